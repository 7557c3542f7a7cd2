"""The 500 Hz control loop: observe, hybrid law (+ residual), differential IK, step physics.

One :meth:`ControlLoop.tick` is one physics step of ``TIMESTEP`` = 2 ms:

1. measure joints (noisy) and the wrench (noisy, tared); forward kinematics of the *measured*
   joints gives the nominal tip pose, twist and Jacobian;
2. express pose error, twist and wrench in the task frame (detected hole frame, wrench about
   the nominal tip);
3. ``u = u_nom + u_rl`` (twist), saturated by magnitude, direction kept
   (:func:`~bt_assembly.control.hybrid.saturate`); a non-finite ``u`` is replaced by zero
   (hold) and counted in ``bad_commands``;
4. the joint reference advances by ``J^+ u dt`` (damped least squares); the reference may lead
   the measured joints by at most ``max_pose_lead`` / ``max_rot_lead`` at the tip, so a blocked
   motion axis cannot build up unbounded servo force (force-limited motion);
5. ``data.ctrl`` gets the joint reference (the UR5e servos are position actuators) and
   ``mj_step`` advances the physics. NaN/Inf or a MuJoCo warning raises
   :class:`~bt_assembly.errors.SimulationError`.

:meth:`hold` commands the measured joint positions and zero twist: the safe stop.

Backends. ``backend="numba"`` (the default) runs steps 1-4 and the checks of step 5 in one
compiled call of :mod:`bt_assembly.control.kernel` per tick (the noise draw and ``mj_step``
stay in Python); ``backend="numpy"`` is the reference, written with numpy, MuJoCo's
``mj_kinematics``/``mj_jacSite`` on a private ``MjData`` and the functions of
:mod:`~bt_assembly.control.hybrid` and :mod:`~bt_assembly.control.ik`. Both draw the same
noise from the sensors' generator in the same order and agree to rounding (about 1e-15 per
tick; ``tests/test_loop_backends.py``), so a seeded episode follows the same course on either
until contact dynamics amplify the rounding, as they amplify any 1e-15 perturbation. The
compiled path leaves the sensing to :class:`~bt_assembly.sim.sensors.Sensors` itself while
sensor faults are active (or for a ``Sensors`` subclass), and hands a tick to the reference
law when its orientation error is near pi (where the reference takes an eigenvector) or its
DLS system is not positive definite. The compiled tick costs about 1.45x a bare ``mj_step``,
the reference about 5.5x (``bench/sim_speed.py``).
"""

from __future__ import annotations

import operator
from dataclasses import dataclass
from typing import Any

import mujoco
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
from bt_assembly.errors import SimulationError
from bt_assembly.sim.cell import TIMESTEP, Cell
from bt_assembly.sim.sensors import GRAVITY, Sensors, cross

BACKENDS = ("numba", "numpy")
_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
             mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADCTRL)
_F64 = np.dtype(np.float64)
# what the compiled sensing replicates (Sensors.joints() and Sensors.wrench())
_SENSING = ("joints", "wrench", "wrench_true", "_raw", "_payload")
_SENSING_FUNCS = tuple(getattr(Sensors, name) for name in _SENSING)
_kernel: Any = None  # bt_assembly.control.kernel, imported by the first numba-backend loop
_OBS_SLICES = operator.itemgetter(slice(0, 3), slice(3, 12), slice(12, 18), slice(18, 24),
                                  slice(24, 30), slice(30, 36), slice(36, 72))  # kernel.POS...


@dataclass
class Observation:
    """What the controller sees, in the task frame (see :mod:`bt_assembly.control.hybrid`).

    ``pos``/``rot``: nominal tip pose (m, 3x3); ``twist`` (6,) [m/s, rad/s]; ``wrench`` (6,)
    applied by the tool [N, N m] about the nominal tip; ``q``, ``qd`` measured joints.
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


class ControlLoop:
    """Runs the hybrid controller on a cell at the physics rate.

    Args:
        cell: the cell to drive.
        sensors: the episode's sensing (noise, faults, tare).
        limits: command and integral limits.
        damping: DLS damping [m], >= 0.
        backend: ``"numba"`` (compiled per-tick math, the default) or ``"numpy"`` (the
            reference); see the module docstring.
    """

    def __init__(self, cell: Cell, sensors: Sensors, limits: CommandLimits | None = None,
                 damping: float = 0.01, backend: str = "numba") -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {', '.join(map(repr, BACKENDS))}, got "
                             f"{backend!r}")
        if abs(cell.model.opt.timestep - TIMESTEP) > 1e-12:
            raise ValueError(f"physics timestep must be {TIMESTEP} s, got "
                             f"{cell.model.opt.timestep}")
        if not damping >= 0:
            raise ValueError(f"damping must be >= 0, got {damping}")
        self.cell = cell
        self.sensors = sensors
        self.limits = limits or CommandLimits()
        self.damping = damping
        self.backend = backend
        self.dt = TIMESTEP
        # the reference's private data for the kinematics of the measured joints
        self._kin = mujoco.MjData(cell.model) if backend == "numpy" else None
        self._jacp = np.zeros((3, cell.model.nv))
        self._jacr = np.zeros((3, cell.model.nv))
        self.task_pos = np.zeros(3)
        self.task_rot = np.eye(3)
        self.q_ref = cell.data.qpos[cell.arm_qpos_adr].copy()
        self.f_int = np.zeros(6)
        self.ticks = 0
        self.last_obs: Observation | None = None
        self.last_u = np.zeros(6)
        self.peak_force = 0.0
        self.peak_force_t = 0.0  # simulated time of the peak [s]
        self.bad_commands = 0
        self.tool_offset = np.zeros(3)  # correction of the nominal tip, tcp frame [m]
        self.tool_rot = np.eye(3)  # correction of the nominal tip orientation (tcp frame)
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
        c = self.cell
        self.q_ref = c.data.qpos[c.arm_qpos_adr].copy()
        self.f_int[:] = 0.0
        self.last_u[:] = 0.0
        self.ticks = 0
        self.peak_force = 0.0
        self.peak_force_t = 0.0
        self.last_obs = None

    def reset_integral(self) -> None:
        self.f_int[:] = 0.0

    # -- public steps (both backends) ------------------------------------------------------
    def observe(self) -> Observation:
        """Measures (one noise draw) and returns the task-frame observation."""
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
        """Sets the joint reference (and the servos' command) to ``q`` (6,) [rad] now, before
        the next tick: a stop that leaves no lead for the servos to press with."""
        self.q_ref = np.array(q, dtype=float)
        self.cell.data.ctrl[:6] = self.q_ref

    def hold(self) -> None:
        """Safe stop for one step: servo to the measured joints, clear the integral."""
        obs = self.observe()
        self.q_ref = obs.q.copy()
        self.f_int[:] = 0.0
        self.last_u = np.zeros(6)
        self._step()

    # -- numpy reference -------------------------------------------------------------------
    def _observe_numpy(self) -> Observation:
        c = self.cell
        m, k = c.model, self._kin
        assert k is not None
        q, qd = self.sensors.joints()
        k.qpos[c.arm_qpos_adr] = q
        mujoco.mj_kinematics(m, k)
        mujoco.mj_comPos(m, k)
        mujoco.mj_jacSite(m, k, self._jacp, self._jacr, c.tcp_site)
        rt = self.task_rot.T
        r_w = k.site_xmat[c.tcp_site].reshape(3, 3)
        jp = self._jacp[:, c.arm_dof_adr]
        jr = self._jacr[:, c.arm_dof_adr]
        p_w = k.site_xpos[c.tcp_site]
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
        w_s = self.sensors.wrench()
        r_s = k.site_xmat[c.ft_site].reshape(3, 3)
        f_w = r_s @ w_s[:3]
        t_w = r_s @ w_s[3:] + cross(k.site_xpos[c.ft_site] - p_w, f_w)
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
        lead = obs.jac @ (q_ref - obs.q)
        lead_p = max(float(np.linalg.norm(lead[:3])), 1e-12)
        lead_r = max(float(np.linalg.norm(lead[3:])), 1e-12)
        scale = min(1.0, lim.max_pose_lead / lead_p, lim.max_rot_lead / lead_r)
        if scale < 1.0:
            q_ref = obs.q + scale * (q_ref - obs.q)
        self.q_ref = q_ref

    def _step(self) -> None:
        """``ctrl = q_ref``, one physics step and its checks."""
        c = self.cell
        d = c.data
        d.ctrl[:6] = self.q_ref
        if self._compiled:
            self._advance_compiled(self._views(), _f64(self.sensors.last_true))
            return
        mujoco.mj_step(c.model, d)
        self.ticks += 1
        if not (np.isfinite(d.qacc).all() and np.isfinite(d.qpos).all()):
            self._raise_physics(-1)
        for w in _WARNINGS:
            if d.warning[w].number > 0:
                self._raise_physics(int(w))
        f = float(np.linalg.norm(self.sensors.last_true[:3]))
        if f > self.peak_force:
            self.peak_force, self.peak_force_t = f, float(d.time)

    def _raise_physics(self, code: int) -> None:
        """Raises the SimulationError for ``code``: -1 NaN/Inf, else an mjtWarning."""
        t = self.cell.data.time
        if code == -1:
            raise SimulationError(f"physics produced NaN/Inf at t={t:.3f} s")
        raise SimulationError(f"MuJoCo instability warning {mujoco.mjtWarning(code).name} at "
                              f"t={t:.3f} s")

    # -- compiled backend (bt_assembly.control.kernel) -------------------------------------
    def _init_compiled(self) -> None:
        global _kernel
        if _kernel is None:
            from bt_assembly.control import kernel as _k

            _kernel = _k
        kernel = _kernel
        c = self.cell
        m = c.model
        self._chain, links = _arm_chain(c)
        idx = np.zeros(kernel.I_SIZE, dtype=np.int64)
        idx[kernel.I_QPOS:kernel.I_QPOS + 6] = c.arm_qpos_adr
        idx[kernel.I_DOF:kernel.I_DOF + 6] = c.arm_dof_adr
        idx[kernel.I_FORCE:kernel.I_FORCE + 3] = range(c.force_adr.start, c.force_adr.stop)
        idx[kernel.I_TORQUE:kernel.I_TORQUE + 3] = range(c.torque_adr.start,
                                                         c.torque_adr.stop)
        idx[kernel.I_TCP] = c.tcp_site
        idx[kernel.I_FT] = c.ft_site
        idx[kernel.I_TCP_LINK] = links[0]
        idx[kernel.I_FT_LINK] = links[1]
        idx[kernel.I_TCP_SAME] = m.site_sameframe[c.tcp_site]
        idx[kernel.I_FT_SAME] = m.site_sameframe[c.ft_site]
        self._idx = idx
        # live views of the model arrays the kinematics reads
        self._model_views = (m.body_pos, m.body_quat, m.jnt_pos, m.jnt_axis, m.qpos0,
                             m.site_pos, m.site_quat)
        self._warn_idx = np.array([int(w) for w in _WARNINGS], dtype=np.int64)
        self._z = np.zeros(18)
        self._data_key: object = None
        self._data_views: tuple[np.ndarray, ...] = ()
        self._static: tuple[np.ndarray, ...] = ()  # the kernel's first arguments
        self._sensing_key: tuple[object, ...] = ()
        self._sensing_plain = False
        self._gains_key: object = None
        self._lim_key: object = None
        self._params = np.zeros(kernel.P_SIZE)  # limits and gains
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
        self._ok_com: object = None
        self._ok_bias: object = None

    def _checked(self, role: str, a: Any) -> np.ndarray:
        """``a`` as the kernel needs it (C-contiguous float64); remembered as ``_ok_<role>``
        when no conversion was needed, so the next tick skips the check."""
        b = _f64(a)
        if b is a:
            setattr(self, "_ok_" + role, a)
        return b

    def _views(self) -> tuple[np.ndarray, ...]:
        """Live views of the true data: qpos, qvel, sensordata, site_xmat, ctrl, qacc and
        the warning counters (rebuilt if the cell's data object is replaced)."""
        d = self.cell.data
        if d is not self._data_key:
            self._data_key = d
            self._data_views = (d.qpos, d.qvel, d.sensordata, d.site_xmat, d.ctrl, d.qacc,
                                d.warning.number)
            self._static = (*self._data_views[:4], *self._model_views, self._idx, self._chain,
                            self._z)
        return self._data_views

    def _plain_sensing(self) -> bool:
        """Whether the kernel may do the sensing: a plain :class:`Sensors` without active
        faults and with none of its sensing methods replaced (on the instance, as tests do,
        or on the class); otherwise :meth:`_sense_reference` runs the sensors' own code."""
        s = self.sensors
        key = self._sensing_key  # (sensors, faults, size of the instance dict)
        if not key or s is not key[0] or s.faults is not key[1] or len(s.__dict__) != key[2]:
            f = s.faults
            self._sensing_key = (s, f, len(s.__dict__))  # a method set on s adds an entry
            self._sensing_plain = (type(s) is Sensors and not s.__dict__.keys() & _SENSING
                                   and not f.wrench_dropout > 0 and not f.wrench_spike_prob > 0
                                   and f.frozen_joint < 0)
        return (self._sensing_plain and Sensors.joints is _SENSING_FUNCS[0]
                and Sensors.wrench is _SENSING_FUNCS[1] and Sensors.wrench_true is _SENSING_FUNCS[2]
                and Sensors._raw is _SENSING_FUNCS[3] and Sensors._payload is _SENSING_FUNCS[4])

    def _sense_reference(self, buf: np.ndarray) -> None:
        """Sensing by :class:`Sensors` itself (faults, or a subclass) into the buffer."""
        s = self.sensors
        q, qd = s.joints()
        w = s.wrench()
        buf[24:30] = q  # kernel.Q
        buf[30:36] = qd  # kernel.QD
        buf[78:84] = w  # kernel.WMEAS
        buf[72:78] = s.last_true  # kernel.TRUE

    def _set_params(self, gains: HybridGains) -> None:
        """Limits and gains into the kernel's parameter array (when either changed)."""
        kn, lim, p = _kernel, self.limits, self._params
        self._lim_key, self._gains_key = lim, gains
        p[:kn.P_KPX] = (self.dt, lim.int_limit, lim.max_pose_lead, lim.max_rot_lead,
                        self.damping, lim.v_max, lim.w_max)
        for off, g in ((kn.P_KPX, gains.kp_x), (kn.P_KPF, gains.kp_f),
                       (kn.P_SIGMA, gains.sigma), (kn.P_FDES, gains.f_des)):
            p[off:off + 6] = g

    def _args(self, buf: np.ndarray) -> tuple[Any, ...]:
        """The kernel's observation arguments after the static ones; draws the noise (or
        senses through :class:`Sensors` while faults are active or its methods replaced)."""
        s = self.sensors
        if self._plain_sensing():
            s.rng.standard_normal(out=self._z)  # = Sensors.joints() then .wrench(): 6+6+3+3
            sensed = False
            s.last_true = buf[72:78]  # kernel.TRUE, written by the kernel
        else:
            self._sense_reference(buf)
            sensed = True
        mass, com, bias = s.compensation
        tp, tr, to, tor = self.task_pos, self.task_rot, self.tool_offset, self.tool_rot
        return (sensed, s.noise_q, s.noise_qd, s.noise_f, s.noise_t, mass * GRAVITY,
                com if com is self._ok_com else self._checked("com", com),
                bias if bias is self._ok_bias else self._checked("bias", bias),
                tp if tp is self._ok_tp else self._checked("tp", tp),
                tr if tr is self._ok_tr else self._checked("tr", tr),
                to if to is self._ok_to else self._checked("to", to),
                tor if tor is self._ok_tor else self._checked("tor", tor), buf)

    def _observation(self, buf: np.ndarray) -> Observation:
        """The Observation as views of the tick's buffer (fresh arrays every tick)."""
        pos, rot, twist, wrench, q, qd, jac = _OBS_SLICES(buf)
        rot.shape = (3, 3)
        jac.shape = (6, 6)
        obs = Observation(pos, rot, twist, wrench, q, qd, jac)
        self.last_obs = obs
        return obs

    def _observe_compiled(self) -> Observation:
        buf = np.empty(_kernel.SIZE)
        self._views()
        if not _kernel.observe(*self._static, *self._args(buf), np.empty(_kernel.W_SIZE)):
            self._bad_shape()
        return self._observation(buf)

    def _bad_shape(self) -> None:
        raise ValueError("ControlLoop: expected goal_pos (3,), goal_rot (3, 3), residual (6,), "
                         "q_ref (6,), f_int (6,), task_pos (3,), task_rot (3, 3), "
                         f"tool_offset (3,), tool_rot (3, 3); task_pos {np.shape(self.task_pos)}, "
                         f"task_rot {np.shape(self.task_rot)}, tool_offset "
                         f"{np.shape(self.tool_offset)}, tool_rot {np.shape(self.tool_rot)}, "
                         f"q_ref {np.shape(self.q_ref)}, f_int {np.shape(self.f_int)}")

    def _tick_compiled(self, goal_pos: np.ndarray, goal_rot: np.ndarray, gains: HybridGains,
                       residual: np.ndarray | None) -> Observation:
        kn = _kernel
        v = self._data_views if self.cell.data is self._data_key else self._views()
        p = self._params
        if gains is not self._gains_key or self.limits is not self._lim_key \
                or p[0] != self.dt or p[4] != self.damping:  # kernel.L_DT, L_DAMP
            self._set_params(gains)
        res = residual
        if res is not None and res is not self._ok_res:
            res = self._checked("res", res)
            if res.shape != (6,) and res.size == 1:  # numpy broadcasting, as the reference
                res = np.full(6, res.reshape(-1)[0])
        fi, qr = self.f_int, self.q_ref
        buf = np.empty(kn.SIZE)
        code = kn.tick(*self._static, *self._args(buf),
                       goal_pos if goal_pos is self._ok_gp else self._checked("gp", goal_pos),
                       goal_rot if goal_rot is self._ok_gr else self._checked("gr", goal_rot),
                       res, fi if fi is self._ok_fi else self._checked("fi", fi),
                       qr if qr is self._ok_qr else self._checked("qr", qr), p, v[4])
        if code == kn.BAD_SHAPE:
            self._bad_shape()
        obs = self._observation(buf)
        if code == kn.FALLBACK:
            self._command_numpy(obs, goal_pos, goal_rot, gains, residual)
            self._step()
            return obs
        if code == kn.HELD:
            self.bad_commands += 1
        self.f_int = self._ok_fi = buf[84:90]  # kernel.FINT
        self.last_u = buf[90:96]  # kernel.U
        self.q_ref = self._ok_qr = buf[96:102]  # kernel.QREF
        self._advance_compiled(v, buf[72:78])  # ctrl[:6] = q_ref: written by the kernel
        return obs

    def _advance_compiled(self, v: tuple[np.ndarray, ...], last_true: np.ndarray) -> None:
        """``mj_step`` and its checks; ``last_true`` is ``sensors.last_true`` (peak force)."""
        c = self.cell
        mujoco.mj_step(c.model, c.data)
        self.ticks += 1
        f = _kernel.physics_status(v[5], v[0], v[6], self._warn_idx, last_true)
        if f < 0.0:
            self._raise_physics(-1 if f == -1.0 else int(-2.0 - f))
        if f > self.peak_force:
            self.peak_force, self.peak_force_t = f, float(c.data.time)


def _arm_chain(cell: Cell) -> tuple[np.ndarray, tuple[int, int]]:
    """The kinematic chain from the world to the tcp site's body, for the compiled
    kinematics: rows (body, hinge joint or -1, arm joint index or -1), root first, and the
    chain positions of the tcp and ft site bodies. Raises ValueError where the model is not
    one the compiled path covers (the numpy backend covers any)."""
    m = cell.model
    arm_q = [int(a) for a in cell.arm_qpos_adr]
    body = int(m.site_bodyid[cell.tcp_site])
    bodies = []
    while body != 0:
        bodies.append(body)
        body = int(m.body_parentid[body])
    bodies.reverse()
    rows = []
    for b in bodies:
        nj = int(m.body_jntnum[b])
        if nj > 1 or int(m.body_mocapid[b]) >= 0:
            raise ValueError(f"backend='numba': body {m.body(b).name!r} on the tcp chain has "
                             f"{nj} joints or is a mocap body; use backend='numpy'")
        j = int(m.body_jntadr[b]) if nj else -1
        k = -1
        if j >= 0:
            qadr = int(m.jnt_qposadr[j])
            if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE or qadr not in arm_q:
                raise ValueError(f"backend='numba': joint {m.joint(j).name!r} on the tcp chain "
                                 "is not one of the arm's hinges; use backend='numpy'")
            k = arm_q.index(qadr)
        rows.append((b, j, k))
    if sorted(r[2] for r in rows if r[2] >= 0) != list(range(6)):
        raise ValueError("backend='numba': the six arm joints are not all on the tcp chain; "
                         "use backend='numpy'")
    ft_body = int(m.site_bodyid[cell.ft_site])
    if ft_body not in bodies:
        raise ValueError("backend='numba': the ft site is not on the tcp chain; use "
                         "backend='numpy'")
    for site in (cell.tcp_site, cell.ft_site):
        if int(m.site_sameframe[site]) not in (0, 1, 3):  # none, body, body rotation
            raise ValueError("backend='numba': a site framed by the body inertia; use "
                             "backend='numpy'")
    links = (bodies.index(int(m.site_bodyid[cell.tcp_site])), bodies.index(ft_body))
    return np.array(rows, dtype=np.int64).reshape(-1, 3), links
