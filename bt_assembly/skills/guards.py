"""Skill guards and the skill subtree: what is evaluated, in which order, on every tick.

A skill ``S = {C_pre, C_inv, C_post, F}`` is the plain py_trees subtree ::

    Skill "S"                  Selector, memory=False       is_skill=True, skill_name="S"
     ├─ PostGuard "S.post"     Sequence, memory=False       C_post, one leaf per condition
     └─ Sequence "S.run"       memory=True
         ├─ PreGuard "S.pre"   Sequence, memory=False       C_pre, one leaf per condition
         ├─ Invariant "S.inv[c1, c2]"   decorator over F     C_inv, evaluated, not ticked
         │   └─ F              an action leaf, or a composite of actions and skills
         └─ PostCheck "S.done" Sequence, memory=False       C_post again (fresh instances)

Guards are condition leaves under Sequences: they return SUCCESS or FAILURE on the tick they
are ticked, never RUNNING (``py_trees.decorators.Condition`` is not used: it returns RUNNING
until its child reaches the wanted status, so a Selector could never fall through it).

Tick semantics
--------------

Every tick of ``S`` runs these steps in order and stops at the first that decides:

==== ============= ===================================================================
step evaluated     effect
==== ============= ===================================================================
1    C_post        Every tick, also while F is RUNNING. All hold: ``S`` returns SUCCESS
     (``S.post``)  on this tick; a RUNNING F is halted (step "halt" below). The action is
                   not ticked, so a skill whose goal already holds costs zero action
                   ticks. An empty C_post never holds (the skill always runs).
2    C_pre         Only on the tick that starts an attempt (``S.run`` not RUNNING); not
     (``S.pre``)   re-checked while F runs (that is what C_inv is for). The first false
                   condition makes ``S`` return FAILURE on this tick, F is not ticked,
                   and ``S.pre``'s ``feedback_message`` is ``"precondition <name> does not
                   hold: <actual vs expected>"``.
3    C_inv         Every tick, before F, in the declared order, by calling
     (before F)    ``evaluate()``. The first false one is a *violation*: a RUNNING F is
                   halted, ``context.safe_hold()`` is called (the robot holds still),
                   ``context.record_violation("invariant", "<name> violated:
                   <message>")`` is called, ``S`` returns FAILURE with ``"invariant
                   <name> violated: <message>"``. F is not ticked on this tick.
4    F             Ticked once (one policy period of the controller).
5    C_inv         Evaluated again: the robot moved during step 4. A violation is handled
     (after F)     as in step 3, also when F has just returned SUCCESS or FAILURE.
6    F's status    RUNNING: ``S`` is RUNNING. FAILURE: ``S`` returns FAILURE (F's
                   feedback says why). SUCCESS: go on to step 7 in the same tick.
7    C_post        ``S.done`` ticks C_post again. All hold: ``S`` returns SUCCESS. Else
     (``S.done``)  ``S`` returns FAILURE, ``"action returned SUCCESS but postcondition
                   <name> does not hold: <actual vs expected>"``.
==== ============= ===================================================================

``S.feedback_message`` repeats the reason of whichever step decided, and ``S.phase`` names
it: ``skipped`` (step 1 before F ever ran in this activation), ``done`` (step 1 after F ran,
or step 7), ``running``, ``pre_failed``, ``invariant_violated``, ``action_failed``,
``post_failed``, ``halted`` (stopped while RUNNING), ``idle``.

**Halt.** ``root.stop(Status.INVALID)`` -- and every priority interrupt by a parent --
calls ``stop(INVALID)`` on every node below that is not INVALID, which calls
``terminate(INVALID)`` on each; a RUNNING action leaf must then leave the robot holding (a
hold set-point, no motion in progress). ``terminate(INVALID)`` also reaches leaves that had
already finished (SUCCESS/FAILURE -> INVALID; a Sequence does this to its children whenever
it starts again), so a leaf tests ``self.status == Status.RUNNING`` inside ``terminate`` to
tell a real halt. ``py_trees.trees.BehaviourTree.interrupt()`` only ends ``tick_tock()``
after the current tick and stops no node: halt with ``tree.root.stop(Status.INVALID)``
(after ``interrupt()`` when tick-tocking).

**Resume.** After a halt, the next tick restarts every memory Sequence at its first child.
Each skill begins with its post guard, so a skill whose postcondition holds returns SUCCESS
at once without ticking its action, and the tree resumes at the first skill whose goal is not
yet met. The postcondition, not a remembered index, says what is done: a skill whose goal
was undone meanwhile (the peg was pulled out) runs again.

**Shared conditions.** One named condition (``ref:``) may serve as C_post of one skill and
C_pre of the next; each use is its own behaviour instance of the same definition.

Compared with BehaviorTree.CPP's pre/post conditions: step 1 is ``_successIf="C_post"``
evaluated on every tick rather than only when the node is IDLE, step 2 is
``_failureIf="!C_pre"`` (evaluated when IDLE), steps 3 and 5 are like ``_while="C_inv"``
except that a violation returns FAILURE (not SKIPPED) and puts the robot in a safe hold, and
step 7 checks the action's claim of success instead of running a ``_post`` script.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any, ClassVar, cast

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import Status

from bt_assembly.config import Param
from bt_assembly.skills.decorators import Invariant

PHASES: tuple[str, ...] = ("idle", "skipped", "done", "running", "pre_failed",
                           "invariant_violated", "action_failed", "post_failed", "halted")


class _ConditionSequence(py_trees.composites.Sequence):
    """A memoryless Sequence of condition leaves that explains its result."""

    ROLE: ClassVar[str] = "composite"
    PARAMS: ClassVar[tuple[Param, ...]] = ()

    FAILED: ClassVar[str] = ""
    """The message of a FAILURE, formatted with ``name`` and ``why`` (the name and feedback
    of the first condition that does not hold); each guard class below sets its wording."""
    HOLDS: ClassVar[str] = ""
    """The message of a SUCCESS."""

    def __init__(self, name: str, conditions: Sequence[Behaviour] = ()) -> None:
        super().__init__(name=name, memory=False, children=list(conditions))

    def _failed_child(self) -> Behaviour | None:
        for child in self.children:
            if child.status == Status.FAILURE:
                return child
        return None

    def explain(self) -> str:
        """The feedback message for the status just reached: :attr:`FAILED` naming the first
        condition that does not hold, :attr:`HOLDS`, or nothing (still running or invalid)."""
        failed = self._failed_child()
        if self.status == Status.FAILURE and failed is not None:
            return self.FAILED.format(name=failed.name, why=failed.feedback_message)
        return self.HOLDS if self.status == Status.SUCCESS else ""

    def tick(self) -> Iterator[Behaviour]:
        for node in super().tick():
            if node is self:
                self.feedback_message = self.explain()
            yield node


class PreGuard(_ConditionSequence):
    """``C_pre``: SUCCESS iff every condition holds; FAILURE names the first that does not."""

    FAILED = "precondition {name} does not hold: {why}"
    HOLDS = "preconditions hold"


class PostGuard(_ConditionSequence):
    """``C_post`` first in the skill: SUCCESS iff every condition holds (the skill is done).

    With no conditions it returns FAILURE, so that a skill without a postcondition runs.
    """

    FAILED = "not yet: {name}: {why}"
    HOLDS = "postcondition holds"

    def tick(self) -> Iterator[Behaviour]:
        """One tick; with no conditions FAILURE at once (the skill then always runs)."""
        if not self.children:
            self.current_child = None
            self.stop(Status.FAILURE)
            self.feedback_message = "no postcondition: the skill always runs"
            yield self
            return
        yield from super().tick()


class PostCheck(_ConditionSequence):
    """``C_post`` after the action: FAILURE if the action claimed SUCCESS too early."""

    FAILED = "action returned SUCCESS but postcondition {name} does not hold: {why}"
    HOLDS = "postcondition holds"


class Skill(py_trees.composites.Selector):
    """The root of one skill subtree (see the module docstring). Build it with
    :func:`build_skill`; ``phase`` and ``feedback_message`` say what decided the last tick."""

    ROLE: ClassVar[str] = "skill"
    PARAMS: ClassVar[tuple[Param, ...]] = ()
    is_skill: ClassVar[bool] = True

    def __init__(self, name: str, post_guard: PostGuard, run: py_trees.composites.Sequence,
                 skill_name: str | None = None) -> None:
        super().__init__(name=name, memory=False, children=[post_guard, run])
        self.skill_name = skill_name or name
        self.post_guard = post_guard
        self.run_branch = run
        self.pre_guard: PreGuard = run.children[0]  # type: ignore[assignment]
        self.invariant: Invariant = run.children[1]  # type: ignore[assignment]
        self.post_check: PostCheck = run.children[2]  # type: ignore[assignment]
        self.action: Behaviour = self.invariant.decorated
        self.phase = "idle"
        self._ran = False

    def tick(self) -> Iterator[Behaviour]:
        """One tick of the skill subtree (module docstring); afterwards :attr:`phase` and
        ``feedback_message`` say which step decided."""
        if self.status != Status.RUNNING:
            self._ran = False
        for node in super().tick():
            if node is self.run_branch:
                self._ran = True
            elif node is self:
                self._explain()
            yield node

    def terminate(self, new_status: Status) -> None:
        """On INVALID: :attr:`phase` becomes ``halted`` (stopped while RUNNING) or ``idle``."""
        if new_status == Status.INVALID:
            self.phase = "halted" if self.status == Status.RUNNING else "idle"
            self.feedback_message = ""

    def _explain(self) -> None:
        if self.status == Status.SUCCESS:
            if self.post_guard.status == Status.SUCCESS and not self._ran:
                self.phase = "skipped"
                self.feedback_message = "postcondition already holds: skipped"
            else:
                self.phase = "done"
                self.feedback_message = "done: postcondition holds"
        elif self.status == Status.RUNNING:
            self.phase = "running"
            tip = self.tip()
            self.feedback_message = f"running {tip.name}" if tip is not None else "running"
        elif self.status == Status.FAILURE:
            if self.pre_guard.status == Status.FAILURE:
                self.phase = "pre_failed"
                self.feedback_message = self.pre_guard.feedback_message
            elif self.invariant.violation is not None:
                self.phase = "invariant_violated"
                self.feedback_message = self.invariant.feedback_message
            elif self.post_check.status == Status.FAILURE:
                self.phase = "post_failed"
                self.feedback_message = self.post_check.feedback_message
            else:
                self.phase = "action_failed"
                why = self.action.feedback_message
                self.feedback_message = (f"action {self.action.name} failed"
                                         + (f": {why}" if why else ""))


def build_skill(name: str, *, action: Behaviour, pre: Sequence[Behaviour] = (),
                post: Sequence[Behaviour] = (), post_check: Sequence[Behaviour] | None = None,
                invariants: Sequence[Any] = (), skill_name: str | None = None) -> Skill:
    """Assembles the skill subtree of the module docstring.

    ``post`` and ``post_check`` are two separate sets of instances of the same conditions (a
    behaviour has one parent); ``post_check`` must have as many as ``post``. ``invariants``
    are condition objects with ``evaluate()``, held by the :class:`Invariant` decorator.
    ``name`` names the nodes; ``skill_name`` (default ``name``) is the skill definition's name.
    """
    post_check = list(post_check) if post_check is not None else []
    if len(post_check) != len(post):
        raise ValueError(f"skill {name!r}: post_check needs one instance per postcondition "
                         f"({len(post)}), got {len(post_check)}")
    inv_names = ", ".join(str(c.name) for c in invariants)
    run = py_trees.composites.Sequence(name=f"{name}.run", memory=True, children=[
        PreGuard(f"{name}.pre", pre),
        Invariant(f"{name}.inv[{inv_names}]", action, invariants),
        PostCheck(f"{name}.done", post_check),
    ])
    return Skill(name, PostGuard(f"{name}.post", post), run, skill_name=skill_name or name)


def iter_preorder(root: Behaviour) -> Iterator[Behaviour]:
    """``root`` and its descendants, parents before children (py_trees' ``iterate()`` is
    post-order)."""
    yield root
    for child in root.children:
        yield from iter_preorder(child)


def skills_in(root: Behaviour) -> list[Skill]:
    """The skill nodes of a tree in depth-first (tick) order."""
    return [cast(Skill, n) for n in iter_preorder(root) if getattr(n, "is_skill", False)]


def skill_phases(root: Behaviour) -> dict[str, str]:
    """``{skill name: phase}`` for every skill in the tree (for tick logs); a skill used twice
    appears as ``Name``, ``Name#2``."""
    out: dict[str, str] = {}
    for skill in skills_in(root):
        key, k = skill.name, 1
        while key in out:
            k += 1
            key = f"{skill.name}#{k}"
        out[key] = getattr(skill, "phase", skill.status.name.lower())
    return out
