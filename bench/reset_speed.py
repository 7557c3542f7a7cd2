"""Cost of an episode reset on a warm cell against raw MuJoCo physics of the same model.

A reset (:func:`bt_assembly.sim.episode.setup_episode` on a cell that is already built) samples
the scenario, restores the model data, sets materials and the hole pose, solves the start IK,
places the peg in the grasp and settles it for ``SETTLE_STEPS`` physics steps. Every training
and evaluation episode starts with one, so it must stay small against the episode itself.

Measured in the same process: the mean reset over ``--seeds`` seeds of a scenario with tilt
and start offset ranges (each seed a different start), and the baseline, bare ``mj_step`` of
the same model from the reset state (best of ``--repeats`` runs of ``--steps`` steps). The
reset is printed in milliseconds and as a multiple of one raw step (the robust figure: it
does not change with the machine's speed), next to the former unit-test bound of 50 ms and
a fresh cell from the model cache (``make_cell()`` and a reset: what a warm reset avoids).
Timing is wall clock and thread CPU time (robust to other load on the machine); the garbage
collector is off while timing.

Usage::

    python bench/reset_speed.py [--seeds 20] [--repeats 5] [--steps 500] [--robot ur5e|panda]
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
os.environ.setdefault("MENAGERIE_ROOT", str((REPO_ROOT.parent / "shared" / "menagerie").resolve()))
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from bt_assembly.sim.cell import make_cell  # noqa: E402
from bt_assembly.sim.episode import SETTLE_STEPS, setup_episode  # noqa: E402
from bt_assembly.sim.scenario import default_scenario  # noqa: E402

BOUND_MS = 50.0
"""The mean reset the unit tests once asserted (now this benchmark's reference line)."""


def timed(fn: Callable[[], object]) -> tuple[float, float]:
    """(wall, thread CPU) seconds of one call of ``fn``."""
    gc.disable()
    c0, t0 = time.thread_time(), time.perf_counter()
    fn()
    t1, c1 = time.perf_counter(), time.thread_time()
    gc.enable()
    return t1 - t0, c1 - c0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="resets timed (one per seed)")
    ap.add_argument("--repeats", type=int, default=5, help="runs of each; the best is kept")
    ap.add_argument("--steps", type=int, default=500, help="raw mj_step calls per run")
    ap.add_argument("--robot", choices=("ur5e", "panda"), default="ur5e")
    args = ap.parse_args(argv)
    if min(args.seeds, args.repeats, args.steps) < 1:
        ap.error("--seeds, --repeats and --steps must be >= 1")
    sc = default_scenario().with_overrides({
        "robot": args.robot, "tilt_alpha_rad": [0.1, 0.15], "start_offset_m": [0.0, 0.004],
        "detector_pos_err_m": 0.0, "detector_yaw_err_rad": 0.0})
    cell = setup_episode(sc, np.random.default_rng(0)).cell  # built, and warm
    m, d = cell.model, cell.data
    state_kind = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(m, state_kind))
    mujoco.mj_getState(m, d, state, state_kind)

    def resets() -> None:
        for seed in range(args.seeds):
            if setup_episode(sc, np.random.default_rng(seed), cell=cell).cell is not cell:
                raise RuntimeError(f"seed {seed} needed another cell: not a warm reset")

    def raw() -> None:
        for _ in range(args.steps):
            mujoco.mj_step(m, d)

    def fresh() -> None:
        setup_episode(sc, np.random.default_rng(0), cell=make_cell(cell.geometry))

    best: dict[str, list[float]] = {k: [math.inf, math.inf] for k in ("reset", "raw", "fresh")}
    for _ in range(args.repeats):  # interleaved, so drifting machine load hits all alike
        for name, fn, count in (("reset", resets, args.seeds), ("raw", raw, args.steps),
                                ("fresh", fresh, 1)):
            if name == "raw":
                mujoco.mj_setState(m, d, state, state_kind)
                mujoco.mj_forward(m, d)
            w, c = timed(fn)
            best[name] = [min(best[name][0], w / count), min(best[name][1], c / count)]
    print(f"{args.robot} cell: nq={m.nq} nv={m.nv} ngeom={m.ngeom}; mujoco {mujoco.__version__}"
          f", numpy {np.__version__}; best of {args.repeats}; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    for i, kind in enumerate(("wall", "cpu")):
        reset, step, new = best["reset"][i], best["raw"][i], best["fresh"][i]
        print(f"[{kind}] reset on a warm cell {1e3 * reset:6.2f} ms = {reset / step:5.0f} raw "
              f"mj_step ({1e6 * step:.1f} us each; {SETTLE_STEPS} of them are its settle); "
              f"bound {BOUND_MS:.0f} ms: {'ok' if 1e3 * reset < BOUND_MS else 'EXCEEDED'}; "
              f"fresh cell from the cache + reset {1e3 * new:6.2f} ms ({new / reset:.1f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
