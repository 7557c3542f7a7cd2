"""The control loop's compiled backend (``backend="numba"``, the default): one kernel call a tick.

:class:`CompiledBackend` runs steps 1-4 of a :class:`~bt_assembly.control.loop.ControlLoop`
tick in one call of :func:`bt_assembly.control.kernel.tick`, on the plant's measurement
(:meth:`~bt_assembly.control.plant.Plant.measure`, into the tick's buffer) and kinematic model
(:meth:`~bt_assembly.control.plant.Plant.kinematic_model`); the kernel writes the servo
targets into the plant's :meth:`~bt_assembly.control.plant.Plant.target_buffer`. The
:class:`~bt_assembly.control.reference.Observation` of a tick is a set of views of its
buffer.

What a tick must not pay for again is kept here: the model arrays, the kernel's parameter
array (limits, gains and redundancy, rebuilt only when one of those objects or ``dt`` or the
damping changed) and, per argument role (task frame, tool correction, goal, residual,
integral, joint reference), the last array found to be C-contiguous float64 (``_ok_<role>``),
which is passed on as it is while it stays the same object; any other array is converted
(:func:`_f64`) and its shape checked by the kernel. The kernel hands a tick back
(``FALLBACK``) when its orientation error is near pi or its DLS system is not positive
definite: that tick's command is the reference law's (:func:`reference_command`).
"""

from __future__ import annotations

import operator
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from bt_assembly.control import kernel
from bt_assembly.control.hybrid import HybridGains
from bt_assembly.control.reference import Observation
from bt_assembly.control.reference import command as reference_command

if TYPE_CHECKING:
    from bt_assembly.control.loop import ControlLoop

kn: Any = kernel  # its numba dispatchers take the arguments their signatures were built for
_F64 = np.dtype(np.float64)


def _f64(a: Any) -> np.ndarray:
    """``a`` as a writeable C-contiguous float64 array, the one array type the compiled
    kernel is built for (itself when it already is one)."""
    if type(a) is np.ndarray and a.dtype is _F64 and a.flags.c_contiguous \
            and a.flags.writeable:
        return a
    return np.array(a, dtype=np.float64, order="C")


class CompiledBackend:
    """The compiled per-tick math of one loop (built by the loop for ``backend="numba"``).

    Args:
        loop: the loop whose plant it reads (arms of up to ``kernel.NMAX`` joints, with a
            kinematic model); a ``ValueError`` otherwise, naming ``backend='numpy'``.
    """

    def __init__(self, loop: ControlLoop) -> None:
        plant = loop.plant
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
        if loop._redundant:
            self._red[0] = loop._posture
            self._red[1], self._red[2] = loop._q_lo, loop._q_hi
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

    def set_posture(self, posture: np.ndarray) -> None:
        """The redundant arm's posture (n,) [rad], as the kernel reads it."""
        self._red[0] = posture

    def _checked(self, role: str, a: Any) -> np.ndarray:
        """``a`` as the kernel needs it (C-contiguous float64); remembered as ``_ok_<role>``
        when no conversion was needed, so the next tick skips the check."""
        b = _f64(a)
        if b is a:
            setattr(self, "_ok_" + role, a)
        return b

    def _set_params(self, loop: ControlLoop, gains: HybridGains) -> None:
        """Limits and gains into the kernel's parameter array (when either changed)."""
        lim, p = loop.limits, self._params
        self._lim_key, self._gains_key = lim, gains
        p[:kn.P_KPX] = (loop.dt, lim.int_limit, lim.max_pose_lead, lim.max_rot_lead,
                        loop.damping, lim.v_max, lim.w_max)
        for off, g in ((kn.P_KPX, gains.kp_x), (kn.P_KPF, gains.kp_f),
                       (kn.P_SIGMA, gains.sigma), (kn.P_FDES, gains.f_des)):
            p[off:off + 6] = g
        self._red_key = loop.redundancy
        p[kn.P_RED] = 1.0 if loop._redundant else 0.0
        p[kn.P_NULL] = loop.redundancy.null_space_gain

    def _frame_args(self, loop: ControlLoop) -> tuple[np.ndarray, ...]:
        """Task frame and tool correction as the kernel takes them."""
        tp, tr, to, tor = loop.task_pos, loop.task_rot, loop.tool_offset, loop.tool_rot
        return (tp if tp is self._ok_tp else self._checked("tp", tp),
                tr if tr is self._ok_tr else self._checked("tr", tr),
                to if to is self._ok_to else self._checked("to", to),
                tor if tor is self._ok_tor else self._checked("tor", tor))

    def _observation(self, loop: ControlLoop, buf: np.ndarray) -> Observation:
        """The Observation as views of the tick's buffer (fresh arrays every tick)."""
        pos, rot, twist, wrench, q, qd, jac = self._obs_slices(buf)
        rot.shape = (3, 3)
        jac.shape = (6, self._n)
        obs = Observation(pos, rot, twist, wrench, q, qd, jac)
        loop.last_obs = obs
        return obs

    def observe(self, loop: ControlLoop) -> Observation:
        """One plant reading as the task-frame observation; also ``loop.last_obs``."""
        buf = np.empty(kn.SIZE)
        self._measure(buf)
        if not kn.observe(*self._static, *self._frame_args(loop), buf, np.empty(kn.W_SIZE),
                          self._n):
            self._bad_shape(loop)
        return self._observation(loop, buf)

    @staticmethod
    def _bad_shape(loop: ControlLoop) -> None:
        raise ValueError("ControlLoop: expected goal_pos (3,), goal_rot (3, 3), residual (6,), "
                         "q_ref (n,), f_int (6,), task_pos (3,), task_rot (3, 3), "
                         f"tool_offset (3,), tool_rot (3, 3); task_pos {np.shape(loop.task_pos)}, "
                         f"task_rot {np.shape(loop.task_rot)}, tool_offset "
                         f"{np.shape(loop.tool_offset)}, tool_rot {np.shape(loop.tool_rot)}, "
                         f"q_ref {np.shape(loop.q_ref)}, f_int {np.shape(loop.f_int)}")

    def tick(self, loop: ControlLoop, goal_pos: np.ndarray, goal_rot: np.ndarray,
             gains: HybridGains, residual: np.ndarray | None) -> Observation:
        """One :meth:`ControlLoop.tick <bt_assembly.control.loop.ControlLoop.tick>`: measure,
        law, step and the plant's step; updates the loop's ``f_int``, ``last_u``, ``q_ref``,
        ``ticks`` and ``bad_commands``."""
        p = self._params
        if gains is not self._gains_key or loop.limits is not self._lim_key \
                or loop.redundancy is not self._red_key \
                or p[0] != loop.dt or p[4] != loop.damping:  # kernel.L_DT, L_DAMP
            self._set_params(loop, gains)
        res = residual
        if res is not None and res is not self._ok_res:
            res = self._checked("res", res)
            if res.shape != (6,) and res.size == 1:  # numpy broadcasting, as the reference
                res = np.full(6, res.reshape(-1)[0])
        fi, qr = loop.f_int, loop.q_ref
        buf = np.empty(kn.SIZE)
        self._measure(buf)
        tp, tr, to, tor = loop.task_pos, loop.task_rot, loop.tool_offset, loop.tool_rot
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
            self._bad_shape(loop)
        obs = self._observation(loop, buf)
        if code == kn.FALLBACK:
            reference_command(loop, obs, goal_pos, goal_rot, gains, residual)
            loop.guard_tick(obs, qr)
            loop._step()
            return obs
        if code == kn.HELD:
            loop.bad_commands += 1
        loop.f_int = self._ok_fi = buf[86:92]  # kernel.FINT
        loop.last_u = buf[92:98]  # kernel.U
        loop.q_ref = self._ok_qr = buf[self._qref_slice]
        if loop.force_guard is not None:
            loop.guard_tick(obs, qr)  # a trip overwrites the kernel's targets before the step
        loop.ticks += 1
        self._plant_step()  # the targets were written by the kernel
        return obs


__all__ = ["CompiledBackend"]
