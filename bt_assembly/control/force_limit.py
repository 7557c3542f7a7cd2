"""The part's force limit enforced at 500 Hz on the measured wrench, and the filtered force
estimate that tells noise from force.

:class:`ForceEstimate` is what every force-based guard reads: per task axis, the median of
the last :data:`MEDIAN_TICKS` measured force samples (an isolated F/T spike, a glitch of one
or two samples, never passes a median of five), then an exponential moving average with
weight ``alpha`` per tick. The norm of that vector is the estimated contact force [N].

:class:`ForceLimitGuard` is the loop's invariant. On every tick, between the measurement and
the servo command, :meth:`ControlLoop.tick <bt_assembly.control.loop.ControlLoop.tick>`
updates the estimate; once it exceeds ``TRIP_MARGIN * force_limit_n`` the guard trips: the
joint reference is frozen at the measured joints on that same tick, in either backend (the
compiled kernel has computed its command by then; the freeze overwrites the servo targets
before the plant steps), the force integral and last command are cleared, and the guard stays
tripped until the skill context has backed off along the contact normal and failed the
running leaf (:meth:`bt_assembly.skills.context.SkillContext.run_period`).

False trips. Gaussian force noise of standard deviation ``s`` per axis passes the median and
the average with a standard deviation at most ``MEDIAN_EMA_NOISE_FACTOR * s * sqrt(alpha /
(2 - alpha))`` per axis (:func:`filtered_noise_std`; measured, ``tests/test_force_limit.py``),
and the norm of three such axes exceeds a threshold ``T`` with probability
:func:`norm_exceed_probability` (the chi distribution with three degrees of freedom). The
guard takes the largest ``alpha`` (the least lag; 1 is no averaging) whose per-tick false-trip
probability at the scenario's declared noise (the upper end of ``noise_force_n``: the sensor's
precision the user states) is at most :data:`FALSE_TRIP_RATE` (:func:`choose_alpha`). At the
UR e-Series' built-in sensor's 3.5 N that is ``alpha`` = 1 (no averaging) for a 40 N part and
about 0.3 for a 15 N part (4 ms to half a step); an 8 N part takes 0.1. Torques are not
limited: the part's limit is a force.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TRIP_MARGIN = 0.8
"""The guard trips when the estimated contact force exceeds this share of the scenario's
``force_limit_n``: the rest is the room the true force needs between the crossing and the
freeze taking hold (the estimate's lag and the arm's momentum)."""
FALSE_TRIP_RATE = 1e-9
"""The most a tick may trip on sensor noise alone, at the declared noise (per tick; an
episode of 30 s at 500 Hz: at most 1.5e-5)."""
MEDIAN_TICKS = 5
"""Length of the per-axis running median in front of the average [ticks] (odd)."""
MEDIAN_EMA_NOISE_FACTOR = 1.3
"""Bound on the ratio of the median-then-average's noise to a plain average's: 0.54 with no
averaging, 0.8 at alpha 0.44, 1.07 at 0.05 (the running medians are correlated), measured on
2e6 samples."""
MIN_ALPHA = 0.02
"""The heaviest averaging the guard will use (a 50-tick time constant, 100 ms)."""


def filtered_noise_std(noise_n: float, alpha: float) -> float:
    """Bound [N] on the per-axis standard deviation of :class:`ForceEstimate` under white
    Gaussian force noise of ``noise_n`` per axis and average weight ``alpha``."""
    return MEDIAN_EMA_NOISE_FACTOR * float(noise_n) * math.sqrt(alpha / (2.0 - alpha))


def norm_exceed_probability(threshold_n: float, sigma_n: float) -> float:
    """Probability that the norm of a 3-vector of independent zero-mean normals of standard
    deviation ``sigma_n`` exceeds ``threshold_n`` (chi distribution, 3 degrees of freedom)."""
    if sigma_n <= 0.0:
        return 0.0 if threshold_n >= 0.0 else 1.0
    x = threshold_n / sigma_n
    return math.erfc(x / math.sqrt(2.0)) + math.sqrt(2.0 / math.pi) * x * math.exp(-x * x / 2)


def false_trip_rate(threshold_n: float, noise_n: float, alpha: float) -> float:
    """Declared per-tick probability that noise alone (``noise_n`` per axis, no force) trips
    a guard at ``threshold_n`` on :class:`ForceEstimate` with weight ``alpha``."""
    return norm_exceed_probability(threshold_n, filtered_noise_std(noise_n, alpha))


def choose_alpha(threshold_n: float, noise_n: float, rate: float = FALSE_TRIP_RATE) -> float:
    """The largest average weight in [:data:`MIN_ALPHA`, 1] whose :func:`false_trip_rate` at
    ``threshold_n`` and ``noise_n`` is at most ``rate`` (:data:`MIN_ALPHA` when none is)."""
    if false_trip_rate(threshold_n, noise_n, 1.0) <= rate:
        return 1.0
    lo, hi = MIN_ALPHA, 1.0
    if false_trip_rate(threshold_n, noise_n, lo) > rate:
        return lo
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if false_trip_rate(threshold_n, noise_n, mid) <= rate:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True, error_model="numpy")
def _update(window: np.ndarray, state: np.ndarray, est: np.ndarray, f0: float, f1: float,
            f2: float, alpha: float) -> float:
    """One sample into the running medians ``window`` (MEDIAN_TICKS, 3) (``state[0]``: the
    next slot; the window starts at zero, so a first sample alone is no median) and the
    average ``est`` (3,); returns the estimate's norm."""
    k = int(state[0])
    window[k, 0], window[k, 1], window[k, 2] = f0, f1, f2
    n = window.shape[0]
    state[0] = (k + 1) % n
    buf = np.empty(n)
    out = 0.0
    for ax in range(3):
        for i in range(n):
            v = window[i, ax]
            j = i
            while j > 0 and buf[j - 1] > v:  # insertion sort of at most MEDIAN_TICKS
                buf[j] = buf[j - 1]
                j -= 1
            buf[j] = v
        med = buf[n // 2]  # MEDIAN_TICKS is odd
        est[ax] += alpha * (med - est[ax])
        out += est[ax] * est[ax]
    return math.sqrt(out)


class ForceEstimate:
    """The filtered measured force (module docstring): per axis a running median of
    :data:`MEDIAN_TICKS` samples, then an average of weight ``alpha`` in (0, 1]."""

    def __init__(self, alpha: float) -> None:
        if not 0.0 < alpha <= 1.0:
            raise ValueError(f"ForceEstimate alpha must be in (0, 1], got {alpha!r}")
        self.alpha = float(alpha)
        self._window = np.zeros((MEDIAN_TICKS, 3))
        self._state = np.zeros(1)  # the next slot
        self.force = np.zeros(3)
        """The estimate (3,) [N], the frame of the samples (the task frame in the loop)."""
        self.norm = 0.0
        """Its norm [N]."""

    def reset(self) -> None:
        """Forgets every sample."""
        self._window[:] = 0.0
        self._state[:] = 0.0
        self.force[:] = 0.0
        self.norm = 0.0

    def update(self, f: np.ndarray) -> float:
        """Adds one force sample (3,) [N]; returns the new :attr:`norm`. A non-finite sample
        is skipped (the loop holds on such a reading anyway)."""
        f0, f1, f2 = float(f[0]), float(f[1]), float(f[2])
        if not (math.isfinite(f0) and math.isfinite(f1) and math.isfinite(f2)):
            return self.norm
        self.norm = _update(self._window, self._state, self.force, f0, f1, f2, self.alpha)
        return self.norm


class ForceLimitGuard:
    """The 500 Hz force limit of one episode (module docstring).

    Args:
        limit_n: the part's force limit [N] (the scenario's ``force_limit_n``), > 0.
        noise_n: the declared force noise per axis [N] (the upper end of ``noise_force_n``).
        margin: the share of ``limit_n`` that trips, in (0, 1].
        rate: the declared per-tick false-trip probability at ``noise_n``.
    """

    def __init__(self, limit_n: float, noise_n: float, margin: float = TRIP_MARGIN,
                 rate: float = FALSE_TRIP_RATE) -> None:
        if not (math.isfinite(limit_n) and limit_n > 0):
            raise ValueError(f"ForceLimitGuard limit_n must be > 0, got {limit_n!r}")
        if not (math.isfinite(noise_n) and noise_n >= 0):
            raise ValueError(f"ForceLimitGuard noise_n must be >= 0, got {noise_n!r}")
        if not 0.0 < margin <= 1.0:
            raise ValueError(f"ForceLimitGuard margin must be in (0, 1], got {margin!r}")
        self.limit_n = float(limit_n)
        self.noise_n = float(noise_n)
        self.threshold_n = margin * self.limit_n
        self.alpha = choose_alpha(self.threshold_n, self.noise_n, rate)
        self.rate = false_trip_rate(self.threshold_n, self.noise_n, self.alpha)
        """The per-tick false-trip probability this guard declares (at most ``rate``, unless
        even :data:`MIN_ALPHA` cannot reach it)."""
        self.estimate = ForceEstimate(self.alpha)
        self.armed = True
        """Whether a crossing trips (off while the context backs off after a trip)."""
        self.tripped = False
        """Tripped and not yet handled by the context."""
        self.trips = 0
        """Trips so far."""
        self.trip_force = np.zeros(3)
        """The estimate (3,) [N] at the last trip (its direction is the contact normal the
        back-off follows)."""
        self.trip_time = 0.0
        """Simulated time of the last trip [s] (set by the loop)."""

    def check(self, f: np.ndarray) -> bool:
        """Updates the estimate with the measured force ``f`` (3,) [N]; True when this sample
        trips the guard (armed, not yet tripped, estimate above the threshold)."""
        norm = self.estimate.update(f)
        if self.armed and not self.tripped and norm > self.threshold_n:
            self.tripped = True
            self.trips += 1
            self.trip_force = self.estimate.force.copy()
            return True
        return False

    def reason(self) -> str:
        """One line: the last trip's estimated force against the threshold and the limit."""
        return (f"force limit: measured contact force {float(np.linalg.norm(self.trip_force)):.1f}"
                f" N above {self.threshold_n:.1f} N ({self.threshold_n / self.limit_n:.0%} of "
                f"the {self.limit_n:g} N limit) at t = {self.trip_time:.3f} s; stopped and "
                f"backed off")

    def acknowledge(self) -> None:
        """The context has handled the trip: armed again, not tripped."""
        self.tripped = False
        self.armed = True


__all__ = ["FALSE_TRIP_RATE", "MEDIAN_TICKS", "TRIP_MARGIN", "ForceEstimate",
           "ForceLimitGuard", "choose_alpha", "false_trip_rate", "filtered_noise_std",
           "norm_exceed_probability"]
