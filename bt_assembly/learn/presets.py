"""Named training presets: the YAML files in the ``policies/`` resource folder.

The folder is :func:`bt_assembly.paths.resource` ``("policies")``: ``<checkout>/policies`` in a
source checkout, ``bt_assembly/data/policies`` in an installed wheel, or
``$BT_ASSEMBLY_HOME/policies``.

``paper``  the paper's SAC configuration (``policies/paper.yaml``).
``fast``   CrossQ, a more sample-efficient alternative (``policies/fast.yaml``; the file
           explains the choice).
``fast_wide`` ``fast`` with the wide residual authority (``action_mode: relative_wide``;
           the file names the differences).
``fast_wide_fused`` ``fast_wide`` with fused updates (32 per jitted call; the file names
           the differences).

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
from bt_assembly.learn.train_config import TrainConfig
from bt_assembly.paths import resource


def preset_dir() -> Path:
    """The folder holding the preset YAML files."""
    return resource("policies")


def list_presets() -> list[str]:
    """Names of the presets found in :func:`preset_dir` (file stems), sorted."""
    d = preset_dir()
    if not d.is_dir():
        return []
    return sorted(p.stem for p in d.glob("*.yaml"))


def preset_path(name: str | os.PathLike[str]) -> Path:
    """The YAML file of a preset name, or ``name`` itself if it is a path to a file."""
    p = Path(name)
    if p.suffix in (".yaml", ".yml") or p.is_file():
        if not p.is_file():
            raise ConfigError("file not found", file=os.fspath(p))
        return p
    candidate = preset_dir() / f"{name}.yaml"
    if not candidate.is_file():
        raise ConfigError(f"unknown preset {os.fspath(name)!r}"
                          f"{did_you_mean(os.fspath(name), list_presets())}", field="preset")
    return candidate


def load_preset(name: str | os.PathLike[str],
                overrides: Mapping[str, Any] | None = None) -> TrainConfig:
    """:class:`TrainConfig` of a preset name or YAML path, with optional ``overrides``."""
    return TrainConfig.from_yaml(preset_path(name), overrides)
