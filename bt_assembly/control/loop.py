"""The 500 Hz control loop: observe, hybrid law (+ residual), differential IK, step the plant.

The loop drives a :class:`~bt_assembly.control.plant.Plant` (the simulated cell:
:class:`bt_assembly.sim.plant.SimPlant`). One :meth:`ControlLoop.tick` is one plant step of
``plant.dt`` = 2 ms:

1. measure joints and the wrench (the plant's readings: noisy, tared); forward kinematics of
   the *measured* joints gives the nominal tip pose, twist and Jacobian;
2. express pose error, twist and wrench in the task frame (detected hole frame, wrench about
   the nominal tip);
3. ``u = u_nom + u_rl`` (twist), saturated by magnitude, direction kept
   (:func:`~bt_assembly.control.hybrid.saturate`); a non-finite ``u`` is replaced by zero
   (hold) and counted in ``bad_commands``;
4. the joint reference advances by ``J^+ u dt`` (damped least squares); the reference may lead
   the measured joints by at most ``max_pose_lead`` / ``max_rot_lead`` at the tip, so a blocked
   motion axis cannot build up unbounded servo force (force-limited motion);
   an arm with more than six joints adds a posture task in the Jacobian's null space and
   keeps the reference inside its joint limits (:class:`Redundancy`);
5. the joint reference becomes the servos' target and the plant steps (a physical failure
   raises :class:`~bt_assembly.errors.SimulationError` there).

:meth:`hold` commands the measured joint positions and zero twist: the safe stop.

The force limit. With a :attr:`ControlLoop.force_guard`
(:class:`~bt_assembly.control.force_limit.ForceLimitGuard`), every tick, after step 4 and
before step 5, feeds the measured force (task frame) to the guard's filtered estimate; on the
tick the estimate crosses the guard's threshold the joint reference is frozen where it stood
before that tick's command, before the plant steps (:meth:`ControlLoop.freeze_on_trip`), the
force integral and the last command cleared, in either backend (``tests/test_force_limit.py``
runs both to the same trip tick). The skill context backs off and fails the running leaf.

Backends. ``backend="numba"`` (the default) runs steps 1-4 in one compiled call per tick
(:class:`~bt_assembly.control.compiled.CompiledBackend`, on the kernel of
:mod:`bt_assembly.control.kernel`, the plant's measurement
(:meth:`~bt_assembly.control.plant.Plant.measure`) and kinematic model
(:meth:`~bt_assembly.control.plant.Plant.kinematic_model`)); ``backend="numpy"`` is the
reference (:mod:`bt_assembly.control.reference`), written with numpy, the plant's
``joints``/``wrench``/``tool_kinematics`` and the functions of
:mod:`~bt_assembly.control.hybrid` and :mod:`~bt_assembly.control.ik`. The plant
makes the same readings either way, and the two agree to rounding (about 1e-15 per tick;
``tests/test_loop_backends.py``), so a seeded episode follows the same course on either until
contact dynamics amplify the rounding, as they amplify any 1e-15 perturbation. The compiled
path hands a tick to the reference law when its orientation error is near pi (where the
reference takes an eigenvector) or its DLS system is not positive definite. On the simulated
cell the compiled tick costs about 1.5x a bare ``mj_step``, the reference about 5.5x
(``bench/sim_speed.py``). This module holds the loop's state and its public steps; the
backends compute a tick on that state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from bt_assembly.config import declared
from bt_assembly.control import reference
from bt_assembly.control.hybrid import CommandLimits, HybridGains
from bt_assembly.control.plant import Plant
from bt_assembly.control.reference import Observation

if TYPE_CHECKING:
    from bt_assembly.control.compiled import CompiledBackend
    from bt_assembly.control.force_limit import ForceLimitGuard

BACKENDS = ("numba", "numpy")
TIMESTEP = 0.002  # the control period the gains are tuned for [s]
STOP_S = 0.08
"""Duration [s] of a smooth stop's deceleration (:meth:`ControlLoop.begin_stop`), at most:
measured over a probe and an insertion (seed 5, stops at 0.8-2.5 s), 80 ms kept the true
contact force within 1.3 N of its value at the stop, 40 ms within 2.6 N, 20 ms within 4 N."""
STOP_TRAVEL_M = 0.002
"""... and shorter where the tip moves faster: it travels at most this far [m] while it
decelerates (a free-space move at 0.25 m/s stops in 16 ms)."""


@dataclass(frozen=True)
class Redundancy:
    """How a redundant arm (more than six joints) uses its null space.

    Args:
        null_space_gain: rate [1/s] at which the joint reference returns to the posture (the
            joints at :meth:`ControlLoop.reset`) inside the null space of the tool Jacobian,
            ``(I - J^+ J) k (q_posture - q_ref) dt`` added per tick; >= 0.
        joint_margin: the joint reference stays this far inside the plant's joint limits
            [rad], >= 0.
    """

    # Each field with its default and the bounds of the controller YAML's ``redundancy:``
    # (:data:`bt_assembly.control.gains.REDUNDANCY_PARAMS`).
    null_space_gain: float = declared("float", 1.0, "posture task rate in the null space [1/s]",
                                      lo=0.0, hi=100.0)
    joint_margin: float = declared("float", 0.05, "joint reference margin inside the joint "
                                   "limits [rad]", lo=0.0, hi=0.5)

    def __post_init__(self) -> None:
        for name in ("null_space_gain", "joint_margin"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v < 1e3):
                raise ValueError(f"Redundancy.{name} must be in [0, 1000), got {v!r}")


class ControlLoop:
    """Runs the hybrid controller on a plant at its step rate.

    Args:
        plant: the robot to drive (:class:`~bt_assembly.control.plant.Plant`; its step must
            be :data:`TIMESTEP`).
        limits: command and integral limits.
        damping: DLS damping [m], >= 0.
        backend: ``"numba"`` (compiled per-tick math, the default; arms of up to
            ``kernel.NMAX`` = 7 joints) or ``"numpy"`` (the reference, any number of joints);
            see the module docstring.
        redundancy: the null-space posture task and joint-limit margin of an arm with more
            than six joints (ignored with six: the DLS step leaves no null space to use).
    """

    def __init__(self, plant: Plant, limits: CommandLimits | None = None,
                 damping: float = 0.01, backend: str = "numba",
                 redundancy: Redundancy | None = None) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {', '.join(map(repr, BACKENDS))}, got "
                             f"{backend!r}")
        if abs(plant.dt - TIMESTEP) > 1e-12:
            raise ValueError(f"physics timestep must be {TIMESTEP} s, got {plant.dt}")
        if not damping >= 0:
            raise ValueError(f"damping must be >= 0, got {damping}")
        self.plant = plant
        self.limits = limits or CommandLimits()
        self.damping = damping
        self.backend = backend
        self.dt = TIMESTEP
        self.task_pos = np.zeros(3)
        self.task_rot = np.eye(3)
        self.q_ref = plant.servo_positions()
        self.f_int = np.zeros(6)
        self.ticks = 0
        self.last_obs: Observation | None = None
        self.last_u = np.zeros(6)
        self.bad_commands = 0
        self.tool_offset = np.zeros(3)  # correction of the nominal tip, tcp frame [m]
        self.tool_rot = np.eye(3)  # correction of the nominal tip orientation (tcp frame)
        self.redundancy = redundancy or Redundancy()
        self._redundant = plant.n_joints > 6
        self._posture = self.q_ref.copy()
        if self._redundant:
            lo, hi = plant.joint_limits()
            m = self.redundancy.joint_margin
            self._q_lo, self._q_hi = np.asarray(lo, float) + m, np.asarray(hi, float) - m
        self._stop: tuple[np.ndarray, np.ndarray, np.ndarray, float, float, int] | None = None
        self.force_guard: ForceLimitGuard | None = None
        """The 500 Hz force limit on the measured wrench (None: none; module docstring)."""
        self._compiled: CompiledBackend | None = None
        if backend == "numba":
            from bt_assembly.control.compiled import CompiledBackend

            self._compiled = CompiledBackend(self)

    def set_tool_correction(self, offset: np.ndarray, rot: np.ndarray) -> None:
        """Corrects the controller's tip model: the tip is at ``offset`` (tcp-site frame)
        with orientation ``rot`` relative to the nominal tip (e.g. an estimated in-hand tilt).
        """
        self.tool_offset = np.asarray(offset, float).copy()
        self.tool_rot = np.asarray(rot, float).copy()

    def set_task_frame(self, pos: np.ndarray, rot: np.ndarray) -> None:
        """The task frame in the world (the detected hole entrance, z out of the bore)."""
        self.task_pos = np.asarray(pos, float).copy()
        self.task_rot = np.asarray(rot, float).copy()

    def reset(self) -> None:
        """Starts a run from the plant's current state: the joint reference (and the posture) at the
        servos' positions, the force integral, last command, tick count and last observation
        cleared."""
        self.q_ref = self.plant.servo_positions()
        self.set_posture(self.q_ref)
        self.f_int[:] = 0.0
        self.last_u[:] = 0.0
        self.ticks = 0
        self.last_obs = None

    @property
    def posture(self) -> np.ndarray:
        """The joint posture (n,) [rad] the null-space task of a redundant arm returns to."""
        return self._posture

    def set_posture(self, q: np.ndarray) -> None:
        """Sets :attr:`posture` (the joints at :meth:`reset` unless set here)."""
        self._posture = np.array(q, dtype=float)
        if self._compiled is not None and self._redundant:
            self._compiled.set_posture(self._posture)

    def reset_integral(self) -> None:
        """Clears the force-error integral (6,) [N s]."""
        self.f_int[:] = 0.0

    # -- public steps (both backends) ------------------------------------------------------
    def observe(self) -> Observation:
        """Measures (one plant reading) and returns the task-frame observation."""
        if self._compiled is not None:
            return self._compiled.observe(self)
        return reference.observe(self)

    def tick(self, goal_pos: np.ndarray, goal_rot: np.ndarray, gains: HybridGains,
             residual: np.ndarray | None = None) -> Observation:
        """One 2 ms control step towards the goal (task frame) with ``gains``.

        ``residual`` is an extra twist ``u_rl`` (6,) added to ``u_nom``. A smooth stop in
        progress (:meth:`begin_stop`) ends.
        """
        self._stop = None
        if self._compiled is not None:
            return self._compiled.tick(self, goal_pos, goal_rot, gains, residual)
        q_prev = self.q_ref
        obs = reference.observe(self)
        reference.command(self, obs, goal_pos, goal_rot, gains, residual)
        self.guard_tick(obs, q_prev)
        self._step()
        return obs

    def guard_tick(self, obs: Observation, q_prev: np.ndarray) -> None:
        """The force limit of one tick (both backends call it after the command, before the
        step, with ``q_prev`` the joint reference before this tick's command): the measured
        force into the guard; a trip freezes the reference now."""
        g = self.force_guard
        if g is not None and g.check(obs.wrench):
            g.trip_time = self.plant.time
            self.freeze_on_trip(q_prev)

    def freeze_on_trip(self, q_prev: np.ndarray) -> None:
        """A force-limit trip: the joint reference (and the servos' target) stays where it
        was before this tick's command (``q_prev``): the motion stops advancing at once, and
        the lead that holds the contact is released by the back-off that follows, not in one
        jump (a jump of the reference to the measured joints while a probe turned the peg on
        the fixture struck it at 24 N for a 10 N part). The force integral and last command
        are cleared."""
        self.f_int = np.zeros(6)
        self.last_u = np.zeros(6)
        self.freeze_reference(q_prev)

    def freeze_reference(self, q: np.ndarray) -> None:
        """Sets the joint reference (and the servos' target) to ``q`` (n,) [rad] now, before
        the next tick: a stop that leaves no lead for the servos to press with."""
        self.q_ref = np.array(q, dtype=float)
        self.plant.command(self.q_ref)

    def begin_stop(self, servo_lag_s: float, stop_s: float = STOP_S,
                   in_contact: bool = True) -> None:
        """Starts a smooth stop (:meth:`stop_target`) from the last observation (measured
        now when there is none) and the current joint reference. ``servo_lag_s``: the
        servos' time constant ``kv / kp`` [s] (the reference leads a joint moving at ``qd``
        by ``servo_lag_s qd``); ``stop_s``: the deceleration's longest duration [s], > 0,
        shortened so that the tip travels at most :data:`STOP_TRAVEL_M`; ``in_contact``
        false (nothing to press on) stops at once instead: the reference (and the servos'
        target) is the measured joints now, whether a hold follows or another leaf."""
        if not stop_s > 0:
            raise ValueError(f"stop_s must be > 0, got {stop_s!r}")
        obs = self.last_obs if self.last_obs is not None else self.observe()
        q0, v0 = np.array(obs.q, dtype=float), np.array(obs.qd, dtype=float)
        speed = float(np.linalg.norm(obs.twist[:3]))
        if not in_contact:  # nothing to press on: the shortest stop, the measured joints now
            stop_s = self.dt
            self.freeze_reference(q0)
        elif speed > 0.0:  # a fast arm stops sooner: at most STOP_TRAVEL_M further
            stop_s = max(self.dt, min(stop_s, 2.0 * STOP_TRAVEL_M / speed))
        static = np.asarray(self.q_ref, dtype=float) - q0 - servo_lag_s * v0
        self._stop = (q0, v0, static, float(servo_lag_s), float(stop_s), 0)

    @property
    def stopping(self) -> bool:
        """Whether a smooth stop has begun (:meth:`begin_stop`) and no tick has run since."""
        return self._stop is not None

    def stop_target(self) -> np.ndarray:
        """The next tick's joint target of the smooth stop: the joints decelerate linearly
        from the measured ``qd`` to rest over ``stop_s`` (travelling ``qd stop_s / 2``), and
        the reference's lead beyond the velocity's (``servo_lag_s qd``: the part that holds a
        contact force) shrinks linearly to zero over the same time, so the stop neither yanks
        the arm (a jump of the target to the measured joints brakes it within a tick: the
        peg, pivoting on the fixture, took a 30 N impulse) nor presses further; after
        ``stop_s`` the target rests where the arm stops."""
        assert self._stop is not None, "stop_target() needs begin_stop() first"
        q0, v0, static, lag, stop_s, k = self._stop
        k += 1
        self._stop = (q0, v0, static, lag, stop_s, k)
        t = min(k * self.dt, stop_s)
        return q0 + v0 * (t - t * t / (2.0 * stop_s)) + (lag * v0 + static) * (1.0 - t / stop_s)

    def hold_at(self, q: np.ndarray) -> Observation:
        """One step of a hold at the joint reference ``q`` (n,) [rad]: measures (also
        ``last_obs``), commands ``q``, clears the integral and last command, steps; returns
        the observation (what the safe hold reads)."""
        obs = self.observe()
        self.q_ref = np.array(q, dtype=float)
        self.f_int[:] = 0.0
        self.last_u = np.zeros(6)
        self._step()
        return obs

    def hold(self) -> None:
        """Safe stop for one step: servo to the measured joints, clear the integral."""
        obs = self.observe()
        self.q_ref = obs.q.copy()
        self.f_int[:] = 0.0
        self.last_u = np.zeros(6)
        self._step()

    # -- shared by both backends ----------------------------------------------------------
    def _step(self) -> None:
        """The joint reference to the servos, one plant step."""
        self.plant.command(self.q_ref)
        self.ticks += 1
        self.plant.step()
