"""Cost of the 500 Hz control loop against raw MuJoCo physics, on the same model and state.

Measures control ticks per second of the full loop (:meth:`ControlLoop.tick`: sensors,
hybrid law, differential IK, ``mj_step`` and its checks) for the product's default backend
(``numba``: the compiled per-tick math of :mod:`bt_assembly.control.kernel`) and for the numpy
reference backend, and of bare ``mujoco.mj_step`` from the same saved state, all in the same
process, and prints their ratios to raw physics (goal of issue #2: the loop at most 1.5x raw
``mj_step``). The state is realistic: the peg pressing on the hole fixture's flat top with the
nominal ``contact`` gains (about -6 N), so the physics carries its contacts and the grasp.

Raw physics is timed twice from the same state: with the ``ctrl`` the loop held at the
snapshot (``raw held``) and replaying the default loop's own ``ctrl`` sequence step by step
(``raw replay``, the same trajectory and solver work as the loop; this is the baseline of the
ratios). The two backends are also run side by side from the state to show they agree
(identical to rounding until contact dynamics amplify it, exactly as a 1e-15 rad perturbation
of the reference does). ``--profile`` prints the top of a cProfile of the default tick.

Timing: best of ``--repeats`` interleaved runs of ``--ticks`` ticks, each from the same saved
state (physics via ``mj_getState``/``mj_setState``, loop state and noise generator), with
wall-clock and thread CPU time (the CPU time is robust to other load on the machine).

Measured (``python bench/sim_speed.py``, thread CPU time; 2 vCPU AMD EPYC, mujoco 4.0.1,
numpy 2.4.6, numba 0.68.1), on a machine loaded by a ``bt-assembly train`` run and a
``bt-assembly eval`` run beside the bench (load average 2-4 on 2 cores)::

    raw mj_step (replay ctrl)      10 777 ticks/s   92.8 us
    ControlLoop.tick [numba]        7 427 ticks/s  134.6 us   1.45 x raw
    ControlLoop.tick [numpy]        1 967 ticks/s  508.5 us   5.48 x raw

Repeated runs gave 1.42-1.48 x for the default backend (the load varied) and 5.4-5.6 x for
the reference; the C-kernel prototype this replaced measured 1.42 x on the same machine with
only the training run beside it.

Usage::

    python bench/sim_speed.py [--ticks 3000] [--repeats 3] [--warmup 300] [--profile]
                              [--robot ur5e|panda]
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import math
import os
import pstats
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
os.environ.setdefault("MENAGERIE_ROOT", str((REPO_ROOT.parent / "shared" / "menagerie").resolve()))
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from bt_assembly.control.gains import load_gains  # noqa: E402
from bt_assembly.control.loop import BACKENDS, ControlLoop  # noqa: E402
from bt_assembly.sim.episode import setup_episode  # noqa: E402
from bt_assembly.sim.scenario import default_scenario  # noqa: E402

STATE = mujoco.mjtState.mjSTATE_INTEGRATION
DEFAULT = "numba"  # ControlLoop's default backend
assert DEFAULT in BACKENDS


class Bench:
    """A pressing state and the means to restore it exactly (physics, loop and noise)."""

    def __init__(self, settle_ticks: int = 400, robot: str = "ur5e") -> None:
        sc = default_scenario().with_overrides({
            "robot": robot,
            "tilt_alpha_rad": 0.0, "tilt_beta_rad": 0.0, "start_offset_m": 0.0,
            "detector_pos_err_m": 0.0, "detector_yaw_err_rad": 0.0,
            # start 5 mm above the fixture's flat top, away from the bore
            "fault_hole_shift_m": 0.047, "start_height_m": 0.005})
        self.episode = ep = setup_episode(sc, np.random.default_rng(0))
        table = load_gains(REPO_ROOT / "controllers"
                           / ("nominal.yaml" if robot == "ur5e" else f"{robot}.yaml"))
        self.gains = table.get("contact")
        self.limits = table.limits
        self.goal_pos = np.zeros(3)
        self.goal_rot = np.eye(3)
        loop = self.make_loop("numpy")
        for _ in range(settle_ticks):
            obs = loop.tick(self.goal_pos, self.goal_rot, self.gains)
        self.f_z = float(obs.wrench[2])
        c = ep.cell
        self.ncon = int(c.data.ncon)
        if not self.f_z < -3.0:
            raise RuntimeError(f"the bench state is not pressing (F_z = {self.f_z:.2f} N)")
        m, d = c.model, c.data
        self.state = np.empty(mujoco.mj_stateSize(m, STATE))
        mujoco.mj_getState(m, d, self.state, STATE)
        self.loop_state = (loop.q_ref.copy(), loop.f_int.copy(), loop.last_u.copy(),
                           ep.plant.peak_force, loop.posture.copy())
        self.rng_state = ep.sensors.rng.bit_generator.state
        self.last_true = ep.sensors.last_true.copy()

    def make_loop(self, backend: str | None = None) -> ControlLoop:
        """A loop on the bench's episode; ``None``: the default backend."""
        ep = self.episode
        if backend is None:
            loop = ControlLoop(ep.plant, self.limits)
        else:
            loop = ControlLoop(ep.plant, self.limits, backend=backend)
        loop.set_task_frame(ep.detected_pos, ep.detected_rot)
        loop.reset()
        return loop

    def restore(self, loop: ControlLoop | None = None) -> None:
        c = self.episode.cell
        mujoco.mj_setState(c.model, c.data, self.state, STATE)
        mujoco.mj_forward(c.model, c.data)  # kinematics and sensors of the restored state
        self.episode.sensors.rng.bit_generator.state = self.rng_state
        self.episode.sensors.last_true = self.last_true.copy()
        if loop is not None:
            q_ref, f_int, last_u, peak, posture = self.loop_state
            loop.q_ref, loop.f_int, loop.last_u = q_ref.copy(), f_int.copy(), last_u.copy()
            loop.set_posture(posture)
            self.episode.plant.peak_force = peak
            loop.ticks = 0

    # -- timed runs (each from the saved state) ---------------------------------------------
    def run_loop(self, loop: ControlLoop, n: int) -> tuple[float, float]:
        """(wall, thread CPU) seconds of ``n`` ticks."""
        self.restore(loop)
        tick, g, p, r = loop.tick, self.gains, self.goal_pos, self.goal_rot
        gc.disable()
        c0, t0 = time.thread_time(), time.perf_counter()
        for _ in range(n):
            tick(p, r, g)
        t1, c1 = time.perf_counter(), time.thread_time()
        gc.enable()
        return t1 - t0, c1 - c0

    def record_ctrl(self, loop: ControlLoop, n: int) -> np.ndarray:
        self.restore(loop)
        d = self.episode.cell.data
        out = np.empty((n, d.ctrl.size))
        for i in range(n):
            out[i] = d.ctrl
            loop.tick(self.goal_pos, self.goal_rot, self.gains)
        return out

    def run_raw(self, n: int, ctrl: np.ndarray | None = None) -> tuple[float, float]:
        """(wall, thread CPU) seconds of ``n`` bare ``mj_step`` calls."""
        self.restore()
        c = self.episode.cell
        m, d = c.model, c.data
        step = mujoco.mj_step
        gc.disable()
        c0, t0 = time.thread_time(), time.perf_counter()
        if ctrl is None:
            for _ in range(n):
                step(m, d)
        else:
            dc = d.ctrl
            for i in range(n):
                dc[:] = ctrl[i]
                step(m, d)
        t1, c1 = time.perf_counter(), time.thread_time()
        gc.enable()
        return t1 - t0, c1 - c0


def check_same_trajectory(bench: Bench, n: int) -> dict[str, float]:
    """How closely the default backend follows the numpy reference from the same state over
    ``n`` free-running ticks.

    Contact with friction amplifies rounding: as a yardstick, the same comparison is made
    between the reference and itself with ``q_ref[0]`` perturbed by 1e-15 rad.
    """
    def run(backend: str | None, eps: float = 0.0) -> np.ndarray:
        loop = bench.make_loop(backend)
        bench.restore(loop)
        loop.q_ref[0] += eps
        nj = loop.plant.n_joints
        rows = np.empty((n, nj + 6))
        for i in range(n):
            obs = loop.tick(bench.goal_pos, bench.goal_rot, bench.gains)
            rows[i, :nj] = loop.q_ref
            rows[i, nj:] = obs.wrench
        return rows

    base, other, pert = run("numpy"), run(None), run("numpy", 1e-15)
    diff = np.abs(base - other)
    nj = base.shape[1] - 6
    tol = np.concatenate([np.full(nj, 1e-12), np.full(6, 1e-9)])  # rad, N / N m
    off = np.flatnonzero((diff > tol).any(axis=1))
    return {"identical_ticks": float(off[0] if off.size else n),
            "dq": float(diff[:, :nj].max()), "dw": float(diff[:, nj:].max()),
            "dq_perturbed": float(np.abs(base - pert)[:, :nj].max()),
            "dw_perturbed": float(np.abs(base - pert)[:, nj:].max())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ticks", type=int, default=3000, help="ticks per timed run")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs; the best is kept")
    ap.add_argument("--warmup", type=int, default=300, help="untimed ticks before timing")
    ap.add_argument("--profile", action="store_true",
                    help="cProfile the default backend's tick")
    ap.add_argument("--robot", choices=("ur5e", "panda"), default="ur5e",
                    help="the cell's robot (default ur5e)")
    args = ap.parse_args(argv)
    if args.ticks < 1 or args.repeats < 1:
        ap.error("--ticks and --repeats must be >= 1")
    n = args.ticks

    bench = Bench(robot=args.robot)
    c = bench.episode.cell
    print(f"model: nq={c.model.nq} nv={c.model.nv} ngeom={c.model.ngeom}; state: pressing "
          f"F_z={bench.f_z:.2f} N, {bench.ncon} contacts; mujoco {mujoco.__version__}, "
          f"numpy {np.__version__}, numba {_numba_version()}")
    t0 = time.perf_counter()
    product = bench.make_loop()
    bench.run_loop(product, 1)
    print(f"first tick of the default backend ({product.backend}, compiled kernel loaded "
          f"from numba's cache or compiled): {time.perf_counter() - t0:.2f} s")
    loops = {f"ControlLoop.tick [{DEFAULT}]": product,
             "ControlLoop.tick [numpy]": bench.make_loop("numpy")}
    for loop in loops.values():
        bench.run_loop(loop, args.warmup)
    bench.run_raw(args.warmup)
    ctrl = bench.record_ctrl(product, n)

    raw_name, held_name = "raw mj_step (replay ctrl)", "raw mj_step (held ctrl)"
    wall: dict[str, float] = {}
    cpu: dict[str, float] = {}
    for _ in range(args.repeats):  # interleaved, so drifting machine load hits all alike
        runs = [(name, lambda loop=loop: bench.run_loop(loop, n)) for name, loop in loops.items()]
        runs += [(held_name, lambda: bench.run_raw(n)), (raw_name, lambda: bench.run_raw(n, ctrl))]
        for name, run in runs:
            w, t = run()
            wall[name] = min(wall.get(name, math.inf), w)
            cpu[name] = min(cpu.get(name, math.inf), t)
    print(f"{n} ticks, best of {args.repeats} (wall clock | thread CPU time, which is the "
          f"robust one on a loaded machine); load average {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} CPUs")
    for name in wall:
        w, t = wall[name], cpu[name]
        print(f"  {name:28s} {n / w:7.0f} ticks/s {1e6 * w / n:7.1f} us  ratio "
              f"{w / wall[raw_name]:4.2f} | {n / t:7.0f} ticks/s {1e6 * t / n:7.1f} us  ratio "
              f"{t / cpu[raw_name]:4.2f}")
    prod, ref = f"ControlLoop.tick [{DEFAULT}]", "ControlLoop.tick [numpy]"
    for kind, res in (("wall", wall), ("cpu", cpu)):
        raw = res[raw_name]
        print(f"[{kind}] loop cost / raw physics: {res[prod] / raw:.2f} (goal <= 1.5; numpy "
              f"reference {res[ref] / raw:.2f}), controller overhead "
              f"{1e6 * (res[prod] - raw) / n:.1f} us/tick ({1e6 * (res[ref] - raw) / n:.1f} "
              f"with numpy, {res[ref] / res[prod]:.2f}x faster loop)")
    k = min(n, 1000)
    eq = check_same_trajectory(bench, k)
    print(f"{DEFAULT} vs numpy over {k} free-running ticks: same to rounding (q_ref 1e-12 rad, "
          f"wrench 1e-9) for the first {eq['identical_ticks']:.0f} ticks; max |dq_ref| "
          f"{eq['dq']:.1e} rad, |d wrench| {eq['dw']:.2f} N (numpy vs itself with q_ref "
          f"+1e-15 rad: {eq['dq_perturbed']:.1e} rad, {eq['dw_perturbed']:.2f} N)")

    if args.profile:
        loop = bench.make_loop()
        bench.restore(loop)
        prof = cProfile.Profile()
        prof.enable()
        for _ in range(n):
            loop.tick(bench.goal_pos, bench.goal_rot, bench.gains)
        prof.disable()
        stats = pstats.Stats(prof)
        stats.sort_stats("tottime").print_stats(18)
        stats.sort_stats("cumulative").print_stats(12)
    return 0


def _numba_version() -> str:
    import numba

    return str(numba.__version__)


if __name__ == "__main__":
    sys.exit(main())
