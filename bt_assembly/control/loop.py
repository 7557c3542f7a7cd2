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

Backends. ``backend="numba"`` (the default) runs steps 1-4 in one compiled call of
:mod:`bt_assembly.control.kernel` per tick, on the plant's measurement
(:meth:`~bt_assembly.control.plant.Plant.measure`) and kinematic model
(:meth:`~bt_assembly.control.plant.Plant.kinematic_model`); ``backend="numpy"`` is the
reference, written with numpy, the plant's ``joints``/``wrench``/``tool_kinematics`` and the
functions of :mod:`~bt_assembly.control.hybrid` and :mod:`~bt_assembly.control.ik`. The plant
makes the same readings either way, and the two agree to rounding (about 1e-15 per tick;
``tests/test_loop_backends.py``), so a seeded episode follows the same course on either until
contact dynamics amplify the rounding, as they amplify any 1e-15 perturbation. The compiled
path hands a tick to the reference law when its orientation error is near pi (where the
reference takes an eigenvector) or its DLS system is not positive definite. On the simulated
cell the compiled tick costs about 1.5x a bare ``mj_step``, the reference about 5.5x
(``bench/sim_speed.py``).
"""

from __future__ import annotations

import operator
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from bt_assembly.control.hybrid import (
    CommandLimits,
    HybridGains,
    hybrid_command,
    integrate_force_error,
    rotation_error,
    saturate,
)
from bt_assembly.control.ik import dls_matrix
from bt_assembly.control.plant import Plant

BACKENDS = ("numba", "numpy")
TIMESTEP = 0.002  # the control period the gains are tuned for [s]
_F64 = np.dtype(np.float64)
_kernel: Any = None  # bt_assembly.control.kernel, imported by the first numba-backend loop


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3-vector cross product (``np.cross`` costs about 30x more for one pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@dataclass
class Observation:
    """What the controller sees, in the task frame (see :mod:`bt_assembly.control.hybrid`).

    ``pos``/``rot``: nominal tip pose (m, 3x3); ``twist`` (6,) [m/s, rad/s]; ``wrench`` (6,)
    applied by the tool [N, N m] about the nominal tip; ``q``, ``qd`` measured joints (n,);
    ``jac`` (6, n) the tip's Jacobian in the task frame.
    """

    pos: np.ndarray
    rot: np.ndarray
    twist: np.ndarray
    wrench: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    jac: np.ndarray


def _f64(a: Any) -> np.ndarray:
    """``a`` as a writeable C-contiguous float64 array, the one array type the compiled
    kernel is built for (itself when it already is one)."""
    if type(a) is np.ndarray and a.dtype is _F64 and a.flags.c_contiguous \
            and a.flags.writeable:
        return a
    return np.array(a, dtype=np.float64, order="C")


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

    null_space_gain: float = 1.0
    joint_margin: float = 0.05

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
        self._compiled = backend == "numba"
        if self._compiled:
            self._init_compiled()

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
        self.q_ref = self.plant.servo_positions()
        self.set_posture(self.q_ref)

    @property
    def posture(self) -> np.ndarray:
        """The joint posture (n,) [rad] the null-space task of a redundant arm returns to."""
        return self._posture

    def set_posture(self, q: np.ndarray) -> None:
        """Sets :attr:`posture` (the joints at :meth:`reset` unless set here)."""
        self._posture = np.array(q, dtype=float)
        if self._compiled and self._redundant:
            self._red[0] = self._posture
        self.f_int[:] = 0.0
        self.last_u[:] = 0.0
        self.ticks = 0
        self.last_obs = None

    def reset_integral(self) -> None:
        self.f_int[:] = 0.0

    # -- public steps (both backends) ------------------------------------------------------
    def observe(self) -> Observation:
        """Measures (one plant reading) and returns the task-frame observation."""
        if self._compiled:
            return self._observe_compiled()
        return self._observe_numpy()

    def tick(self, goal_pos: np.ndarray, goal_rot: np.ndarray, gains: HybridGains,
             residual: np.ndarray | None = None) -> Observation:
        """One 2 ms control step towards the goal (task frame) with ``gains``.

        ``residual`` is an extra twist ``u_rl`` (6,) added to ``u_nom``.
        """
        if self._compiled:
            return self._tick_compiled(goal_pos, goal_rot, gains, residual)
        obs = self._observe_numpy()
        self._command_numpy(obs, goal_pos, goal_rot, gains, residual)
        self._step()
        return obs

    def freeze_reference(self, q: np.ndarray) -> None:
        """Sets the joint reference (and the servos' target) to ``q`` (n,) [rad] now, before
        the next tick: a stop that leaves no lead for the servos to press with."""
        self.q_ref = np.array(q, dtype=float)
        self.plant.command(self.q_ref)

    def hold(self) -> None:
        """Safe stop for one step: servo to the measured joints, clear the integral."""
        obs = self.observe()
        self.q_ref = obs.q.copy()
        self.f_int[:] = 0.0
        self.last_u = np.zeros(6)
        self._step()

    # -- numpy reference -------------------------------------------------------------------
    def _observe_numpy(self) -> Observation:
        plant = self.plant
        q, qd = plant.joints()
        kin = plant.tool_kinematics(q)
        rt = self.task_rot.T
        r_w = kin.tcp_rot
        jp = kin.jac[:3]
        jr = kin.jac[3:]
        p_w = kin.tcp_pos
        if self.tool_offset.any():
            o = r_w @ self.tool_offset
            p_w = p_w + o
            skew = np.array([[0.0, -o[2], o[1]], [o[2], 0.0, -o[0]], [-o[1], o[0], 0.0]])
            jp = jp - skew @ jr
            r_w = r_w @ self.tool_rot
        jac = np.vstack([rt @ jp, rt @ jr])
        pos = rt @ (p_w - self.task_pos)
        rot = rt @ r_w
        twist = jac @ qd
        w_s = plant.wrench()
        r_s = kin.ft_rot
        f_w = r_s @ w_s[:3]
        t_w = r_s @ w_s[3:] + _cross(kin.ft_pos - p_w, f_w)
        wrench = np.concatenate([rt @ f_w, rt @ t_w])
        obs = Observation(pos, rot, twist, wrench, q, qd, jac)
        self.last_obs = obs
        return obs

    def _command_numpy(self, obs: Observation, goal_pos: np.ndarray, goal_rot: np.ndarray,
                       gains: HybridGains, residual: np.ndarray | None) -> None:
        """Hybrid law, DLS step and lead limit: sets ``f_int``, ``last_u``, ``q_ref``."""
        x_err = np.concatenate([goal_pos - obs.pos, rotation_error(goal_rot, obs.rot)])
        f_err = gains.f_des - obs.wrench
        lim = self.limits
        self.f_int = integrate_force_error(self.f_int, f_err, gains.sigma, self.dt,
                                           lim.int_limit)
        u = hybrid_command(x_err, -obs.twist, f_err, self.f_int, gains.kp_x, gains.kp_f,
                           gains.sigma)
        if residual is not None:
            u = u + residual
        if not np.isfinite(u).all():
            # A NaN/Inf command (a corrupt residual or observation) must never reach the
            # servos: hold still this tick instead, and count it.
            self.bad_commands += 1
            u = np.zeros(6)
            self.f_int[:] = 0.0
        u = saturate(u, lim.v_max, lim.w_max)
        self.last_u = u
        jinv = dls_matrix(obs.jac, self.damping)
        q_ref = self.q_ref + jinv @ (u * self.dt)
        if self._redundant:  # posture task in the Jacobian's null space
            null = np.eye(q_ref.size) - jinv @ obs.jac
            pull = self.redundancy.null_space_gain * (self._posture - self.q_ref)
            q_ref = q_ref + null @ (pull * self.dt)
        lead = obs.jac @ (q_ref - obs.q)
        lead_p = max(float(np.linalg.norm(lead[:3])), 1e-12)
        lead_r = max(float(np.linalg.norm(lead[3:])), 1e-12)
        scale = min(1.0, lim.max_pose_lead / lead_p, lim.max_rot_lead / lead_r)
        if scale < 1.0:
            q_ref = obs.q + scale * (q_ref - obs.q)
        if self._redundant:
            q_ref = np.clip(q_ref, self._q_lo, self._q_hi)
        self.q_ref = q_ref

    def _step(self) -> None:
        """The joint reference to the servos, one plant step."""
        self.plant.command(self.q_ref)
        self.ticks += 1
        self.plant.step()

    # -- compiled backend (bt_assembly.control.kernel) -------------------------------------
    def _init_compiled(self) -> None:
        global _kernel
        if _kernel is None:
            from bt_assembly.control import kernel as _k

            _kernel = _k
        kn = _kernel
        plant = self.plant
        n = plant.n_joints
        if not 0 < n <= kn.NMAX:
            raise ValueError(f"backend='numba' covers arms of up to {kn.NMAX} joints, this "
                             f"plant has {n}; use backend='numpy'")
        km = plant.kinematic_model()
        if km is None:
            raise ValueError("backend='numba': the plant has no kinematic model; use "
                             "backend='numpy'")
        self._static = (km.body_pos, km.body_quat, km.jnt_pos, km.jnt_axis, km.qpos0,
                        km.site_pos, km.site_quat, km.idx, km.chain)
        self._measure = plant.measure
        self._plant_step = plant.step
        self._target = plant.target_buffer()
        self._n = n
        # the Observation's views of the buffer: pos, rot, twist, wrench, q, qd, jac
        self._obs_slices: Callable[[np.ndarray], tuple[np.ndarray, ...]] = \
            operator.itemgetter(slice(kn.POS, kn.POS + 3), slice(kn.ROT, kn.ROT + 9),
                                slice(kn.TWIST, kn.TWIST + 6), slice(kn.WRENCH, kn.WRENCH + 6),
                                slice(0, n), slice(n, 2 * n), slice(kn.JAC, kn.JAC + 6 * n))
        self._qref_slice = slice(kn.QREF, kn.QREF + n)
        # posture and joint-reference bounds (3, n) of the redundancy (unused with six joints)
        self._red = np.zeros((3, n))
        if self._redundant:
            self._red[0] = self._posture
            self._red[1], self._red[2] = self._q_lo, self._q_hi
        self._gains_key: object = None
        self._lim_key: object = None
        self._red_key: object = None
        self._params = np.zeros(kn.P_SIZE)  # limits, gains and redundancy
        # Arrays found C-contiguous float64 (passed to the kernel as they are while they stay
        # the same objects; their shapes are checked there), by role.
        self._ok_tp: object = None
        self._ok_tr: object = None
        self._ok_to: object = None
        self._ok_tor: object = None
        self._ok_gp: object = None
        self._ok_gr: object = None
        self._ok_res: object = None
        self._ok_fi: object = None
        self._ok_qr: object = None

    def _checked(self, role: str, a: Any) -> np.ndarray:
        """``a`` as the kernel needs it (C-contiguous float64); remembered as ``_ok_<role>``
        when no conversion was needed, so the next tick skips the check."""
        b = _f64(a)
        if b is a:
            setattr(self, "_ok_" + role, a)
        return b

    def _set_params(self, gains: HybridGains) -> None:
        """Limits and gains into the kernel's parameter array (when either changed)."""
        kn, lim, p = _kernel, self.limits, self._params
        self._lim_key, self._gains_key = lim, gains
        p[:kn.P_KPX] = (self.dt, lim.int_limit, lim.max_pose_lead, lim.max_rot_lead,
                        self.damping, lim.v_max, lim.w_max)
        for off, g in ((kn.P_KPX, gains.kp_x), (kn.P_KPF, gains.kp_f),
                       (kn.P_SIGMA, gains.sigma), (kn.P_FDES, gains.f_des)):
            p[off:off + 6] = g
        self._red_key = self.redundancy
        p[kn.P_RED] = 1.0 if self._redundant else 0.0
        p[kn.P_NULL] = self.redundancy.null_space_gain

    def _frame_args(self) -> tuple[np.ndarray, ...]:
        """Task frame and tool correction as the kernel takes them."""
        tp, tr, to, tor = self.task_pos, self.task_rot, self.tool_offset, self.tool_rot
        return (tp if tp is self._ok_tp else self._checked("tp", tp),
                tr if tr is self._ok_tr else self._checked("tr", tr),
                to if to is self._ok_to else self._checked("to", to),
                tor if tor is self._ok_tor else self._checked("tor", tor))

    def _observation(self, buf: np.ndarray) -> Observation:
        """The Observation as views of the tick's buffer (fresh arrays every tick)."""
        pos, rot, twist, wrench, q, qd, jac = self._obs_slices(buf)
        rot.shape = (3, 3)
        jac.shape = (6, self._n)
        obs = Observation(pos, rot, twist, wrench, q, qd, jac)
        self.last_obs = obs
        return obs

    def _observe_compiled(self) -> Observation:
        buf = np.empty(_kernel.SIZE)
        self._measure(buf)
        if not _kernel.observe(*self._static, *self._frame_args(), buf,
                               np.empty(_kernel.W_SIZE), self._n):
            self._bad_shape()
        return self._observation(buf)

    def _bad_shape(self) -> None:
        raise ValueError("ControlLoop: expected goal_pos (3,), goal_rot (3, 3), residual (6,), "
                         "q_ref (n,), f_int (6,), task_pos (3,), task_rot (3, 3), "
                         f"tool_offset (3,), tool_rot (3, 3); task_pos {np.shape(self.task_pos)}, "
                         f"task_rot {np.shape(self.task_rot)}, tool_offset "
                         f"{np.shape(self.tool_offset)}, tool_rot {np.shape(self.tool_rot)}, "
                         f"q_ref {np.shape(self.q_ref)}, f_int {np.shape(self.f_int)}")

    def _tick_compiled(self, goal_pos: np.ndarray, goal_rot: np.ndarray, gains: HybridGains,
                       residual: np.ndarray | None) -> Observation:
        kn = _kernel
        p = self._params
        if gains is not self._gains_key or self.limits is not self._lim_key \
                or self.redundancy is not self._red_key \
                or p[0] != self.dt or p[4] != self.damping:  # kernel.L_DT, L_DAMP
            self._set_params(gains)
        res = residual
        if res is not None and res is not self._ok_res:
            res = self._checked("res", res)
            if res.shape != (6,) and res.size == 1:  # numpy broadcasting, as the reference
                res = np.full(6, res.reshape(-1)[0])
        fi, qr = self.f_int, self.q_ref
        buf = np.empty(kn.SIZE)
        self._measure(buf)
        tp, tr, to, tor = self.task_pos, self.task_rot, self.tool_offset, self.tool_rot
        code = kn.tick(*self._static,
                       tp if tp is self._ok_tp else self._checked("tp", tp),
                       tr if tr is self._ok_tr else self._checked("tr", tr),
                       to if to is self._ok_to else self._checked("to", to),
                       tor if tor is self._ok_tor else self._checked("tor", tor), buf,
                       goal_pos if goal_pos is self._ok_gp else self._checked("gp", goal_pos),
                       goal_rot if goal_rot is self._ok_gr else self._checked("gr", goal_rot),
                       res, fi if fi is self._ok_fi else self._checked("fi", fi),
                       qr if qr is self._ok_qr else self._checked("qr", qr), p, self._red,
                       self._target)
        if code == kn.BAD_SHAPE:
            self._bad_shape()
        obs = self._observation(buf)
        if code == kn.FALLBACK:
            self._command_numpy(obs, goal_pos, goal_rot, gains, residual)
            self._step()
            return obs
        if code == kn.HELD:
            self.bad_commands += 1
        self.f_int = self._ok_fi = buf[86:92]  # kernel.FINT
        self.last_u = buf[92:98]  # kernel.U
        self.q_ref = self._ok_qr = buf[self._qref_slice]
        self.ticks += 1
        self._plant_step()  # the targets were written by the kernel
        return obs
