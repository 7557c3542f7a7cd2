"""Locating the official MuJoCo Menagerie models (UR5e, Robotiq 2F-85, Franka Panda).

Resolution is the ``mujoco-menagerie`` package's own: ``MENAGERIE_ROOT=<dir>`` makes it read
``<dir>/<robot name>``; otherwise it downloads the model on first use into its cache. Every
failure becomes one :class:`~bt_assembly.errors.ModelNotFoundError` that names both fixes.
"""

from __future__ import annotations

import os

import mujoco

from bt_assembly.errors import ModelNotFoundError

UR5E = ("universal_robots_ur5e", "ur5e")
ROBOTIQ_2F85 = ("robotiq_2f85", "2f85")
PANDA = ("franka_emika_panda", "panda")


def _fix_hint(robot: str) -> str:
    root = os.environ.get("MENAGERIE_ROOT")
    where = (f"MENAGERIE_ROOT={root} has no folder {robot}/" if root
             else "MENAGERIE_ROOT is unset and the download failed")
    return (f"Menagerie model {robot!r} not found ({where}). Fix: connect to the internet so "
            f"mujoco-menagerie can download it on first use, or set MENAGERIE_ROOT=<dir> where "
            f"<dir>/{robot}/ holds the model (e.g. a clone of mujoco_menagerie).")


def load_spec(robot: str, entry: str) -> mujoco.MjSpec:
    """A fresh, editable :class:`mujoco.MjSpec` of ``robot``'s entry point ``entry``.

    A spec can be attached only once, so call this again for every composition.
    Raises :class:`ModelNotFoundError` with the way to fix it when the model is missing.
    """
    try:
        import mujoco_menagerie as mm
    except ImportError as exc:  # pragma: no cover - it is a hard dependency
        raise ModelNotFoundError("the mujoco-menagerie package is not installed: "
                                 "pip install mujoco-menagerie") from exc
    try:
        return mm.get(robot).spec(entry)
    except mm.MenagerieError as exc:
        raise ModelNotFoundError(f"{_fix_hint(robot)} [{exc}]") from exc
    except (OSError, ValueError) as exc:
        raise ModelNotFoundError(f"{_fix_hint(robot)} [{exc}]") from exc
