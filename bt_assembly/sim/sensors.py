"""What the controller observes: noisy joint states and a tared, payload-compensated wrench.

Noise and faults change only what is *observed*; the true state in ``cell.data`` is never
touched. All randomness comes from the generator passed in.

Wrench convention. MuJoCo's ``force``/``torque`` sensors at the ``ft`` site (the tool flange,
frame = gripper mount: z along the fingers) report the wrench the arm exerts on the tool. The
payload (gripper plus peg, mass and centre of mass taken from the model at :meth:`tare`) is
subtracted for the current orientation, and the residual at tare time is removed, so the
reading is the **wrench the tool applies to the environment** (sensor frame, torques about the
flange): pressing the peg down on a surface with 10 N reads ``R_sensor^T (0, 0, -10)``.

Two implementations of the same readings: :meth:`Sensors.joints` and :meth:`Sensors.wrench`
(numpy, with faults and glitches), and :meth:`Sensors.measure` (both at once into a buffer,
compiled with numba, :func:`_sense`), which runs whenever no fault or glitch is active and
otherwise calls the two methods. Both draw the same standard normals in the same order (the
four ``rng.normal`` calls draw n + n + 3 + 3 of them), so an episode's course does not depend
on which runs; ``tests/test_loop_backends.py`` holds them together.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from bt_assembly.sim.cell import Cell

GRAVITY = 9.81


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3-vector cross product (``np.cross`` costs about 30x more for one pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@dataclass(frozen=True)
class Faults:
    """Sensor faults injected into the observation (all off by default)."""

    wrench_dropout: float = 0.0
    wrench_spike_n: float = 0.0
    wrench_spike_prob: float = 0.0
    frozen_joint: int = -1

    @property
    def active(self) -> bool:
        """Whether any fault changes the readings."""
        return self.wrench_dropout > 0 or self.wrench_spike_prob > 0 or self.frozen_joint >= 0


@njit(cache=True, error_model="numpy")
def _sense(qpos: np.ndarray, qvel: np.ndarray, sensordata: np.ndarray, site_xmat: np.ndarray,
           idx: np.ndarray, z: np.ndarray, noise_q: float, noise_qd: float, noise_f: float,
           noise_t: float, payload_mg: float, payload_com: np.ndarray, bias: np.ndarray,
           true: np.ndarray, out: np.ndarray) -> None:
    """:meth:`Sensors.joints` then :meth:`Sensors.wrench` without faults, for ``n`` joints,
    from the ``2n + 6`` standard normals ``z``: measured joints into ``out[0:n]`` (positions)
    and ``out[n:2n]`` (velocities), the compensated true wrench into ``true`` (6,), the
    measured wrench into ``out[2n:2n + 6]``. ``idx``: the joints' qpos addresses (n), dof
    addresses (n), the force and torque sensor addresses and the F/T site id.
    ``payload_mg`` [N]: payload weight; ``payload_com`` (3,) [m] sensor frame; ``bias`` (6,):
    the tare."""
    n = (z.shape[0] - 6) // 2
    for i in range(n):
        out[i] = qpos[idx[i]] + z[i] * noise_q
    for i in range(n):
        out[n + i] = qvel[idx[n + i]] + z[n + i] * noise_qd
    ft = idx[2 * n + 2]
    # payload reading: f = R^T (0, 0, m g) = m g R[2, :], t = com x f
    f0 = site_xmat[ft, 6] * payload_mg
    f1 = site_xmat[ft, 7] * payload_mg
    f2 = site_xmat[ft, 8] * payload_mg
    t0 = payload_com[1] * f2 - payload_com[2] * f1
    t1 = payload_com[2] * f0 - payload_com[0] * f2
    t2 = payload_com[0] * f1 - payload_com[1] * f0
    fa, ta = idx[2 * n], idx[2 * n + 1]
    true[0] = sensordata[fa + 0] - f0 - bias[0]
    true[1] = sensordata[fa + 1] - f1 - bias[1]
    true[2] = sensordata[fa + 2] - f2 - bias[2]
    true[3] = sensordata[ta + 0] - t0 - bias[3]
    true[4] = sensordata[ta + 1] - t1 - bias[4]
    true[5] = sensordata[ta + 2] - t2 - bias[5]
    for i in range(3):
        out[2 * n + i] = true[i] + z[2 * n + i] * noise_f
        out[2 * n + 3 + i] = true[3 + i] + z[2 * n + 3 + i] * noise_t


class Sensors:
    """Noisy sensing of one episode.

    Args:
        cell: the cell whose true state is read.
        rng: generator for all noise (the episode's).
        noise_q: joint position noise std [rad]; noise_qd: joint velocity std [rad/s];
        noise_f: force std [N]; noise_t: torque std [N m].
    """

    def __init__(self, cell: Cell, rng: np.random.Generator, noise_q: float = 0.0,
                 noise_qd: float = 0.0, noise_f: float = 0.0, noise_t: float = 0.0,
                 faults: Faults | None = None) -> None:
        for name, v in (("noise_q", noise_q), ("noise_qd", noise_qd), ("noise_f", noise_f),
                        ("noise_t", noise_t)):
            if not v >= 0:
                raise ValueError(f"{name} must be >= 0, got {v}")
        self.cell = cell
        self.rng = rng
        self.noise_q, self.noise_qd = noise_q, noise_qd
        self.noise_f, self.noise_t = noise_f, noise_t
        self._faults = faults or Faults()
        self._glitch_joints: Callable[[np.ndarray, np.ndarray],
                                      tuple[np.ndarray, np.ndarray]] | None = None
        self._glitch_wrench: Callable[[np.ndarray], np.ndarray] | None = None
        self._n = n = len(cell.arm_qpos_adr)
        self._compiled = not self._faults.active
        self._frozen_q: float | None = None
        self._payload_mass = 0.0
        self._payload_com = np.zeros(3)  # in the sensor frame
        self._bias = np.zeros(6)
        self.last_true = np.zeros(6)
        """The compensated true wrench (6,) of the last wrench reading, sensor frame (the
        noise-free reading: for the true contact force, never for control)."""
        d = cell.data
        self._views = (d.qpos, d.qvel, d.sensordata, d.site_xmat)
        self._idx = np.array([*cell.arm_qpos_adr, *cell.arm_dof_adr, cell.force_adr.start,
                              cell.torque_adr.start, cell.ft_site], dtype=np.int64)
        self._z = np.zeros(2 * n + 6)

    @property
    def faults(self) -> Faults:
        """The sensor faults of the episode."""
        return self._faults

    @faults.setter
    def faults(self, faults: Faults) -> None:
        self._faults = faults
        self._compiled = not faults.active and self._glitch_joints is None \
            and self._glitch_wrench is None

    def set_glitch(self, joints: Callable[[np.ndarray, np.ndarray],
                                          tuple[np.ndarray, np.ndarray]] | None = None,
                   wrench: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        """Injects a glitch the scenario's faults do not model (tests): ``joints(q, qd) ->
        (q, qd)`` and ``wrench(w) -> w`` transform every reading after its noise and faults;
        ``None`` removes one."""
        self._glitch_joints, self._glitch_wrench = joints, wrench
        self.faults = self._faults

    def joints(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured arm joint positions [rad] and velocities [rad/s], shape (n,) each."""
        c = self.cell
        n = self._n
        q = c.data.qpos[c.arm_qpos_adr] + self.rng.normal(0.0, 1.0, n) * self.noise_q
        qd = c.data.qvel[c.arm_dof_adr] + self.rng.normal(0.0, 1.0, n) * self.noise_qd
        j = self.faults.frozen_joint
        if j >= 0:
            if self._frozen_q is None:
                self._frozen_q = float(q[j])
            q[j] = self._frozen_q
            qd[j] = 0.0
        if self._glitch_joints is not None:
            q, qd = self._glitch_joints(q, qd)
        return q, qd

    def measure(self, out: np.ndarray) -> None:
        """:meth:`joints` then :meth:`wrench` into ``out[:2n + 6]`` (float64): positions,
        velocities, wrench; compiled (:func:`_sense`) while no fault or glitch is active."""
        if self._compiled:
            self.rng.standard_normal(out=self._z)
            qpos, qvel, sensordata, site_xmat = self._views
            _sense(qpos, qvel, sensordata, site_xmat, self._idx, self._z, self.noise_q,
                   self.noise_qd, self.noise_f, self.noise_t, self._payload_mass * GRAVITY,
                   self._payload_com, self._bias, self.last_true, out)
            return
        q, qd = self.joints()
        w = self.wrench()
        n = self._n
        out[0:n] = q
        out[n:2 * n] = qd
        out[2 * n:2 * n + 6] = w

    def _raw(self) -> np.ndarray:
        d, c = self.cell.data, self.cell
        return np.concatenate([d.sensordata[c.force_adr], d.sensordata[c.torque_adr]])

    def _payload(self) -> np.ndarray:
        """The reading the payload alone would give at the current orientation."""
        r = self.cell.data.site_xmat[self.cell.ft_site].reshape(3, 3)
        f = r.T @ np.array([0.0, 0.0, self._payload_mass * GRAVITY])
        return np.concatenate([f, cross(self._payload_com, f)])

    def tare(self) -> None:
        """Identifies the payload from the model and zeroes the reading (tool at rest, no
        contact): call after the grasp has settled."""
        c = self.cell
        m, d = c.model, c.data
        mujoco.mj_forward(m, d)
        mass = float(m.body_subtreemass[c.mount_body]) + float(m.body_mass[c.peg_body])
        com_w = (m.body_subtreemass[c.mount_body] * d.subtree_com[c.mount_body]
                 + m.body_mass[c.peg_body] * d.xipos[c.peg_body]) / mass
        r = d.site_xmat[c.ft_site].reshape(3, 3)
        self._payload_mass = mass
        self._payload_com = r.T @ (com_w - d.site_xpos[c.ft_site])
        self._bias = self._raw() - self._payload()

    @property
    def compensation(self) -> tuple[float, np.ndarray, np.ndarray]:
        """The tare :meth:`tare` identified: payload mass [kg], payload centre of mass in the
        sensor frame (3,) [m] and the bias (6,) [N, N m] subtracted from the raw reading (the
        arrays themselves, not copies: read only)."""
        return self._payload_mass, self._payload_com, self._bias

    def wrench_true(self) -> np.ndarray:
        """Noise-free compensated wrench (sensor frame), for logging and tests."""
        self.last_true = self._raw() - self._payload() - self._bias
        return self.last_true.copy()

    def wrench(self) -> np.ndarray:
        """Measured wrench the tool applies to the environment, sensor frame, (6,)."""
        w = self.wrench_true()
        w[:3] += self.rng.normal(0.0, 1.0, 3) * self.noise_f
        w[3:] += self.rng.normal(0.0, 1.0, 3) * self.noise_t
        f = self.faults
        if f.wrench_dropout > 0 and self.rng.random() < f.wrench_dropout:
            w[:] = 0.0
        if f.wrench_spike_prob > 0 and self.rng.random() < f.wrench_spike_prob:
            w[:3] += self.rng.normal(0.0, 1.0, 3) * f.wrench_spike_n
        if self._glitch_wrench is not None:
            w = self._glitch_wrench(w)
        return w
