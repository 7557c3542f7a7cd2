"""``bt-assembly train``: residual policy training from a preset (``policies/<name>.yaml``)."""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from typing import TYPE_CHECKING, Any

import numpy as np

from bt_assembly.argtypes import int_range
from bt_assembly.reader import check_writable

if TYPE_CHECKING:
    from bt_assembly.learn.train import TrainResult

MAX_STEPS = 10**10
"""Most env steps ``--steps`` takes."""

MAX_ENVS = 256
"""Most env processes ``--n-envs`` takes (``bt_assembly.learn.train_config.MAX_ENVS``)."""


class ZeroPolicy:
    """The nominal controller as a 'model': the zero residual action (relative mode)."""

    def predict(self, obs: Any, deterministic: bool = True) -> tuple[np.ndarray, None]:
        """The zero action (24,) for any observation, with no recurrent state (sb3's ``predict``
        signature)."""
        return np.zeros(24, np.float32), None


def add_subcommands(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Registers ``train``, ``curves`` and ``audit`` (each sets ``func``)."""
    p = sub.add_parser("train", help="train a residual policy with sbx (SAC or CrossQ)")
    p.add_argument("--config", required=True,
                   help="preset name or YAML (policies/paper.yaml, policies/fast.yaml)")
    p.add_argument("--steps", type=int_range(1, MAX_STEPS), default=None,
                   help="env steps, 1 to 10**10 (default: the config's; with --resume, the "
                        "run's own)")
    p.add_argument("--out", default=None, help="output directory (default runs/train/<name>)")
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint")
    p.add_argument("--env", default=None, help="override env_id (e.g. bt_assembly/Align-v0)")
    p.add_argument("--n-envs", type=int_range(1, MAX_ENVS), default=None, metavar="N",
                   help="envs collecting experience, each in its own process when N > 1 "
                        f"(1 to {MAX_ENVS}; default: the config's n_envs, with --resume the "
                        "run's own)")
    p.add_argument("--init", default=None, metavar="POLICY",
                   help="start the actor from a compact policy (.npz, e.g. "
                        "policies/shipped/policy.npz) and fine-tune it; its sizes, "
                        "observation and actions must fit the config (not with --resume)")
    p.add_argument("--no-nominal", action="store_true",
                   help="skip evaluating the nominal controller on the eval seeds")
    p.add_argument("--json", action="store_true",
                   help="print the result as one JSON object on stdout (no progress bar; "
                        "the other lines go to stderr)")
    p.set_defaults(func=cmd_train)
    c = sub.add_parser("curves", help="plot the training curves of several runs on one figure",
                       description="Success rate and mean return against env steps of each "
                       "run (a training directory or its eval.jsonl, optionally LABEL=PATH), "
                       "with the nominal controller's values on the same seeds (--nominal, "
                       "else the nominal.json beside the first run's eval.jsonl). Compare "
                       "only runs that evaluated the same seeds.")
    c.add_argument("runs", nargs="+", metavar="[LABEL=]RUN")
    c.add_argument("-o", "--out", required=True, help="output PNG")
    c.add_argument("--nominal", default=None, help="nominal.json of the eval seeds")
    c.add_argument("--diagnostics", action="store_true",
                   help="add the entropy coefficient and critic loss of each run (training "
                        "directories) from its TensorBoard log")
    c.set_defaults(func=cmd_curves)
    a = sub.add_parser("audit", help="compare a run's critic Q values with the returns in its "
                       "replay buffer, checkpoint by checkpoint",
                       description="For every checkpoint of a training directory: the median "
                       "critic estimate Q(s, a) on transitions collected before it, the median "
                       "observed discounted return of the same transitions (those of the "
                       "last --window env steps before it), their difference "
                       "(over-estimation), Q(s, pi(s)), the share of saturated action "
                       "components and the entropy coefficient. Needs the replay buffer kept "
                       "with the newest checkpoint.")
    a.add_argument("run", help="training directory (bt-assembly train --out)")
    a.add_argument("--samples", type=int_range(1, 10**6), default=4000,
                   help="transitions sampled per checkpoint (1 to 10**6, default 4000)")
    a.add_argument("--window", type=int_range(0, MAX_STEPS), default=5000,
                   help="sample the transitions of the last N env steps before each "
                        "checkpoint (default 5000; 0: all before it)")
    a.add_argument("--seed", type=int_range(0, 2**32 - 1), default=0,
                   help="seed of the sampling (default 0)")
    a.add_argument("--json", action="store_true", help="print the rows as JSON")
    a.set_defaults(func=cmd_audit)


def _default_label(path: str) -> str:
    """A run's directory name (also for ``<dir>/eval.jsonl``)."""
    p = os.path.normpath(path)
    if not os.path.isdir(p) and os.path.basename(p) == "eval.jsonl":
        p = os.path.dirname(p) or p
    return os.path.basename(p) or path


def _eval_log(path: str) -> str:
    return os.path.join(path, "eval.jsonl") if os.path.isdir(path) else path


def _read_nominal(path: str) -> dict[str, Any]:
    """A ``nominal.json`` (through :func:`bt_assembly.reader.read_json`): an object whose
    ``success_rate`` is a number or null and ``mean_return`` a number."""
    from bt_assembly.errors import ConfigError
    from bt_assembly.reader import read_json

    data = read_json(path)
    ok = isinstance(data, dict) and all(
        isinstance(data.get(k), (int, float)) and not isinstance(data.get(k), bool)
        or (k == "success_rate" and data.get(k) is None) for k in ("success_rate", "mean_return"))
    if not ok:
        raise ConfigError("not a nominal baseline (expected an object with the numbers "
                          "'success_rate' and 'mean_return')", file=path)
    return data


def cmd_curves(args: argparse.Namespace) -> int:
    """``bt-assembly curves``: exit 0, or 2 (a one-line error) for a missing or malformed
    log."""
    from bt_assembly.errors import ConfigError
    from bt_assembly.learn.curves import plot_training_curves

    runs: dict[str, str] = {}
    for item in args.runs:
        label, eq, path = item.partition("=")
        if not eq or not label or os.path.exists(item):
            label, path = _default_label(item), item
        log = _eval_log(path)
        if not os.path.isfile(log):
            raise ConfigError(f"{log}: no eval log (a training directory holds eval.jsonl)",
                              field="runs")
        if label in runs:
            raise ConfigError(f"{label!r} is given twice (name the runs: LABEL=PATH)",
                              field="runs")
        runs[label] = log
    check_writable(args.out, "-o", make_parents=False)
    nominal_file = args.nominal
    if nominal_file is None:
        guess = os.path.join(os.path.dirname(next(iter(runs.values()))), "nominal.json")
        nominal_file = guess if os.path.isfile(guess) else None
    nominal = None
    if nominal_file is not None:
        nominal = _read_nominal(nominal_file)
    diagnostics = _diagnostics(runs) if args.diagnostics else None
    try:
        out = plot_training_curves(
            runs, args.out, None if nominal is None else nominal.get("success_rate"),
            None if nominal is None else nominal.get("mean_return"), diagnostics=diagnostics)
    except ConfigError:
        raise  # a malformed log: already names its file and line
    except ValueError as exc:
        raise ConfigError(str(exc), field="runs") from None
    print(f"wrote {out}")
    return 0


def _diagnostics(runs: dict[str, str]) -> dict[str, Any]:
    """The learner's TensorBoard scalars of each run (``{label: eval.jsonl}``), read from the
    ``log_dir`` its ``config.yaml`` names; the critic loss in the env's reward units (divided
    by ``reward_scale`` squared)."""
    from bt_assembly.errors import ConfigError
    from bt_assembly.learn.curves import read_training_scalars
    from bt_assembly.learn.train_config import TrainConfig

    out = {}
    for label, log in runs.items():
        run_dir = os.path.dirname(log) or "."
        cfg_path = os.path.join(run_dir, "config.yaml")
        if not os.path.isfile(cfg_path):
            raise ConfigError(f"{run_dir}: no config.yaml (--diagnostics needs training "
                              "directories)", field="runs")
        cfg = TrainConfig.from_yaml(cfg_path)
        scalars = read_training_scalars(os.path.join(run_dir, cfg.log_dir))
        # a run with reward_scale fits scaled rewards: its critic loss back in env units
        k = 1.0 / cfg.reward_scale**2
        scalars["train/critic_loss"] = [(st, v * k) for st, v in scalars["train/critic_loss"]]
        out[label] = scalars
    return out


def cmd_audit(args: argparse.Namespace) -> int:
    """``bt-assembly audit``: exit 0, or 2 (a one-line error) for a run without checkpoints or
    replay buffer."""
    from bt_assembly.errors import ConfigError
    from bt_assembly.learn.critic_audit import audit_run, format_audit

    if not os.path.isdir(args.run):
        raise ConfigError(f"{args.run}: not a training directory", field="run")
    rows = audit_run(args.run, samples=args.samples, window=args.window,
                     rng=np.random.default_rng(args.seed))
    if args.json:
        print(json.dumps([r.to_dict() for r in rows]))
    else:
        print(format_audit(rows))
    return 0


def train_summary(result: TrainResult) -> str:
    """The lines ``bt-assembly train`` ends with (a :class:`~bt_assembly.learn.train.TrainResult`
    for a person): the steps, the time and the folder, then the best evaluation and the policy
    exported from it."""
    resumed = f", resumed from step {result.resumed_from}" if result.resumed_from else ""
    lines = [f"trained: {result.num_timesteps} env steps in {result.wall_s:.1f} s into "
             f"{result.out_dir}{resumed}"]
    success = ("n/a" if result.best_success_rate is None
               else f"{result.best_success_rate:.2f}")
    lines.append(f"  best: step {result.best_step}, eval success {success}, mean return "
                 f"{result.best_mean_return:.1f} ({len(result.evals)} evaluation(s))")
    lines.append(f"  policy: {result.policy_path} (model {result.best_model_path})")
    return "\n".join(lines)


def train_result_json(result: TrainResult, nominal: dict[str, Any] | None = None,
                      resume_command: str | None = None) -> dict[str, Any]:
    """``bt-assembly train --json``'s object: every field of the
    :class:`~bt_assembly.learn.train.TrainResult` (paths as strings, ``evals`` the evaluation
    rows), the nominal controller's evaluation on the eval seeds (``nominal``, or null) and,
    after a stop, the command that continues the run (``resume_command``, else null)."""
    from dataclasses import fields

    from bt_assembly.learn.train_config import to_plain

    out: dict[str, Any] = {}
    for f in fields(result):
        value = getattr(result, f.name)
        out[f.name] = str(value) if isinstance(value, os.PathLike) else to_plain(value)
    out["nominal"] = to_plain(nominal)
    out["resume_command"] = resume_command
    return out


def cmd_train(args: argparse.Namespace) -> int:
    """Trains; the nominal controller is evaluated on the eval seeds once (at the first
    evaluation, or read back from ``nominal.json`` on resume) and ``curve.png`` is redrawn
    after every evaluation, so a long run can be watched. Exit code 0, or 128 + the signal
    number when SIGINT/SIGTERM stopped it early (a checkpoint was written: ``--resume``)."""
    import signal

    import bt_assembly.learn.envs  # noqa: F401  (registers the env ids)
    from bt_assembly.atomic import atomic_write_text
    from bt_assembly.learn.curves import plot_training_curve
    from bt_assembly.learn.evaluation import evaluate
    from bt_assembly.learn.presets import load_preset
    from bt_assembly.learn.train import train
    from bt_assembly.learn.train_envs import build_env

    if args.init is not None and not args.resume:  # (train refuses --init with --resume)
        from bt_assembly.learn.artefact import CompactPolicy

        CompactPolicy.load(args.init)  # a missing or corrupt file fails before any env starts
    overrides: dict[str, Any] = {"env_id": args.env} if args.env else {}
    name = os.path.splitext(os.path.basename(str(args.config)))[0]
    out = args.out or os.path.join("runs", "train", name)
    saved = os.path.join(out, "config.yaml")
    saved_cfg = None
    if args.resume and os.path.exists(saved):
        from bt_assembly.learn.train_config import TrainConfig

        saved_cfg = TrainConfig.from_yaml(saved)
    n_envs = args.n_envs
    if n_envs is None and saved_cfg is not None:
        n_envs = saved_cfg.n_envs  # the run's own, as for the step target
    if n_envs is not None:
        overrides["n_envs"] = n_envs
    cfg = load_preset(args.config, overrides or None)
    check_writable(out, "--out", folder=True)
    nominal_path = os.path.join(out, "nominal.json")
    nominal: dict[str, Any] | None = None
    if args.resume and not args.no_nominal and os.path.exists(nominal_path):
        nominal = _read_nominal(nominal_path)

    def nominal_baseline() -> dict[str, Any] | None:
        nonlocal nominal
        if nominal is None and not args.no_nominal:
            env = build_env(cfg, None)
            try:
                nominal = evaluate(ZeroPolicy(), env, cfg.eval_episodes, cfg.eval_seeds_base)
            finally:
                env.close()
            atomic_write_text(nominal_path, json.dumps(nominal))
        return nominal

    def redraw(_row: dict[str, Any] | None = None, with_nominal: bool = True) -> None:
        base = nominal_baseline() if with_nominal else nominal
        plot_training_curve(os.path.join(out, "eval.jsonl"), os.path.join(out, "curve.png"),
                            nominal_success=None if base is None else base["success_rate"],
                            nominal_return=None if base is None else base["mean_return"])

    steps = args.steps
    if steps is None and saved_cfg is not None:
        steps = saved_cfg.total_steps  # the run's own target
    result = train(cfg, out, steps=steps, resume=args.resume, on_eval=redraw, init=args.init,
                   progress=not args.json)
    try:  # after a stop, no nominal evaluation: the process was asked to end
        redraw(with_nominal=result.interrupted is None)
    except Exception as exc:  # noqa: BLE001 - the run itself is saved; say so and go on
        print(f"warning: could not draw {os.path.join(out, 'curve.png')}: {exc}",
              file=sys.stderr)
    resume_cmd = None
    if result.interrupted is not None:
        again = ["--config", args.config, "--out", out, "--resume"]
        if args.env:
            again[2:2] = ["--env", args.env]
        if cfg.n_envs != 1:
            again += ["--n-envs", str(cfg.n_envs)]
        if args.no_nominal:
            again.append("--no-nominal")
        resume_cmd = "bt-assembly train " + shlex.join(str(a) for a in again)
    if args.json:
        print(json.dumps(train_result_json(result, nominal, resume_cmd)))
    else:
        print(train_summary(result))
    if nominal is not None:
        print(f"nominal on the eval seeds: success {nominal['success_rate']}, "
              f"mean return {nominal['mean_return']:.1f}",
              file=sys.stderr if args.json else sys.stdout)
    if result.interrupted is not None:
        print(f"interrupted by {result.interrupted} at step {result.num_timesteps} of "
              f"{steps or cfg.total_steps}; continue with: {resume_cmd}",
              file=sys.stderr if args.json else sys.stdout)
        return 128 + int(signal.Signals[result.interrupted])
    return 0
