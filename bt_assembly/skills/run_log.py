"""What a run books while its tree drives the cell: the record's and the checks' raw data.

The skill context (:class:`~bt_assembly.skills.context.SkillContext`) and the action leaves
append to one :class:`RunLog` per run; the runner's record (:meth:`Runner.record
<bt_assembly.skills.runner.Runner.record>`), the suites' episode summaries, the safety check
and the environments' collision flag read it back. Nothing here drives the robot.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class Violation:
    """An invariant violation (``kind``, ``message``) at simulated time ``sim_time`` [s]."""

    kind: str
    message: str
    sim_time: float


@dataclass
class RunLog:
    """The bookkeeping of one run. Times are simulated seconds, forces newtons."""

    violations: list[Violation] = field(default_factory=list)
    """Invariant violations, in order."""
    collisions: int = 0
    """Robot-environment contact onsets: periods in contact after one without."""
    collision_periods: int = 0
    """Policy periods that ended in robot-environment contact."""
    in_collision: bool = False
    """Whether the last driven period ended in robot-environment contact."""
    force_trace: list[tuple[float, float]] = field(default_factory=list)
    """``(t, the period's largest true peg-fixture contact force [N])`` at the end of every
    driven period."""
    depth_trace: list[tuple[float, float]] = field(default_factory=list)
    """``(t, tip depth below the detected entrance [m])`` after every action leaf's period."""
    nan_actions: int = 0
    """Residual decisions that were not finite (the leaf ran the nominal command instead)."""
    leaves: list[dict[str, Any]] = field(default_factory=list)
    """Which leaf drove each policy period, consecutive periods merged: ``name``,
    ``t_start_s``, ``t_end_s`` and ``periods``; a safe stop's hold period is booked as
    ``safe hold``."""
    failed_leaves: list[str] = field(default_factory=list)
    """Action leaves that returned FAILURE, in order: each one made the tree fall back, retry
    or recover (an episode that succeeds with none is first-time-through)."""
    peak_in_hand_slip: float = 0.0
    """The largest in-hand slip [m] the slip sensor read at the end of a driven period
    (:meth:`~bt_assembly.skills.estimates.Estimates.in_hand_slip`)."""
    peak_force_leaf: str | None = None
    """The leaf (or ``safe hold``) whose period held the episode's peak true contact force
    (peg on fixture, ``SimPlant.peak_contact_force``)."""
    peak_force_at_s: float | None = None
    """Simulated time of that peak [s] (the 500 Hz tick, ``SimPlant.peak_contact_t``)."""

    def book(self, name: str, t0: float, t1: float, peak_at: float | None) -> None:
        """Books the stretch ``[t0, t1]`` driven by leaf ``name`` (merged with the last one
        when that is the same leaf's and ends at ``t0``; nothing when no time passed).
        ``peak_at``: the time of a new peak true force within it, else ``None``."""
        if t1 <= t0:
            return
        last = self.leaves[-1] if self.leaves else None
        if last is not None and last["name"] == name and abs(last["t_end_s"] - t0) < 1e-9:
            last["t_end_s"] = t1
            last["periods"] += 1
        else:
            self.leaves.append({"name": name, "t_start_s": t0, "t_end_s": t1, "periods": 1})
        if peak_at is not None:
            self.peak_force_leaf, self.peak_force_at_s = name, peak_at

    def end_period(self, t: float, true_force: float, contact: bool, slip: float = 0.0) -> None:
        """Books the end of a driven period at ``t``: the true contact force norm, whether
        the robot touches the environment (an onset counts as a collision) and the in-hand
        slip [m]."""
        self.force_trace.append((t, true_force))
        self.peak_in_hand_slip = max(self.peak_in_hand_slip, slip)
        if contact:
            self.collision_periods += 1
            if not self.in_collision:
                self.collisions += 1
        self.in_collision = contact

    def leaf_times(self) -> dict[str, float]:
        """Simulated seconds per leaf name (summed over its stretches), in first-run order."""
        out: dict[str, float] = {}
        for seg in self.leaves:
            out[seg["name"]] = out.get(seg["name"], 0.0) + seg["t_end_s"] - seg["t_start_s"]
        return out
