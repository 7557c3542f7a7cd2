"""Where the shipped suites live, and a suite file from a name or a path."""

from __future__ import annotations

import os
from pathlib import Path

from bt_assembly.config import did_you_mean
from bt_assembly.errors import ConfigError
from bt_assembly.paths import resource_root


def suites_dir() -> Path:
    """Where the shipped suites live: ``suites/`` under the resource root (the checkout's
    top-level ``suites/``, or the wheel's ``bt_assembly/data/suites``). A ``BT_ASSEMBLY_HOME``
    laid out before the suites moved, with only ``tests/scenarios/``, is still read there."""
    root = resource_root()
    legacy = root / "tests" / "scenarios"
    if not (root / "suites").is_dir() and legacy.is_dir():
        return legacy
    return root / "suites"


def find_suite(name_or_path: str) -> str:
    """A suite file from a path, or from a bare name of a shipped suite (``paper``)."""
    if os.path.exists(name_or_path) or os.sep in name_or_path or name_or_path.endswith(
            (".yaml", ".yml")):
        return name_or_path
    candidate = suites_dir() / f"{name_or_path}.yaml"
    if candidate.is_file():
        return os.fspath(candidate)
    shipped = sorted(p.stem for p in suites_dir().glob("*.yaml")) if suites_dir().is_dir() else []
    raise ConfigError(f"no suite file {name_or_path!r}{did_you_mean(name_or_path, shipped)}",
                      field="--suite")


__all__ = ["find_suite", "suites_dir"]
