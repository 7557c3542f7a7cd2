"""Running a YAML tree on one episode and summarising it (the ``bt-assembly run`` record).

The record (``--json``) holds at least: ``success`` (bool: the true peg tip reached the depth
goal within 1 mm), ``sim_time_s``, ``policy_steps`` (tree ticks = 40 Hz periods),
``peak_force_n`` (the peak true contact force between the peg and the fixture over the 500 Hz
ticks, :mod:`bt_assembly.sim.contact_force`; the true wrist force's is ``peak_wrist_force_n``),
``peak_force_tick`` (the 500 Hz tick it came on, 1-based; 0: no contact),
``ticks_over_limit`` (ticks whose true contact force exceeded ``force_limit_n``),
``peak_wrist_force_n`` (the peak true wrist force: contact plus tool inertia, the old
``peak_force_n``), ``force_trips`` (the loop's 500 Hz force-limit trips on the measured
wrench, :mod:`bt_assembly.control.force_limit`), ``final_depth_m`` (true),
``failure`` (null or a short reason), ``seed``, ``robot`` (the scenario's ``robot``:
``ur5e`` or ``panda``), ``scenario`` (resolved values and the sampled
episode), ``skills`` (``{name, status, ticks}`` per skill in execution order) and
``resumed`` (a skill was skipped at start because its post-condition already held),
``violations``, ``nan_actions``, ``collisions`` (robot-environment contact onsets, counted per
policy period), ``peak_in_hand_slip_m`` (the largest in-hand slip the slip sensor read at a
period's end) and ``grasp_loosened_at`` (sim time the ``fault_grasp_loosen_n`` fault began,
or null).
"""

from __future__ import annotations

import gc
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import py_trees

from bt_assembly.control.gains import GainTable, load_gains
from bt_assembly.control.loop import ControlLoop
from bt_assembly.errors import ConfigError
from bt_assembly.paths import resource
from bt_assembly.sim.episode import Episode, setup_episode
from bt_assembly.sim.scenario import Scenario
from bt_assembly.skills.actions import check_policy_keys
from bt_assembly.skills.composites import Choose
from bt_assembly.skills.context import SkillContext
from bt_assembly.skills.envelope import check_envelope

Status = py_trees.common.Status


class SkillTickCounter(py_trees.visitors.VisitorBase):
    """Counts, per skill node, the tree ticks in which it was ticked (in first-tick order)."""

    def __init__(self, skill_names: set[str]) -> None:
        super().__init__(full=False)
        self.skill_names = skill_names
        self.ticks: dict[str, int] = {}

    def run(self, behaviour: py_trees.behaviour.Behaviour) -> None:
        """Visitor step: counts one tick of ``behaviour`` if it is one of the counted skill
        nodes."""
        if getattr(behaviour, "is_skill", False) and behaviour.name in self.skill_names:
            self.ticks[behaviour.name] = self.ticks.get(behaviour.name, 0) + 1


def action_ticks(skill: py_trees.behaviour.Behaviour) -> int:
    """Total ticks of the action leaves below a skill node."""
    return sum(getattr(b, "tick_count", 0) for b in skill.iterate())


#: Runners built between two full garbage collections (:func:`collect_finished_runs`).
GC_EVERY = 20
_runners_built = 0


def collect_finished_runs() -> None:
    """Runs a full garbage collection before every :data:`GC_EVERY`-th :class:`Runner`.

    A finished run's objects form reference cycles (py_trees' parent links, the context its
    behaviours share, a training env's policy callback), so only the cyclic collector frees
    them, and with them the episode's MuJoCo model and data. Beside the large heap of the
    imported libraries, Python's generation thresholds put that collection off for dozens of
    episodes, so a long suite or training run would hold many finished episodes' memory. A
    full collection every :data:`GC_EVERY` runners bounds what is held to that many
    episodes, at a cost per episode of a twentieth of one collection.
    """
    global _runners_built
    _runners_built += 1
    if _runners_built % GC_EVERY == 0:
        gc.collect()


def robot_gains_file(gains_file: str, robot: str) -> str:
    """The gain file for ``robot``: ``gains_file`` itself, except that the shipped default
    (``controllers/nominal.yaml``, the UR5e's) stands for the shipped file of the scenario's
    robot (``controllers/<robot>.yaml``) when the robot is another."""
    nominal = resource("controllers", "nominal.yaml")
    if robot != "ur5e" and os.path.abspath(gains_file) == os.path.abspath(nominal):
        return os.fspath(resource("controllers", f"{robot}.yaml"))
    return gains_file


@dataclass
class Runner:
    """Holds one episode's tree, context and bookkeeping so it can be ticked, halted and
    ticked again (resume) from tests and the CLI."""

    tree_file: str
    scenario: Scenario
    seed: int
    gains_file: str
    policies: dict[str, Callable[..., Any] | None] = field(default_factory=dict)
    history_len: int = 4
    episode: Episode | None = None
    on_tick: Callable[[Runner], None] | None = None
    resume_state: dict[str, Any] | None = None
    overlay: Any = None
    """An adapted skill's :class:`~bt_assembly.skills.overlay.Overlay` (None: the files as
    they are)."""

    def __post_init__(self) -> None:
        from bt_assembly.skills.loader import load_tree

        collect_finished_runs()
        self.rng = np.random.default_rng(self.seed)
        self.loaded = load_tree(self.tree_file, overlay=self.overlay)
        check_envelope(self.loaded.root, self.scenario, os.fspath(self.tree_file))
        if self.policies:  # a key the leaves ask for must be given (None: nominal on purpose)
            check_policy_keys(self.loaded.root, self.policies,
                              f"the policy set for {self.tree_file}")
        robot = str(self.scenario["robot"])
        ov = self.overlay
        self.gains: GainTable = load_gains(robot_gains_file(self.gains_file, robot),
                                           ov.gains if ov is not None else None,
                                           ov.file if ov is not None else "<overlay>")
        if self.gains.robot != robot:
            raise ConfigError(f"gains for robot {self.gains.robot!r}, but the scenario's robot "
                              f"is {robot!r}", file=self.gains.file, field="robot")
        if self.episode is None:
            self.episode = setup_episode(self.scenario, self.rng)
        ep = self.episode
        self.loop = ControlLoop(ep.plant, self.gains.limits, redundancy=self.gains.redundancy)
        self.loop.set_task_frame(ep.detected_pos, ep.detected_rot)
        self.loop.reset()
        ep.plant.reset_peak()
        self.context = SkillContext(ep, self.loop, self.gains, history_len=self.history_len,
                                    policies=dict(self.policies))
        if self.resume_state:
            st = self.resume_state
            est = self.context.estimates
            if st.get("tilt_estimate") is not None:
                alpha, beta = st["tilt_estimate"]
                est.apply_tilt(alpha, beta,
                               follow_rotation=bool(st.get("tilt_follows_rotation", False)))
            if st.get("align_goal") is not None:
                est.align_goal = (np.array(st["align_goal"][0]), np.array(st["align_goal"][1]))
            if st.get("found_entrance") is not None:
                est.found_entrance = np.array(st["found_entrance"], dtype=float)
            self.context.period.index = int(st.get("period_index", 0))
        self.tree = py_trees.trees.BehaviourTree(self.loaded.root)
        names = {s.name for s in self.loaded.skills}
        self.counter = SkillTickCounter(names)
        self.tree.visitors.append(self.counter)
        self.tree.setup(context=self.context)
        self.policy_steps = 0
        self.first_statuses: dict[str, tuple[Status, int]] = {}
        # whether this run continues an interrupted one (here, or from a checkpoint): only
        # then does a skill skipped by its post-condition count as resumed (a retreat skill
        # whose post-condition holds at the start of every run is no resume)
        self.continued = bool(self.resume_state)

    @property
    def root(self) -> py_trees.behaviour.Behaviour:
        """The tree's root behaviour."""
        return self.loaded.root

    def tick(self) -> Status:
        """One tree tick (one policy period): counts it, records the first status and action ticks
        of each skill in this activation, calls :attr:`on_tick`; returns the root's status."""
        # Only skills not yet seen in this activation need their action ticks counted.
        pending = [s for s in self.loaded.skills if s.name not in self.first_statuses]
        before = {s.name: action_ticks(s) for s in pending}
        self.tree.tick()
        self.policy_steps += 1
        for s in pending:
            if s.status != Status.INVALID:
                self.first_statuses[s.name] = (s.status, action_ticks(s) - before[s.name])
        if self.on_tick is not None:
            self.on_tick(self)
        return self.root.status

    def interrupt(self) -> None:
        """Halts the tree: every running node gets ``stop(INVALID)`` (running leaves
        terminate and leave the robot holding)."""
        self.tree.interrupt()
        self.root.stop(Status.INVALID)
        self.first_statuses.clear()  # the next activation decides whether it resumed
        self.continued = True

    def checkpoint(self) -> dict[str, Any]:
        """What the skills learned about the cell (tilt estimate, align goal, found entrance), so
        a new process on the same cell state can resume (``Runner(..., resume_state=...)``)."""
        est = self.context.estimates
        ag = est.align_goal
        return {"tilt_estimate": est.tilt, "tilt_follows_rotation": est.follows_rotation,
                "align_goal": None if ag is None else [ag[0].tolist(), ag[1].tolist()],
                "found_entrance": (None if est.found_entrance is None
                                   else est.found_entrance.tolist()),
                "period_index": self.context.period.index}

    def run(self, max_ticks: int | None = None) -> Status:
        """Ticks until the root succeeds or fails, the simulated time passes the time budget by 1 s,
        or ``max_ticks`` (default: the budget's periods at 40 Hz plus 80) ticks ran; returns the
        root's status."""
        budget = self.context.time_budget
        limit = max_ticks if max_ticks is not None else int(budget * 40) + 80
        status = self.root.status
        for _ in range(limit):
            status = self.tick()
            if status in (Status.SUCCESS, Status.FAILURE):
                break
            if self.context.sim_time > budget + 1.0:
                break
        return status

    def failure_reason(self) -> str | None:
        """Why the episode did not succeed (``None`` when it did): the physics failure, else the
        last invariant violation, else the feedback of the node where the tree ended (where that
        is a ``Choose`` none of whose conditions held, a fallback that did not apply: the last
        action leaf that failed before it), else the time budget or the final status."""
        if self.root.status == Status.SUCCESS and self.success():
            return None
        if self.context.sim_error:
            return f"simulation: {self.context.sim_error}"
        if self.context.log.violations:
            v = self.context.log.violations[-1]
            return f"{v.kind}: {v.message}"
        tip = self.root.tip()
        failed = self.context.log.failed_leaves
        if isinstance(tip, Choose) and tip.chosen is None and failed:
            tip = next((n for n in self.root.iterate() if n.name == failed[-1]), tip)
        if tip is not None and tip.feedback_message:
            return f"{tip.name}: {tip.feedback_message}"
        if self.root.status == Status.RUNNING:
            return "time budget exhausted"
        return f"tree ended {self.root.status.name}"

    def success(self) -> bool:
        """Whether the tree ended in SUCCESS with the true tip at least the depth goal less
        1 mm deep."""
        ep = self.episode
        assert ep is not None
        return bool(self.root.status == Status.SUCCESS
                    and ep.insertion_depth() >= ep.params.insert_depth - 0.001)

    def record(self) -> dict[str, Any]:
        """The episode's record (module docstring), JSON-ready."""
        ep = self.episode
        assert ep is not None
        ctx = self.context
        log = ctx.log
        skills = []
        for s in self.loaded.skills:
            if s.name in self.counter.ticks or s.status != Status.INVALID:
                skills.append({"name": s.name, "status": s.status.name,
                               "ticks": self.counter.ticks.get(s.name, 0),
                               "action_ticks": action_ticks(s)})
        order = list(self.counter.ticks)
        skills.sort(key=lambda r: order.index(r["name"]) if r["name"] in order else 1e9)
        resumed = self.continued and any(st == Status.SUCCESS and n == 0
                                         for st, n in self.first_statuses.values())
        ok = self.success()
        return {
            "success": ok,
            "sim_time_s": round(ctx.sim_time, 4),
            "policy_steps": self.policy_steps,
            "peak_force_n": round(ep.plant.peak_contact_force, 3),
            "peak_force_tick": int(ep.plant.peak_contact_step),
            "ticks_over_limit": int(ep.plant.steps_over_limit),
            "first_over_limit_s": (None if ep.plant.first_over_t is None
                                   else round(ep.plant.first_over_t, 4)),
            "peak_wrist_force_n": round(ep.plant.peak_force, 3),
            "force_limit_n": float(ep.scenario["force_limit_n"]),
            "force_trips": 0 if self.loop.force_guard is None else self.loop.force_guard.trips,
            "final_depth_m": round(ep.insertion_depth(), 6),
            "failure": None if ok else self.failure_reason(),
            "seed": self.seed,
            "robot": str(ep.scenario["robot"]),
            "scenario": {"values": ep.scenario.resolved(), "sampled": ep.params.as_dict(),
                         "source": ep.scenario.source},
            "skills": skills,
            "resumed": resumed,
            "violations": [{"kind": v.kind, "message": v.message, "t": round(v.sim_time, 3)}
                           for v in log.violations],
            "nan_actions": log.nan_actions,
            "collisions": log.collisions,
            "peak_in_hand_slip_m": round(log.peak_in_hand_slip, 6),
            "grasp_loosened_at": (None if ep.grasp_fault is None
                                  else ep.grasp_fault.loosened_at),
            "tree": os.fspath(self.tree_file),
            "leaves": [{"name": g["name"], "t_start_s": round(g["t_start_s"], 4),
                        "t_end_s": round(g["t_end_s"], 4), "periods": g["periods"]}
                       for g in log.leaves],
            "peak_force_leaf": log.peak_force_leaf,
            "peak_force_at_s": (None if log.peak_force_at_s is None
                                else round(log.peak_force_at_s, 4)),
            "failed_leaves": list(log.failed_leaves),
            "first_time_through": ok and not log.failed_leaves and not log.violations,
        }
