"""The envs a training runs on: one checked env, or ``n_envs`` in spawned worker processes.

:func:`build_env` makes the env of a :class:`~bt_assembly.learn.train_config.TrainConfig`
(``gymnasium.make`` of its id, or a factory) and checks its spaces against the policy's
``(18 * history_len,)`` observations and ``(24,)`` actions; :func:`build_vec_env` runs
``n_envs`` of them, each in its own spawned process (stable-baselines3's ``SubprocVecEnv``),
whose workers ignore SIGINT and SIGTERM so that the learner can finish its step and write its
checkpoint.
"""

from __future__ import annotations

import signal
from collections.abc import Callable
from typing import Any

from bt_assembly.config import did_you_mean
from bt_assembly.errors import ConfigError
from bt_assembly.learn.train_config import ACT_DIM, OBS_PER_STEP, TrainConfig


def build_env(config: TrainConfig, make_env: Callable[[], Any] | None = None) -> Any:
    """The env :func:`train` uses: ``make_env()`` if given, else
    ``gymnasium.make(config.env_id, history_len=config.history_len, **config.env_kwargs)``
    with its spaces checked against ``(18 * history_len,)`` and ``(24,)``.

    Ids under ``bt_assembly/`` are registered by importing :mod:`bt_assembly.learn.envs`
    first; other ids must be registered already or written ``module:EnvId``.
    """
    import gymnasium

    if make_env is not None:
        return make_env()
    env_id = config.env_id
    if env_id.startswith("bt_assembly/") and env_id not in gymnasium.registry:
        import bt_assembly.learn.envs  # noqa: F401  (registers the bt_assembly/ ids)
    if ":" not in env_id and env_id not in gymnasium.registry:
        raise ConfigError(f"environment {env_id!r} is not registered"
                          f"{did_you_mean(env_id, gymnasium.registry.keys())}; import the "
                          "module that registers it, or write 'module:EnvId'", field="env_id")
    env = gymnasium.make(env_id, history_len=config.history_len, **config.env_kwargs)
    want = (OBS_PER_STEP * config.history_len,)
    if tuple(env.observation_space.shape or ()) != want:
        env.close()
        raise ConfigError(f"env {env_id!r} has observation shape {env.observation_space.shape},"
                          f" expected {want} (18 * history_len {config.history_len})",
                          field="env_id")
    if tuple(env.action_space.shape or ()) != (ACT_DIM,):
        env.close()
        raise ConfigError(f"env {env_id!r} has action shape {env.action_space.shape}, "
                          f"expected ({ACT_DIM},)", field="env_id")
    return env


class _EnvFactory:
    """Builds one training env in a :class:`SubprocVecEnv` worker process (picklable: the
    config and ``make_env``, which must then be a module-level function or class).

    The worker ignores SIGINT and SIGTERM: a Ctrl-C reaches the whole process group, and the
    main process must be able to finish its step and write its checkpoint; a worker ends
    when the main process closes the VecEnv or its pipe (the main process died)."""

    def __init__(self, config: TrainConfig, make_env: Callable[[], Any] | None) -> None:
        self.config = config
        self.make_env = make_env

    def __call__(self) -> Any:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
        return learner_env(build_env(self.config, self.make_env), self.config)


class ScaledReward:
    """The reward times ``scale``, as a picklable callable for gymnasium's ``TransformReward``."""

    def __init__(self, scale: float) -> None:
        self.scale = scale

    def __call__(self, reward: Any) -> float:
        return float(reward) * self.scale


def learner_env(env: Any, config: TrainConfig) -> Any:
    """``env`` as the learner sees it: in a stable-baselines3 ``Monitor`` (episode returns and
    lengths in the env's own units, for the rollout logs), and with ``config.reward_scale`` != 1
    its reward multiplied by that factor outside the Monitor, so that the replay buffer holds
    the scaled reward."""
    import gymnasium
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(env)
    if config.reward_scale != 1.0:
        env = gymnasium.wrappers.TransformReward(env, ScaledReward(config.reward_scale))
    return env


def build_vec_env(config: TrainConfig, make_env: Callable[[], Any] | None = None) -> Any:
    """``config.n_envs`` training envs (:func:`build_env` each), every one in its own
    spawned process (stable-baselines3's ``SubprocVecEnv``). One vec step is one env step of
    each env; the model seeds env ``i`` with ``seed + i`` (sb3's ``VecEnv.seed``)."""
    from stable_baselines3.common.vec_env import SubprocVecEnv

    return SubprocVecEnv([_EnvFactory(config, make_env) for _ in range(config.n_envs)],
                         start_method="spawn")


__all__ = ["build_env", "build_vec_env"]
