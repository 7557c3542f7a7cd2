"""Decorators: the skill :class:`Invariant`, and the registered ``TickLimit`` and ``Inverter``.

:class:`Invariant` is what makes ``C_inv`` of a skill hold *while* its action runs; see the
tick semantics in :mod:`bt_assembly.skills.guards`. It is built by the loader from a skill's
``invariants:`` list and is not a YAML type of its own.

Registered YAML types:

``TickLimit``  ``child`` must finish within ``max_ticks`` ticks, else it is halted and the
               decorator returns FAILURE. Counts ticks, not wall-clock time, so it means the
               same in a simulation running faster or slower than real time
               (``py_trees.decorators.Timeout`` reads the wall clock).
``Inverter``   SUCCESS <-> FAILURE (``py_trees.decorators.Inverter``).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any, ClassVar

import py_trees
from py_trees.common import Status

from bt_assembly.config import Param
from bt_assembly.skills.registry import register


class Invariant(py_trees.decorators.Decorator):
    """Runs ``child`` while every condition in ``conditions`` holds.

    The conditions are attributes of the decorator, not children: they are evaluated
    directly with ``evaluate()`` (no tick, no status of their own) before and after the child
    is ticked. :meth:`setup` forwards its keyword arguments to them.

    On a violation the running child is stopped (``stop(INVALID)``, which calls its
    ``terminate``), ``context.safe_hold()`` is called if the context has it,
    ``context.record_violation("invariant", "<name> violated: <message>")`` likewise, and the
    decorator returns FAILURE
    with ``feedback_message`` ``"invariant <name> violated: <condition's message>"``.
    ``violation`` then holds ``(name, message)`` until the next tick.
    """

    ROLE: ClassVar[str] = "decorator"
    PARAMS: ClassVar[tuple[Param, ...]] = ()

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour,
                 conditions: Sequence[Any] = ()) -> None:
        super().__init__(name=name, child=child)
        for cond in conditions:
            if not callable(getattr(cond, "evaluate", None)):
                raise TypeError(f"invariant {getattr(cond, 'name', cond)!r} has no evaluate()")
        self.conditions: list[Any] = list(conditions)
        self.context: object = None  # any context; safe_hold/record_violation when it has them
        self.violation: tuple[str, str] | None = None
        self.violations = 0

    def setup(self, **kwargs: Any) -> None:
        """Keeps the ``context`` keyword and sets up the conditions (they are not children)."""
        self.context = kwargs.get("context")
        for cond in self.conditions:
            cond.setup(**kwargs)

    def shutdown(self) -> None:
        """Shuts the conditions down."""
        for cond in self.conditions:
            cond.shutdown()

    def first_violation(self) -> tuple[str, str] | None:
        """``(name, message)`` of the first condition that does not hold, else ``None``."""
        for cond in self.conditions:
            holds, message = cond.evaluate()
            if not holds:
                return cond.name, message
        return None

    def _violated(self, name: str, message: str) -> None:
        self.violation = (name, message)
        self.violations += 1
        self.feedback_message = f"invariant {name} violated: {message}"
        if self.decorated.status == Status.RUNNING:
            self.decorated.stop(Status.INVALID)
        hold = getattr(self.context, "safe_hold", None)
        if callable(hold):
            hold()
        record = getattr(self.context, "record_violation", None)
        if callable(record):
            record("invariant", f"{name} violated: {message}")
        self.stop(Status.FAILURE)

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        """One tick: the conditions, the child, the conditions again (class docstring); a violation
        fails the decorator at once. Yields the nodes ticked, itself last."""
        if self.status != Status.RUNNING:
            self.initialise()
        self.violation = None
        found = self.first_violation()
        if found is not None:
            self._violated(*found)
            yield self
            return
        yield from self.decorated.tick()
        found = self.first_violation()
        if found is not None:
            self._violated(*found)
            yield self
            return
        new_status = self.update()
        if new_status != Status.RUNNING:
            self.stop(new_status)
        self.status = new_status
        yield self

    def update(self) -> Status:
        """The child's status (no violation this tick)."""
        self.feedback_message = ""
        return self.decorated.status


@register("TickLimit")
class TickLimit(py_trees.decorators.Decorator):
    """Fails (halting the child) if the child is still RUNNING after ``max_ticks`` ticks."""

    ROLE: ClassVar[str] = "decorator"
    PARAMS: ClassVar[tuple[Param, ...]] = (
        Param("max_ticks", "int", None, "ticks the child may take (one tick is one policy "
              "period)", lo=1, required=True),
    )

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, max_ticks: int) -> None:
        super().__init__(name=name, child=child)
        if max_ticks < 1:
            raise ValueError(f"max_ticks must be >= 1, got {max_ticks}")
        self.max_ticks = int(max_ticks)
        self.ticks = 0

    def initialise(self) -> None:
        """Starts the tick count of a new activation."""
        self.ticks = 0

    def update(self) -> Status:
        """The child's status, or FAILURE when it is still RUNNING at ``max_ticks`` ticks (the
        decorator then halts it)."""
        self.ticks += 1
        status = self.decorated.status
        if status == Status.RUNNING and self.ticks >= self.max_ticks:
            self.feedback_message = (f"still running after {self.ticks} ticks "
                                     f"(max_ticks {self.max_ticks})")
            return Status.FAILURE  # Decorator.stop() halts the running child
        self.feedback_message = ""
        return status


@register("Inverter")
class Inverter(py_trees.decorators.Inverter):
    """SUCCESS becomes FAILURE and FAILURE becomes SUCCESS; RUNNING stays RUNNING."""

    ROLE: ClassVar[str] = "decorator"
    PARAMS: ClassVar[tuple[Param, ...]] = ()

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour) -> None:
        super().__init__(name=name, child=child)
