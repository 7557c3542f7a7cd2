"""The fast skill's own tip speeds in contact, per leaf: what the wide residual authority
(``relative_wide``, :mod:`bt_assembly.learn.residual`) is sized against.

Runs nominal episodes of ``trees/assembly.yaml`` (seeds ``0 .. N-1`` of the paper's
conditions, or of a scenario with ``KEY=VALUE`` overrides, ``KEY=LO,HI`` for a range) and
records, at the end of every policy period of every action leaf, the tip's linear and angular
speed (task frame) and the period's mean push (``-F_z``). A period counts as *in contact* when
its mean push exceeds ``--push`` (1 N). Printed per leaf (``class:name``): periods, periods
in contact, and the median / p90 / p99 over the contact periods of the linear speed [m/s], the
angular speed [rad/s] and the push [N]; ``--json`` prints the same as one JSON object.

Usage::

    python bench/contact_speeds.py 10
    python bench/contact_speeds.py 10 detector_pos_err_m=0.0008,0.002 \\
        detector_yaw_err_rad=0.01,0.03        # the spiral search (hard/detector_error_large)
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np


def _value(text: str) -> float | list[float]:
    parts = [float(x) for x in text.split(",")]
    return parts[0] if len(parts) == 1 else parts


def measure(episodes: int, overrides: dict[str, Any], push_n: float = 1.0) -> dict[str, Any]:
    """``{leaf: statistics}`` over ``episodes`` nominal episodes (see the module docstring)."""
    from bt_assembly.paths import resource
    from bt_assembly.sim.scenario import default_scenario
    from bt_assembly.skills.actions import ControlAction
    from bt_assembly.skills.runner import Runner

    rows: dict[str, list[tuple[float, float, float]]] = {}
    step = ControlAction.step

    def recording_step(self: ControlAction) -> Any:
        status = step(self)
        ctx = self.context
        obs = ctx.loop.last_obs
        if obs is not None:
            rows.setdefault(f"{type(self).__name__}:{self.name}", []).append(
                (float(np.linalg.norm(obs.twist[:3])), float(np.linalg.norm(obs.twist[3:])),
                 -float(ctx.period.wrench_mean[2])))
        return status

    ControlAction.step = recording_step  # type: ignore[method-assign]
    try:
        scenario = default_scenario().with_overrides(overrides)
        for seed in range(episodes):
            Runner(str(resource("trees", "assembly.yaml")), scenario, seed,
                   str(resource("controllers", "nominal.yaml")), policies={},
                   history_len=4).run()
    finally:
        ControlAction.step = step  # type: ignore[method-assign]

    def pct(x: np.ndarray) -> list[float] | None:
        return [round(float(np.percentile(x, q)), 4) for q in (50, 90, 99)] if len(x) else None

    out: dict[str, Any] = {}
    for leaf, values in sorted(rows.items()):
        a = np.array(values)
        c = a[a[:, 2] > push_n]
        out[leaf] = {"periods": len(a), "contact_periods": len(c),
                     "lin_m_s": pct(c[:, 0]), "rot_rad_s": pct(c[:, 1]),
                     "push_n": pct(c[:, 2])}
    return out


def main(argv: list[str] | None = None) -> int:
    """Command line (the module docstring); returns the exit status."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("episodes", type=int, help="nominal episodes (seeds 0 .. N-1)")
    ap.add_argument("overrides", nargs="*", help="scenario KEY=VALUE or KEY=LO,HI")
    ap.add_argument("--push", type=float, default=1.0, help="mean push that counts as "
                    "contact [N] (default 1)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    overrides: dict[str, Any] = {}
    for item in args.overrides:
        key, sep, text = item.partition("=")
        if not sep:
            ap.error(f"override {item!r} is not KEY=VALUE")
        try:
            overrides[key] = _value(text)
        except ValueError:
            ap.error(f"override {item!r}: {text!r} is not a number or LO,HI")
    stats = measure(args.episodes, overrides, args.push)
    if args.json:
        print(json.dumps(stats, indent=1))
        return 0
    print(f"{'leaf':36s} {'periods':>7s} {'contact':>7s}  lin m/s p50/p90/p99   "
          f"rot rad/s p50/p90/p99   push N p50/p90/p99")
    for leaf, s in stats.items():
        def f(v: list[float] | None) -> str:
            return "-" if v is None else " / ".join(f"{x:g}" for x in v)
        print(f"{leaf:36s} {s['periods']:7d} {s['contact_periods']:7d}  {f(s['lin_m_s']):22s} "
              f"{f(s['rot_rad_s']):24s} {f(s['push_n'])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
