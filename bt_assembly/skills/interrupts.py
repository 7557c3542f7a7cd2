"""Interrupting a run and resuming it: the operator's pause, as the tests and the benchmark
drive it (one definition, so both measure the same thing)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import py_trees

from bt_assembly.skills.runner import Runner, action_ticks

Status = py_trees.common.Status
RESUMED_SKILLS = ("Align", "Insert")  # the skills a resume must not redo once finished


@dataclass(frozen=True)
class InterruptResult:
    """One interrupted episode: where it was interrupted and how it ended."""

    seed: int
    interrupt_tick: int
    hold_periods: int
    running: str | None  # the skill running at the interrupt (None: between skills)
    success: bool
    redone: tuple[str, ...]  # finished skills whose action leaves ticked again
    failure: str | None


def interrupted_episode(runner: Runner, interrupt_tick: int, hold_periods: int) -> InterruptResult:
    """Runs ``runner`` for ``interrupt_tick`` tree ticks, interrupts it (every running node
    halted, the robot holding), holds the robot ``hold_periods`` policy periods (a paused
    cell), then runs it to the end. Reports whether it succeeded and which skills that had
    finished before the interrupt had their action leaves ticked again."""
    for _ in range(interrupt_tick):
        if runner.tick() != Status.RUNNING:
            break
    skills = {s.name: s for s in runner.loaded.skills}
    finished = [n for n in RESUMED_SKILLS
                if n in skills and skills[n].status == Status.SUCCESS]
    running = next((n for n in RESUMED_SKILLS
                    if n in skills and skills[n].status == Status.RUNNING), None)
    before = {n: action_ticks(skills[n]) for n in finished}
    runner.interrupt()
    for _ in range(hold_periods):
        runner.context.safe_hold()
    runner.run()
    redone = tuple(n for n in finished if action_ticks(skills[n]) != before[n])
    return InterruptResult(runner.seed, interrupt_tick, hold_periods, running,
                           runner.success(), redone,
                           None if runner.success() else runner.failure_reason())


def random_interrupt(rng: np.random.Generator, max_tick: int,
                     max_hold: int = 40) -> tuple[int, int]:
    """An interrupt time in ``[1, max_tick]`` tree ticks and a hold of ``[0, max_hold]``
    policy periods, drawn from ``rng``."""
    return int(rng.integers(1, max_tick + 1)), int(rng.integers(0, max_hold + 1))
