"""Experience collection across processes: env steps/s of one ``Assembly-v0`` env in this
process against stable-baselines3's ``SubprocVecEnv`` with N envs in worker processes.

    python bench/vec_env_speed.py [--envs 2] [--seconds 20] [--env bt_assembly/Assembly-v0]

Random actions in [-1, 1] (seeded), resets included. Each variant first steps through a
warm-up (the workers' imports, compiled kernels and settled grasp, not counted), then steps
for ``--seconds``. SB3's off-policy algorithms (and sbx's, which share its collection loop)
take such a VecEnv as ``env`` with ``n_envs > 1``: one ``step`` of the VecEnv is one
transition per env, so steps/s here counts transitions of all envs together.

    python bench/vec_env_speed.py --train [--preset fast] [--steps 800] [--variants 1:1,2:1,2:-1]

The real trainer instead (``bt_assembly.learn.train.train``, learning included): each variant
``N:G`` trains ``--preset`` with ``n_envs = N`` and ``gradient_steps = G`` for ``--steps`` env
steps (``learning_starts`` a quarter of them, one evaluation episode halfway and one at the
end). The figure is the second half's env steps over its wall time less the final
evaluation's, so spawning the envs, the warm-up and the JIT compilation of the first updates
are left out; the evaluation's share of the whole run is printed beside it (evaluation runs
in the learner's process, and collection waits for it). ``2:1`` is SB3's meaning of
``gradient_steps: 1`` with 2 envs (one update per 2 env steps), ``2:-1`` one update per env
step as ``1:1`` does.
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


def train_rate(preset: str, env_id: str, n_envs: int, gradient_steps: int, steps: int,
               seed: int) -> dict[str, float]:
    """One variant of ``--train`` (see the module docstring)."""
    import tempfile

    from bt_assembly.learn.presets import load_preset
    from bt_assembly.learn.train import train

    half = steps // 2
    cfg = load_preset(preset, {"env_id": env_id, "n_envs": n_envs,
                               "gradient_steps": gradient_steps, "total_steps": steps,
                               "learning_starts": steps // 4, "eval_every": half,
                               "eval_episodes": 1, "checkpoint_every": 10 * steps,
                               "save_replay_buffer": False, "seed": seed})
    with tempfile.TemporaryDirectory() as tmp:
        res = train(cfg, os.path.join(tmp, "run"), progress=False)
    first, last = res.evals[0], res.evals[-1]
    learn_s = last["wall_s"] - first["wall_s"] - last["eval_s"]
    eval_s = sum(r["eval_s"] for r in res.evals)
    return {"steps_per_s": (res.num_timesteps - first["step"]) / learn_s,
            "eval_share": eval_s / res.wall_s, "wall_s": res.wall_s}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=2, help="N, the SubprocVecEnv's envs")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--env", default="bt_assembly/Assembly-v0")
    ap.add_argument("--warm-steps", type=int, default=40)
    ap.add_argument("--train", action="store_true", help="time the real trainer instead")
    ap.add_argument("--preset", default="fast", help="--train: the training preset")
    ap.add_argument("--steps", type=int, default=800, help="--train: env steps per variant")
    ap.add_argument("--variants", default="1:1,2:1,2:-1",
                    help="--train: n_envs:gradient_steps, comma-separated")
    a = ap.parse_args()
    if a.envs < 2 or a.seconds <= 0:
        ap.error("--envs must be at least 2 and --seconds positive")
    os.environ.setdefault("MENAGERIE_ROOT", os.path.join(os.path.dirname(__file__), "..", "..",
                                                         "shared", "menagerie"))
    if a.train:
        try:
            variants = [tuple(int(x) for x in v.split(":")) for v in a.variants.split(",")]
        except ValueError:
            ap.error(f"--variants {a.variants!r}: expected N:G[,N:G...]")
        if a.steps < 40 or any(len(v) != 2 or v[0] < 1 for v in variants):
            ap.error("--steps must be at least 40 and each variant N:G with N >= 1")
        print(f"train, {a.preset} preset on {a.env}, {a.steps} env steps per variant, "
              f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}", flush=True)
        base = None
        for n, g in variants:
            r = train_rate(a.preset, a.env, n, g, a.steps, seed=0)
            base = base or r["steps_per_s"]
            print(f"  n_envs {n}, gradient_steps {g:2d}: {r['steps_per_s']:6.1f} env steps/s "
                  f"learning ({r['steps_per_s'] / base:.2f}x the first); evaluation "
                  f"{r['eval_share']:.0%} of the run's {r['wall_s']:.0f} s; load "
                  f"{os.getloadavg()[0]:.2f}", flush=True)
        return 0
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
