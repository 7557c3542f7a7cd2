"""The checkpoint store of a training directory, and resuming from it.

``out_dir/checkpoints/step_<N>.zip`` (the model), ``step_<N>.yaml`` (the config) and
``step_<N>.replay.pkl`` (the replay buffer, kept with the newest checkpoint only: they are
large, about 0.7 GB at 1e6 transitions of 72 + 24 numbers). Each file is written to
``<name>.tmp`` and renamed, the model zip last, so a checkpoint whose zip exists is complete
(:func:`write_checkpoint`, :func:`list_checkpoints`, :func:`latest_checkpoint`). A resume
must keep the model hyperparameters (:func:`check_resume`) and reseeds with
:func:`resume_seed`.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bt_assembly.atomic import atomic_write
from bt_assembly.errors import ConfigError
from bt_assembly.learn.train_config import MODEL_FIELDS, TrainConfig


@dataclass(frozen=True)
class Checkpoint:
    """One complete checkpoint in ``out_dir/checkpoints``."""

    step: int
    model_path: Path
    config_path: Path
    replay_path: Path | None


_CKPT_RE = re.compile(r"^step_(\d+)\.zip$")


def _ckpt_paths(ckpt_dir: Path, step: int) -> tuple[Path, Path, Path]:
    """The model zip, config YAML and replay buffer paths of the checkpoint at ``step``."""
    stem = ckpt_dir / f"step_{step:09d}"
    return (stem.with_name(stem.name + ".zip"), stem.with_name(stem.name + ".yaml"),
            stem.with_name(stem.name + ".replay.pkl"))


def list_checkpoints(out_dir: str | os.PathLike[str]) -> list[Checkpoint]:
    """Complete checkpoints of a training directory, oldest first."""
    ckpt_dir = Path(out_dir) / "checkpoints"
    if not ckpt_dir.is_dir():
        return []
    out = []
    for p in ckpt_dir.iterdir():
        m = _CKPT_RE.match(p.name)
        if m:
            step = int(m.group(1))
            zip_path, cfg_path, replay = _ckpt_paths(ckpt_dir, step)
            out.append(Checkpoint(step, zip_path, cfg_path, replay if replay.exists() else None))
    return sorted(out, key=lambda c: c.step)


def latest_checkpoint(out_dir: str | os.PathLike[str]) -> Checkpoint | None:
    """The newest complete checkpoint, or ``None``."""
    ckpts = list_checkpoints(out_dir)
    return ckpts[-1] if ckpts else None


def write_checkpoint(out_dir: Path, model: Any, config: TrainConfig) -> int:
    """Writes the checkpoint of ``model`` at its step count into ``out_dir/checkpoints``
    (the replay buffer if ``config.save_replay_buffer``, the config, the model zip last) and
    deletes the older checkpoints' replay buffers; returns the step."""
    n = model.num_timesteps
    ckpt_dir = out_dir / "checkpoints"
    ckpt_dir.mkdir(exist_ok=True)
    zip_path, cfg_path, replay_path = _ckpt_paths(ckpt_dir, n)
    if config.save_replay_buffer:
        atomic_write(replay_path, model.save_replay_buffer)
    config.save_yaml(cfg_path)
    atomic_write(zip_path, model.save)
    for old in list_checkpoints(out_dir):
        if old.step != n and old.replay_path is not None:
            old.replay_path.unlink()
    return int(n)


def derived_seed(seed: int, stream: int) -> int:
    """A seed in [0, 2**31) derived from the config ``seed`` and a ``stream`` number (numpy
    ``SeedSequence([seed, stream])``): the same pair, the same seed."""
    return int(np.random.SeedSequence([seed, stream]).generate_state(1)[0] % 2**31)


def resume_seed(seed: int, step: int) -> int:
    """The seed a resumed run reseeds its RNGs with (the networks' noise, the replay sampling,
    env ``i`` with this + i): :func:`derived_seed` of the config seed and the checkpoint's
    step count, so resuming the same checkpoint twice gives the same run."""
    return derived_seed(seed, step)


def check_resume(config: TrainConfig, ckpt: Checkpoint) -> None:
    """A :class:`ConfigError` naming the checkpoint's config when ``config`` changes one of
    :data:`~bt_assembly.learn.train_config.MODEL_FIELDS`."""
    saved = TrainConfig.from_yaml(ckpt.config_path).to_dict()
    now = config.to_dict()
    diff = [k for k in MODEL_FIELDS if saved[k] != now[k]]
    if diff:
        shown = ", ".join(f"{k}: {saved[k]!r} -> {now[k]!r}" for k in diff)
        raise ConfigError(f"cannot resume with changed model hyperparameters ({shown}); "
                          "use the checkpoint's values or start a new run",
                          file=str(ckpt.config_path))


__all__ = ["Checkpoint", "check_resume", "latest_checkpoint",
           "list_checkpoints", "resume_seed", "write_checkpoint"]
