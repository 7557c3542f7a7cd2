"""Paired comparison of two controllers run on the same seeds (e.g. a residual policy against
the nominal controller).

Every controller of a suite runs the same seeded episodes, so the difference a policy makes
is measured per seed, which removes the scenario-to-scenario spread that dominates the raw
numbers (a peak force of 12-25 N across seeds against a policy effect under 1 N):

* success: the four counts (both succeed, only the baseline, only this controller, neither)
  and the exact two-sided sign test (McNemar's exact test) on the discordant pairs
  (``scipy.stats.binomtest`` at p = 1/2);
* peak force [N]: mean of ``this - baseline`` per seed, its 95 % bootstrap interval
  (``scipy.stats.bootstrap``, percentile method, ``n_boot`` resamples of the seeds), how many
  seeds are lower, higher and equal, and which are higher (``higher_seeds``);
* time to insert [s]: the same over the seeds where both succeeded.

A seed where either episode crashed (``crash`` set: its peak force and time are not
measurements) counts in the success table but not in the force and time differences
(``excluded_crashed``).

A difference is called measurable when its 95 % interval excludes zero over at least
:data:`MIN_PAIRS` pairs (``p < 0.05`` for success). The resampling uses its own
``numpy.random.Generator`` seeded with ``seed``, so a report depends on the episodes only.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

N_BOOT = 2000
EQUAL_TOL = 1e-9
MIN_PAIRS = 10
"""Fewest pairs for a difference to count as measurable (the percentile bootstrap is too
narrow on a handful of seeds)."""


def sign_test_p(k: int, n: int) -> float:
    """Exact two-sided binomial (sign) test of ``k`` successes in ``n`` trials at p = 1/2:
    the probability of a split at least as uneven as ``k : n - k``; 1.0 for ``n == 0``."""
    if n < 0 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return 1.0
    from scipy import stats  # here, not at import: a worker process never needs scipy.stats

    return float(stats.binomtest(k, n, 0.5).pvalue)


def bootstrap_mean_ci(diffs: Sequence[float], rng: np.random.Generator, n_boot: int = N_BOOT,
                      level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``diffs`` at confidence ``level``
    (``scipy.stats.bootstrap``: ``n_boot`` resamples with replacement, all drawn at once from
    ``rng``, so the same generator state gives the same interval). A single value gives the
    point interval (scipy needs two; every resample of one value is that value)."""
    d = np.asarray(diffs, float)
    if d.size == 0:
        raise ValueError("no differences to resample")
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    if d.size == 1:
        return float(d[0]), float(d[0])
    # scipy draws the resample indices as rng.integers(0, n, (n_boot, n)) in one call; the
    # ends are scipy.stats.quantile's linear interpolation of the resampled means, which can
    # differ from np.quantile's in the last bit: an end on a tie of the report's 4-decimal
    # rounding may then round either way (1e-4).
    from scipy import stats

    ci = stats.bootstrap((d,), np.mean, n_resamples=n_boot, confidence_level=level,
                         method="percentile", vectorized=True, rng=rng).confidence_interval
    return float(ci.low), float(ci.high)


def _delta(seed_diffs: list[tuple[int, float]], rng: np.random.Generator,
           n_boot: int) -> dict[str, Any]:
    if not seed_diffs:
        return {"episodes": 0, "mean": None, "ci95": None, "lower": 0, "higher": 0,
                "equal": 0, "higher_seeds": [], "measurable": False}
    diffs = [d for _, d in seed_diffs]
    lo, hi = bootstrap_mean_ci(diffs, rng, n_boot)
    return {"episodes": len(diffs), "mean": round(float(np.mean(diffs)), 4),
            "ci95": [round(lo, 4), round(hi, 4)],
            "lower": sum(1 for d in diffs if d < -EQUAL_TOL),
            "higher": sum(1 for d in diffs if d > EQUAL_TOL),
            "equal": sum(1 for d in diffs if abs(d) <= EQUAL_TOL),
            "higher_seeds": [s for s, d in seed_diffs if d > EQUAL_TOL],
            "measurable": bool(len(diffs) >= MIN_PAIRS and (lo > 0.0 or hi < 0.0))}


def paired_comparison(baseline: Sequence[Mapping[str, Any]], other: Sequence[Mapping[str, Any]],
                      *, against: str = "nominal", seed: int = 0,
                      n_boot: int = N_BOOT) -> dict[str, Any]:
    """Compares the episodes of ``other`` with those of ``baseline`` that share a seed.

    Each episode is a mapping with ``seed``, ``success``, ``peak_force_n`` and
    ``sim_time_s`` (the rows :func:`bt_assembly.suites.episode.run_episode` returns).
    Returns a JSON-ready mapping (module docstring) with a one-line ``summary``."""
    base = {int(e["seed"]): e for e in baseline}
    pairs = [(base[int(e["seed"])], e) for e in other if int(e["seed"]) in base]
    rng = np.random.default_rng(seed)
    both = sum(1 for b, o in pairs if b["success"] and o["success"])
    only_base = sum(1 for b, o in pairs if b["success"] and not o["success"])
    only_this = sum(1 for b, o in pairs if o["success"] and not b["success"])
    p = sign_test_p(only_this, only_base + only_this)
    measured = [(b, o) for b, o in pairs if not b.get("crash") and not o.get("crash")]
    force = _delta([(int(o["seed"]), float(o["peak_force_n"]) - float(b["peak_force_n"]))
                    for b, o in measured], rng, n_boot)
    time = _delta([(int(o["seed"]), float(o["sim_time_s"]) - float(b["sim_time_s"]))
                   for b, o in measured if b["success"] and o["success"]], rng, n_boot)
    out: dict[str, Any] = {
        "against": against, "episodes": len(pairs),
        "excluded_crashed": len(pairs) - len(measured),
        "success": {"both": both, "only_baseline": only_base, "only_this": only_this,
                    "neither": len(pairs) - both - only_base - only_this,
                    "sign_test_p": round(p, 4), "measurable": p < 0.05},
        "peak_force_delta_n": force, "time_delta_s": time,
    }
    out["summary"] = summary_line(out)
    return out


def _word(delta: Mapping[str, Any], unit: str, lower: str, higher: str) -> str:
    if delta["mean"] is None:
        return f"no pairs for {unit}"
    lo, hi = delta["ci95"]
    what = "no measurable change"
    if delta["measurable"]:
        what = lower if hi < 0 else higher
    return f"{what} ({delta['mean']:+.3f} {unit}, 95 % CI {lo:+.3f} to {hi:+.3f})"


def summary_line(cmp: Mapping[str, Any]) -> str:
    """``success +2/-0 (p 0.5), peak force lower (-0.51 N, ...), time no measurable ...``."""
    s = cmp["success"]
    return (f"vs {cmp['against']} on {cmp['episodes']} seeds: success +{s['only_this']}/"
            f"-{s['only_baseline']} (sign test p {s['sign_test_p']:.3g}); peak force "
            + _word(cmp["peak_force_delta_n"], "N", "lower", "higher") + "; time to insert "
            + _word(cmp["time_delta_s"], "s", "shorter", "longer"))


__all__ = ["bootstrap_mean_ci", "paired_comparison", "sign_test_p", "summary_line"]
