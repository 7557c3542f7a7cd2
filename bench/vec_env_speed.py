"""Experience collection across processes: env steps/s of one ``Assembly-v0`` env in this
process against stable-baselines3's ``SubprocVecEnv`` with N envs in worker processes.

    python bench/vec_env_speed.py [--envs 2] [--seconds 20] [--env bt_assembly/Assembly-v0]

Random actions in [-1, 1] (seeded), resets included. Each variant first steps through a
warm-up (the workers' imports, compiled kernels and settled grasp, not counted), then steps
for ``--seconds``. SB3's off-policy algorithms (and sbx's, which share its collection loop)
take such a VecEnv as ``env`` with ``n_envs > 1``: one ``step`` of the VecEnv is one
transition per env, so steps/s here counts transitions of all envs together.

    python bench/vec_env_speed.py --train [--preset fast] [--steps 800] [--eval-episodes 2]
                                  [--variants 1:1,2:1,2:-1,1:1:a,2:-1:a]

The real trainer instead (``bt_assembly.learn.train.train``, learning included): each variant
``N:G[:a]`` trains ``--preset`` with ``n_envs = N`` and ``gradient_steps = G`` (``:a``:
``eval_async``) for ``--steps`` env steps, ``learning_starts`` a quarter of them, with
``--eval-episodes`` evaluation episodes at every quarter. Two figures: the whole run's env
steps per second of wall time (spawning, warm-up, JIT compilation and evaluations
included), and, for in-process evaluation, the learning rate: the last quarter's env steps
over its wall time less the final evaluation's (start-up and compilation left out).
``2:1`` is SB3's meaning of ``gradient_steps: 1`` with 2 envs (one update per 2 env steps),
``2:-1`` one update per env step as ``1:1`` does.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any

import numpy as np

from bt_assembly.learn.action_map import ACTION_DIM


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
        vec.step(rng.uniform(-1.0, 1.0, (n_envs, ACTION_DIM)).astype(np.float32))

    vec.reset()
    for _ in range(warm_steps):
        step()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        step()
        n += 1
    return n * n_envs / (time.perf_counter() - t0)


def train_rate(preset: str, env_id: str, n_envs: int, gradient_steps: int, eval_async: bool,
               steps: int, eval_episodes: int, seed: int) -> dict[str, Any]:
    """One variant of ``--train`` (see the module docstring)."""
    import tempfile

    from bt_assembly.learn.presets import load_preset
    from bt_assembly.learn.train import train

    quarter = steps // 4
    cfg = load_preset(preset, {"env_id": env_id, "n_envs": n_envs,
                               "gradient_steps": gradient_steps, "total_steps": steps,
                               "learning_starts": quarter, "eval_every": quarter,
                               "eval_episodes": eval_episodes, "eval_async": eval_async,
                               "checkpoint_every": 10 * steps, "save_replay_buffer": False,
                               "seed": seed})
    with tempfile.TemporaryDirectory() as tmp:
        res = train(cfg, os.path.join(tmp, "run"), progress=False)
    out: dict[str, Any] = {"run_rate": res.num_timesteps / res.wall_s, "wall_s": res.wall_s,
                           "eval_s": sum(r["eval_s"] for r in res.evals), "learn_rate": None,
                           "returns": [round(r["mean_return"], 2) for r in res.evals]}
    if not eval_async:
        prev, last = res.evals[-2], res.evals[-1]
        learn_s = last["wall_s"] - prev["wall_s"] - last["eval_s"]
        out["learn_rate"] = (last["step"] - prev["step"]) / learn_s
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=2, help="N, the SubprocVecEnv's envs")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--env", default="bt_assembly/Assembly-v0")
    ap.add_argument("--warm-steps", type=int, default=40)
    ap.add_argument("--train", action="store_true", help="time the real trainer instead")
    ap.add_argument("--preset", default="fast", help="--train: the training preset")
    ap.add_argument("--steps", type=int, default=800, help="--train: env steps per variant")
    ap.add_argument("--eval-episodes", type=int, default=2, help="--train: per evaluation")
    ap.add_argument("--variants", default="1:1,2:1,2:-1,1:1:a,2:-1:a",
                    help="--train: n_envs:gradient_steps[:a], comma-separated (a: eval_async)")
    a = ap.parse_args()
    if a.envs < 2 or a.seconds <= 0:
        ap.error("--envs must be at least 2 and --seconds positive")
    os.environ.setdefault("MENAGERIE_ROOT", os.path.join(os.path.dirname(__file__), "..", "..",
                                                         "shared", "menagerie"))
    if a.train:
        variants = []
        for v in a.variants.split(","):
            parts = v.split(":")
            try:
                n, g = int(parts[0]), int(parts[1])
            except (ValueError, IndexError):
                ap.error(f"--variants: {v!r} is not N:G or N:G:a")
            if n < 1 or len(parts) > 3 or parts[2:] not in ([], ["a"]):
                ap.error(f"--variants: {v!r} is not N:G or N:G:a with N >= 1")
            variants.append((n, g, parts[2:] == ["a"]))
        if a.steps < 80 or a.eval_episodes < 1:
            ap.error("--steps must be at least 80 and --eval-episodes positive")
        print(f"train, {a.preset} preset on {a.env}, {a.steps} env steps per variant, "
              f"{a.eval_episodes} episodes per evaluation, {os.cpu_count()} CPUs, load "
              f"{os.getloadavg()[0]:.2f}", flush=True)
        for n, g, asy in variants:
            r = train_rate(a.preset, a.env, n, g, asy, a.steps, a.eval_episodes, seed=0)
            learn = ("" if r["learn_rate"] is None
                     else f", learning {r['learn_rate']:6.1f} env steps/s")
            print(f"  n_envs {n}, gradient_steps {g:2d}, eval {'async' if asy else 'in-process'}"
                  f": whole run {r['run_rate']:6.1f} env steps/s ({r['wall_s']:.0f} s, "
                  f"evaluations {r['eval_s']:.0f} s){learn}; eval returns {r['returns']}; "
                  f"load {os.getloadavg()[0]:.2f}", flush=True)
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
