"""``bt-assembly adapt``: the search, the optional residual, the held-out verdict, the folder.

:func:`adapt` runs, for one suite row:

1. stage 1, the parameter search (:mod:`bt_assembly.adapt.study`) on the row's tuning seeds;
2. when the best feasible trial beats the nominal on those seeds and ``residual`` steps are
   asked for, stage 2: a residual policy trained (or fine-tuned from ``init``) by
   :func:`bt_assembly.learn.train.train` on the tuned tree and gains, on the same row;
3. the paired comparison on the held-out seeds (none of them a tuning seed) of the adapted
   skill against the nominal (:mod:`bt_assembly.adapt.verdict`).

It writes into the output folder ``study.db``, ``pareto.png``, ``report.md`` and
``report.json`` always, and ``overlay.yaml`` (with ``policy.npz`` where stage 2 ran and
won) only when the adapted skill beat the nominal on the held-out seeds: a folder without
``overlay.yaml`` is not an adapted skill (:mod:`bt_assembly.suites.adapted`), and a stale
one from an earlier run is removed first.
"""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import dataclass
from typing import Any

import yaml

from bt_assembly.adapt.space import build_space
from bt_assembly.adapt.study import (
    STUDY_FILE,
    Episodes,
    Row,
    best_feasible,
    completed,
    nominal_trial,
    open_study,
    pooled,
    run_study,
    tasks_all,
    tasks_for,
)
from bt_assembly.adapt.verdict import judge
from bt_assembly.atomic import atomic_write_text
from bt_assembly.errors import ConfigError
from bt_assembly.paths import resource_root
from bt_assembly.skills.overlay import overlay_from_mapping
from bt_assembly.suites.adapted import OVERLAY_FILE, POLICY_FILE


@dataclass
class AdaptResult:
    """What :func:`adapt` decided: ``shipped`` (the folder holds an adapted skill), the
    report (JSON-ready) and the files written."""

    shipped: bool
    report: dict[str, Any]
    files: list[str]


def _rel(path: str) -> str:
    """``path`` under the resource root as a relative path (else absolute)."""
    root = os.path.realpath(resource_root())
    real = os.path.realpath(path)
    return os.path.relpath(real, root) if real.startswith(root + os.sep) else real


def load_row(suite_file: str, scenario: str, tuning: int, heldout: int) -> tuple[Any, Row]:
    """The suite and the :class:`Row` of ``scenario`` with its first ``tuning`` tuning and
    ``heldout`` held-out seeds."""
    from bt_assembly.suites.suite import find_suite, load_suite

    suite = load_suite(find_suite(suite_file))
    sc = suite.get(scenario)
    tun, held = sc.adapt_seeds(tuning, heldout)
    return suite, Row(suite.file, sc.name, suite.tree, suite.gains, sc.scenario().values,
                      tun, held, {"tree": _rel(suite.tree), "gains": _rel(suite.gains)})


def load_rows(suite_file: str, scenarios: str, tuning: int,
              heldout: int) -> tuple[Any, list[Row]]:
    """The suite and the rows of ``scenarios`` (one name, or several joined by commas: a
    generalist tuned on their union), each with its first ``tuning`` tuning and ``heldout``
    held-out seeds."""
    names = [n.strip() for n in scenarios.split(",")]
    if not all(names) or len(set(names)) != len(names):
        raise ConfigError(f"{scenarios!r}: expected distinct row names joined by commas",
                          field="--scenario")
    loaded = [load_row(suite_file, n, tuning, heldout) for n in names]
    return loaded[0][0], [r for _, r in loaded]


def _per(rows: list[Row], what: Any) -> Any:
    """``what(row)`` for one row, else ``{name: what(row)}``."""
    return what(rows[0]) if len(rows) == 1 else {r.name: what(r) for r in rows}


def train_residual(row: Row, conditions: dict[str, Any], overlay_path: str, out: str,
                   steps: int, init: str | None, progress: bool) -> str:
    """Stage 2: trains a residual on the overlaid tree and gains on the row's conditions
    (sampled per episode from seeds apart from the held-out ones); returns its policy
    file."""
    from bt_assembly.learn.train import train
    from bt_assembly.learn.train_config import TrainConfig

    cfg = TrainConfig(env_kwargs={"task": "assembly", "tree": row.tree,
                                  "overrides": conditions, "overlay": overlay_path},
                      total_steps=steps, learning_starts=min(1000, max(1, steps // 5)),
                      eval_every=max(1, steps // 2), eval_episodes=5,
                      checkpoint_every=steps, eval_seeds_base=7_000_000,
                      save_replay_buffer=False)
    res = train(cfg, os.path.join(out, "stage2"), resume=os.path.isdir(
        os.path.join(out, "stage2", "checkpoints")), progress=progress, init=init)
    return os.fspath(res.policy_path)


def adapt(suite_file: str, scenario: str, out: str, *, trials: int = 20, episodes: int = 10,
          heldout: int = 50, workers: int = 1, ray: str | None = None,
          residual: int = 0, space: str | None = None, init: str | None = None,
          seed: int = 0, progress: bool = False) -> AdaptResult:
    """Adapts the skill to one suite row, or to the union of several (``scenario`` names
    joined by commas; module docstring)."""
    from bt_assembly.adapt.plots import pareto_plot
    from bt_assembly.adapt.verdict import markdown

    suite, rows = load_rows(suite_file, scenario, episodes, heldout)
    row, name = rows[0], "+".join(r.name for r in rows)
    if residual and len(rows) > 1:
        raise ConfigError("stage 2 trains on one row; give one --scenario with --residual",
                          field="--residual")
    dims = build_space(row.tree, row.gains, space)
    os.makedirs(out, exist_ok=True)
    stale = os.path.join(out, OVERLAY_FILE)
    for file in (OVERLAY_FILE, POLICY_FILE):  # only a won run leaves an adapted skill here
        if os.path.exists(os.path.join(out, file)):
            os.remove(os.path.join(out, file))
    meta = {"suite": _rel(suite.file), "scenario": name,
            "tuning_seeds": _per(rows, lambda r: r.tuning_seeds),
            "space": [d.text() for d in dims], "tree": row.base["tree"],
            "gains": row.base["gains"]}
    study = open_study(out, f"adapt-{suite.name}-{name}", meta, seed)
    t0 = time.perf_counter()
    before = float(study.user_attrs.get("wall_s", study.user_attrs.get("wall_before_s", 0.0)))

    def count_wall(_: Any) -> None:  # stage 1's wall time, over the runs that resumed it
        study.set_user_attr("wall_s", before + time.perf_counter() - t0)

    warm = tasks_for(row, None, row.tuning_seeds[:1], "warm")
    with Episodes(workers, ray, warm) as eps:
        run_study(study, rows, dims, trials, eps, progress=progress, on_trial=count_wall)
        stage1_s = float(study.user_attrs.get("wall_s", before))
        files = [os.path.join(out, STUDY_FILE)]
        files.append(pareto_plot(completed(study), min(r.force_limit for r in rows),
                                 os.path.join(out, "pareto.png")))
        nom, best = nominal_trial(study), best_feasible(study)
        report: dict[str, Any] = {
            "suite": _rel(suite.file), "scenario": name,
            "conditions": _per(rows, lambda r: suite.get(r.name).conditions_json()),
            "force_limit_n": min(r.force_limit for r in rows), "tree": row.base["tree"],
            "gains": row.base["gains"], "tuning_seeds": meta["tuning_seeds"],
            "heldout_seeds": _per(rows, lambda r: r.heldout_seeds), "space": meta["space"],
            "trials": len(completed(study)), "stage1_wall_s": round(stage1_s, 1),
            "workers": workers, "ray": ray,
            "feasible_trials": sum(1 for t in completed(study)
                                   if all(c <= 0 for c in t.user_attrs["constraints"])),
            "nominal_tuning": _attrs(nom), "best_trial": None if best is None else best.number,
            "best_tuning": _attrs(best), "stage2": None, "heldout": None}
        beats = best is not None and nom is not None and best.number != nom.number and (
            tuple(best.values) < tuple(nom.values)
            or not all(c <= 0 for c in nom.user_attrs["constraints"]))
        shipped = False
        if not beats:
            report["verdict"] = ("not shipped: no feasible trial beat the nominal on the "
                                 "tuning seeds")
        else:
            ov = overlay_from_mapping(best.user_attrs["overlay"], os.path.join(out,
                                                                               OVERLAY_FILE))
            report["overlay"] = ov.as_data()
            arms = {"nominal": (None, "none"), "stage1": (ov, "none")}
            if residual:
                cand = os.path.join(out, "stage2", "tuned_overlay.yaml")
                os.makedirs(os.path.dirname(cand), exist_ok=True)
                atomic_write_text(cand, yaml.safe_dump(ov.as_data(), sort_keys=False))
                t2 = time.perf_counter()
                policy = train_residual(row, suite.get(row.name).conditions_json(), cand, out,
                                        residual, init, progress)
                report["stage2"] = {"steps": residual, "init": init, "policy": policy,
                                    "wall_s": round(time.perf_counter() - t2, 1)}
                arms["stage2"] = (ov, policy)
            runs = {k: eps.run(tasks_all(rows, o, True, k, p),
                               f"held-out {k}" if progress else None)
                    for k, (o, p) in arms.items()}
            held = {k: pooled(rows, r) for k, r in runs.items()}
            shipped, pick, verdict = judge(runs, held)
            report["heldout"] = {"metrics": held, "verdict_detail": verdict, "picked": pick}
            report["verdict"] = verdict["line"]
            if shipped:
                if pick == "stage2":
                    shutil.copyfile(arms["stage2"][1], os.path.join(out, POLICY_FILE))
                    files.append(os.path.join(out, POLICY_FILE))
                atomic_write_text(stale, "# bt-assembly adapt: what changed against the tree "
                                  "and gains in base (bt_assembly/skills/overlay.py)\n"
                                  + yaml.safe_dump(ov.as_data(), sort_keys=False))
                files.append(stale)
    report["shipped"] = shipped
    from bt_assembly.suites.report import report_json

    atomic_write_text(os.path.join(out, "report.json"), report_json(report))
    atomic_write_text(os.path.join(out, "report.md"), markdown(report))
    files += [os.path.join(out, "report.json"), os.path.join(out, "report.md")]
    return AdaptResult(shipped, report, files)


def _attrs(t: Any) -> dict[str, Any] | None:
    if t is None:
        return None
    keep = ("episodes", "successes", "failure_rate", "median_time_s", "p95_peak_force_n",
            "unsafe", "nominal")
    return {"trial": t.number, **{k: t.user_attrs.get(k) for k in keep}}


def check_out(out: str) -> None:
    """``--out`` is a folder (or can be one)."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise ConfigError(f"{out} exists and is not a folder", field="--out")


__all__ = ["AdaptResult", "adapt", "check_out", "load_row", "load_rows", "train_residual"]
