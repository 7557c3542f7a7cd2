"""Training speed: SAC update rate and FLOP efficiency, sbx vs stable-baselines3, env steps/s.

    python bench/train_speed.py [--quick] [--env bt_assembly/Assembly-v0] [--history-len 4]

Prints, at the paper's size (batch 400, actor and critics [400, 400, 200], obs 18 * l, act 24):

1. sbx SAC updates/s, called as in training (one ``train(gradient_steps=1)`` per env step,
   replay sampling included) and fused (``gradient_steps=32`` in one jitted call).
2. The FLOP rate those imply (analytic count, :func:`sac_update_flops`) against a plain
   ``jax.numpy`` matmul's FLOP rate measured in the same run (ratio printed).
3. stable-baselines3 (torch) SAC updates/s on the same spaces and config (ratio printed).
4. Env steps/s without learning (random actions) for ``--env``; if that id cannot be made,
   a clearly labelled stand-in env with the same spaces and no physics is used instead.
5. One policy decision: the compact numpy artefact vs sbx ``predict``.

Each measurement runs for about ``--seconds`` (3 s; 1 s with ``--quick``) after a warm-up
that absorbs JIT compilation.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bt_assembly.learn.action_map import ACTION_DIM  # noqa: E402  (after the path above)
from bt_assembly.skills.obs import CLIP  # noqa: E402

PAPER_ARCH = (400, 400, 200)
BATCH = 400


def mlp_flops(sizes: Sequence[int]) -> int:
    """Forward FLOPs per sample of a dense MLP with layer widths ``sizes`` (in, ..., out):
    ``2 * sum(in_i * out_i)`` (multiply-adds; biases and activations are ignored)."""
    return 2 * sum(a * b for a, b in zip(sizes[:-1], sizes[1:], strict=True))


def sac_update_flops(obs_dim: int, act_dim: int, arch: Sequence[int], batch: int) -> int:
    """FLOPs of one SAC update (2 critics, policy_delay 1), counted analytically.

    With ``Fa`` = actor forward per sample (``obs -> arch -> 2 * act``: mean and log_std
    heads) and ``Fq`` = one critic forward per sample (``obs + act -> arch -> 1``), and a
    backward pass costing 2 forwards when both weight and input gradients are needed, 1 when
    only input gradients are:

    * critic step: actor forward on next_obs (``Fa``), 2 target critics (``2 Fq``), 2 critics
      forward (``2 Fq``) and backward (``4 Fq``): ``Fa + 8 Fq``;
    * actor step: actor forward (``Fa``), 2 critics forward (``2 Fq``), backward through
      the critics to the action only (``2 Fq``) and through the actor (``2 Fa``):
      ``3 Fa + 4 Fq``;

    total ``batch * (4 Fa + 12 Fq)``. Adam, the target soft update and the entropy
    coefficient are O(parameters), under 1 % at batch 400, and are left out.
    """
    fa = mlp_flops([obs_dim, *arch, 2 * act_dim])
    fq = mlp_flops([obs_dim + act_dim, *arch, 1])
    return batch * (4 * fa + 12 * fq)


def _timed(fn: Callable[[], object], seconds: float, min_calls: int = 3) -> tuple[int, float]:
    """Calls ``fn`` repeatedly for about ``seconds``; returns (calls, elapsed)."""
    n = 0
    t0 = time.perf_counter()
    while True:
        fn()
        n += 1
        dt = time.perf_counter() - t0
        if n >= min_calls and dt >= seconds:
            return n, dt


class StandInEnv:
    """NOT the simulator: the real spaces (obs 18 * l in [-5, 5], act 24 in [-1, 1]) with
    random observations, zero reward and 200-step episodes. Used only where an env is needed
    for its spaces, and for the env-speed line when ``--env`` cannot be made."""

    def __init__(self, history_len: int, seed: int = 0):
        import gymnasium as gym

        self.observation_space = gym.spaces.Box(-CLIP, CLIP, (18 * history_len,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self._rng = np.random.default_rng(seed)
        self._t = 0

    def _obs(self) -> np.ndarray:
        return self._rng.uniform(-1.0, 1.0, self.observation_space.shape).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._t = 0
        return self._obs(), {}

    def step(self, action):
        self._t += 1
        return self._obs(), 0.0, False, self._t >= 200, {}

    def close(self) -> None:
        pass


def _as_gym(env: StandInEnv):
    import gymnasium as gym

    class _Wrapped(gym.Env):
        def __init__(self) -> None:
            self.observation_space = env.observation_space
            self.action_space = env.action_space

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return env.reset(seed=seed, options=options)

        def step(self, action):
            return env.step(action)

    return _Wrapped()


def _fill_buffer(model, obs_dim: int, n: int, rng: np.random.Generator) -> None:
    for _ in range(n):
        obs = rng.uniform(-1, 1, (1, obs_dim)).astype(np.float32)
        nxt = rng.uniform(-1, 1, (1, obs_dim)).astype(np.float32)
        act = rng.uniform(-1, 1, (1, ACTION_DIM)).astype(np.float32)
        model.replay_buffer.add(obs, nxt, act, rng.normal(size=1).astype(np.float32),
                                np.zeros(1, np.float32), [{}])


def _update_rate(model, seconds: float, gradient_steps: int, batch: int = BATCH) -> float:
    from stable_baselines3.common.logger import configure

    model.set_logger(configure(None, []))
    for _ in range(3):  # compile / warm up
        model.train(gradient_steps=gradient_steps, batch_size=batch)
    n, dt = _timed(lambda: model.train(gradient_steps=gradient_steps, batch_size=batch),
                   seconds)
    return n * gradient_steps / dt


def fast_preset_rate(spaces_env, obs_dim: int, seconds: float,
                     rng: np.random.Generator) -> tuple[float, str]:
    """Updates/s of the ``fast`` preset (policies/fast.yaml) on the same spaces."""
    from bt_assembly.learn.presets import load_preset
    from bt_assembly.learn.train_config import algo_class

    cfg = load_preset("fast")
    kwargs = dict(learning_rate=cfg.learning_rate, buffer_size=20_000,
                  batch_size=cfg.batch_size, learning_starts=0, gamma=cfg.gamma,
                  policy_delay=cfg.policy_delay, policy_kwargs={"net_arch": list(cfg.net_arch)},
                  seed=0, verbose=0)
    if cfg.algo == "sac":
        kwargs["tau"] = cfg.tau
    model = algo_class(cfg.algo)("MlpPolicy", spaces_env, **kwargs)
    _fill_buffer(model, obs_dim, 5000, rng)
    rate = _update_rate(model, seconds, 1, cfg.batch_size)
    return rate, (f"{cfg.algo}, net {list(cfg.net_arch)}, batch {cfg.batch_size}, "
                  f"policy_delay {cfg.policy_delay}")


def matmul_flop_rate(n: int, seconds: float) -> float:
    """FLOP/s of a jitted float32 ``(n x n) @ (n x n)`` matmul in jax.numpy."""
    import jax
    import jax.numpy as jnp

    key_a, key_b = jax.random.split(jax.random.PRNGKey(0))
    a = jax.random.normal(key_a, (n, n), jnp.float32)
    b = jax.random.normal(key_b, (n, n), jnp.float32)
    f = jax.jit(lambda x, y: x @ y)
    f(a, b).block_until_ready()
    calls, dt = _timed(lambda: f(a, b).block_until_ready(), seconds)
    return calls * 2.0 * n**3 / dt


def env_rate(env_id: str, history_len: int, seconds: float, seed: int) -> tuple[float, str]:
    """Env steps/s with random actions (resets included, the first one excluded)."""
    label = env_id
    try:
        import gymnasium as gym

        if env_id.startswith("bt_assembly/") and env_id not in gym.registry:
            import bt_assembly.learn.envs  # noqa: F401  (registers the bt_assembly/ ids)
        env = gym.make(env_id, history_len=history_len)
    except Exception as exc:  # noqa: BLE001 - any failure: fall back, and say why
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        env = StandInEnv(history_len, seed)
        label = (f"STAND-IN env (no physics, random observations) because {env_id!r} could "
                 f"not be made: {why}")
    rng = np.random.default_rng(seed)
    try:
        env.reset(seed=seed)
        episodes = [0]

        def one() -> None:
            a = rng.uniform(-1.0, 1.0, ACTION_DIM).astype(np.float32)
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                episodes[0] += 1
                env.reset(seed=seed + episodes[0])

        n, dt = _timed(one, seconds)
    finally:
        env.close()
    return n / dt, f"{label} ({episodes[0]} episode ends in {n} steps)"


def decision_latency(model, obs_dim: int, seconds: float) -> tuple[float, float]:
    """Seconds per decision: compact artefact ``act`` vs sbx ``predict(deterministic)``."""
    from bt_assembly.learn.artefact import CompactPolicy, export_actor

    obs = np.random.default_rng(1).uniform(-1, 1, obs_dim).astype(np.float32)
    with tempfile.TemporaryDirectory() as d:
        path = export_actor(model, os.path.join(d, "p.npz"))
        pol = CompactPolicy.load(path)
    for _ in range(200):
        pol.act(obs)
        model.predict(obs, deterministic=True)
    best = []
    for _ in range(5):  # best of 5 windows: the least disturbed by other processes
        n, dt = _timed(lambda: pol.act(obs), seconds / 5, min_calls=200)
        best.append(dt / n)
    n, dt = _timed(lambda: model.predict(obs, deterministic=True), seconds, min_calls=50)
    return min(best), dt / n


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1 s per measurement")
    ap.add_argument("--seconds", type=float, default=None, help="seconds per measurement")
    ap.add_argument("--env", default="bt_assembly/Assembly-v0", help="env id for steps/s")
    ap.add_argument("--history-len", type=int, default=4, help="l (obs = 18 * l)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    seconds = args.seconds if args.seconds is not None else (1.0 if args.quick else 3.0)
    obs_dim = 18 * args.history_len

    import jax
    import sbx
    import stable_baselines3 as sb3
    import torch

    rng = np.random.default_rng(args.seed)
    print(f"train_speed: obs {obs_dim} (l={args.history_len}), act {ACTION_DIM}, batch {BATCH}, "
          f"net {list(PAPER_ARCH)}; {seconds:g} s per measurement")
    print(f"  jax {jax.__version__} on {jax.devices()[0].platform} ({os.cpu_count()} CPUs), "
          f"sbx {sbx.__version__}, torch {torch.__version__} ({torch.get_num_threads()} "
          f"threads), stable-baselines3 {sb3.__version__}")

    common = dict(learning_rate=1e-4, buffer_size=20_000, batch_size=BATCH,
                  learning_starts=0, policy_kwargs={"net_arch": list(PAPER_ARCH)},
                  seed=args.seed, verbose=0)
    spaces_env = _as_gym(StandInEnv(args.history_len, args.seed))
    jmodel = sbx.SAC("MlpPolicy", spaces_env, **common)
    _fill_buffer(jmodel, obs_dim, 5000, rng)
    ups_step = _update_rate(jmodel, seconds, 1)
    ups_fused = _update_rate(jmodel, seconds, 32)
    fast_rate, fast_label = fast_preset_rate(spaces_env, obs_dim, seconds, rng)
    print("\n[1] sbx SAC update rate")
    print(f"  as in training (train(gradient_steps=1) per env step): {ups_step:8.1f} updates/s")
    print(f"  fused (gradient_steps=32 per jitted call):             {ups_fused:8.1f} updates/s")
    print(f"  fast preset ({fast_label}): {fast_rate:8.1f} updates/s "
          f"({fast_rate / ups_step:.1f}x the paper preset)")

    flops = sac_update_flops(obs_dim, ACTION_DIM, PAPER_ARCH, BATCH)
    mm_small = matmul_flop_rate(400, seconds)
    mm_big = matmul_flop_rate(1024, seconds)
    print("\n[2] FLOP rate (one update = batch * (4 Fa + 12 Fq), see sac_update_flops)")
    print(f"  FLOPs per update: {flops / 1e9:.3f} GFLOP")
    print(f"  SAC as in training: {ups_step * flops / 1e9:7.2f} GFLOP/s;  fused: "
          f"{ups_fused * flops / 1e9:7.2f} GFLOP/s")
    print(f"  jax.numpy matmul 400^3: {mm_small / 1e9:7.2f} GFLOP/s;  1024^3: "
          f"{mm_big / 1e9:7.2f} GFLOP/s")
    print(f"  ratio SAC / matmul 400^3: as in training {ups_step * flops / mm_small:.2f}, "
          f"fused {ups_fused * flops / mm_small:.2f}")

    tmodel = sb3.SAC("MlpPolicy", spaces_env, device="cpu", **common)
    _fill_buffer(tmodel, obs_dim, 5000, rng)
    ups_torch = _update_rate(tmodel, seconds, 1)
    print("\n[3] sbx (jax) vs stable-baselines3 (torch), same spaces and config")
    print(f"  sb3 SAC: {ups_torch:8.1f} updates/s;  sbx SAC: {ups_step:8.1f} updates/s;  "
          f"ratio sbx/sb3 = {ups_step / ups_torch:.2f}")

    rate, label = env_rate(args.env, args.history_len, seconds, args.seed)
    print("\n[4] env steps/s without learning (random actions)")
    print(f"  {rate:8.1f} steps/s: {label}")
    if ups_step > 0:
        print(f"  with one update per step, training runs at most "
              f"{1.0 / (1.0 / rate + 1.0 / ups_step):.1f} steps/s")

    t_act, t_pred = decision_latency(jmodel, obs_dim, seconds)
    print("\n[5] one policy decision (paper size)")
    print(f"  compact numpy act(): {t_act * 1e6:7.1f} us;  sbx predict(deterministic): "
          f"{t_pred * 1e6:7.1f} us;  speed-up {t_pred / t_act:.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
