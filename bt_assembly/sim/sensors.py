"""What the controller observes: noisy joint states and a tared, payload-compensated wrench.

Noise and faults change only what is *observed*; the true state in ``cell.data`` is never
touched. All randomness comes from the generator passed in.

Wrench convention. MuJoCo's ``force``/``torque`` sensors at the ``ft`` site (the tool flange,
frame = gripper mount: z along the fingers) report the wrench the arm exerts on the tool. The
payload (gripper plus peg, mass and centre of mass taken from the model at :meth:`tare`) is
subtracted for the current orientation, and the residual at tare time is removed, so the
reading is the **wrench the tool applies to the environment** (sensor frame, torques about the
flange): pressing the peg down on a surface with 10 N reads ``R_sensor^T (0, 0, -10)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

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
        self.faults = faults or Faults()
        self._frozen_q: float | None = None
        self._payload_mass = 0.0
        self._payload_com = np.zeros(3)  # in the sensor frame
        self._bias = np.zeros(6)
        self.last_true = np.zeros(6)

    def joints(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured arm joint positions [rad] and velocities [rad/s], shape (6,) each."""
        c = self.cell
        q = c.data.qpos[c.arm_qpos_adr] + self.rng.normal(0.0, 1.0, 6) * self.noise_q
        qd = c.data.qvel[c.arm_dof_adr] + self.rng.normal(0.0, 1.0, 6) * self.noise_qd
        j = self.faults.frozen_joint
        if j >= 0:
            if self._frozen_q is None:
                self._frozen_q = float(q[j])
            q[j] = self._frozen_q
            qd[j] = 0.0
        return q, qd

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
        return w
