"""Controller gain tables (``controllers/*.yaml``), validated with file/line/field errors.

Format::

    limits: {v_max: 0.05, w_max: 0.5, int_limit: 20.0, max_pose_lead: 0.002, max_rot_lead: 0.02}
    gains:
      contact: {kp_x: 20, kp_f: [0, 0, 0.002, 0, 0, 0], sigma: [0, 0, 1, 0, 0, 0],
                f_des: [0, 0, -6, 0, 0, 0]}

Each entry becomes a :class:`~bt_assembly.control.hybrid.HybridGains` (``kd_x`` and ``ki_f``
are derived, so they are not accepted as keys). A scalar is broadcast to the 6 axes.

Optional: ``robot`` (``ur5e``, the default, or ``panda``: the arm whose servos the limits and
``free_space.servo_lag_s`` are tuned for; a scenario of another robot refuses the file) and
``redundancy`` (:class:`~bt_assembly.control.loop.Redundancy`: ``null_space_gain`` [1/s],
``joint_margin`` [rad], for an arm with more than six joints).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from bt_assembly.config import Param, check_params, did_you_mean, line_of, load_yaml, params_of
from bt_assembly.control.hybrid import GAIN_PARAMS, CommandLimits, HybridGains
from bt_assembly.control.loop import Redundancy
from bt_assembly.control.trajectory import FreeSpaceLimits
from bt_assembly.errors import ConfigError

LIMIT_PARAMS: tuple[Param, ...] = params_of(CommandLimits)
"""``limits:``, the fields of :class:`~bt_assembly.control.hybrid.CommandLimits`."""
FREE_SPACE_PARAMS: tuple[Param, ...] = params_of(FreeSpaceLimits)
"""``free_space:``, the fields of :class:`~bt_assembly.control.trajectory.FreeSpaceLimits`."""
REDUNDANCY_PARAMS: tuple[Param, ...] = params_of(Redundancy)
"""``redundancy:``, the fields of :class:`~bt_assembly.control.loop.Redundancy`."""
ROBOTS = ("ur5e", "panda")
GAINS_FILE_PARAMS: tuple[Param, ...] = (
    Param("robot", "str", "ur5e", "the arm the gains are for", choices=ROBOTS),
    Param("limits", "any", None, "command limits wherever contact is possible",
          schema={"type": "object"}),
    Param("free_space", "any", None, "command limits during planned moves in free space",
          schema={"type": "object"}),
    Param("redundancy", "any", None, "the null-space posture task of an arm with more than "
          "six joints", schema={"type": "object"}),
    Param("gains", "any", None, "named gain sets (a non-empty mapping)", required=True,
          schema={"type": "object", "minProperties": 1}),
)
"""The top-level keys of a controller YAML (each ``any`` one is checked by its own table)."""


@dataclass(frozen=True)
class GainTable:
    """Named gain sets plus the command limits, from one controller YAML.

    ``limits`` hold wherever contact is possible (the small reference lead bounds the
    servo force on a blocked axis); ``free_space`` holds during planned moves in free space
    (:class:`~bt_assembly.control.trajectory.FreeSpaceLimits`)."""

    gains: dict[str, HybridGains]
    limits: CommandLimits
    file: str
    free_space: FreeSpaceLimits = FreeSpaceLimits()
    robot: str = "ur5e"
    redundancy: Redundancy = Redundancy()

    def planned_limits(self, free: FreeSpaceLimits | None = None) -> CommandLimits:
        """The loop's command limits during a planned move under ``free`` (default
        :attr:`free_space`): its leads, and twist limits with headroom above its speeds for
        the feedback and feed-forward."""
        f = free or self.free_space
        return CommandLimits(v_max=min(1.0, 2.0 * f.v_max), w_max=min(5.0, 2.0 * f.w_max),
                             int_limit=self.limits.int_limit, max_pose_lead=f.max_pose_lead,
                             max_rot_lead=f.max_rot_lead)

    def get(self, name: str, where: str = "") -> HybridGains:
        """The gain set ``name``; an unknown name is a :class:`ConfigError` with a did-you-mean
        (``where`` is its field)."""
        if name not in self.gains:
            raise ConfigError(f"no gain set {name!r} in {self.file}"
                              f"{did_you_mean(name, self.gains)}", field=where or None)
        return self.gains[name]


def load_gains(path: str | os.PathLike[str],
               overlay: Mapping[str, Mapping[str, Any]] | None = None,
               overlay_file: str = "<overlay>") -> GainTable:
    """Loads and validates a controller gain file (module docstring); errors name file, line and
    field. ``overlay`` (an adapted skill's ``gains:``, :mod:`bt_assembly.skills.overlay`)
    replaces fields of named gain sets; its errors name ``overlay_file``."""
    path = os.fspath(path)
    data = load_yaml(path)
    top = check_params(data, GAINS_FILE_PARAMS, where="", file=path)
    limits = CommandLimits(**check_params(top["limits"], LIMIT_PARAMS, where="limits",
                                          file=path))
    free = FreeSpaceLimits(**check_params(top["free_space"], FREE_SPACE_PARAMS,
                                          where="free_space", file=path))
    raw = top["gains"]
    if not isinstance(raw, dict) or not raw:
        raise ConfigError("expected a non-empty mapping of gain sets", file=path,
                          line=line_of(data, "gains"), field="gains")
    table = {}
    for name in overlay or {}:
        if name not in raw:
            raise ConfigError(f"no gain set {name!r} in {path}{did_you_mean(str(name), raw)}",
                              file=overlay_file, field=f"gains.{name}")
    for name, entry in raw.items():
        vals = check_params(entry, GAIN_PARAMS, where=f"gains.{name}", file=path)
        if overlay and name in overlay:
            changed = check_params(overlay[name], GAIN_PARAMS, where=f"gains.{name}",
                                   file=overlay_file)
            vals.update({k: changed[k] for k in overlay[name]})
        table[str(name)] = HybridGains(**vals)
    red = Redundancy(**check_params(top["redundancy"], REDUNDANCY_PARAMS, where="redundancy",
                                    file=path))
    return GainTable(table, limits, path, free, str(top["robot"]), red)
