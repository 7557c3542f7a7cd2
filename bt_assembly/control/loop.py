"""The 500 Hz control loop: observe, hybrid law (+ residual), differential IK, step physics.

One :meth:`ControlLoop.tick` is one physics step of ``TIMESTEP`` = 2 ms:

1. measure joints (noisy) and the wrench (noisy, tared); forward kinematics of the *measured*
   joints on a private ``MjData`` gives the nominal tip pose, twist and Jacobian;
2. express pose error, twist and wrench in the task frame (detected hole frame, wrench about
   the nominal tip);
3. ``u = u_nom + u_rl`` (twist), clipped by :class:`~bt_assembly.control.hybrid.CommandLimits`;
   a non-finite ``u`` is replaced by zero (hold) and counted in ``bad_commands``;
4. the joint reference advances by ``J^+ u dt`` (damped least squares); the reference may lead
   the measured joints by at most ``max_pose_lead`` / ``max_rot_lead`` at the tip, so a blocked
   motion axis cannot build up unbounded servo force (force-limited motion);
5. ``data.ctrl`` gets the joint reference (the UR5e servos are position actuators) and
   ``mj_step`` advances the physics. NaN/Inf or a MuJoCo warning raises
   :class:`~bt_assembly.errors.SimulationError`.

:meth:`hold` commands the measured joint positions and zero twist: the safe stop.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from bt_assembly.control.hybrid import (
    CommandLimits,
    HybridGains,
    hybrid_command,
    integrate_force_error,
    rotation_error,
)
from bt_assembly.control.ik import dls_matrix
from bt_assembly.errors import SimulationError
from bt_assembly.sim.cell import TIMESTEP, Cell
from bt_assembly.sim.sensors import Sensors, cross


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


class ControlLoop:
    """Runs the hybrid controller on a cell at the physics rate.

    Args:
        cell: the cell to drive.
        sensors: the episode's sensing (noise, faults, tare).
        limits: command and integral limits.
        damping: DLS damping [m].
    """

    def __init__(self, cell: Cell, sensors: Sensors, limits: CommandLimits | None = None,
                 damping: float = 0.01) -> None:
        if abs(cell.model.opt.timestep - TIMESTEP) > 1e-12:
            raise ValueError(f"physics timestep must be {TIMESTEP} s, got "
                             f"{cell.model.opt.timestep}")
        self.cell = cell
        self.sensors = sensors
        self.limits = limits or CommandLimits()
        self.damping = damping
        self.dt = TIMESTEP
        self._kin = mujoco.MjData(cell.model)
        lim = self.limits
        self._u_hi = np.array([lim.v_max] * 3 + [lim.w_max] * 3)
        self._u_lo = -self._u_hi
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
        self.bad_commands = 0
        self.tool_offset = np.zeros(3)  # correction of the nominal tip, tcp frame [m]
        self.tool_rot = np.eye(3)  # correction of the nominal tip orientation (tcp frame)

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
        self.last_obs = None

    def reset_integral(self) -> None:
        self.f_int[:] = 0.0

    # -- sensing ---------------------------------------------------------------------------
    def observe(self) -> Observation:
        c = self.cell
        m, k = c.model, self._kin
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

    # -- acting ----------------------------------------------------------------------------
    def tick(self, goal_pos: np.ndarray, goal_rot: np.ndarray, gains: HybridGains,
             residual: np.ndarray | None = None) -> Observation:
        """One 2 ms control step towards the goal (task frame) with ``gains``.

        ``residual`` is an extra twist ``u_rl`` (6,) added to ``u_nom``.
        """
        obs = self.observe()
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
        u = np.minimum(np.maximum(u, self._u_lo), self._u_hi)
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
        self._step()
        return obs

    def hold(self) -> None:
        """Safe stop for one step: servo to the measured joints, clear the integral."""
        obs = self.observe()
        self.q_ref = obs.q.copy()
        self.f_int[:] = 0.0
        self.last_u = np.zeros(6)
        self._step()

    def _step(self) -> None:
        c = self.cell
        d = c.data
        d.ctrl[:6] = self.q_ref
        mujoco.mj_step(c.model, d)
        self.ticks += 1
        if not (np.isfinite(d.qacc).all() and np.isfinite(d.qpos).all()):
            raise SimulationError(f"physics produced NaN/Inf at t={d.time:.3f} s")
        for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
                  mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADCTRL):
            if d.warning[w].number > 0:
                raise SimulationError(f"MuJoCo instability warning {w.name} at "
                                      f"t={d.time:.3f} s")
        f = float(np.linalg.norm(self.sensors.last_true[:3]))
        if f > self.peak_force:
            self.peak_force = f
