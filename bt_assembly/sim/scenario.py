"""Scenario descriptions: everything that varies between episodes, validated on load.

A scenario YAML is a flat mapping of the fields in :data:`SCENARIO_PARAMS`. Numeric fields
marked *range* accept a number or a ``[lo, hi]`` pair; a pair is sampled uniformly per episode
with the caller's :class:`numpy.random.Generator` (:meth:`Scenario.sample`). Lengths in metres,
angles in radians, forces in newtons.

**What alpha and beta tilt.** The paper randomises the peg inclination alpha, beta in
[0.1, 0.15] rad. Here both are *relative* peg-to-bore inclinations that the controller does not
know, so that alignment genuinely needs force/torque feedback:

* ``tilt_alpha_rad`` -- the peg sits tilted **in the grasp**, about the pads' normal (the
  closing axis of the 2F-85). That is the one rotation a parallel-jaw grasp of a square peg
  leaves free, so the grasp stays physical. Forward kinematics cannot see it.
* ``tilt_beta_rad`` -- the **hole fixture** is tilted about the orthogonal horizontal axis,
  while the simulated detector reports it level (plus its own error). Vision cannot see it.

A start that a pure free-space motion could fix (tilting the tool, which forward kinematics
reports exactly) would make Align trivial; this reading does not. Each magnitude is sampled in
its range and given a random sign.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from bt_assembly.config import Param, as_range, check_params, line_of, load_yaml, parse_override
from bt_assembly.errors import ConfigError
from bt_assembly.sim.part_rules import (
    DEFAULT_GRASP_DEPTH_M,
    PART_PARAMS,
    check_part,
    part_values,
)

R = "range"
SCENARIO_PARAMS: tuple[Param, ...] = (
    Param("name", "str", "paper", "scenario name"),
    Param("peg_side_m", R, (0.0295, 0.0295), "square peg side; a round peg's diameter "
          "(unused by a rectangular one)", lo=0.004, hi=0.09),
    Param("peg_length_m", R, (0.08, 0.08), "peg length (the gripper holds its top "
          "grasp_depth_m)", lo=0.03, hi=0.12),
    Param("peg_mass_kg", R, (0.12, 0.12), "peg mass", lo=0.002, hi=0.5),
    Param("hole_clearance_m", R, (0.00025, 0.00025), "radial clearance per side",
          lo=0.00001, hi=0.003),
    Param("hole_depth_m", R, (0.03, 0.03), "bore depth (a through hole: the plate's "
          "thickness)", lo=0.005, hi=0.08),
    Param("hole_chamfer_m", R, (0.001, 0.001), "45-degree chamfer width at the entrance",
          lo=0.0, hi=0.003),
    Param("hole_x_m", R, (-0.13, -0.13), "hole centre x in the world (UR5e base) frame",
          lo=-0.6, hi=0.6),
    Param("hole_y_m", R, (0.49, 0.49), "hole centre y in the world frame", lo=-0.7, hi=0.7),
    Param("hole_yaw_rad", R, (0.0, 0.0), "hole yaw about world z (the tool turns to the "
          "nearest yaw the part fits: a quarter turn for a square, half for a rectangle, none "
          "for a round pin)", lo=-3.1416, hi=3.1416),
    Param("friction_peg", R, (0.0, 0.2), "sliding friction of the peg (peg-hole contacts use "
          "the larger of peg and hole)", lo=0.0, hi=1.0),
    Param("friction_hole", R, (0.0, 0.2), "sliding friction of the hole fixture", lo=0.0,
          hi=1.0),
    Param("tilt_alpha_rad", R, (0.10, 0.15), "peg tilt in the grasp about the pad normal "
          "(magnitude; random sign)", lo=0.0, hi=0.3),
    Param("tilt_beta_rad", R, (0.10, 0.15), "hole tilt about the other horizontal axis, unseen "
          "by the detector (magnitude; random sign)", lo=0.0, hi=0.3),
    Param("start_offset_m", R, (0.0, 0.004), "radial offset of the start above the detected "
          "hole (random direction)", lo=0.0, hi=0.02),
    Param("start_height_m", R, (0.015, 0.015), "start height of the nominal peg tip above the "
          "detected entrance", lo=0.005, hi=0.1),
    Param("noise_joint_pos_rad", R, (1e-4, 1e-4), "std of joint position noise", lo=0.0,
          hi=0.01),
    Param("noise_joint_vel_rad_s", R, (1e-3, 1e-3), "std of joint velocity noise", lo=0.0,
          hi=0.1),
    Param("noise_force_n", R, (0.3, 0.3), "std of force noise per axis", lo=0.0, hi=10.0),
    Param("noise_torque_nm", R, (0.01, 0.01), "std of torque noise per axis", lo=0.0, hi=1.0),
    Param("detector_pos_err_m", R, (0.0, 0.0008), "detector position error magnitude "
          "(random direction in the table plane)", lo=0.0, hi=0.02),
    Param("detector_yaw_err_rad", R, (0.0, 0.01), "detector yaw error magnitude (random "
          "sign)", lo=0.0, hi=0.2),
    Param("robot", "str", "ur5e", "the arm and gripper: ur5e (UR5e + Robotiq 2F-85) or panda "
          "(Franka Panda with its hand)", choices=("ur5e", "panda")),
    Param("grasp", "str", "friction", "how the peg is held: friction (default) or weld "
          "(ablation)", choices=("friction", "weld")),
    Param("time_budget_s", "float", 30.0, "episode time budget (simulated seconds)", lo=0.1,
          hi=600.0),
    Param("force_limit_n", "float", 40.0, "contact force limit (the grasp slips near 40 N); "
          "the skill's set-points derive from it", lo=8.0, hi=200.0),
    Param("insert_depth_m", R, (0.02, 0.02), "depth goal of Insert below the entrance",
          lo=0.002, hi=0.08),
    # Faults (scenario suites): probabilities/magnitudes; all off in normal scenarios.
    Param("fault_wrench_dropout", "float", 0.0, "probability per control tick that the F/T "
          "reading drops to zero", lo=0.0, hi=1.0),
    Param("fault_wrench_spike_n", "float", 0.0, "magnitude of random F/T spikes", lo=0.0,
          hi=1000.0),
    Param("fault_wrench_spike_prob", "float", 0.0, "probability per tick of a spike", lo=0.0,
          hi=1.0),
    Param("fault_frozen_joint", "int", -1, "index of a joint whose reading freezes at reset "
          "(-1: none)", lo=-1, hi=5),
    Param("fault_action", "str", "none", "corrupt residual actions: none, nan or huge",
          choices=("none", "nan", "huge")),
    Param("fault_grasp_loosen_n", "float", 0.0, "grip force lost after contact (N of the "
          "actuator force); 0: none", lo=0.0, hi=10.0),
    Param("fault_hole_shift_m", "float", 0.0, "hole moved by this much from where the "
          "detector says, beyond detector error", lo=0.0, hi=0.05),
    Param("seed", "int", 0, "base seed of the episode's random generator", lo=0),
) + PART_PARAMS

_PARAMS_BY_NAME = {p.name: p for p in SCENARIO_PARAMS}

GRASPED_LENGTH_M = DEFAULT_GRASP_DEPTH_M
"""How much of the peg the 2F-85 holds by default (``grasp_depth_m``), from the peg's top: the
pads' length (37.6 mm) plus :data:`~bt_assembly.sim.cell_spec.PEG_TOP_ABOVE_PADS`, rounded up
(``tests/test_cell.py`` checks it against the model)."""
FINGER_CLEARANCE_M = 0.018  # the free peg length beyond the goal depth (fingertips clear)
FLOOR_CLEARANCE_M = 0.002  # the depth goal stays this far above the bore's floor
START_CLEARANCE_M = 0.001  # the start's lowest peg corner stays this far above the fixture
WORKSPACE_HEADROOM_M = 0.025
"""Room above the highest declared start height that the tree's workspace box keeps (the
``in_workspace`` invariant, :class:`~bt_assembly.skills.conditions.InWorkspace`): a start off
the detected axis is first lifted by the Retreat skill (12 mm, ``trees/retreat.yaml``), and
the measured tip jitters with the joint noise."""
TIP_LEVER_M = 1.0
"""Bound [m] on the lever from any arm joint to the tip (the UR5e reaches 0.85 m, the Panda
0.86 m): the measured tip jitters by at most lever times joint-position noise per joint."""
NOISE_SIGMAS = 4.0
"""A measured quantity is taken to stay within this many standard deviations of its noise."""


REACH: dict[str, tuple[float, float, float, float]] = {
    "ur5e": (math.radians(60.0), math.radians(150.0), 0.30, 0.80),
    "panda": (math.radians(30.0), math.radians(120.0), 0.35, 0.70),
}
"""Where the reset IK (from the robot's home posture) places the start, per robot: the hole's
bearing from the base about world z [rad] and its distance [m], lowest and highest. Measured
on a 7 x 7 grid of each region, at start heights 5 and 150 mm above entrances of
10- and 80-mm bores and hole yaws -0.5, 0 and 0.5 rad: every start within 0.1 mm. Outside
them the IK stops in another branch or short of the pose (a hole at the base's origin, which
the declared hole_x_m, hole_y_m ranges allow, put the start 450 mm off)."""


def _box_polar(xlo: float, xhi: float, ylo: float, yhi: float) -> tuple[float, float,
                                                                        float, float]:
    """The smallest and largest bearing [rad, in (-pi, pi]] and distance [m] from the origin
    over the box (bearings from its corners: the box must not contain the origin)."""
    corners = [(x, y) for x in (xlo, xhi) for y in (ylo, yhi)]
    angles = [math.atan2(y, x) for x, y in corners]
    near = math.hypot(min(max(0.0, xlo), xhi) if not xlo <= 0.0 <= xhi else 0.0,
                      min(max(0.0, ylo), yhi) if not ylo <= 0.0 <= yhi else 0.0)
    return min(angles), max(angles), near, max(math.hypot(x, y) for x, y in corners)


def tip_noise_m(values: dict[str, Any]) -> float:
    """Bound [m] on the measured tip's jitter from the declared joint-position noise (the
    upper end of ``noise_joint_pos_rad``): :data:`NOISE_SIGMAS` standard deviations of six
    joints' errors, each on :data:`TIP_LEVER_M`."""
    return NOISE_SIGMAS * TIP_LEVER_M * math.sqrt(6.0) * float(as_range(
        values["noise_joint_pos_rad"])[1])


def start_contact_height(values: dict[str, Any]) -> float:
    """The lowest declared start height [m] at which no declared value can put the peg on
    the fixture at the start: the tilted peg's lowest corner (``(side / 2) sin alpha``) above
    the fixture top, tilted by ``beta`` about the true bore, under the whole peg face (the
    start offset, the face's half diagonal, the detector's error and the declared hole shift
    from the true axis), plus :data:`START_CLEARANCE_M`. Every range at its worst end. (The
    joint noise moves the measured tip, not the arm: it is no part of this.)"""
    def hi(key: str) -> float:
        return float(as_range(values[key])[1])

    side = hi("peg_side_m")
    half_diagonal = side / math.sqrt(2.0)
    if values.get("peg_shape") == "rectangular":
        w, d = hi("peg_width_m"), hi("peg_depth_m")
        side, half_diagonal = max(w, d), math.hypot(w, d) / 2.0
    reach = (hi("start_offset_m") + half_diagonal + hi("detector_pos_err_m")
             + float(values["fault_hole_shift_m"]))
    return (side / 2.0 * math.sin(hi("tilt_alpha_rad")) + reach * math.sin(hi("tilt_beta_rad"))
            + START_CLEARANCE_M)


def check_consistency(values: dict[str, Any], file: str | None = None,
                      where: str = "", lines: Any = None) -> None:
    """Cross-field checks of a scenario's ranges, so that every value inside them builds a
    cell the skill can work in. Raises :class:`ConfigError` naming the field:

    * the part's rules (:func:`~bt_assembly.sim.part_rules.check_part`: shape, stroke, pin
      chamfer, grasp depth, a through hole's support);
    * on a blind bore, ``insert_depth_m`` at most ``hole_depth_m`` less :data:`FLOOR_CLEARANCE_M`;
    * the peg's free length (``peg_length_m`` less ``grasp_depth_m``) at least
      ``insert_depth_m`` plus :data:`FINGER_CLEARANCE_M`, or the fingers reach the fixture;
    * ``start_height_m`` at least :func:`start_contact_height`, or the peg may start on the
      fixture (the ``force_ok`` invariant's first tick);
    * the hole box (``hole_x_m``, ``hole_y_m``, widened by the declared shift, detector
      error and start offset) inside the robot's :data:`REACH`, or the start is not reached.

    The start against the tree's workspace box is checked where the tree is known
    (:func:`bt_assembly.skills.envelope.check_envelope`).

    Ranges are compared at their worst ends (the deepest goal against the shallowest bore).
    ``lines`` is the mapping as read from the file (for the line numbers), if any.
    """
    def lo(key: str) -> float:
        return float(as_range(values[key])[0])

    def hi(key: str) -> float:
        return float(as_range(values[key])[1])

    pre = (f"{where} " if where.startswith("--") else f"{where}.") if where else ""
    check_part(values, file=file, pre=pre, lines=lines)
    blind = values.get("hole_type", "blind") == "blind"  # through: check_part bounds the goal
    if blind and hi("insert_depth_m") > lo("hole_depth_m") - FLOOR_CLEARANCE_M + 1e-12:
        raise ConfigError(f"depth goal up to {hi('insert_depth_m') * 1e3:.1f} mm, but the bore "
                          f"may be only {lo('hole_depth_m') * 1e3:.1f} mm deep (the goal must "
                          f"stay {FLOOR_CLEARANCE_M * 1e3:.0f} mm above its floor)",
                          file=file, line=line_of(lines, "insert_depth_m"),
                          field=pre + "insert_depth_m")
    robot = str(values.get("robot", "ur5e"))
    if robot in REACH:
        a_lo, a_hi, r_lo, r_hi = REACH[robot]
        m = (float(values["fault_hole_shift_m"]) + hi("detector_pos_err_m")
             + hi("start_offset_m"))
        box = (lo("hole_x_m") - m, hi("hole_x_m") + m, lo("hole_y_m") - m, hi("hole_y_m") + m)
        inside = box[0] <= 0.0 <= box[1] and box[2] <= 0.0 <= box[3]
        b_lo, b_hi, near, far = _box_polar(*box) if not inside else (0.0, 0.0, 0.0, 0.0)
        if inside or b_lo < a_lo - 1e-12 or b_hi > a_hi + 1e-12 or near < r_lo - 1e-12 \
                or far > r_hi + 1e-12:
            where_ = ("over the base" if inside else
                      f"at bearings {math.degrees(b_lo):.0f} to {math.degrees(b_hi):.0f} deg "
                      f"and {near:.2f} to {far:.2f} m from the {robot}'s base")
            raise ConfigError(
                f"the hole (with its declared shift, detector error and start offset) may lie "
                f"{where_}; its start is reached "
                f"at {math.degrees(a_lo):.0f} to {math.degrees(a_hi):.0f} deg and {r_lo:.2f} "
                f"to {r_hi:.2f} m", file=file, line=line_of(lines, "hole_x_m"),
                field=pre + "hole_x_m")
    need = start_contact_height(values)
    if lo("start_height_m") < need - 1e-12:
        raise ConfigError(f"a start {lo('start_height_m') * 1e3:.1f} mm above the entrance may "
                          f"put the peg on the fixture: the declared tilts, offsets and hole "
                          f"shift need at least {need * 1e3:.1f} mm",
                          file=file, line=line_of(lines, "start_height_m"),
                          field=pre + "start_height_m")
    free = lo("peg_length_m") - float(values.get("grasp_depth_m", GRASPED_LENGTH_M))
    if hi("insert_depth_m") + FINGER_CLEARANCE_M > free + 1e-12:
        raise ConfigError(f"a {lo('peg_length_m') * 1e3:.0f} mm peg leaves {free * 1e3:.0f} mm "
                          f"below the gripper (grasp_depth_m), short of the depth goal "
                          f"{hi('insert_depth_m') * 1e3:.1f} mm plus "
                          f"{FINGER_CLEARANCE_M * 1e3:.0f} mm for the fingers",
                          file=file, line=line_of(lines, "peg_length_m"),
                          field=pre + "peg_length_m")


@dataclass(frozen=True)
class Scenario:
    """A validated scenario; range fields hold ``(lo, hi)`` pairs. Build it with
    :func:`load_scenario`, :func:`default_scenario` or :meth:`with_overrides`."""

    values: dict[str, Any]
    source: str = "<default>"

    def __getitem__(self, key: str) -> Any:
        return self.values[key]

    def with_overrides(self, overrides: dict[str, Any] | list[str],
                       where: str = "--set") -> Scenario:
        """A copy with fields replaced; ``overrides`` is a mapping or ``key=value`` strings."""
        if isinstance(overrides, list):
            overrides = dict(parse_override(o) for o in overrides)
        merged = dict(self.values)
        for key, value in overrides.items():
            if key not in _PARAMS_BY_NAME:
                from bt_assembly.config import did_you_mean
                raise ConfigError(f"unknown scenario field {key!r}"
                                  f"{did_you_mean(key, _PARAMS_BY_NAME)}", field=where)
            merged[key] = _PARAMS_BY_NAME[key].check(value, f"{where} {key}")
        check_consistency(merged, where=where)
        return Scenario(merged, self.source)

    def sample(self, rng: np.random.Generator) -> EpisodeParams:
        """Draws one episode's concrete values. Same generator state, same episode."""
        v = self.values

        def u(key: str) -> float:
            lo, hi = as_range(v[key])
            return float(lo) if lo == hi else float(rng.uniform(lo, hi))

        def signed(key: str) -> float:
            mag = u(key)
            return mag if rng.random() < 0.5 else -mag

        offset = u("start_offset_m")
        phi = float(rng.uniform(0.0, 2 * math.pi))
        det = u("detector_pos_err_m")
        phi_d = float(rng.uniform(0.0, 2 * math.pi))
        shift = v["fault_hole_shift_m"]
        phi_s = float(rng.uniform(0.0, 2 * math.pi))
        return EpisodeParams(
            peg_side=u("peg_side_m"), peg_length=u("peg_length_m"), peg_mass=u("peg_mass_kg"),
            clearance=u("hole_clearance_m"), depth=u("hole_depth_m"),
            chamfer=u("hole_chamfer_m"),
            hole_xy=(u("hole_x_m") + shift * math.cos(phi_s),
                     u("hole_y_m") + shift * math.sin(phi_s)),
            hole_yaw=u("hole_yaw_rad"),
            friction_peg=u("friction_peg"), friction_hole=u("friction_hole"),
            alpha=signed("tilt_alpha_rad"), beta=signed("tilt_beta_rad"),
            start_offset=(offset * math.cos(phi), offset * math.sin(phi)),
            start_height=u("start_height_m"),
            noise_q=u("noise_joint_pos_rad"), noise_qd=u("noise_joint_vel_rad_s"),
            noise_f=u("noise_force_n"), noise_t=u("noise_torque_nm"),
            detector_xy_err=(det * math.cos(phi_d) - shift * math.cos(phi_s),
                             det * math.sin(phi_d) - shift * math.sin(phi_s)),
            detector_yaw_err=signed("detector_yaw_err_rad"),
            insert_depth=u("insert_depth_m"),
            **part_values(v, rng),
        )

    def resolved(self) -> dict[str, Any]:
        """JSON-friendly values (ranges as lists)."""
        return {k: (list(x) if isinstance(x, tuple) else x) for k, x in self.values.items()}


@dataclass(frozen=True)
class EpisodeParams:
    """One episode's concrete values (SI units). ``detector_xy_err`` is what the detector
    adds to the true hole position; ``hole_xy`` is the true position."""

    peg_side: float
    peg_length: float
    peg_mass: float
    clearance: float
    depth: float
    chamfer: float
    hole_xy: tuple[float, float]
    hole_yaw: float
    friction_peg: float
    friction_hole: float
    alpha: float
    beta: float
    start_offset: tuple[float, float]
    start_height: float
    noise_q: float
    noise_qd: float
    noise_f: float
    noise_t: float
    detector_xy_err: tuple[float, float]
    detector_yaw_err: float
    insert_depth: float
    peg_shape: str = "square"
    peg_width: float = 0.0
    peg_depth: float = 0.0
    clearance_width: float = 0.0
    pin_chamfer: float = 0.0
    grasp_depth: float = 0.042
    through: bool = False
    support_gap: float = 0.0

    def geometry_key(self) -> tuple[float, ...]:
        """Values that need a model rebuild when they change."""
        return (round(self.peg_side, 7), round(self.peg_length, 7), round(self.peg_mass, 6),
                round(self.clearance, 7), round(self.depth, 7), round(self.chamfer, 7),
                round(self.peg_width, 7), round(self.peg_depth, 7), round(self.clearance_width, 7),
                round(self.pin_chamfer, 7),
                round(self.grasp_depth, 7), round(self.support_gap, 7))

    def as_dict(self) -> dict[str, Any]:
        """The values as a JSON-ready mapping (tuples as lists)."""
        return {k: (list(x) if isinstance(x, tuple) else x)
                for k, x in dataclasses.asdict(self).items()}


def default_scenario() -> Scenario:
    """The paper's training conditions (every field at its declared default)."""
    return Scenario({p.name: p.default for p in SCENARIO_PARAMS}, "<default: paper>")


def scenario_from_mapping(data: Any, file: str | None = None, where: str = "") -> Scenario:
    """A :class:`Scenario` from a mapping of :data:`SCENARIO_PARAMS` fields, validated and
    cross-checked (:func:`check_consistency`); errors name ``file``, the line and the field."""
    values = check_params(data, SCENARIO_PARAMS, where=where, file=file)
    check_consistency(values, file=file, where=where, lines=data)
    return Scenario(values, file or "<mapping>")


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Loads and validates a scenario YAML (a flat mapping of :data:`SCENARIO_PARAMS`)."""
    path = os.fspath(path)
    data = load_yaml(path)
    if data is None:
        data = {}
    return scenario_from_mapping(data, file=path)
