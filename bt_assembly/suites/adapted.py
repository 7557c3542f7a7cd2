"""An adapted skill folder (written by ``bt-assembly adapt``), read as a controller.

A folder is an adapted skill when it holds ``overlay.yaml`` (:mod:`bt_assembly.skills.overlay`:
only what changed against the tree and gains it was made for) and, where the residual stage
ran, ``policy.npz`` (the residual, trained on the overlaid tree). ``adapt`` writes
``overlay.yaml`` only when the adapted skill beat the nominal on held-out seeds; its study,
report and Pareto plot lie beside it (:mod:`bt_assembly.adapt`).

It runs as ``--adapted DIR`` (``run``, ``eval``, ``sweep``) or as a suite controller
``NAME=adapted:DIR``: on the tree the overlay names in ``base.tree`` (a path under the
resource root, or absolute), else the suite's; the overlay's gains change the suite's gain
file. A folder without ``overlay.yaml`` is refused with one line.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

from bt_assembly.errors import ConfigError
from bt_assembly.paths import resource_root

OVERLAY_FILE = "overlay.yaml"
POLICY_FILE = "policy.npz"


@dataclass(frozen=True)
class Adapted:
    """An adapted skill folder: its ``overlay`` (an
    :class:`~bt_assembly.skills.overlay.Overlay`), the residual ``policy`` file (``"none"``
    when stage 2 did not run) and the ``tree`` it was made for (None: not recorded)."""

    folder: str
    overlay: Any
    policy: str
    tree: str | None

    def task_overlay(self) -> dict[str, Any]:
        """The overlay as an episode task carries it (plain data and its file)."""
        return {"data": self.overlay.as_data(), "file": self.overlay.file}


def base_path(value: str) -> str:
    """A ``base`` path of an overlay: absolute as is, relative under the resource root."""
    return value if os.path.isabs(value) else os.fspath(resource_root() / value)


def load_adapted(folder: str | os.PathLike[str], where: str = "--adapted") -> Adapted:
    """Reads an adapted skill folder (module docstring); errors are one line at ``where``."""
    from bt_assembly.skills.overlay import load_overlay

    folder = os.path.abspath(os.path.expanduser(os.fspath(folder)))
    path = os.path.join(folder, OVERLAY_FILE)
    if not os.path.isdir(folder):
        raise ConfigError(f"{folder}: no such folder", field=where)
    if not os.path.isfile(path):
        raise ConfigError(f"{folder} is not an adapted skill (no {OVERLAY_FILE}: adapt ships "
                          "one only when the adapted skill beat the nominal)", field=where)
    ov = load_overlay(path)
    policy = os.path.join(folder, POLICY_FILE)
    tree = ov.base.get("tree")
    if tree is not None and not os.path.isfile(base_path(tree)):
        raise ConfigError(f"base tree not found: {base_path(tree)}", file=path,
                          field="base.tree")
    return Adapted(folder, ov, policy if os.path.isfile(policy) else "none",
                   base_path(tree) if tree is not None else None)


__all__ = ["OVERLAY_FILE", "POLICY_FILE", "Adapted", "base_path", "load_adapted"]
