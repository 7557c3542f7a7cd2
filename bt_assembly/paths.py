"""Default locations of user-editable resources, in a checkout and in an installed wheel.

In a source checkout the folders ``trees/``, ``controllers/``, ``policies/``, ``suites/`` and
``assets/`` sit next to the package; a wheel carries copies under ``bt_assembly/data/`` (links
in the checkout; see ``pyproject.toml``). ``BT_ASSEMBLY_HOME=<dir>`` overrides both. The
checkout's ``experiments/`` is not a resource: nothing in the package reads it.
"""

from __future__ import annotations

import os
from pathlib import Path

_PKG = Path(__file__).resolve().parent


def resource_root() -> Path:
    """The folder holding ``trees/``, ``controllers/``, ``policies/``, ``suites/`` and
    ``assets/``: ``$BT_ASSEMBLY_HOME`` if set, else the checkout when the package runs from
    one, else the wheel's ``bt_assembly/data``."""
    env = os.environ.get("BT_ASSEMBLY_HOME")
    if env:
        return Path(env)
    checkout = _PKG.parent
    if (checkout / "trees").is_dir() and (checkout / "controllers").is_dir():
        return checkout
    return _PKG / "data"


def resource(*parts: str) -> Path:
    """A path under the resource root, e.g. ``resource("trees", "assembly.yaml")``."""
    return resource_root().joinpath(*parts)


def shipped_policy_tree() -> Path:
    """The tree the shipped residual policy (``policies/shipped/policy.npz``) was trained on:
    the probing strategy, ``trees/probe/assembly.yaml``."""
    return resource("trees", "probe", "assembly.yaml")
