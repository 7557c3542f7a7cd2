"""Base classes shared by every node type (no simulator is touched in any ``__init__``).

* :class:`ConditionBehaviour` -- a leaf that evaluates a predicate over the
  :class:`~bt_assembly.skills.context.SkillContext` given to ``setup(context=...)``:
  SUCCESS when it holds, FAILURE otherwise; ``feedback_message`` says actual vs expected.
* :class:`ActionBehaviour` -- a leaf that drives the robot; each tick runs one policy period
  of control ticks (see :func:`bt_assembly.skills.context.ticks_for_period`).

Every node class declares ``PARAMS`` (a tuple of :class:`~bt_assembly.config.Param`) which the
YAML loader validates before calling ``__init__(name, **params)``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

import py_trees

from bt_assembly.config import Param

if TYPE_CHECKING:  # the context needs MuJoCo; loading and rendering a tree does not
    from bt_assembly.skills.context import SkillContext


def defaults(declared: tuple[Param, ...], given: dict[str, Any]) -> dict[str, Any]:
    """Declared defaults overlaid with the given (already validated) values."""
    out = {p.name: p.default for p in declared}
    out.update(given)
    return out


class LeafBehaviour(py_trees.behaviour.Behaviour):
    """A leaf node type: its declared ``PARAMS`` with the defaults filled in (``params``) and
    the run's context, which ``setup(context=...)`` gives it."""

    PARAMS: ClassVar[tuple[Param, ...]] = ()
    context: SkillContext
    """The run's context (``None`` until :meth:`setup`)."""

    def __init__(self, name: str, **params: Any) -> None:
        super().__init__(name=name)
        self.params = defaults(self.PARAMS, params)
        self.context = None  # type: ignore[assignment]  # until setup()

    def setup(self, **kwargs: Any) -> None:
        """Keeps the ``context`` keyword (the run's
        :class:`~bt_assembly.skills.context.SkillContext`)."""
        self.context = kwargs.get("context")  # type: ignore[assignment]


class ConditionBehaviour(LeafBehaviour):
    """A predicate leaf. Subclasses implement :meth:`evaluate`."""

    ROLE: ClassVar[str] = "condition"

    def evaluate(self) -> tuple[bool, str]:
        """``(holds, "actual ... expected ...")`` for the current state."""
        raise NotImplementedError  # abstract: every registered subclass overrides it

    def update(self) -> py_trees.common.Status:
        """SUCCESS when :meth:`evaluate` holds, else FAILURE; its message becomes the
        ``feedback_message``."""
        ok, msg = self.evaluate()
        self.feedback_message = msg
        return py_trees.common.Status.SUCCESS if ok else py_trees.common.Status.FAILURE


class ActionBehaviour(LeafBehaviour):
    """A leaf that moves the robot; ``tick_count`` counts its ticks since construction."""

    ROLE: ClassVar[str] = "action"

    def __init__(self, name: str, **params: Any) -> None:
        super().__init__(name, **params)
        self.tick_count = 0

    def update(self) -> py_trees.common.Status:
        """Counts the tick and runs :meth:`step`."""
        self.tick_count += 1
        return self.step()

    def step(self) -> py_trees.common.Status:
        """One policy period of work; RUNNING, SUCCESS or FAILURE."""
        raise NotImplementedError  # abstract: every registered subclass overrides it
