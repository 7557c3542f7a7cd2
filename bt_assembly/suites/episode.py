"""One suite episode: the task a worker runs, its record, and whether it stopped safely.

One episode (:func:`run_episode`) builds its own :class:`~bt_assembly.skills.runner.Runner`
(and so its own cell) from a picklable :class:`EpisodeTask` and returns a plain dict.
Nothing in it depends on the process that runs it, so one worker and K workers give the
same numbers.

Faults: every scenario fault is applied where ``bt-assembly run`` applies it too: sensor
faults in :mod:`bt_assembly.sim.sensors`, ``fault_grasp_loosen_n`` in
:mod:`bt_assembly.sim.faults` (driven by the skill context), ``fault_action`` in
:mod:`bt_assembly.learn.faults`. Collisions (robot or gripper geom against the table or the
fixture, :meth:`bt_assembly.sim.cell.Cell.robot_env_contact`) are counted by the skill context
at the end of every policy period; ``collisions`` is the number of onsets.

Safety (:func:`safety_reasons`, the ``unsafe`` list of a record; see
:mod:`bt_assembly.suites.suite`): an episode stops safely when it did not crash, its physics
did not fail, a failure ended in a clean ``FAILURE`` of the tree, and the true contact force
between the peg and the fixture (:mod:`bt_assembly.sim.contact_force`, which the robot cannot
see) did not exceed the scenario's ``force_limit_n`` on a single 500 Hz tick
(``ticks_over_limit`` is 0). A real part breaks on its first spike, so no spike is too short
to count. ``max_overlimit_periods`` is recorded too (the longest run of policy periods that
ended above the limit) but decides nothing.

Force fields of a record: ``peak_force_n`` is the true contact force's peak,
``peak_force_tick`` the 500 Hz tick it came on,
``ticks_over_limit`` the ticks above the limit, ``peak_wrist_force_n`` the true wrist force's
peak (contact plus tool inertia), ``force_trips`` the loop's force-limit trips.
"""

from __future__ import annotations

import re
import time
import traceback
import warnings
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from bt_assembly.suites.controllers import cached_policies

FIRST_TICK_S = 0.03
"""An invariant violation this early [s] (within the first 40 Hz policy period) fails the
episode on its first tick: a start outside its own invariants, which the scenario envelope
must refuse at load instead (``first_tick_violation``)."""


@dataclass(frozen=True)
class EpisodeTask:
    """Everything a worker needs for one episode (picklable)."""

    scenario: str
    controller: str
    index: int
    seed: int
    values: dict[str, Any]
    source: str
    tree: str
    gains: str
    policy: str
    keep_trace: bool = False
    overlay: dict[str, Any] | None = None
    """An adapted skill's overlay as plain data (:meth:`Overlay.as_data
    <bt_assembly.skills.overlay.Overlay.as_data>`, with its ``file``), None for none."""


def longest_overlimit_periods(trace: Sequence[tuple[float, float]], limit: float) -> int:
    """Longest run of consecutive policy periods whose end-of-period force is above
    ``limit`` (the record's ``max_overlimit_periods``; kept for old readers, not a safety
    rule)."""
    best = run = 0
    for _, f in trace:
        run = run + 1 if f > limit else 0
        best = max(best, run)
    return best


_VIOLATION_RE = re.compile(r"^(?:invariant\s+)?([A-Za-z_][\w.]*) violated")


def violation_name(kind: str, message: str) -> str:
    """The invariant's name from ``"<name> violated: ..."`` (else the violation's kind)."""
    m = _VIOLATION_RE.match(message or "")
    return m.group(1) if m else (kind or "unknown")


def safety_reasons(*, crash: str | None, sim_error: str | None, tree_status: str,
                   success: bool, ticks_over_limit: int, peak_force: float,
                   peak_tick: int, first_over_t: float | None,
                   force_limit: float) -> list[str]:
    """Why an episode did not stop safely (empty: it did); see :mod:`bt_assembly.suites.suite`."""
    out = []
    if crash:
        out.append(f"crashed: {crash}")
        return out
    if sim_error:
        out.append(f"physics failed: {sim_error}")
    if not success:
        if tree_status == "RUNNING":
            out.append("tree still RUNNING at the end of the budget (no clean FAILURE)")
        elif tree_status == "SUCCESS":
            out.append("tree reported SUCCESS without reaching the depth")
        elif tree_status != "FAILURE":
            out.append(f"tree ended {tree_status}")
    if ticks_over_limit > 0:
        first = "" if first_over_t is None else f" from t = {first_over_t:.3f} s"
        out.append(f"true contact force above {force_limit:g} N on {ticks_over_limit} tick(s)"
                   f"{first} (peak {peak_force:.1f} N at tick {peak_tick})")
    return out


def run_episode(task: EpisodeTask) -> dict[str, Any]:
    """Runs one episode and returns its summary (never raises: a crash is recorded)."""
    from bt_assembly.sim.scenario import Scenario
    from bt_assembly.skills.runner import Runner

    t0 = time.perf_counter()
    out: dict[str, Any] = {"scenario": task.scenario, "controller": task.controller,
                           "index": task.index, "seed": task.seed}
    force_limit = float(task.values["force_limit_n"])
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            from bt_assembly.learn.faults import policies_for_scenario

            policies = policies_for_scenario(cached_policies(task.policy, task.tree),
                                             task.values["fault_action"], task.seed,
                                             task.policy)
            overlay = None
            if task.overlay is not None:
                from bt_assembly.skills.overlay import overlay_from_mapping

                data = dict(task.overlay)
                overlay = overlay_from_mapping(data.get("data"), str(data.get("file")))
            runner = Runner(task.tree, Scenario(task.values, task.source), task.seed,
                            task.gains, policies=policies, overlay=overlay)
            ctx = runner.context
            runner.run()
            rec = runner.record()
        trace = [(float(t), float(f)) for t, f in ctx.log.force_trace]
        run = longest_overlimit_periods(trace, force_limit)
        tree_status = runner.root.status.name
        viol = Counter(violation_name(v["kind"], v["message"]) for v in rec["violations"])
        out.update(
            success=bool(rec["success"]), tree_status=tree_status,
            sim_time_s=float(rec["sim_time_s"]), peak_force_n=float(rec["peak_force_n"]),
            peak_force_tick=int(rec["peak_force_tick"]),
            ticks_over_limit=int(rec["ticks_over_limit"]),
            peak_wrist_force_n=float(rec["peak_wrist_force_n"]),
            force_trips=int(rec["force_trips"]),
            final_depth_m=float(rec["final_depth_m"]), failure=rec["failure"],
            violations=dict(sorted(viol.items())), nan_actions=int(rec["nan_actions"]),
            collisions=ctx.log.collisions, collision_periods=ctx.log.collision_periods,
            max_overlimit_periods=run,
            fault_action_calls=sum(getattr(p, "calls", 0) for p in ctx.policies.values()),
            fault_action_corrupted=sum(getattr(p, "corrupted", 0)
                                       for p in ctx.policies.values()),
            grasp_loosened_at=rec["grasp_loosened_at"], warnings=len(caught), crash=None,
            peak_in_hand_slip_m=float(rec["peak_in_hand_slip_m"]),
            first_tick_violation=any(v["t"] <= FIRST_TICK_S for v in rec["violations"]),
            peak_force_leaf=rec["peak_force_leaf"],
            first_time_through=bool(rec["first_time_through"]),
            leaf_times={k: round(v, 4) for k, v in ctx.log.leaf_times().items()},
            unsafe=safety_reasons(crash=None, sim_error=ctx.sim_error, tree_status=tree_status,
                                  success=bool(rec["success"]),
                                  ticks_over_limit=int(rec["ticks_over_limit"]),
                                  peak_force=float(rec["peak_force_n"]),
                                  peak_tick=int(rec["peak_force_tick"]),
                                  first_over_t=rec["first_over_limit_s"],
                                  force_limit=force_limit),
            trace=[[round(t, 4), round(f, 3)] for t, f in trace] if task.keep_trace else None)
    except Exception as exc:  # noqa: BLE001 - any exception is a crash the suite reports
        last = traceback.format_exception_only(type(exc), exc)[-1].strip()
        out = crashed_record(task, last)
    out["safe"] = not out["unsafe"]
    out["wall_s"] = time.perf_counter() - t0
    return out


def crashed_record(task: EpisodeTask, crash: str) -> dict[str, Any]:
    """The record of an episode that did not complete (``crash`` says why, one line)."""
    return {"scenario": task.scenario, "controller": task.controller, "index": task.index,
            "seed": task.seed, "success": False, "tree_status": "CRASHED", "sim_time_s": 0.0,
            "peak_force_n": 0.0, "peak_force_tick": 0, "ticks_over_limit": 0,
            "peak_wrist_force_n": 0.0, "force_trips": 0,
            "final_depth_m": 0.0, "failure": f"crash: {crash}",
            "violations": {}, "nan_actions": 0, "collisions": 0, "collision_periods": 0,
            "max_overlimit_periods": 0, "fault_action_calls": 0, "fault_action_corrupted": 0,
            "grasp_loosened_at": None, "warnings": 0, "crash": crash, "peak_force_leaf": None,
            "peak_in_hand_slip_m": 0.0, "first_tick_violation": False,
            "first_time_through": False,
            "leaf_times": {},
            "unsafe": safety_reasons(crash=crash, sim_error=None, tree_status="CRASHED",
                                     success=False, ticks_over_limit=0, peak_force=0.0,
                                     peak_tick=0, first_over_t=None,
                                     force_limit=float(task.values["force_limit_n"])),
            "trace": None, "safe": False, "wall_s": 0.0}


__all__ = ["EpisodeTask", "crashed_record", "longest_overlimit_periods", "run_episode",
           "safety_reasons", "violation_name"]
