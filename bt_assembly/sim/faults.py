"""Physical faults that start during an episode (sensor faults are in :mod:`.sensors`).

``fault_grasp_loosen_n`` (scenario): once the true peg-fixture contact force at the end of a
policy period reaches :data:`CONTACT_FORCE_N` (the peg has touched the fixture), the gripper
actuator's force range shrinks by that many newtons (:meth:`Cell.set_grip_force_loss`), so
the grasp loosens while the skill is pressing: the peg may creep or slip in the hand.
The episode's :class:`GraspLoosen` is updated by the skill context after every policy
period (:meth:`bt_assembly.skills.context.SkillContext.run_period`), so the CLI, the
environments and the suites all apply it the same way.
"""

from __future__ import annotations

import math

from bt_assembly.sim.cell import Cell

CONTACT_FORCE_N = 2.0
"""True contact force [N] that counts as contact (starts ``fault_grasp_loosen_n``)."""


class GraspLoosen:
    """Applies ``fault_grasp_loosen_n`` once, at the first contact.

    Args:
        cell: the episode's cell (its model is changed; :func:`setup_episode` restores it).
        loosen_n: actuator force lost [N], >= 0 (0: no fault).
        contact_force_n: true contact force [N] that triggers it, > 0.
    """

    def __init__(self, cell: Cell, loosen_n: float = 0.0,
                 contact_force_n: float = CONTACT_FORCE_N) -> None:
        if not math.isfinite(loosen_n) or loosen_n < 0.0:
            raise ValueError(f"fault_grasp_loosen_n must be >= 0 N, got {loosen_n}")
        if not math.isfinite(contact_force_n) or contact_force_n <= 0.0:
            raise ValueError(f"contact_force_n must be > 0 N, got {contact_force_n}")
        self.cell = cell
        self.loosen_n = float(loosen_n)
        self.contact_force_n = float(contact_force_n)
        self.loosened_at: float | None = None

    def update(self, true_force_n: float, sim_time_s: float) -> bool:
        """Called after each policy period with the true contact force norm [N]; returns
        whether the grasp loosened in this call."""
        if self.loosen_n <= 0.0 or self.loosened_at is not None:
            return False
        if not true_force_n >= self.contact_force_n:
            return False
        self.cell.set_grip_force_loss(self.loosen_n)
        self.loosened_at = round(float(sim_time_s), 4)
        return True
