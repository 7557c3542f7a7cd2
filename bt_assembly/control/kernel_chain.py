"""Forward kinematics and the tcp site Jacobian of a hinge chain, compiled (numba), with
MuJoCo's own formulas: the kinematics part of the compiled tick
(:mod:`bt_assembly.control.kernel`).

The chain comes from the plant's :class:`~bt_assembly.control.plant.KinematicModel` (MuJoCo's
model arrays and the indices of the chain, the arm joints and the tcp and ft sites). The
simulated plant's ``tool_kinematics`` runs ``mj_kinematics``, ``mj_comPos`` and ``mj_jacSite``
on a private ``MjData`` (every geom and dof of the cell); here only the hinge chain from the
world to the tcp site is computed, with the formulas of ``mj_kinematics``, ``mj_local2Global``
and the quaternion utilities of ``engine_util_spatial.c``, operation by operation in IEEE
double precision, without ``fastmath``. The Jacobian column of hinge ``j`` is ``[axis_j x (p -
anchor_j); axis_j]`` (``mj_jac`` gets the same through the subtree centre of mass, so the two
differ by rounding; ``tests/test_loop_backends.py`` checks both against MuJoCo).

:func:`chain_kinematics` writes the first :data:`W_CHAIN_END` slots of the tick's work array
(``W_*`` below; rotations row-major); the tick's own scratch follows them. Compilation and its
cache: as :mod:`bt_assembly.control.kernel` says (an edit here needs that module's cached code
deleted).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from bt_assembly.control.plant import (
    C_ARM,
    C_BODY,
    C_JNT,
    I_FT,
    I_FT_LINK,
    I_FT_SAME,
    I_QPOS,
    I_TCP,
    I_TCP_LINK,
    I_TCP_SAME,
)

# -- the chain's slots of the work array (room for NMAX = 7 joints) ---------------------------
W_TCP_POS, W_TCP_MAT, W_FT_POS, W_FT_MAT = 0, 3, 12, 15  # site poses (rotations row-major)
W_JP, W_JR = 24, 45  # tcp site Jacobian, translation and rotation rows, (3, n) row-major
W_ANCHOR, W_AXIS, W_HAS = 66, 87, 108  # per arm joint: anchor, axis (world), on the chain
W_LINK_TCP, W_LINK_FT = 115, 131  # pose of each site's body: pos (3), quat (4), mat (9)
W_RW = 147  # a body's rotation while the chain is walked; the corrected tip rotation after
W_CHAIN_END = 156

_MINVAL = 1e-15  # mjMINVAL
_SAMEFRAME_NONE, _SAMEFRAME_BODY = 0, 1  # mjtSameFrame (BODYROT: position as NONE)


# -- kinematics (MuJoCo's formulas: engine_util_spatial.c, engine_core_smooth.c) --------------
# Quaternions and vectors as tuples of scalars: no arrays, no reference counting.
@njit(cache=True, error_model="numpy")
def _mul_quat(a0: float, a1: float, a2: float, a3: float, b0: float, b1: float, b2: float,
              b3: float) -> tuple[float, float, float, float]:
    """``mju_mulQuat``."""
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


@njit(cache=True, error_model="numpy")
def _rot_vec_quat(v0: float, v1: float, v2: float, q0: float, q1: float, q2: float,
                  q3: float) -> tuple[float, float, float]:
    """``mju_rotVecQuat``."""
    if v0 == 0 and v1 == 0 and v2 == 0:
        return 0.0, 0.0, 0.0
    if q0 == 1 and q1 == 0 and q2 == 0 and q3 == 0:
        return v0, v1, v2
    t0 = q0 * v0 + q2 * v2 - q3 * v1
    t1 = q0 * v1 + q3 * v0 - q1 * v2
    t2 = q0 * v2 + q1 * v1 - q2 * v0
    return (v0 + 2 * (q2 * t2 - q3 * t1), v1 + 2 * (q3 * t0 - q1 * t2),
            v2 + 2 * (q1 * t1 - q2 * t0))


@njit(cache=True, error_model="numpy")
def _normalize4(q0: float, q1: float, q2: float,
                q3: float) -> tuple[float, float, float, float]:
    """``mju_normalize4``."""
    n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    if n < _MINVAL:
        return 1.0, 0.0, 0.0, 0.0
    if abs(n - 1) > _MINVAL:
        inv = 1 / n
        return q0 * inv, q1 * inv, q2 * inv, q3 * inv
    return q0, q1, q2, q3


@njit(cache=True, error_model="numpy")
def _quat2mat(w: np.ndarray, o: int, q0: float, q1: float, q2: float,
              q3: float) -> None:
    """``mju_quat2Mat`` into ``w[o:o + 9]`` (row-major)."""
    if q0 == 1 and q1 == 0 and q2 == 0 and q3 == 0:
        for i in range(9):
            w[o + i] = 1.0 if i % 4 == 0 else 0.0
        return
    q00, q01, q02, q03 = q0 * q0, q0 * q1, q0 * q2, q0 * q3
    q11, q12, q13 = q1 * q1, q1 * q2, q1 * q3
    q22, q23, q33 = q2 * q2, q2 * q3, q3 * q3
    w[o + 0] = q00 + q11 - q22 - q33
    w[o + 4] = q00 - q11 + q22 - q33
    w[o + 8] = q00 - q11 - q22 + q33
    w[o + 1] = 2 * (q12 - q03)
    w[o + 2] = 2 * (q13 + q02)
    w[o + 3] = 2 * (q12 + q03)
    w[o + 5] = 2 * (q23 - q01)
    w[o + 6] = 2 * (q13 - q02)
    w[o + 7] = 2 * (q23 + q01)


@njit(cache=True, error_model="numpy")
def _site(w: np.ndarray, link: int, same: int, site: int, site_pos: np.ndarray,
          site_quat: np.ndarray, pos: int, mat: int) -> None:
    """``mj_local2Global`` of a site on the body whose pose is at ``w[link:link + 16]``,
    into ``w[pos:pos + 3]`` and ``w[mat:mat + 9]``."""
    m = link + 7
    for a in range(3):
        if same == _SAMEFRAME_BODY:
            w[pos + a] = w[link + a]
        else:
            w[pos + a] = w[m + 3 * a] * site_pos[site, 0] + w[m + 3 * a + 1] * site_pos[site, 1] \
                + w[m + 3 * a + 2] * site_pos[site, 2]
            w[pos + a] += w[link + a]
    if same == _SAMEFRAME_NONE:
        t = _mul_quat(w[link + 3], w[link + 4], w[link + 5], w[link + 6], site_quat[site, 0],
                      site_quat[site, 1], site_quat[site, 2], site_quat[site, 3])
        _quat2mat(w, mat, t[0], t[1], t[2], t[3])
    else:
        for i in range(9):
            w[mat + i] = w[m + i]


@njit(cache=True, error_model="numpy")
def _store_link(w: np.ndarray, o: int, px: float, py: float, pz: float, q0: float, q1: float,
                q2: float, q3: float) -> None:
    """A body pose into ``w[o:o + 16]``: pos, quat and the rotation at ``w[W_RW]``."""
    w[o], w[o + 1], w[o + 2] = px, py, pz
    w[o + 3], w[o + 4], w[o + 5], w[o + 6] = q0, q1, q2, q3
    for i in range(9):
        w[o + 7 + i] = w[W_RW + i]


@njit(cache=True, error_model="numpy")
def chain_kinematics(q: np.ndarray, idx: np.ndarray, chain: np.ndarray,
                     body_pos: np.ndarray, body_quat: np.ndarray, jnt_pos: np.ndarray,
                     jnt_axis: np.ndarray, qpos0: np.ndarray, site_pos: np.ndarray,
                     site_quat: np.ndarray, w: np.ndarray, n: int) -> None:
    """Forward kinematics (``mj_kinematics``) of the n joints in ``q[:n]`` (the tick buffer's
    measurement block starts with them) along ``chain`` into ``w``: the tcp and ft site poses
    and the tcp site Jacobian of the arm joints."""
    for k in range(n):
        w[W_HAS + k] = 0.0
    px, py, pz = 0.0, 0.0, 0.0  # the world frame
    q0, q1, q2, q3 = 1.0, 0.0, 0.0, 0.0
    m0, m1, m2, m3, m4, m5, m6, m7, m8 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    tcp_link, ft_link = idx[I_TCP_LINK], idx[I_FT_LINK]
    for c in range(chain.shape[0]):
        b = chain[c, C_BODY]
        bx, by, bz = body_pos[b, 0], body_pos[b, 1], body_pos[b, 2]
        vx = m0 * bx + m1 * by + m2 * bz  # mju_rotVecMat + mju_add3
        vy = m3 * bx + m4 * by + m5 * bz
        vz = m6 * bx + m7 * by + m8 * bz
        px, py, pz = px + vx, py + vy, pz + vz
        q0, q1, q2, q3 = _mul_quat(q0, q1, q2, q3, body_quat[b, 0], body_quat[b, 1],
                                   body_quat[b, 2], body_quat[b, 3])
        j = chain[c, C_JNT]
        if j >= 0:  # one hinge
            k = chain[c, C_ARM]
            ja0, ja1, ja2 = jnt_axis[j, 0], jnt_axis[j, 1], jnt_axis[j, 2]
            jo0, jo1, jo2 = jnt_pos[j, 0], jnt_pos[j, 1], jnt_pos[j, 2]
            x0, x1, x2 = _rot_vec_quat(ja0, ja1, ja2, q0, q1, q2, q3)
            a0, a1, a2 = _rot_vec_quat(jo0, jo1, jo2, q0, q1, q2, q3)
            a0, a1, a2 = a0 + px, a1 + py, a2 + pz
            angle = q[k] - qpos0[idx[I_QPOS + k]]
            if angle == 0:
                l0, l1, l2, l3 = 1.0, 0.0, 0.0, 0.0
            else:
                s = math.sin(angle * 0.5)
                l0, l1, l2, l3 = math.cos(angle * 0.5), ja0 * s, ja1 * s, ja2 * s
            q0, q1, q2, q3 = _mul_quat(q0, q1, q2, q3, l0, l1, l2, l3)
            e0, e1, e2 = a0 - px, a1 - py, a2 - pz
            f0, f1, f2 = _rot_vec_quat(jo0, jo1, jo2, q0, q1, q2, q3)
            px += e0 - f0
            py += e1 - f1
            pz += e2 - f2
            w[W_AXIS + 3 * k], w[W_AXIS + 3 * k + 1], w[W_AXIS + 3 * k + 2] = x0, x1, x2
            w[W_ANCHOR + 3 * k], w[W_ANCHOR + 3 * k + 1], w[W_ANCHOR + 3 * k + 2] = a0, a1, a2
            w[W_HAS + k] = 1.0
        q0, q1, q2, q3 = _normalize4(q0, q1, q2, q3)
        _quat2mat(w, W_RW, q0, q1, q2, q3)  # W_RW as scratch here
        m0, m1, m2, m3, m4 = w[W_RW], w[W_RW + 1], w[W_RW + 2], w[W_RW + 3], w[W_RW + 4]
        m5, m6, m7, m8 = w[W_RW + 5], w[W_RW + 6], w[W_RW + 7], w[W_RW + 8]
        if c == tcp_link:
            _store_link(w, W_LINK_TCP, px, py, pz, q0, q1, q2, q3)
        if c == ft_link:
            _store_link(w, W_LINK_FT, px, py, pz, q0, q1, q2, q3)
    _site(w, W_LINK_TCP, idx[I_TCP_SAME], idx[I_TCP], site_pos, site_quat, W_TCP_POS,
          W_TCP_MAT)
    _site(w, W_LINK_FT, idx[I_FT_SAME], idx[I_FT], site_pos, site_quat, W_FT_POS, W_FT_MAT)
    for k in range(n):  # jacp = axis x (p - anchor), jacr = axis
        if w[W_HAS + k] == 0.0:
            for a in range(3):
                w[W_JP + n * a + k] = 0.0
                w[W_JR + n * a + k] = 0.0
            continue
        x0, x1, x2 = w[W_AXIS + 3 * k], w[W_AXIS + 3 * k + 1], w[W_AXIS + 3 * k + 2]
        d0 = w[W_TCP_POS] - w[W_ANCHOR + 3 * k]
        d1 = w[W_TCP_POS + 1] - w[W_ANCHOR + 3 * k + 1]
        d2 = w[W_TCP_POS + 2] - w[W_ANCHOR + 3 * k + 2]
        w[W_JP + k] = x1 * d2 - x2 * d1
        w[W_JP + n + k] = x2 * d0 - x0 * d2
        w[W_JP + 2 * n + k] = x0 * d1 - x1 * d0
        w[W_JR + k], w[W_JR + n + k], w[W_JR + 2 * n + k] = x0, x1, x2


@njit(cache=True, error_model="numpy")
def kinematics(q: np.ndarray, idx: np.ndarray, chain: np.ndarray, body_pos: np.ndarray,
               body_quat: np.ndarray, jnt_pos: np.ndarray, jnt_axis: np.ndarray,
               qpos0: np.ndarray, site_pos: np.ndarray,
               site_quat: np.ndarray) -> tuple[np.ndarray, ...]:
    """Tcp site position (3,), rotation (3, 3), ft site position and rotation, and the tcp
    site Jacobian (6, n: translation rows first) of the arm joints ``q`` (n,), world frame:
    what the tick computes, for the tests against ``mj_kinematics`` / ``mj_jacSite``."""
    n = q.shape[0]
    joints = np.zeros(n)
    joints[:] = q
    w = np.empty(W_CHAIN_END)
    chain_kinematics(joints, idx, chain, body_pos, body_quat, jnt_pos, jnt_axis, qpos0,
                     site_pos, site_quat, w, n)
    jac = np.empty((6, n))
    for a in range(3):
        for j in range(n):
            jac[a, j] = w[W_JP + n * a + j]
            jac[a + 3, j] = w[W_JR + n * a + j]
    return (w[W_TCP_POS:W_TCP_POS + 3].copy(), w[W_TCP_MAT:W_TCP_MAT + 9].reshape(3, 3).copy(),
            w[W_FT_POS:W_FT_POS + 3].copy(), w[W_FT_MAT:W_FT_MAT + 9].reshape(3, 3).copy(), jac)
