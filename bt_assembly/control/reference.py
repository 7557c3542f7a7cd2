"""The control loop's numpy reference backend (``backend="numpy"``): one tick's math with numpy.

:func:`observe` makes one plant reading (``plant.joints``, ``plant.wrench``) and evaluates
``plant.tool_kinematics`` of the measured joints: the nominal tip pose (corrected by the
loop's tool offset and rotation), its twist and Jacobian, and the wrench about the tip, all in
the task frame (:class:`Observation`). :func:`command` is the hybrid law of
:mod:`~bt_assembly.control.hybrid` (plus the residual), the damped least-squares step of
:mod:`~bt_assembly.control.ik`, the null-space posture task of a redundant arm and the lead
limit; it updates the loop's ``f_int``, ``last_u`` and ``q_ref``. Both act on the state of a
:class:`~bt_assembly.control.loop.ControlLoop` (its private redundancy state included: the
backends are the loop's parts), whose module docstring gives the tick step by step.

This is the definition the compiled backend (:mod:`bt_assembly.control.compiled`) reproduces
to rounding, and the law it hands a tick to when its orientation error is near pi or its DLS
system is not positive definite.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from bt_assembly.control.hybrid import (
    HybridGains,
    hybrid_command,
    integrate_force_error,
    rotation_error,
    saturate,
)
from bt_assembly.control.ik import dls_matrix

if TYPE_CHECKING:
    from bt_assembly.control.loop import ControlLoop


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


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3-vector cross product (``np.cross`` costs about 30x more for one pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def observe(loop: ControlLoop) -> Observation:
    """One plant reading as the task-frame observation; also ``loop.last_obs``."""
    plant = loop.plant
    q, qd = plant.joints()
    kin = plant.tool_kinematics(q)
    rt = loop.task_rot.T
    r_w = kin.tcp_rot
    jp = kin.jac[:3]
    jr = kin.jac[3:]
    p_w = kin.tcp_pos
    if loop.tool_offset.any():
        o = r_w @ loop.tool_offset
        p_w = p_w + o
        skew = np.array([[0.0, -o[2], o[1]], [o[2], 0.0, -o[0]], [-o[1], o[0], 0.0]])
        jp = jp - skew @ jr
        r_w = r_w @ loop.tool_rot
    jac = np.vstack([rt @ jp, rt @ jr])
    pos = rt @ (p_w - loop.task_pos)
    rot = rt @ r_w
    twist = jac @ qd
    w_s = plant.wrench()
    r_s = kin.ft_rot
    f_w = r_s @ w_s[:3]
    t_w = r_s @ w_s[3:] + _cross(kin.ft_pos - p_w, f_w)
    wrench = np.concatenate([rt @ f_w, rt @ t_w])
    obs = Observation(pos, rot, twist, wrench, q, qd, jac)
    loop.last_obs = obs
    return obs


def command(loop: ControlLoop, obs: Observation, goal_pos: np.ndarray, goal_rot: np.ndarray,
            gains: HybridGains, residual: np.ndarray | None) -> None:
    """Hybrid law, DLS step and lead limit: sets ``loop.f_int``, ``last_u``, ``q_ref``."""
    x_err = np.concatenate([goal_pos - obs.pos, rotation_error(goal_rot, obs.rot)])
    f_err = gains.f_des - obs.wrench
    lim = loop.limits
    loop.f_int = integrate_force_error(loop.f_int, f_err, gains.sigma, loop.dt, lim.int_limit)
    u = hybrid_command(x_err, -obs.twist, f_err, loop.f_int, gains.kp_x, gains.kp_f,
                       gains.sigma)
    if residual is not None:
        u = u + residual
    if not np.isfinite(u).all():
        # A NaN/Inf command (a corrupt residual or observation) must never reach the
        # servos: hold still this tick instead, and count it.
        loop.bad_commands += 1
        u = np.zeros(6)
        loop.f_int[:] = 0.0
    u = saturate(u, lim.v_max, lim.w_max)
    loop.last_u = u
    jinv = dls_matrix(obs.jac, loop.damping)
    q_ref = loop.q_ref + jinv @ (u * loop.dt)
    if loop._redundant:  # posture task in the Jacobian's null space
        null = np.eye(q_ref.size) - jinv @ obs.jac
        pull = loop.redundancy.null_space_gain * (loop._posture - loop.q_ref)
        q_ref = q_ref + null @ (pull * loop.dt)
    lead = obs.jac @ (q_ref - obs.q)
    lead_p = max(float(np.linalg.norm(lead[:3])), 1e-12)
    lead_r = max(float(np.linalg.norm(lead[3:])), 1e-12)
    scale = min(1.0, lim.max_pose_lead / lead_p, lim.max_rot_lead / lead_r)
    if scale < 1.0:
        q_ref = obs.q + scale * (q_ref - obs.q)
    if loop._redundant:
        q_ref = np.clip(q_ref, loop._q_lo, loop._q_hi)
    loop.q_ref = q_ref


__all__ = ["Observation", "command", "observe"]
