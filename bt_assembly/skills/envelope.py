"""A consistent envelope: a declared scenario either starts inside the
tree's invariants or is refused at load.

:mod:`bt_assembly.sim.scenario` checks what the scenario alone decides (the depth goal
against the bore, the peg and the fingers; a start high enough that no declared tilt, offset,
shift or noise puts the peg on the fixture). What needs the tree as well is checked here,
when a run is built (:class:`~bt_assembly.skills.runner.Runner`), with every range at its
worst end: the start (``start_height_m`` above the detected entrance, ``start_offset_m``
off its axis, the measured tip's jitter :func:`~bt_assembly.sim.scenario.tip_noise_m`), and
the start lifted by the tree's retreat (the largest ``lift_m`` of a ``Retract`` in a skill
whose post-condition is ``ClearToAlign``: a start off the axis retreats first), must lie
inside every ``InWorkspace`` invariant's box. A refusal is one line naming the skill, the
invariant and the field.
"""

from __future__ import annotations

from typing import Any

import py_trees

from bt_assembly.config import as_range
from bt_assembly.errors import ConfigError
from bt_assembly.sim.scenario import Scenario, tip_noise_m


def _retreat_lift(skill: Any) -> float:
    """The largest lift [m] of a ``Retract`` in ``skill``'s action when its post-condition
    holds a ``ClearToAlign`` (a retreat the start may run first), else 0."""
    from bt_assembly.skills.conditions import ClearToAlign
    from bt_assembly.skills.motion_leaves import Retract

    if not any(isinstance(c, ClearToAlign) for c in skill.post_guard.children):
        return 0.0
    return max((float(n.params["lift_m"]) for n in skill.action.iterate()
                if isinstance(n, Retract)), default=0.0)


def check_envelope(root: py_trees.behaviour.Behaviour, scenario: Scenario,
                   where: str = "") -> None:
    """Raises :class:`~bt_assembly.errors.ConfigError` (one line) when a start the scenario
    declares can leave an ``InWorkspace`` invariant of the tree under ``root`` on the first
    ticks (module docstring); ``where`` names the tree file."""
    from bt_assembly.skills.conditions import InWorkspace
    from bt_assembly.skills.guards import skills_in

    v = scenario.values
    noise = tip_noise_m(v)
    top = float(as_range(v["start_height_m"])[1])
    off = float(as_range(v["start_offset_m"])[1])
    skills = skills_in(root)
    lift = max((_retreat_lift(s) for s in skills), default=0.0)
    for skill in skills:
        for cond in skill.invariant.conditions:
            if not isinstance(cond, InWorkspace):
                continue
            box = cond.box(scenario)
            high = top + lift + noise
            if high > box["above_m"] + 1e-12:
                raise ConfigError(
                    f"skill {skill.name}: invariant {cond.name} allows the tip up to "
                    f"{box['above_m'] * 1e3:.0f} mm above the entrance, but a start up to "
                    f"{top * 1e3:.0f} mm, lifted {lift * 1e3:.0f} mm by the retreat, with "
                    f"{noise * 1e3:.1f} mm of joint noise, reaches {high * 1e3:.1f} mm",
                    file=where or None, field="start_height_m")
            wide = off + noise
            if wide > box["lateral_m"] + 1e-12:
                raise ConfigError(
                    f"skill {skill.name}: invariant {cond.name} allows the tip "
                    f"{box['lateral_m'] * 1e3:.0f} mm off the axis, but a start up to "
                    f"{off * 1e3:.0f} mm off it, with {noise * 1e3:.1f} mm of joint noise, "
                    f"reaches {wide * 1e3:.1f} mm", file=where or None, field="start_offset_m")


__all__ = ["check_envelope"]
