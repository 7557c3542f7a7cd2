"""Named training presets: the YAML files in the repository's ``policies/`` directory.

``paper``  the paper's SAC configuration (``policies/paper.yaml``).
``fast``   CrossQ, a more sample-efficient alternative (``policies/fast.yaml``; the file
           explains the choice).

A preset name or a path to any YAML file in the same format is accepted by
:func:`load_preset`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from bt_assembly.config import did_you_mean
from bt_assembly.errors import ConfigError
from bt_assembly.learn.train import TrainConfig

PRESET_DIR = Path(__file__).resolve().parents[2] / "policies"
"""``<repository>/policies``."""


def list_presets() -> list[str]:
    """Names of the presets found in :data:`PRESET_DIR` (file stems), sorted."""
    if not PRESET_DIR.is_dir():
        return []
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))


def preset_path(name: str | os.PathLike[str]) -> Path:
    """The YAML file of a preset name, or ``name`` itself if it is a path to a file."""
    p = Path(name)
    if p.suffix in (".yaml", ".yml") or p.is_file():
        if not p.is_file():
            raise ConfigError("file not found", file=os.fspath(p))
        return p
    candidate = PRESET_DIR / f"{name}.yaml"
    if not candidate.is_file():
        raise ConfigError(f"unknown preset {os.fspath(name)!r}"
                          f"{did_you_mean(os.fspath(name), list_presets())}", field="preset")
    return candidate


def load_preset(name: str | os.PathLike[str],
                overrides: Mapping[str, Any] | None = None) -> TrainConfig:
    """:class:`TrainConfig` of a preset name or YAML path, with optional ``overrides``."""
    return TrainConfig.from_yaml(preset_path(name), overrides)
