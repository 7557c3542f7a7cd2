"""Registered composites: ``Sequence``, ``Selector``, ``RecoverAndRetry`` and ``Choose``.

``Sequence`` / ``Selector``
    The py_trees composites (subclasses, so display and visitors treat them as such) with
    one parameter, ``memory``. ``Sequence`` defaults to ``memory: true`` (a series of motions
    resumes at the running child), ``Selector`` to ``memory: false`` (priorities are
    re-checked every tick).

``RecoverAndRetry`` -- ``children: [main, recovery]``, ``params: {max_attempts: N}``
    Ticks ``main``. SUCCESS/RUNNING pass through. On FAILURE, if ``main`` has failed fewer
    than ``max_attempts`` times, ``recovery`` runs once (as many ticks as it takes) and
    ``main`` is started again; the switch happens within the tick. So ``main`` is attempted
    at most ``max_attempts`` times and ``recovery`` at most ``max_attempts - 1`` times. It
    fails when ``main`` has failed ``max_attempts`` times or ``recovery`` fails.

``Choose`` -- ``children: [{when: COND, do: NODE}, ..., {else: NODE}]``
    On the tick it starts, evaluates the ``when`` conditions in order (``evaluate()``, as for
    invariants) and runs the ``do`` node of the first that holds, else the ``else`` node, else
    fails. With ``memory: true`` (default) the choice stands until that branch finishes;
    with ``memory: false`` it is made again every tick and a branch that loses the choice
    while RUNNING is halted. The ``do``/``else`` nodes are the children shown in the tree;
    ``feedback_message`` says which branch was taken.
"""

from __future__ import annotations

from collections.abc import Iterator
from collections.abc import Sequence as Seq
from typing import Any, ClassVar

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import Status

from bt_assembly.config import Param
from bt_assembly.skills.registry import register


@register("Sequence")
class Sequence(py_trees.composites.Sequence):
    """Ticks children in order while they succeed (py_trees Sequence)."""

    ROLE: ClassVar[str] = "composite"
    PARAMS: ClassVar[tuple[Param, ...]] = (
        Param("memory", "bool", True, "resume at the RUNNING child instead of re-ticking the "
              "children before it"),
    )

    def __init__(self, name: str = "Sequence", children: Seq[Behaviour] | None = None,
                 memory: bool = True) -> None:
        super().__init__(name=name, memory=memory, children=children)


@register("Selector")
class Selector(py_trees.composites.Selector):
    """Ticks children in order until one succeeds or runs (py_trees Selector)."""

    ROLE: ClassVar[str] = "composite"
    PARAMS: ClassVar[tuple[Param, ...]] = (
        Param("memory", "bool", False, "resume at the RUNNING child instead of re-checking "
              "higher priorities every tick"),
    )

    def __init__(self, name: str = "Selector", children: Seq[Behaviour] | None = None,
                 memory: bool = False) -> None:
        super().__init__(name=name, memory=memory, children=children)


@register("RecoverAndRetry")
class RecoverAndRetry(py_trees.composites.Composite):
    """Attempt ``main`` up to ``max_attempts`` times, running ``recovery`` between attempts."""

    ROLE: ClassVar[str] = "composite"
    CHILDREN: ClassVar[tuple[int, int | None]] = (2, 2)
    CHILD_NAMES: ClassVar[tuple[str, ...]] = ("main", "recovery")
    PARAMS: ClassVar[tuple[Param, ...]] = (
        Param("max_attempts", "int", 3, "attempts of the main child, recoveries in between",
              lo=1, hi=1000),
    )

    def __init__(self, main: Behaviour, recovery: Behaviour, max_attempts: int = 3,
                 name: str = "RecoverAndRetry") -> None:
        if max_attempts < 1:
            raise ValueError(f"max_attempts must be >= 1, got {max_attempts}")
        super().__init__(name=name, children=[main, recovery])
        self.main = main
        self.recovery = recovery
        self.max_attempts = int(max_attempts)
        self.attempts = 0  # main attempts started in this activation
        self.recoveries = 0
        self._phase = "main"

    @classmethod
    def from_children(cls, name: str, children: Seq[Behaviour],
                      **params: Any) -> RecoverAndRetry:
        """Builds it from the loader's ``children: [main, recovery]``."""
        main, recovery = children
        return cls(main, recovery, name=name, **params)

    def tick(self) -> Iterator[Behaviour]:
        """One tick (module docstring): ticks ``main`` or ``recovery``, switching between them
        within the tick; yields the nodes ticked, itself last."""
        if self.status != Status.RUNNING:
            self.attempts = 0
            self.recoveries = 0
            self._phase = "main"
            self.initialise()
        while True:
            if self._phase == "main":
                child = self.main
                if child.status != Status.RUNNING:
                    self.attempts += 1
            else:
                child = self.recovery
                if child.status != Status.RUNNING:
                    self.recoveries += 1
            self.current_child = child
            yield from child.tick()
            status = child.status
            if status == Status.RUNNING:
                self.status = Status.RUNNING
                self.feedback_message = (f"attempt {self.attempts}/{self.max_attempts}"
                                         if self._phase == "main" else
                                         f"recovering after attempt {self.attempts}")
                yield self
                return
            if self._phase == "main":
                if status == Status.SUCCESS:
                    self.feedback_message = f"succeeded on attempt {self.attempts}"
                    self.stop(Status.SUCCESS)
                    yield self
                    return
                if self.attempts >= self.max_attempts:
                    why = f": {child.feedback_message}" if child.feedback_message else ""
                    self.feedback_message = (f"{child.name} failed {self.attempts} times "
                                             f"(max_attempts {self.max_attempts}){why}")
                    self.stop(Status.FAILURE)
                    yield self
                    return
                self._phase = "recovery"
            else:
                if status == Status.FAILURE:
                    why = f": {child.feedback_message}" if child.feedback_message else ""
                    self.feedback_message = (f"recovery {child.name} failed after attempt "
                                             f"{self.attempts}{why}")
                    self.stop(Status.FAILURE)
                    yield self
                    return
                self._phase = "main"


@register("Choose")
class Choose(py_trees.composites.Composite):
    """Runs the branch of the first ``when`` condition that holds, else ``else``."""

    ROLE: ClassVar[str] = "composite"
    BRANCHES: ClassVar[bool] = True
    PARAMS: ClassVar[tuple[Param, ...]] = (
        Param("memory", "bool", True, "keep the chosen branch until it finishes (false: "
              "choose again every tick)"),
    )

    def __init__(self, branches: Seq[tuple[Any, Behaviour]],
                 otherwise: Behaviour | None = None, memory: bool = True,
                 name: str = "Choose") -> None:
        if not branches:
            raise ValueError("Choose needs at least one when/do branch")
        for cond, _ in branches:
            if not callable(getattr(cond, "evaluate", None)):
                raise TypeError(f"when-condition {getattr(cond, 'name', cond)!r} has no "
                                f"evaluate()")
        nodes = [node for _, node in branches] + ([otherwise] if otherwise is not None else [])
        super().__init__(name=name, children=nodes)
        self.branches = list(branches)
        self.otherwise = otherwise
        self.memory = memory
        self.context: object = None
        self.chosen: str | None = None  # "when <cond>" or "else"

    def setup(self, **kwargs: Any) -> None:
        """Keeps the ``context`` keyword and sets up the ``when`` conditions (they are not
        children)."""
        self.context = kwargs.get("context")
        for cond, _ in self.branches:
            cond.setup(**kwargs)

    def shutdown(self) -> None:
        """Shuts the ``when`` conditions down."""
        for cond, _ in self.branches:
            cond.shutdown()

    def choose(self) -> tuple[Behaviour | None, str]:
        """``(node, why)`` for the branch whose condition holds now (or the else node)."""
        reasons = []
        for cond, node in self.branches:
            holds, message = cond.evaluate()
            if holds:
                return node, f"when {cond.name}"
            reasons.append(f"{cond.name}: {message}")
        if self.otherwise is not None:
            return self.otherwise, "else"
        return None, "no branch condition holds (" + "; ".join(reasons) + ")"

    def tick(self) -> Iterator[Behaviour]:
        """One tick (module docstring): chooses the branch on a fresh start (every tick with
        ``memory: false``, halting a branch that loses the choice), ticks it and takes its status;
        FAILURE when no branch applies. Yields the nodes ticked, itself last."""
        fresh = self.status != Status.RUNNING
        if fresh:
            self.initialise()
        if fresh or not self.memory:
            node, why = self.choose()
            previous = None if fresh else self.current_child
            if previous is not None and previous is not node and \
                    previous.status == Status.RUNNING:
                previous.stop(Status.INVALID)
            if node is None:
                self.chosen = None
                self.current_child = None
                self.feedback_message = why
                self.stop(Status.FAILURE)
                yield self
                return
            self.chosen = why
            self.current_child = node
        child = self.current_child
        assert child is not None  # set above on the first tick of every activation
        yield from child.tick()
        self.feedback_message = f"{self.chosen} -> {child.name}"
        if child.status == Status.RUNNING:
            self.status = Status.RUNNING
        else:
            self.stop(child.status)
        yield self
