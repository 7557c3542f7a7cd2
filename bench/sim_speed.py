"""Cost of the 500 Hz control loop against raw MuJoCo physics, on the same model and state.

Measures control ticks per second of the full loop (:meth:`ControlLoop.tick`: sensors,
hybrid law, differential IK, ``mj_step`` and its checks) and of bare ``mujoco.mj_step`` from
the same saved state, in the same run, and prints their ratio (loop cost / raw physics). The
state is realistic: the peg pressing on the hole fixture's flat top with the nominal
``contact`` gains (about -6 N), so the physics carries its contacts and the grasp.

Raw physics is timed twice from the same state: with the ``ctrl`` the loop held at the
snapshot (``raw held``) and replaying the loop's own ``ctrl`` sequence step by step
(``raw replay``, the same trajectory and solver work as the loop; this is the baseline of the
ratio).

``--variant fast`` also times :class:`FastControlLoop`, a numpy prototype of the same law
with about a third of the numpy calls; ``--variant compiled`` times
:class:`CompiledControlLoop`, the per-tick math as a small C kernel (built with the system C
compiler at start-up, called through ctypes); ``--variant all`` both. Each prototype is checked
against :class:`ControlLoop` from the same state (identical to rounding until contact
dynamics amplify it, exactly as a 1e-15 rad perturbation of the baseline does).
``--profile`` prints the top of a cProfile of ``ControlLoop.tick``.

Timing: best of ``--repeats`` interleaved runs of ``--ticks`` ticks, each from the same saved
state (physics via ``mj_getState``/``mj_setState``, loop state and noise generator), with
wall-clock and thread CPU time (the CPU time is robust to other load on the machine).

Usage::

    python bench/sim_speed.py [--ticks 3000] [--repeats 3] [--warmup 300]
                              [--variant baseline|fast|compiled|all] [--profile]
"""

from __future__ import annotations

import argparse
import atexit
import cProfile
import ctypes
import gc
import math
import os
import pstats
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
os.environ.setdefault("MENAGERIE_ROOT", str((REPO_ROOT.parent / "shared" / "menagerie").resolve()))
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from bt_assembly.control.gains import load_gains  # noqa: E402
from bt_assembly.control.hybrid import HybridGains  # noqa: E402
from bt_assembly.control.loop import ControlLoop, Observation  # noqa: E402
from bt_assembly.errors import SimulationError  # noqa: E402
from bt_assembly.sim.episode import setup_episode  # noqa: E402
from bt_assembly.sim.scenario import default_scenario  # noqa: E402
from bt_assembly.sim.sensors import GRAVITY, Faults  # noqa: E402

STATE = mujoco.mjtState.mjSTATE_INTEGRATION
_WARN = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
         mujoco.mjtWarning.mjWARN_BADQVEL)


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """A contiguous index array as a slice (a view, no fancy-index copy)."""
    idx = np.asarray(idx)
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class FastControlLoop(ControlLoop):
    """Prototype of an optimised :meth:`ControlLoop.tick`: the same law and noise stream,
    about a third of the numpy calls. What changes against ``loop.py`` / ``sensors.py``
    (each a proposal):

    1. Sensors: one ``standard_normal(18)`` draw for joint and wrench noise (the same stream
       as the four ``normal`` calls), joint reads through slices instead of fancy indexing,
       the six F/T values as one slice, the payload as a constant 6x3 map (fixed at tare)
       times the gravity direction in the sensor frame.
    2. Task-frame Jacobian in one product: ``mj_jacSite`` writes into the two halves of one
       (6, nv) buffer, premultiplied by a cached block-diagonal task rotation.
    3. Wrench to the task frame in two products: the shift of the torque reference from the
       flange to the tip is a constant 6x6 map in the sensor frame (both sites are on the
       gripper mount), then one block-diagonal rotation.
    4. ``rotation_error`` through ``mju_mat2Quat`` + ``mju_quat2Vel`` (C) instead of
       ``arccos``/``eigh`` in numpy.
    5. Derived gain products (``2 sqrt(kp_x)``, ``0.01 kp_f``, ``1 - sigma``) cached per gains
       object; ``np.clip`` replaced by ``minimum``/``maximum``; norms as ``math.sqrt(v @ v)``.
    6. IK: the tick needs ``J^+ (u dt)``, one vector, not the 6x6 map: ``J J^T + l^2 I`` is
       Cholesky-factored and solved in place with ``mju_cholFactor``/``mju_cholSolve``
       instead of ``np.linalg.solve`` with six right-hand sides plus ``diag_indices_from``.
    7. ``_step``: the instability warnings read from one live view of
       ``data.warning.number``; the two ``np.isfinite`` scans are dropped, because MuJoCo
       itself tests qpos/qvel/qacc for NaN/Inf/huge values after every step, resets the data
       and raises exactly the warnings checked here (so those scans never fire).

    Falls back to :meth:`ControlLoop.tick` with sensor faults or a tool correction.
    """

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        c = self.cell
        m = c.model
        self._qs = _as_slice(c.arm_qpos_adr)
        self._ds = _as_slice(c.arm_dof_adr)
        self._jfull = np.zeros((6, m.nv))
        self._jacp_v, self._jacr_v = self._jfull[:3], self._jfull[3:]
        self._rt = np.eye(3)
        self._rt6 = np.eye(6)
        self._r6 = np.zeros((6, 6))
        self._jjt = np.zeros((6, 6))
        self._lam2_eye = self.damping * self.damping * np.eye(6)
        self._y = np.zeros(6)
        self._quat = np.zeros(4)
        self._rvec = np.zeros(3)
        self._x_err = np.zeros(6)
        self._warn = c.data.warning.number  # live view
        self._warn_idx = tuple(int(w) for w in _WARN)
        self._gains_key: object = None
        self._gains_cache: tuple[np.ndarray, ...] = ()
        self._tare_key: object = None
        self._payload6 = np.zeros((6, 3))
        fa, ta = c.force_adr, c.torque_adr
        self._ws = slice(fa.start, ta.stop) if fa.stop == ta.start else None
        s = self.sensors
        self._noise6 = np.array([s.noise_f] * 3 + [s.noise_t] * 3)
        self._plain_tool = True
        self._plain = (s.faults == Faults() and self._ws is not None
                       and m.site_bodyid[c.tcp_site] == m.site_bodyid[c.ft_site])
        # Flange -> tip shift of the torque reference, constant in the sensor frame.
        k = self._kin
        k.qpos[:] = c.data.qpos
        mujoco.mj_kinematics(m, k)
        r_s = k.site_xmat[c.ft_site].reshape(3, 3)
        a_s = r_s.T @ (k.site_xpos[c.ft_site] - k.site_xpos[c.tcp_site])
        self._shift6 = np.eye(6)
        self._shift6[3:, :3] = _skew(a_s)
        self.set_task_frame(self.task_pos, self.task_rot)

    def set_task_frame(self, pos: np.ndarray, rot: np.ndarray) -> None:
        super().set_task_frame(pos, rot)
        self._rt = np.ascontiguousarray(self.task_rot.T)
        self._rt6[:3, :3] = self._rt
        self._rt6[3:, 3:] = self._rt

    def set_tool_correction(self, offset: np.ndarray, rot: np.ndarray) -> None:
        super().set_tool_correction(offset, rot)
        self._plain_tool = not self.tool_offset.any() and np.array_equal(self.tool_rot,
                                                                          np.eye(3))

    def _derived(self, gains: HybridGains) -> tuple[np.ndarray, ...]:
        if gains is not self._gains_key:
            self._gains_key = gains
            self._gains_cache = (gains.kp_x, 2.0 * np.sqrt(gains.kp_x), gains.kp_f,
                                 0.01 * gains.kp_f, 1.0 - gains.sigma, gains.sigma,
                                 gains.f_des)
        return self._gains_cache

    def _payload_map(self) -> np.ndarray:
        """(6, 3) map from the gravity direction in the sensor frame to the payload's
        reading; rebuilt when the sensors are tared again."""
        s = self.sensors
        if s._payload_com is not self._tare_key:
            self._tare_key = s._payload_com
            mg = s._payload_mass * GRAVITY
            self._payload6[:3] = mg * np.eye(3)
            self._payload6[3:] = mg * _skew(s._payload_com)
        return self._payload6

    def tick(self, goal_pos: np.ndarray, goal_rot: np.ndarray, gains: HybridGains,
             residual: np.ndarray | None = None) -> Observation:
        if not (self._plain_tool and self._plain):
            return super().tick(goal_pos, goal_rot, gains, residual)
        c = self.cell
        m, d, k, s = c.model, c.data, self._kin, self.sensors
        ft, tcp = c.ft_site, c.tcp_site
        # -- sensing (same noise stream as Sensors.joints() then Sensors.wrench()) ---------
        z = s.rng.standard_normal(18)
        q = d.qpos[self._qs] + z[:6] * s.noise_q
        qd = d.qvel[self._ds] + z[6:12] * s.noise_qd
        # R^T (0, 0, m g) = m g R[2, :], the last row of the site frame (flat 6:9)
        w_s = d.sensordata[self._ws] - self._payload_map() @ d.site_xmat[ft, 6:9]
        w_s -= s._bias
        s.last_true = w_s.copy()
        w_s += z[12:] * self._noise6
        # -- kinematics of the measured joints (private data) -------------------------------
        k.qpos[self._qs] = q
        mujoco.mj_kinematics(m, k)
        mujoco.mj_comPos(m, k)
        mujoco.mj_jacSite(m, k, self._jacp_v, self._jacr_v, tcp)
        rt = self._rt
        jac = self._rt6 @ self._jfull[:, self._ds]
        pos = rt @ (k.site_xpos[tcp] - self.task_pos)
        rot = rt @ k.site_xmat[tcp].reshape(3, 3)
        twist = jac @ qd
        r6 = self._r6
        r6[:3, :3] = r6[3:, 3:] = rt @ k.site_xmat[ft].reshape(3, 3)
        wrench = r6 @ (self._shift6 @ w_s)
        obs = Observation(pos, rot, twist, wrench, q, qd, jac)
        self.last_obs = obs
        # -- hybrid law --------------------------------------------------------------------
        kp_x, kd_x, kp_f, ki_f, one_m_s, sigma, f_des = self._derived(gains)
        x_err = self._x_err
        np.subtract(goal_pos, pos, out=x_err[:3])
        mujoco.mju_mat2Quat(self._quat, (goal_rot @ rot.T).ravel())
        mujoco.mju_quat2Vel(x_err[3:], self._quat, 1.0)
        f_err = f_des - wrench
        lim = self.limits
        f_int = self.f_int + sigma * f_err * self.dt
        np.maximum(f_int, -lim.int_limit, out=f_int)
        np.minimum(f_int, lim.int_limit, out=f_int)
        self.f_int = f_int
        u = one_m_s * (kp_x * x_err - kd_x * twist) + sigma * (kp_f * f_err + ki_f * f_int)
        if residual is not None:
            u += residual
        np.maximum(u, self._u_lo, out=u)
        np.minimum(u, self._u_hi, out=u)
        self.last_u = u
        # -- damped least squares for this one command -------------------------------------
        jjt = self._jjt
        np.matmul(jac, jac.T, out=jjt)
        jjt += self._lam2_eye
        mujoco.mju_cholFactor(jjt, 0.0)
        mujoco.mju_cholSolve(self._y, jjt, u * self.dt)
        q_ref = self.q_ref + self._y @ jac
        lead = jac @ (q_ref - q)
        l_p = lead[:3]
        l_r = lead[3:]
        scale = min(1.0, lim.max_pose_lead / max(math.sqrt(l_p @ l_p), 1e-12),
                    lim.max_rot_lead / max(math.sqrt(l_r @ l_r), 1e-12))
        if scale < 1.0:
            q_ref = q + scale * (q_ref - q)
        self.q_ref = q_ref
        # -- physics -----------------------------------------------------------------------
        d.ctrl[:6] = q_ref
        mujoco.mj_step(m, d)
        self.ticks += 1
        wn = self._warn
        for w in self._warn_idx:
            if wn[w]:
                raise SimulationError(f"MuJoCo instability warning "
                                      f"{mujoco.mjtWarning(w).name} at t={d.time:.3f} s")
        t = s.last_true
        f = math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
        if f > self.peak_force:
            self.peak_force = f
        return obs


_C_SOURCE = r"""
#include <math.h>
#include <stdint.h>

/* Pointer table (uint64 addresses), see CompiledControlLoop._build_table. */
enum { D_QPOS, D_QVEL, D_SENS, D_FTMAT, K_QPOS, K_TCPPOS, K_TCPMAT, K_FTPOS, K_FTMAT,
       JACP, JACR, D_CTRL, PARAMS, GAINS, IN, STATE, OUT };
/* PARAMS: noise_q, noise_qd, noise_f, noise_t, mg, pc[3], bias[6], task_pos[3],
           task_rot[9], lam2, dt, int_limit, v_max, w_max, max_pose_lead, max_rot_lead,
           nv, dof0 */
enum { P_NQ = 0, P_NQD, P_NF, P_NT, P_MG, P_PC, P_BIAS = 8, P_TPOS = 14, P_TROT = 17,
       P_LAM2 = 26, P_DT, P_ILIM, P_VMAX, P_WMAX, P_PLEAD, P_RLEAD, P_NV, P_DOF0, P_N };
/* GAINS: kp_x, kd_x, kp_f, ki_f, sigma, f_des (6 each) */
/* IN: z[18], goal_pos[3], goal_rot[9], residual[6], has_residual */
enum { I_Z = 0, I_GPOS = 18, I_GROT = 21, I_RES = 30, I_HASRES = 36, I_N };
/* STATE: q_ref[6], f_int[6], last_u[6], last_true[6], w_meas[6] */
enum { S_QREF = 0, S_FINT = 6, S_U = 12, S_TRUE = 18, S_W = 24, S_N = 30 };
/* OUT: pos[3], rot[9], twist[6], wrench[6], q[6], qd[6], jac[36] */
enum { O_POS = 0, O_ROT = 3, O_TW = 12, O_WR = 18, O_Q = 24, O_QD = 30, O_JAC = 36, O_N = 72 };

#define PTR(i) ((double*)(uintptr_t)P[i])

static void cross3(const double* a, const double* b, double* r) {
  r[0] = a[1] * b[2] - a[2] * b[1];
  r[1] = a[2] * b[0] - a[0] * b[2];
  r[2] = a[0] * b[1] - a[1] * b[0];
}

/* Joint and wrench measurement (Sensors.joints + Sensors.wrench without faults). */
void bt_sense(const uint64_t* P) {
  const double *qpos = PTR(D_QPOS), *qvel = PTR(D_QVEL), *sd = PTR(D_SENS);
  const double *r = PTR(D_FTMAT), *pr = PTR(PARAMS), *z = PTR(IN);
  double *kq = PTR(K_QPOS), *st = PTR(STATE), *out = PTR(OUT);
  for (int i = 0; i < 6; i++) {
    out[O_Q + i] = qpos[i] + z[i] * pr[P_NQ];
    out[O_QD + i] = qvel[i] + z[6 + i] * pr[P_NQD];
    kq[i] = out[O_Q + i];
  }
  double f[3] = {r[6] * pr[P_MG], r[7] * pr[P_MG], r[8] * pr[P_MG]}, t[3];
  cross3(pr + P_PC, f, t);
  for (int i = 0; i < 3; i++) {
    st[S_TRUE + i] = sd[i] - f[i] - pr[P_BIAS + i];
    st[S_TRUE + 3 + i] = sd[3 + i] - t[i] - pr[P_BIAS + 3 + i];
    st[S_W + i] = st[S_TRUE + i] + z[12 + i] * pr[P_NF];
    st[S_W + 3 + i] = st[S_TRUE + 3 + i] + z[15 + i] * pr[P_NT];
  }
}

/* Rotation vector of r (row-major 3x3), as hybrid.rotation_error. */
static void rotvec(const double* r, double* v) {
  double c = (r[0] + r[4] + r[8] - 1.0) / 2.0;
  c = c > 1.0 ? 1.0 : (c < -1.0 ? -1.0 : c);
  double angle = acos(c), ax[3] = {r[7] - r[5], r[2] - r[6], r[3] - r[1]};
  if (angle < 1e-7) { for (int i = 0; i < 3; i++) v[i] = 0.5 * ax[i]; return; }
  double s = sin(angle);
  if (s < 1e-6) {  /* near pi: a a^T = (sym(r) - c I) / (1 - c), largest diagonal */
    int k = 0;
    for (int i = 1; i < 3; i++) if (r[4 * i] > r[4 * k]) k = i;
    double col[3], n = 0;
    for (int i = 0; i < 3; i++) {
      col[i] = 0.5 * (r[3 * i + k] + r[3 * k + i]) - (i == k ? c : 0.0);
      n += col[i] * col[i];
    }
    n = sqrt(n);
    for (int i = 0; i < 3; i++) v[i] = col[i] / n * angle;
    return;
  }
  for (int i = 0; i < 3; i++) v[i] = ax[i] * (angle / (2.0 * s));
}

/* Observation, hybrid law, DLS step and lead limit; writes q_ref and ctrl. */
void bt_law(const uint64_t* P) {
  const double *pr = PTR(PARAMS), *g = PTR(GAINS), *in = PTR(IN);
  const double *jp = PTR(JACP), *jr = PTR(JACR), *p_w = PTR(K_TCPPOS), *r_w = PTR(K_TCPMAT);
  const double *p_ft = PTR(K_FTPOS), *r_s = PTR(K_FTMAT), *tp = pr + P_TPOS, *tr = pr + P_TROT;
  double *st = PTR(STATE), *out = PTR(OUT), *ctrl = PTR(D_CTRL);
  int nv = (int)pr[P_NV], d0 = (int)pr[P_DOF0];
  double *J = out + O_JAC, *q = out + O_Q, *qd = out + O_QD;
  /* rt = tr^T: rt[a][b] = tr[b][a] */
  for (int a = 0; a < 3; a++) {
    for (int j = 0; j < 6; j++) {
      double sp = 0, sr = 0;
      for (int b = 0; b < 3; b++) {
        sp += tr[3 * b + a] * jp[b * nv + d0 + j];
        sr += tr[3 * b + a] * jr[b * nv + d0 + j];
      }
      J[6 * a + j] = sp;
      J[6 * (a + 3) + j] = sr;
    }
    double s = 0;
    for (int b = 0; b < 3; b++) s += tr[3 * b + a] * (p_w[b] - tp[b]);
    out[O_POS + a] = s;
    for (int c = 0; c < 3; c++) {
      double x = 0;
      for (int b = 0; b < 3; b++) x += tr[3 * b + a] * r_w[3 * b + c];
      out[O_ROT + 3 * a + c] = x;
    }
  }
  for (int i = 0; i < 6; i++) {
    double s = 0;
    for (int j = 0; j < 6; j++) s += J[6 * i + j] * qd[j];
    out[O_TW + i] = s;
  }
  const double* w = st + S_W;
  double f_w[3], t_w[3], arm[3], tc[3];
  for (int a = 0; a < 3; a++) {
    f_w[a] = r_s[3 * a] * w[0] + r_s[3 * a + 1] * w[1] + r_s[3 * a + 2] * w[2];
    t_w[a] = r_s[3 * a] * w[3] + r_s[3 * a + 1] * w[4] + r_s[3 * a + 2] * w[5];
    arm[a] = p_ft[a] - p_w[a];
  }
  cross3(arm, f_w, tc);
  for (int a = 0; a < 3; a++) t_w[a] += tc[a];
  for (int a = 0; a < 3; a++) {
    out[O_WR + a] = tr[a] * f_w[0] + tr[3 + a] * f_w[1] + tr[6 + a] * f_w[2];
    out[O_WR + 3 + a] = tr[a] * t_w[0] + tr[3 + a] * t_w[1] + tr[6 + a] * t_w[2];
  }
  /* errors */
  double x_err[6], rr[9];
  const double *gr = in + I_GROT, *rot = out + O_ROT;
  for (int a = 0; a < 3; a++) {
    x_err[a] = in[I_GPOS + a] - out[O_POS + a];
    for (int c = 0; c < 3; c++)
      rr[3 * a + c] = gr[3 * a] * rot[3 * c] + gr[3 * a + 1] * rot[3 * c + 1]
                      + gr[3 * a + 2] * rot[3 * c + 2];
  }
  rotvec(rr, x_err + 3);
  double u[6], lim = pr[P_ILIM];
  for (int i = 0; i < 6; i++) {
    double fe = g[30 + i] - out[O_WR + i];
    double fi = st[S_FINT + i] + g[24 + i] * fe * pr[P_DT];
    fi = fi < -lim ? -lim : (fi > lim ? lim : fi);
    st[S_FINT + i] = fi;
    double motion = g[i] * x_err[i] + g[6 + i] * (-out[O_TW + i]);
    double force = g[12 + i] * fe + g[18 + i] * fi;
    double v = (1.0 - g[24 + i]) * motion + g[24 + i] * force;
    if (in[I_HASRES] != 0.0) v += in[I_RES + i];
    double hi = i < 3 ? pr[P_VMAX] : pr[P_WMAX];
    v = v > hi ? hi : v;   /* np.minimum(np.maximum(u, lo), hi), NaN propagates */
    v = v < -hi ? -hi : v;
    u[i] = v;
    st[S_U + i] = v;
  }
  /* (J J^T + lam2 I) y = u dt by Cholesky; dq = J^T y */
  double A[36], y[6];
  for (int i = 0; i < 6; i++)
    for (int j = 0; j <= i; j++) {
      double s = 0;
      for (int k = 0; k < 6; k++) s += J[6 * i + k] * J[6 * j + k];
      A[6 * i + j] = s + (i == j ? pr[P_LAM2] : 0.0);
    }
  for (int j = 0; j < 6; j++) {
    double s = A[6 * j + j];
    for (int k = 0; k < j; k++) s -= A[6 * j + k] * A[6 * j + k];
    A[6 * j + j] = sqrt(s);
    for (int i = j + 1; i < 6; i++) {
      double t = A[6 * i + j];
      for (int k = 0; k < j; k++) t -= A[6 * i + k] * A[6 * j + k];
      A[6 * i + j] = t / A[6 * j + j];
    }
  }
  for (int i = 0; i < 6; i++) {
    double s = u[i] * pr[P_DT];
    for (int k = 0; k < i; k++) s -= A[6 * i + k] * y[k];
    y[i] = s / A[6 * i + i];
  }
  for (int i = 5; i >= 0; i--) {
    double s = y[i];
    for (int k = i + 1; k < 6; k++) s -= A[6 * k + i] * y[k];
    y[i] = s / A[6 * i + i];
  }
  double qn[6], dql[6];
  for (int j = 0; j < 6; j++) {
    double s = 0;
    for (int i = 0; i < 6; i++) s += J[6 * i + j] * y[i];
    qn[j] = st[S_QREF + j] + s;
    dql[j] = qn[j] - q[j];
  }
  double lp = 0, lr = 0;
  for (int i = 0; i < 6; i++) {
    double s = 0;
    for (int j = 0; j < 6; j++) s += J[6 * i + j] * dql[j];
    if (i < 3) lp += s * s; else lr += s * s;
  }
  lp = sqrt(lp); lr = sqrt(lr);
  double scale = 1.0, a = pr[P_PLEAD] / (lp > 1e-12 ? lp : 1e-12);
  double b = pr[P_RLEAD] / (lr > 1e-12 ? lr : 1e-12);
  if (a < scale) scale = a;
  if (b < scale) scale = b;
  for (int j = 0; j < 6; j++) {
    double v = scale < 1.0 ? q[j] + scale * dql[j] : qn[j];
    st[S_QREF + j] = v;
    ctrl[j] = v;
  }
}
"""


def _compile_kernel() -> ctypes.CDLL:
    """Compiles :data:`_C_SOURCE` with the system C compiler into a temporary folder."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise RuntimeError("--variant compiled needs a C compiler (cc or gcc) on PATH")
    tmp = Path(tempfile.mkdtemp(prefix="bt_sim_speed_"))
    atexit.register(shutil.rmtree, tmp, True)
    src, lib = tmp / "kernel.c", tmp / "kernel.so"
    src.write_text(_C_SOURCE)
    # No -ffast-math: IEEE arithmetic as numpy's, so the trajectories can be compared.
    subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(lib), str(src), "-lm"],
                   check=True)
    dll = ctypes.CDLL(str(lib))
    for fn in (dll.bt_sense, dll.bt_law):
        fn.argtypes = [ctypes.c_void_p]
        fn.restype = None
    return dll


class CompiledControlLoop(ControlLoop):
    """Prototype: the per-tick math of :meth:`ControlLoop.tick` (sensor model, frames, hybrid
    law, DLS step, lead limit) as two calls into a small C kernel (:data:`_C_SOURCE`) that
    reads and writes the MjData arrays in place; Python keeps the noise draw (same stream),
    the MuJoCo calls (kinematics, Jacobian, ``mj_step``), the warning check and the
    :class:`Observation`. Falls back to :meth:`ControlLoop.tick` with sensor faults or a
    tool correction. ``q_ref`` and ``f_int`` live in the kernel's state buffer.
    """

    _lib: ctypes.CDLL | None = None

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        if CompiledControlLoop._lib is None:
            CompiledControlLoop._lib = _compile_kernel()
        lib = CompiledControlLoop._lib
        self._sense, self._law = lib.bt_sense, lib.bt_law
        c, s = self.cell, self.sensors
        m, d, k = c.model, c.data, self._kin
        qs, ds = _as_slice(c.arm_qpos_adr), _as_slice(c.arm_dof_adr)
        fa, ta = c.force_adr, c.torque_adr
        self._plain = (isinstance(qs, slice) and isinstance(ds, slice) and fa.stop == ta.start
                       and s.faults == Faults())
        self._plain_tool = True
        self._params = np.zeros(35)
        self._gains = np.zeros(36)
        self._in = np.zeros(37)
        self._st = np.zeros(30)
        self._out = np.zeros(72)
        self._z = self._in[0:18]
        self._goal = self._in[18:21]
        self._grot = self._in[21:30].reshape(3, 3)
        self._res = self._in[30:36]
        self._qref_v = self._st[0:6]
        self._fint_v = self._st[6:12]
        self._warn = d.warning.number
        self._warn_idx = tuple(int(w) for w in _WARN)
        self._gains_key: object = None
        self._tare_key: object = None
        if not self._plain:
            return
        f8 = 8

        def adr(a: np.ndarray, offset: int = 0) -> int:
            return int(a.ctypes.data) + f8 * int(offset)

        tcp, ft = c.tcp_site, c.ft_site
        self._table = np.array([
            adr(d.qpos, qs.start), adr(d.qvel, ds.start), adr(d.sensordata, fa.start),
            adr(d.site_xmat, 9 * ft), adr(k.qpos, qs.start), adr(k.site_xpos, 3 * tcp),
            adr(k.site_xmat, 9 * tcp), adr(k.site_xpos, 3 * ft), adr(k.site_xmat, 9 * ft),
            adr(self._jacp), adr(self._jacr), adr(d.ctrl), adr(self._params),
            adr(self._gains), adr(self._in), adr(self._st), adr(self._out)], dtype=np.uint64)
        self._table_adr = int(self._table.ctypes.data)
        lim, p = self.limits, self._params
        p[0:4] = (s.noise_q, s.noise_qd, s.noise_f, s.noise_t)
        p[26:35] = (self.damping * self.damping, self.dt, lim.int_limit, lim.v_max, lim.w_max,
                    lim.max_pose_lead, lim.max_rot_lead, m.nv, ds.start)
        self._qref_v[:] = self.q_ref
        self.q_ref = self._qref_v
        self._fint_v[:] = self.f_int
        self.f_int = self._fint_v
        self.set_task_frame(self.task_pos, self.task_rot)

    def set_task_frame(self, pos: np.ndarray, rot: np.ndarray) -> None:
        super().set_task_frame(pos, rot)
        if hasattr(self, "_params"):
            self._params[14:17] = self.task_pos
            self._params[17:26] = self.task_rot.ravel()

    def set_tool_correction(self, offset: np.ndarray, rot: np.ndarray) -> None:
        super().set_tool_correction(offset, rot)
        self._plain_tool = not self.tool_offset.any() and np.array_equal(self.tool_rot,
                                                                          np.eye(3))

    def tick(self, goal_pos: np.ndarray, goal_rot: np.ndarray, gains: HybridGains,
             residual: np.ndarray | None = None) -> Observation:
        if not (self._plain and self._plain_tool):
            return super().tick(goal_pos, goal_rot, gains, residual)
        c, s = self.cell, self.sensors
        m, d, k = c.model, c.data, self._kin
        if self.q_ref is not self._qref_v:  # reset() or the fallback rebinds them
            self._qref_v[:] = self.q_ref
            self.q_ref = self._qref_v
        if self.f_int is not self._fint_v:
            self._fint_v[:] = self.f_int
            self.f_int = self._fint_v
        if s._bias is not self._tare_key:  # (re)tared: payload and bias
            self._tare_key = s._bias
            self._params[4] = s._payload_mass * GRAVITY
            self._params[5:8] = s._payload_com
            self._params[8:14] = s._bias
        if gains is not self._gains_key:
            self._gains_key = gains
            self._gains[:] = np.concatenate([gains.kp_x, 2.0 * np.sqrt(gains.kp_x),
                                             gains.kp_f, 0.01 * gains.kp_f, gains.sigma,
                                             gains.f_des])
        s.rng.standard_normal(out=self._z)
        self._goal[:] = goal_pos
        self._grot[:] = goal_rot
        if residual is None:
            self._in[36] = 0.0
        else:
            self._res[:] = residual
            self._in[36] = 1.0
        self._sense(self._table_adr)
        mujoco.mj_kinematics(m, k)
        mujoco.mj_comPos(m, k)
        mujoco.mj_jacSite(m, k, self._jacp, self._jacr, c.tcp_site)
        self._law(self._table_adr)
        mujoco.mj_step(m, d)
        self.ticks += 1
        wn = self._warn
        for w in self._warn_idx:
            if wn[w]:
                raise SimulationError(f"MuJoCo instability warning "
                                      f"{mujoco.mjtWarning(w).name} at t={d.time:.3f} s")
        o = self._out.copy()
        obs = Observation(o[0:3], o[3:12].reshape(3, 3), o[12:18], o[18:24], o[24:30],
                          o[30:36], o[36:72].reshape(6, 6))
        self.last_obs = obs
        st = self._st
        self.last_u = st[12:18].copy()
        s.last_true = st[18:24].copy()
        f = math.sqrt(st[18] * st[18] + st[19] * st[19] + st[20] * st[20])
        if f > self.peak_force:
            self.peak_force = f
        return obs


class Bench:
    """A pressing state and the means to restore it exactly (physics, loop and noise)."""

    def __init__(self, settle_ticks: int = 400) -> None:
        sc = default_scenario().with_overrides({
            "tilt_alpha_rad": 0.0, "tilt_beta_rad": 0.0, "start_offset_m": 0.0,
            "detector_pos_err_m": 0.0, "detector_yaw_err_rad": 0.0,
            # start 5 mm above the fixture's flat top, away from the bore
            "fault_hole_shift_m": 0.047, "start_height_m": 0.005})
        self.episode = ep = setup_episode(sc, np.random.default_rng(0))
        table = load_gains(REPO_ROOT / "controllers" / "nominal.yaml")
        self.gains = table.get("contact")
        self.limits = table.limits
        self.goal_pos = np.zeros(3)
        self.goal_rot = np.eye(3)
        loop = self.make_loop(ControlLoop)
        for _ in range(settle_ticks):
            obs = loop.tick(self.goal_pos, self.goal_rot, self.gains)
        self.f_z = float(obs.wrench[2])
        c = ep.cell
        self.ncon = int(c.data.ncon)
        if not self.f_z < -3.0:
            raise RuntimeError(f"the bench state is not pressing (F_z = {self.f_z:.2f} N)")
        m, d = c.model, c.data
        self.state = np.empty(mujoco.mj_stateSize(m, STATE))
        mujoco.mj_getState(m, d, self.state, STATE)
        self.loop_state = (loop.q_ref.copy(), loop.f_int.copy(), loop.last_u.copy(),
                           loop.peak_force)
        self.rng_state = ep.sensors.rng.bit_generator.state
        self.last_true = ep.sensors.last_true.copy()

    def make_loop(self, cls: type[ControlLoop]) -> ControlLoop:
        ep = self.episode
        loop = cls(ep.cell, ep.sensors, self.limits)
        loop.set_task_frame(ep.detected_pos, ep.detected_rot)
        loop.reset()
        return loop

    def restore(self, loop: ControlLoop | None = None) -> None:
        c = self.episode.cell
        mujoco.mj_setState(c.model, c.data, self.state, STATE)
        mujoco.mj_forward(c.model, c.data)  # kinematics and sensors of the restored state
        self.episode.sensors.rng.bit_generator.state = self.rng_state
        self.episode.sensors.last_true = self.last_true.copy()
        if loop is not None:
            q_ref, f_int, last_u, peak = self.loop_state
            loop.q_ref, loop.f_int, loop.last_u = q_ref.copy(), f_int.copy(), last_u.copy()
            loop.peak_force = peak
            loop.ticks = 0

    # -- timed runs (each from the saved state) ---------------------------------------------
    def run_loop(self, loop: ControlLoop, n: int) -> tuple[float, float]:
        """(wall, thread CPU) seconds of ``n`` ticks."""
        self.restore(loop)
        tick, g, p, r = loop.tick, self.gains, self.goal_pos, self.goal_rot
        gc.disable()
        c0, t0 = time.thread_time(), time.perf_counter()
        for _ in range(n):
            tick(p, r, g)
        t1, c1 = time.perf_counter(), time.thread_time()
        gc.enable()
        return t1 - t0, c1 - c0

    def record_ctrl(self, loop: ControlLoop, n: int) -> np.ndarray:
        self.restore(loop)
        d = self.episode.cell.data
        out = np.empty((n, d.ctrl.size))
        for i in range(n):
            out[i] = d.ctrl
            loop.tick(self.goal_pos, self.goal_rot, self.gains)
        return out

    def run_raw(self, n: int, ctrl: np.ndarray | None = None) -> tuple[float, float]:
        """(wall, thread CPU) seconds of ``n`` bare ``mj_step`` calls."""
        self.restore()
        c = self.episode.cell
        m, d = c.model, c.data
        step = mujoco.mj_step
        gc.disable()
        c0, t0 = time.thread_time(), time.perf_counter()
        if ctrl is None:
            for _ in range(n):
                step(m, d)
        else:
            dc = d.ctrl
            for i in range(n):
                dc[:] = ctrl[i]
                step(m, d)
        t1, c1 = time.perf_counter(), time.thread_time()
        gc.enable()
        return t1 - t0, c1 - c0


def check_same_trajectory(bench: Bench, cls: type[ControlLoop], n: int) -> dict[str, float]:
    """How closely ``cls`` follows ControlLoop from the same state over ``n`` ticks.

    Contact with friction amplifies rounding: as a yardstick, the same comparison is made
    between ControlLoop and itself with ``q_ref[0]`` perturbed by 1e-15 rad.
    """
    def run(kind: type[ControlLoop], eps: float = 0.0) -> np.ndarray:
        loop = bench.make_loop(kind)
        bench.restore(loop)
        loop.q_ref[0] += eps
        rows = np.empty((n, 12))
        for i in range(n):
            obs = loop.tick(bench.goal_pos, bench.goal_rot, bench.gains)
            rows[i, :6] = loop.q_ref
            rows[i, 6:] = obs.wrench
        return rows

    base, other, pert = run(ControlLoop), run(cls), run(ControlLoop, 1e-15)
    diff = np.abs(base - other)
    tol = np.concatenate([np.full(6, 1e-12), np.full(6, 1e-9)])  # rad, N / N m
    off = np.flatnonzero((diff > tol).any(axis=1))
    return {"identical_ticks": float(off[0] if off.size else n),
            "dq": float(diff[:, :6].max()), "dw": float(diff[:, 6:].max()),
            "dq_perturbed": float(np.abs(base - pert)[:, :6].max()),
            "dw_perturbed": float(np.abs(base - pert)[:, 6:].max())}


VARIANTS: dict[str, type[ControlLoop]] = {"baseline": ControlLoop, "fast": FastControlLoop,
                                          "compiled": CompiledControlLoop}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ticks", type=int, default=3000, help="ticks per timed run")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs; the best is kept")
    ap.add_argument("--warmup", type=int, default=300, help="untimed ticks before timing")
    ap.add_argument("--variant", choices=("baseline", "fast", "compiled", "all"),
                    default="baseline",
                    help="also time a prototype: fast (numpy), compiled (C kernel), all")
    ap.add_argument("--profile", action="store_true", help="cProfile ControlLoop.tick")
    args = ap.parse_args(argv)
    if args.ticks < 1 or args.repeats < 1:
        ap.error("--ticks and --repeats must be >= 1")
    n = args.ticks
    names = ["baseline"] + ({"baseline": [], "all": ["fast", "compiled"]}.get(
        args.variant, [args.variant]))

    bench = Bench()
    c = bench.episode.cell
    print(f"model: nq={c.model.nq} nv={c.model.nv} ngeom={c.model.ngeom}; state: pressing "
          f"F_z={bench.f_z:.2f} N, {bench.ncon} contacts; mujoco {mujoco.__version__}")
    loops = {name: bench.make_loop(VARIANTS[name]) for name in names}
    for loop in loops.values():
        bench.run_loop(loop, args.warmup)
    bench.run_raw(args.warmup)
    ctrl = bench.record_ctrl(loops["baseline"], n)

    label = {"baseline": "ControlLoop.tick", "fast": "FastControlLoop.tick",
             "compiled": "CompiledControlLoop.tick"}
    raw_name, held_name = "raw mj_step (replay ctrl)", "raw mj_step (held ctrl)"
    wall: dict[str, float] = {}
    cpu: dict[str, float] = {}
    for _ in range(args.repeats):  # interleaved, so drifting machine load hits all alike
        runs = [(label[name], lambda loop=loop: bench.run_loop(loop, n))
                for name, loop in loops.items()]
        runs += [(held_name, lambda: bench.run_raw(n)), (raw_name, lambda: bench.run_raw(n, ctrl))]
        for name, run in runs:
            w, t = run()
            wall[name] = min(wall.get(name, math.inf), w)
            cpu[name] = min(cpu.get(name, math.inf), t)
    print(f"{n} ticks, best of {args.repeats} (wall clock | thread CPU time, which is the "
          f"robust one on a loaded machine); load average {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} CPUs")
    for name in wall:
        w, t = wall[name], cpu[name]
        print(f"  {name:26s} {n / w:7.0f} ticks/s {1e6 * w / n:7.1f} us  ratio "
              f"{w / wall[raw_name]:4.2f} | {n / t:7.0f} ticks/s {1e6 * t / n:7.1f} us  ratio "
              f"{t / cpu[raw_name]:4.2f}")
    for kind, res in (("wall", wall), ("cpu", cpu)):
        base, raw = res[label["baseline"]], res[raw_name]
        print(f"[{kind}] loop cost / raw physics: {base / raw:.2f} (goal <= 1.5), controller "
              f"overhead {1e6 * (base - raw) / n:.1f} us/tick")
        for name in names[1:]:
            t = res[label[name]]
            print(f"[{kind}]   {name}: {t / raw:.2f} x raw physics, overhead "
                  f"{1e6 * (t - raw) / n:.1f} us/tick ({(base - t) / (base - raw):.0%} of the "
                  f"baseline overhead removed, {base / t:.2f}x faster loop)")
    k = min(n, 1000)
    for name in names[1:]:
        eq = check_same_trajectory(bench, VARIANTS[name], k)
        print(f"{name} vs baseline over {k} ticks: same to rounding (q_ref 1e-12 rad, wrench "
              f"1e-9) for the first {eq['identical_ticks']:.0f} ticks; max |dq_ref| "
              f"{eq['dq']:.1e} rad, |d wrench| {eq['dw']:.2f} N (baseline vs itself with "
              f"q_ref +1e-15 rad: {eq['dq_perturbed']:.1e} rad, {eq['dw_perturbed']:.2f} N)")

    if args.profile:
        loop = bench.make_loop(ControlLoop)
        bench.restore(loop)
        prof = cProfile.Profile()
        prof.enable()
        for _ in range(n):
            loop.tick(bench.goal_pos, bench.goal_rot, bench.gains)
        prof.disable()
        stats = pstats.Stats(prof)
        stats.sort_stats("tottime").print_stats(18)
        stats.sort_stats("cumulative").print_stats(12)
    return 0


if __name__ == "__main__":
    sys.exit(main())
