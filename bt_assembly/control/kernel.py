"""The compiled per-tick math of :class:`~bt_assembly.control.loop.ControlLoop` (numba).

The loop's default backend (``backend="numba"``) runs the arithmetic of one 2 ms tick in one
call of :func:`tick` (:func:`observe` for an observation alone); the measurement and the step
are the plant's (:mod:`bt_assembly.control.plant`: ``Plant.measure`` fills the buffer's
measurement block, ``Plant.step`` advances it). The functions mirror the numpy reference path
(``backend="numpy"``: :mod:`bt_assembly.control.loop`, :mod:`bt_assembly.control.hybrid`,
:mod:`bt_assembly.control.ik`, the plant's ``tool_kinematics``) operation by operation in IEEE
double precision, without ``fastmath``, so the two backends agree to rounding:

* :func:`~bt_assembly.control.kernel_chain.chain_kinematics`: forward kinematics and tcp site
  Jacobian of the *measured* joints, from the plant's
  :class:`~bt_assembly.control.plant.KinematicModel` (a hinge chain in MuJoCo's model format,
  with MuJoCo's own formulas: :mod:`bt_assembly.control.kernel_chain`);
* :func:`_frames`: the observation in the task frame (tip pose with the tool correction,
  Jacobian, twist, wrench about the tip);
* :func:`_command`: hybrid law, anti-windup integral, residual, non-finite hold, clipping,
  damped least-squares step (Cholesky here, LU there) and the pose-lead limit; writes the
  plant's joint targets.

What a tick produces lives in one flat float64 buffer (offsets ``Q`` ... ``QREF``), so the
loop hands out fresh arrays every tick, as the numpy path does; scratch lives in one work
array (``W_*``), so a call allocates twice. Small vectors are passed around as scalars,
not array views (every view costs reference counting).

Compilation: ``cache=True`` stores the machine code beside this module (``__pycache__``;
numba falls back to a per-user cache folder where that is not writable). The first tick in
a fresh environment compiles for several seconds; a later process loads the cached code in
about 0.5 s (numba's import included). Editing this file invalidates the cache; editing
:mod:`~bt_assembly.control.kernel_chain` does not invalidate this module's (numba checks only
the file of the cached function, and takes the imported ``W_*`` as constants): delete the
cached ``kernel.*.nbi``/``.nbc`` files of ``__pycache__`` after such an edit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from bt_assembly.control.kernel_chain import (
    W_FT_MAT,
    W_FT_POS,
    W_JP,
    W_JR,
    W_RW,
    W_TCP_MAT,
    W_TCP_POS,
    chain_kinematics,
)

NMAX = 7  # most arm joints n the kernel covers

# -- layout of the per-tick buffer (n arm joints) ---------------------------------------------
# The plant's measurement (Plant.measure writes buf[:2n + 6]): joint positions at Q = 0, joint
# velocities at n, the wrench at 2n.
Q = 0
POS, ROT, TWIST, WRENCH = 20, 23, 32, 38  # the Observation's pose, twist, wrench
JAC = 44  # its Jacobian, (6, n) row-major (room for NMAX columns)
FINT = 86  # force-error integral after this tick
U = 92  # clipped twist command
QREF = 98  # joint reference after this tick (n)
SIZE = 105

# -- layout of the parameter array: dt, int_limit, max_pose_lead, max_rot_lead, damping,
# v_max, w_max (the twist's norm limits), then the gains kp_x, kp_f, sigma, f_des (6 each),
# then the redundancy: 1 when the null-space posture task and the joint limits apply, and
# the null-space gain [1/s]
L_DT, L_INT, L_POSE, L_ROT, L_DAMP, L_VMAX, L_WMAX = 0, 1, 2, 3, 4, 5, 6
P_KPX, P_KPF, P_SIGMA, P_FDES, P_RED, P_NULL, P_SIZE = 7, 13, 19, 25, 31, 32, 33

# -- return codes of tick() -------------------------------------------------------------------
OK, HELD, FALLBACK, BAD_SHAPE = 0, 1, 2, 3

# -- layout of the work array (scratch of one call): the chain's slots (W_TCP_POS ...
# W_RW, up to kernel_chain.W_CHAIN_END), then the law's
W_XERR, W_U, W_FI, W_A, W_Y = 156, 162, 168, 174, 210  # the law (6, 6, 6, 36, 6)
W_QN, W_DQ, W_Y2, W_NZ = 216, 223, 230, 236  # (n, n, 6, n)
W_SIZE = 243


# -- observation ------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _frames(w: np.ndarray, task_pos: np.ndarray, task_rot: np.ndarray, tool_offset: np.ndarray,
            tool_rot: np.ndarray, buf: np.ndarray, n: int) -> None:
    """The task-frame observation (``bt_assembly.control.reference.observe`` from ``site_xpos``,
    ``site_xmat`` and the Jacobian on) from the kinematics in ``w`` (modified). The tool
    correction applies when ``tool_offset`` is not zero (``tool_offset.any()``)."""
    px, py, pz = w[W_TCP_POS], w[W_TCP_POS + 1], w[W_TCP_POS + 2]
    rw = W_TCP_MAT
    if tool_offset[0] != 0.0 or tool_offset[1] != 0.0 or tool_offset[2] != 0.0:
        r = W_TCP_MAT
        o0 = w[r] * tool_offset[0] + w[r + 1] * tool_offset[1] + w[r + 2] * tool_offset[2]
        o1 = w[r + 3] * tool_offset[0] + w[r + 4] * tool_offset[1] + w[r + 5] * tool_offset[2]
        o2 = w[r + 6] * tool_offset[0] + w[r + 7] * tool_offset[1] + w[r + 8] * tool_offset[2]
        px, py, pz = px + o0, py + o1, pz + o2
        for j in range(n):  # jp - skew(o) @ jr
            r0, r1, r2 = w[W_JR + j], w[W_JR + n + j], w[W_JR + 2 * n + j]
            s0 = -o2 * r1 + o1 * r2
            s1 = o2 * r0 - o0 * r2
            s2 = -o1 * r0 + o0 * r1
            w[W_JP + j] = w[W_JP + j] - s0
            w[W_JP + n + j] = w[W_JP + n + j] - s1
            w[W_JP + 2 * n + j] = w[W_JP + 2 * n + j] - s2
        for b in range(3):  # r_w @ tool_rot
            for c in range(3):
                w[W_RW + 3 * b + c] = w[r + 3 * b] * tool_rot[0, c] \
                    + w[r + 3 * b + 1] * tool_rot[1, c] + w[r + 3 * b + 2] * tool_rot[2, c]
        rw = W_RW
    # rt = task_rot^T: rt[a, b] = task_rot[b, a]
    for a in range(3):
        t0, t1, t2 = task_rot[0, a], task_rot[1, a], task_rot[2, a]
        for j in range(n):
            buf[JAC + n * a + j] = t0 * w[W_JP + j] + t1 * w[W_JP + n + j] \
                + t2 * w[W_JP + 2 * n + j]
            buf[JAC + n * (a + 3) + j] = t0 * w[W_JR + j] + t1 * w[W_JR + n + j] \
                + t2 * w[W_JR + 2 * n + j]
        buf[POS + a] = t0 * (px - task_pos[0]) + t1 * (py - task_pos[1]) \
            + t2 * (pz - task_pos[2])
        for c in range(3):
            buf[ROT + 3 * a + c] = t0 * w[rw + c] + t1 * w[rw + 3 + c] + t2 * w[rw + 6 + c]
    for i in range(6):
        s = 0.0
        for j in range(n):
            s += buf[JAC + n * i + j] * buf[n + j]  # velocities at n
        buf[TWIST + i] = s
    # wrench (at 2n): sensor -> world, torque about the (corrected) tip, world -> task
    r, m = W_FT_MAT, 2 * n
    fx = w[r] * buf[m] + w[r + 1] * buf[m + 1] + w[r + 2] * buf[m + 2]
    fy = w[r + 3] * buf[m] + w[r + 4] * buf[m + 1] + w[r + 5] * buf[m + 2]
    fz = w[r + 6] * buf[m] + w[r + 7] * buf[m + 1] + w[r + 8] * buf[m + 2]
    tx = w[r] * buf[m + 3] + w[r + 1] * buf[m + 4] + w[r + 2] * buf[m + 5]
    ty = w[r + 3] * buf[m + 3] + w[r + 4] * buf[m + 4] + w[r + 5] * buf[m + 5]
    tz = w[r + 6] * buf[m + 3] + w[r + 7] * buf[m + 4] + w[r + 8] * buf[m + 5]
    ax, ay, az = w[W_FT_POS] - px, w[W_FT_POS + 1] - py, w[W_FT_POS + 2] - pz
    tx = tx + (ay * fz - az * fy)
    ty = ty + (az * fx - ax * fz)
    tz = tz + (ax * fy - ay * fx)
    for a in range(3):
        t0, t1, t2 = task_rot[0, a], task_rot[1, a], task_rot[2, a]
        buf[WRENCH + a] = t0 * fx + t1 * fy + t2 * fz
        buf[WRENCH + 3 + a] = t0 * tx + t1 * ty + t2 * tz


# -- hybrid law, DLS step, lead limit ---------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _rotation_error(r_goal: np.ndarray, buf: np.ndarray,
                    w: np.ndarray) -> bool:
    """``hybrid.rotation_error(r_goal, rot)`` with ``rot`` in ``buf[ROT]``, into
    ``w[W_XERR + 3:W_XERR + 6]``. False near an angle of pi, where the reference takes an
    eigenvector: the caller then falls back to it."""
    r = W_A  # (3, 3) scratch: r_goal @ rot^T
    for a in range(3):
        for c in range(3):
            w[r + 3 * a + c] = r_goal[a, 0] * buf[ROT + 3 * c] \
                + r_goal[a, 1] * buf[ROT + 3 * c + 1] + r_goal[a, 2] * buf[ROT + 3 * c + 2]
    e = W_XERR + 3
    cos = (w[r] + w[r + 4] + w[r + 8] - 1.0) / 2.0
    if cos != cos:  # NaN: np.clip and arccos keep it, and so does the result
        w[e] = w[e + 1] = w[e + 2] = cos
        return True
    angle = math.acos(min(max(cos, -1.0), 1.0))
    a0, a1, a2 = w[r + 7] - w[r + 5], w[r + 2] - w[r + 6], w[r + 3] - w[r + 1]
    if angle < 1e-7:
        w[e], w[e + 1], w[e + 2] = 0.5 * a0, 0.5 * a1, 0.5 * a2
        return True
    s = math.sin(angle)
    if s < 1e-6:
        return False
    k = angle / (2.0 * s)
    w[e], w[e + 1], w[e + 2] = a0 * k, a1 * k, a2 * k
    return True


@njit(cache=True, error_model="numpy")
def _command(buf: np.ndarray, goal_pos: np.ndarray, goal_rot: np.ndarray,
             residual: np.ndarray | None, f_int: np.ndarray, q_ref: np.ndarray,
             p: np.ndarray, red: np.ndarray, ctrl: np.ndarray, w: np.ndarray) -> int:
    """``bt_assembly.control.reference.command`` for the observation in ``buf``; ``f_int``,
    ``q_ref`` (n,) are the state before the tick (read only); ``red`` (3, n): the posture and
    the lower and upper joint-reference bounds, used when ``p[P_RED]`` is 1. Writes ``buf[FINT]``,
    ``buf[U]``, ``buf[QREF]`` and ``ctrl[:n]``; returns :data:`OK`, :data:`HELD` (non-finite command
    replaced by a hold) or :data:`FALLBACK` (nothing written: an orientation error near pi or
    a DLS system that is not positive definite; the caller runs the reference instead)."""
    for i in range(3):
        w[W_XERR + i] = goal_pos[i] - buf[POS + i]
    if not _rotation_error(goal_rot, buf, w):
        return FALLBACK
    dt, int_lim = p[L_DT], p[L_INT]
    finite = True
    for i in range(6):
        kp_x, kp_f, sigma, f_des = p[P_KPX + i], p[P_KPF + i], p[P_SIGMA + i], p[P_FDES + i]
        f_err = f_des - buf[WRENCH + i]
        v = f_int[i] + sigma * f_err * dt
        fi = min(max(v, -int_lim), int_lim) if v == v else v
        motion = kp_x * w[W_XERR + i] + 2.0 * math.sqrt(kp_x) * (-buf[TWIST + i])
        force = kp_f * f_err + 0.01 * kp_f * fi
        ui = (1.0 - sigma) * motion + sigma * force
        if residual is not None:
            ui = ui + residual[i]
        w[W_U + i] = ui
        w[W_FI + i] = fi
        if not math.isfinite(ui):
            finite = False
    for i in range(6):
        if not finite:  # a NaN/Inf command never reaches the servos: hold this tick
            w[W_U + i] = 0.0
            w[W_FI + i] = 0.0
    # saturation by magnitude, directions kept (hybrid.saturate, the same operations)
    for k, li in ((0, L_VMAX), (3, L_WMAX)):
        lim = p[li]
        nrm = math.sqrt(w[W_U + k] * w[W_U + k] + w[W_U + k + 1] * w[W_U + k + 1]
                        + w[W_U + k + 2] * w[W_U + k + 2])
        if nrm > lim:
            scale = lim / nrm
            w[W_U + k] *= scale
            w[W_U + k + 1] *= scale
            w[W_U + k + 2] *= scale
    # (J J^T + damping^2 I) y = u dt by Cholesky; dq = J^T y
    n = q_ref.shape[0]
    lam2 = p[L_DAMP] * p[L_DAMP]
    for i in range(6):
        for j in range(i + 1):
            s = 0.0
            for k in range(n):
                s += buf[JAC + n * i + k] * buf[JAC + n * j + k]
            w[W_A + 6 * i + j] = s + lam2 if i == j else s
    for j in range(6):
        s = w[W_A + 7 * j]
        for k in range(j):
            s -= w[W_A + 6 * j + k] * w[W_A + 6 * j + k]
        if not s > 0.0:
            return FALLBACK
        d = math.sqrt(s)
        w[W_A + 7 * j] = d
        for i in range(j + 1, 6):
            t = w[W_A + 6 * i + j]
            for k in range(j):
                t -= w[W_A + 6 * i + k] * w[W_A + 6 * j + k]
            w[W_A + 6 * i + j] = t / d
    for i in range(6):
        w[W_Y + i] = w[W_U + i] * dt
    _cholesky_solve(w, W_Y)
    for j in range(n):
        s = 0.0
        for i in range(6):
            s += buf[JAC + n * i + j] * w[W_Y + i]
        w[W_QN + j] = q_ref[j] + s
    redundant = p[P_RED] == 1.0
    if redundant:  # posture task in the null space: z - J^T (J J^T + damping^2 I)^-1 J z
        gain = p[P_NULL]
        for j in range(n):
            w[W_NZ + j] = gain * (red[0, j] - q_ref[j]) * dt
        for i in range(6):
            s = 0.0
            for k in range(n):
                s += buf[JAC + n * i + k] * w[W_NZ + k]
            w[W_Y2 + i] = s
        _cholesky_solve(w, W_Y2)
        for j in range(n):
            s = 0.0
            for i in range(6):
                s += buf[JAC + n * i + j] * w[W_Y2 + i]
            w[W_QN + j] = w[W_QN + j] + (w[W_NZ + j] - s)
    for j in range(n):
        w[W_DQ + j] = w[W_QN + j] - buf[Q + j]
    lp = 0.0
    lr = 0.0
    for i in range(6):
        s = 0.0
        for j in range(n):
            s += buf[JAC + n * i + j] * w[W_DQ + j]
        if i < 3:
            lp += s * s
        else:
            lr += s * s
    lead_p = max(math.sqrt(lp), 1e-12)
    lead_r = max(math.sqrt(lr), 1e-12)
    scale = min(1.0, p[L_POSE] / lead_p, p[L_ROT] / lead_r)
    for j in range(n):
        v = buf[Q + j] + scale * w[W_DQ + j] if scale < 1.0 else w[W_QN + j]
        if redundant:
            v = min(max(v, red[1, j]), red[2, j])
        buf[QREF + j] = v
        ctrl[j] = v
    for j in range(6):
        buf[FINT + j] = w[W_FI + j]
        buf[U + j] = w[W_U + j]
    return OK if finite else HELD


@njit(cache=True, error_model="numpy")
def _cholesky_solve(w: np.ndarray, y: int) -> None:
    """Solves ``L L^T x = w[y:y + 6]`` in place with the Cholesky factor ``L`` at ``W_A``
    (lower triangle, row-major 6 x 6)."""
    for i in range(6):
        s = w[y + i]
        for k in range(i):
            s -= w[W_A + 6 * i + k] * w[y + k]
        w[y + i] = s / w[W_A + 7 * i]
    for i in range(5, -1, -1):
        s = w[y + i]
        for k in range(i + 1, 6):
            s -= w[W_A + 6 * k + i] * w[y + k]
        w[y + i] = s / w[W_A + 7 * i]


# -- entry points -----------------------------------------------------------------------------
# Arguments: first what stays the same for a loop (the kinematic model's arrays), then the
# loop's values of this tick, then the buffer (its measurement block filled by the plant).
@njit(cache=True, error_model="numpy")
def observe(body_pos: np.ndarray, body_quat: np.ndarray, jnt_pos: np.ndarray,
            jnt_axis: np.ndarray, qpos0: np.ndarray, site_pos: np.ndarray,
            site_quat: np.ndarray, idx: np.ndarray, chain: np.ndarray,
            task_pos: np.ndarray, task_rot: np.ndarray, tool_offset: np.ndarray,
            tool_rot: np.ndarray, buf: np.ndarray, w: np.ndarray, n: int) -> bool:
    """The observation into ``buf`` (``ControlLoop.observe``) from the plant's measurement
    of ``n`` joints in ``buf[:2n + 6]``: kinematics of the measured joints from the model
    arrays (``body_pos`` ... ``site_quat``, along ``chain``), then the task-frame observation;
    ``w`` is scratch of :data:`W_SIZE`. False (nothing written) when the task frame or the
    tool correction has the wrong shape or ``n`` is not in 1 .. :data:`NMAX`."""
    if not (task_pos.shape == (3,) and task_rot.shape == (3, 3)
            and tool_offset.shape == (3,) and tool_rot.shape == (3, 3) and 0 < n <= NMAX):
        return False
    # the chain reads the joints at buf[:n], which is where Q = 0 puts them
    chain_kinematics(buf, idx, chain, body_pos, body_quat, jnt_pos, jnt_axis, qpos0, site_pos,
                     site_quat, w, n)
    _frames(w, task_pos, task_rot, tool_offset, tool_rot, buf, n)
    return True


@njit(cache=True, error_model="numpy")
def tick(body_pos: np.ndarray, body_quat: np.ndarray, jnt_pos: np.ndarray,
         jnt_axis: np.ndarray, qpos0: np.ndarray, site_pos: np.ndarray,
         site_quat: np.ndarray, idx: np.ndarray, chain: np.ndarray,
         task_pos: np.ndarray, task_rot: np.ndarray, tool_offset: np.ndarray,
         tool_rot: np.ndarray, buf: np.ndarray, goal_pos: np.ndarray, goal_rot: np.ndarray,
         residual: np.ndarray | None, f_int: np.ndarray, q_ref: np.ndarray,
         params: np.ndarray, red: np.ndarray, ctrl: np.ndarray) -> int:
    """:func:`observe`, then the hybrid law, DLS step, null-space posture task (when
    ``params[P_RED]`` is 1), lead limit and joint-reference bounds (``params``: limits and
    gains, see ``L_*``, ``P_*``; ``residual``: None or (6,); ``f_int`` (6,), ``q_ref`` (n,):
    the state before the tick, read only; ``red`` (3, n): posture, lower and upper bounds).
    Writes ``buf`` and ``ctrl[:n]`` (the plant's
    :meth:`~bt_assembly.control.plant.Plant.target_buffer`). Returns :data:`OK`,
    :data:`HELD` (a non-finite command replaced by a hold, the integral cleared),
    :data:`FALLBACK` (observation done, nothing else written: an orientation error near pi or
    a DLS system that is not positive definite, for the reference to handle) or
    :data:`BAD_SHAPE` (nothing computed: an argument from outside has the wrong shape)."""
    n = q_ref.shape[0]
    w = np.empty(W_SIZE)
    if not observe(body_pos, body_quat, jnt_pos, jnt_axis, qpos0, site_pos, site_quat, idx,
                   chain, task_pos, task_rot, tool_offset, tool_rot, buf, w, n):
        return BAD_SHAPE
    if not (goal_pos.shape == (3,) and goal_rot.shape == (3, 3) and f_int.shape == (6,)
            and red.shape == (3, n)):
        return BAD_SHAPE
    if residual is not None and residual.shape != (6,):
        return BAD_SHAPE
    return _command(buf, goal_pos, goal_rot, residual, f_int, q_ref, params, red, ctrl, w)
