"""Experience collection across processes: env steps/s of one ``Assembly-v0`` env in this
process against stable-baselines3's ``SubprocVecEnv`` with N envs in worker processes.

    python bench/vec_env_speed.py [--envs 2] [--seconds 20] [--env bt_assembly/Assembly-v0]

Random actions in [-1, 1] (seeded), resets included. Each variant first steps through a
warm-up (the workers' imports, compiled kernels and settled grasp, not counted), then steps
for ``--seconds``. SB3's off-policy algorithms (and sbx's, which share its collection loop)
take such a VecEnv as ``env`` with ``n_envs > 1``: one ``step`` of the VecEnv is one
transition per env, so steps/s here counts transitions of all envs together.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any

import numpy as np

ACT_DIM = 24


def make(env_id: str, seed: int) -> Any:
    def _init() -> Any:
        import gymnasium as gym

        import bt_assembly.learn.envs  # noqa: F401  (registers the ids)

        env = gym.make(env_id)
        env.reset(seed=seed)
        return env

    return _init


def rate(vec: Any, n_envs: int, seconds: float, warm_steps: int, seed: int) -> float:
    """Transitions per second of ``vec`` (an SB3 VecEnv) after ``warm_steps`` steps."""
    rng = np.random.default_rng(seed)

    def step() -> None:
        vec.step(rng.uniform(-1.0, 1.0, (n_envs, ACT_DIM)).astype(np.float32))

    vec.reset()
    for _ in range(warm_steps):
        step()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        step()
        n += 1
    return n * n_envs / (time.perf_counter() - t0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=2, help="N, the SubprocVecEnv's envs")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--env", default="bt_assembly/Assembly-v0")
    ap.add_argument("--warm-steps", type=int, default=40)
    a = ap.parse_args()
    if a.envs < 2 or a.seconds <= 0:
        ap.error("--envs must be at least 2 and --seconds positive")
    os.environ.setdefault("MENAGERIE_ROOT", os.path.join(os.path.dirname(__file__), "..", "..",
                                                         "shared", "menagerie"))
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    print(f"{a.env}, random actions, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}",
          flush=True)
    one = DummyVecEnv([make(a.env, 0)])
    r1 = rate(one, 1, a.seconds, a.warm_steps, 0)
    one.close()
    print(f"  1 env in this process:  {r1:7.1f} env steps/s", flush=True)
    sub = SubprocVecEnv([make(a.env, i) for i in range(a.envs)], start_method="spawn")
    rn = rate(sub, a.envs, a.seconds, a.warm_steps, 0)
    sub.close()
    print(f"  SubprocVecEnv, {a.envs} envs: {rn:7.1f} env steps/s "
          f"({rn / r1:.2f}x, efficiency {rn / (a.envs * r1):.0%})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
