"""Stage 1 of ``bt-assembly adapt``: the parameter search (Optuna, multi-objective).

Every trial is one point of the search space (:mod:`bt_assembly.adapt.space`) written as an
overlay and run on the same paired tuning seeds of one suite row, the episodes in parallel
(one local pool, or one Ray session, for the whole study: :class:`Episodes`). Objectives,
both minimised: the failure rate and the median simulated time to insert over the
successes (the row's time budget when none succeeded). Constraints (``constraints_func``,
feasible when every value is <= 0): the unsafe episodes (read from the records' ``safe``
field, :mod:`bt_assembly.suites.episode`, so the suites' safety rule is the search's) and
the p95 peak force minus the row's force limit. The first trial is the shipped nominal
(``enqueue_trial``). The sampler is Optuna's TPE with a seeded generator (multivariate, 8
random start-up trials after the nominal).

The study lives in ``study.db`` (SQLite) in the output folder: a killed run resumes there
(a trial that was running when it died is marked failed and not counted), and
``optuna-dashboard sqlite:///DIR/study.db`` opens it. The study's user attributes hold the
row, the tuning seeds and the space; a resume with another row, seeds or space is refused.
"""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bt_assembly.adapt.space import Dim, nominal_values, overlay_of
from bt_assembly.errors import ConfigError

STUDY_FILE = "study.db"


def _has_set_constraint() -> bool:
    import optuna

    return hasattr(optuna.trial.Trial, "set_constraint")


SET_CONSTRAINT = _has_set_constraint()
"""Whether this Optuna takes a trial's constraints from ``Trial.set_constraint`` (5.0 on)
rather than the sampler's ``constraints_func``."""


def metrics(records: Sequence[dict[str, Any]], force_limit: float,
            time_budget: float) -> dict[str, Any]:
    """A batch's objectives and constraints: ``failure_rate``, ``median_time_s`` (over the
    successes; ``time_budget`` when none), ``p95_peak_force_n``, ``unsafe`` (records whose
    ``safe`` is false), ``successes``, ``episodes``, and ``successes_by_seed``."""
    n = len(records)
    ok = [r for r in records if r["success"]]
    times = [float(r["sim_time_s"]) for r in ok]
    peaks = [float(r["peak_force_n"]) for r in records]
    return {"episodes": n, "successes": len(ok),
            "failure_rate": 1.0 - len(ok) / n if n else 1.0,
            "median_time_s": float(np.median(times)) if times else float(time_budget),
            "p95_peak_force_n": float(np.percentile(peaks, 95)) if peaks else 0.0,
            "unsafe": sum(1 for r in records if not r["safe"]),
            "force_limit_n": float(force_limit),
            "successes_by_seed": {str(r["seed"]): bool(r["success"]) for r in records}}


def pooled(rows: Sequence[Row], records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """:func:`metrics` of a batch over one row, or pooled over several (the union a
    generalist is tuned on): the failure rate and median time over every episode, the
    unsafe episodes summed, and as ``p95_peak_force_n``/``force_limit_n`` those of the row
    whose p95 lies highest against its own limit (the constraint holds when it holds for
    every row); ``per_row`` gives each row's own numbers."""
    if len(rows) == 1:
        return metrics(records, rows[0].force_limit, rows[0].time_budget)
    per = {row.name: metrics([r for r in records if r["scenario"] == row.name],
                             row.force_limit, row.time_budget) for row in rows}
    m = metrics(records, min(r.force_limit for r in rows), max(r.time_budget for r in rows))
    worst = max(per.values(), key=lambda x: x["p95_peak_force_n"] - x["force_limit_n"])
    m.update(p95_peak_force_n=worst["p95_peak_force_n"], force_limit_n=worst["force_limit_n"],
             successes_by_seed={f"{r['scenario']}:{r['seed']}": bool(r["success"])
                                for r in records},
             per_row={k: {x: v[x] for x in ("episodes", "successes", "median_time_s",
                                             "p95_peak_force_n", "unsafe")}
                      for k, v in per.items()})
    return m


def feasible(m: dict[str, Any]) -> bool:
    """0 unsafe episodes and the p95 peak force within the limit."""
    return m["unsafe"] == 0 and m["p95_peak_force_n"] <= m["force_limit_n"]


def constraints(m: dict[str, Any]) -> list[float]:
    """The constraint values (<= 0: satisfied): unsafe episodes, p95 force over the limit."""
    return [float(m["unsafe"]), m["p95_peak_force_n"] - m["force_limit_n"]]


@dataclass
class Row:
    """What a trial runs: the suite's files, one row's scenario values and its seeds."""

    suite_file: str
    name: str
    tree: str
    gains: str
    values: dict[str, Any]
    tuning_seeds: list[int]
    heldout_seeds: list[int]
    base: dict[str, str] = field(default_factory=dict)

    @property
    def force_limit(self) -> float:
        """The row's force limit [N]."""
        return float(self.values["force_limit_n"])

    @property
    def time_budget(self) -> float:
        """The row's time budget [s]."""
        return float(self.values["time_budget_s"])


class Episodes:
    """Runs batches of episodes on one local pool (``workers`` > 1), in this process, or in
    one Ray session (``ray``), kept open across the study's batches."""

    def __init__(self, workers: int, ray: str | None, warm: Sequence[Any] = ()) -> None:
        self.workers, self.ray, self._pool, self._ray = workers, ray, None, None
        if ray is not None:
            from bt_assembly.suites.ray_backend import RaySession

            self._ray = RaySession(ray, num_cpus=workers if ray == "local" else None)
        elif workers > 1:
            from bt_assembly.suites.pool import LocalPool

            self._pool = LocalPool(workers, warm_tasks=warm)

    def run(self, tasks: Sequence[Any], desc: str | None = None) -> list[dict[str, Any]]:
        """The records of ``tasks``, in task order (with a progress bar on stderr named
        ``desc`` when given)."""
        from tqdm import tqdm

        from bt_assembly.suites.episode import run_episode

        with tqdm(total=len(tasks), desc=desc, file=sys.stderr, disable=desc is None,
                  dynamic_ncols=True) as bar:
            def tick(i: int, r: Any) -> None:
                bar.update(1)

            if self._ray is not None:
                from bt_assembly.suites.ray_backend import run_ray

                return run_ray(tasks, on_result=tick)
            if self._pool is not None:
                return self._pool.run(tasks, on_result=tick)
            out = []
            for t in tasks:
                out.append(run_episode(t))
                bar.update(1)
            return out

    def close(self) -> None:
        """Stops the pool or the Ray session."""
        for backend in (self._pool, self._ray):
            if backend is not None:
                backend.close()

    def __enter__(self) -> Episodes:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def tasks_for(row: Row, overlay: Any, seeds: Sequence[int], label: str,
              policy: str = "none") -> list[Any]:
    """The episode tasks of one overlay on ``seeds`` (``label``: the controller name)."""
    from bt_assembly.suites.episode import EpisodeTask

    data = None if overlay is None else {"data": overlay.as_data(), "file": overlay.file}
    return [EpisodeTask(row.name, label, i, s, row.values, f"{row.suite_file}#{row.name}",
                        row.tree, row.gains, policy, overlay=data)
            for i, s in enumerate(seeds)]


def tasks_all(rows: Sequence[Row], overlay: Any, heldout: bool, label: str,
              policy: str = "none") -> list[Any]:
    """The tasks of one overlay on every row's tuning (or ``heldout``) seeds."""
    return [t for row in rows for t in tasks_for(
        row, overlay, row.heldout_seeds if heldout else row.tuning_seeds, label, policy)]


def suggest(trial: Any, dims: Sequence[Dim]) -> dict[str, Any]:
    """One value per dimension from the trial (its distribution from the dimension)."""
    out: dict[str, Any] = {}
    for d in dims:
        if d.choices is not None:
            out[d.key] = trial.suggest_categorical(d.key, list(d.choices))
        elif d.kind == "int":
            out[d.key] = trial.suggest_int(d.key, int(d.lo), int(d.hi))  # type: ignore[arg-type]
        else:
            out[d.key] = trial.suggest_float(d.key, float(d.lo), float(d.hi),  # type: ignore[arg-type]
                                             log=d.log)
    return out


def _constraints_func(trial: Any) -> list[float]:
    return list(trial.user_attrs.get("constraints", [1.0, 1.0]))


def open_study(out: str, study_name: str, meta: dict[str, Any], seed: int) -> Any:
    """The study in ``out/study.db``: created, or loaded to resume when its ``meta``
    matches; trials left running by a killed run are marked failed."""
    import optuna
    from optuna.trial import TrialState

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = f"sqlite:///{os.path.abspath(os.path.join(out, STUDY_FILE))}"
    # Optuna 5 reads the constraints a trial sets (Trial.set_constraint); before it, the
    # sampler's constraints_func reads them from the trial's attributes
    kw: dict[str, Any] = {} if SET_CONSTRAINT else {"constraints_func": _constraints_func}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        sampler = optuna.samplers.TPESampler(seed=seed, multivariate=True, n_startup_trials=8,
                                             **kw)
    study = optuna.create_study(study_name=study_name, storage=storage, sampler=sampler,
                                directions=["minimize", "minimize"], load_if_exists=True)
    old = study.user_attrs.get("meta")
    if old is None:
        study.set_user_attr("meta", meta)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            study.set_metric_names(["failure_rate", "median_time_s"])
    elif old != meta:
        diff = sorted(k for k in set(old) | set(meta) if old.get(k) != meta.get(k))
        raise ConfigError(f"{os.path.join(out, STUDY_FILE)} holds a study of another "
                          f"{', '.join(diff)}; resume with the same inputs or use another "
                          "--out", field="--out")
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        study._storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
    return study


def completed(study: Any) -> list[Any]:
    """The study's complete trials, in order."""
    from optuna.trial import TrialState

    return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))


def run_study(study: Any, rows: Row | Sequence[Row], dims: Sequence[Dim], trials: int,
              episodes: Episodes, progress: bool = False,
              on_trial: Callable[[Any], None] | None = None) -> None:
    """Runs trials until ``trials`` are complete (the nominal first when none is), each on
    the tuning seeds of ``rows`` (one row, or several pooled: :func:`pooled`)."""
    rows = [rows] if isinstance(rows, Row) else list(rows)
    row = rows[0]
    from optuna.trial import TrialState
    from tqdm import tqdm

    done = completed(study)
    waiting = study.get_trials(deepcopy=False, states=(TrialState.WAITING,))
    if not any(t.user_attrs.get("nominal") for t in done) and not waiting:
        study.enqueue_trial(nominal_values(dims), user_attrs={"nominal": True})
    nominal = nominal_values(dims)

    def objective(trial: Any) -> tuple[float, float]:
        values = suggest(trial, dims)
        ov = overlay_of(dims, values, row.gains, row.base)
        m = pooled(rows, episodes.run(tasks_all(rows, ov, False, f"trial{trial.number}")))
        for k, v in m.items():
            trial.set_user_attr(k, v)
        trial.set_user_attr("constraints", constraints(m))
        if SET_CONSTRAINT:
            for key, value in zip(("unsafe_episodes", "p95_over_limit_n"), constraints(m),
                                  strict=True):
                trial.set_constraint(key, value)
        trial.set_user_attr("nominal", bool(values == nominal))
        trial.set_user_attr("overlay", ov.as_data())
        return m["failure_rate"], m["median_time_s"]

    left = max(0, trials - len(done))
    with tqdm(total=trials, initial=trials - left,
              desc=f"adapt {'+'.join(r.name for r in rows)}", file=sys.stderr,
              disable=not progress, dynamic_ncols=True) as bar:
        while len(completed(study)) < trials:
            study.optimize(objective, n_trials=1, catch=())
            t = study.trials[-1]
            bar.update(1)
            if t.state == TrialState.COMPLETE:
                bar.set_postfix_str(f"last {t.user_attrs['successes']}/"
                                    f"{t.user_attrs['episodes']}, "
                                    f"{t.user_attrs['median_time_s']:.2f} s")
            if on_trial is not None:
                on_trial(t)


def nominal_trial(study: Any) -> Any:
    """The complete trial of the shipped nominal (None if it has not run)."""
    return next((t for t in completed(study) if t.user_attrs.get("nominal")), None)


def best_feasible(study: Any) -> Any:
    """The feasible complete trial with the lowest failure rate, then the lowest median
    time (a point of the feasible Pareto front); None when no trial is feasible."""
    ok = [t for t in completed(study) if all(c <= 0 for c in t.user_attrs["constraints"])]
    return min(ok, key=lambda t: (t.values[0], t.values[1], t.number)) if ok else None


__all__ = ["STUDY_FILE", "Episodes", "Row", "best_feasible", "completed", "constraints",
           "feasible", "metrics", "nominal_trial", "open_study", "pooled", "run_study",
           "suggest", "tasks_all", "tasks_for"]
