"""The ``bt-assembly`` command.

Exit codes (a contract): 0 success, 1 a failed insertion (or a failed expectation), 2 bad
input (malformed YAML, unknown node type, missing model or policy file).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from bt_assembly.argtypes import SEED_MAX, float_range, int_range
from bt_assembly.errors import BtAssemblyError
from bt_assembly.learn.policy_select import load_policies  # also importable from here
from bt_assembly.paths import resource
from bt_assembly.reader import check_writable

if TYPE_CHECKING:
    from bt_assembly.skills.runner import Runner

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def _add_run(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("run", help="run one assembly episode with the YAML tree")
    p.add_argument("--scenario", help="scenario YAML (default: the paper's training conditions)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario field (repeatable), e.g. --set tilt_alpha_rad=0")
    p.add_argument("--tree", default=str(resource("trees", "assembly.yaml")),
                   help="tree YAML (default: trees/assembly.yaml)")
    p.add_argument("--gains", default=str(resource("controllers", "nominal.yaml")),
                   help="controller gain YAML (default: controllers/nominal.yaml)")
    p.add_argument("--policy", default="auto",
                   help="residual policy .npz, 'none' for the nominal controller, or 'auto' "
                        "(default): the shipped policy on the tree it was trained on "
                        "(trees/probe/assembly.yaml), else nominal")
    p.add_argument("--seed", type=int_range(0, SEED_MAX), default=None,
                   help="episode seed, 0 to 2**63-1 (default: scenario seed)")
    p.add_argument("--adapted", metavar="DIR",
                   help="an adapted skill folder (bt-assembly adapt): its overlay on the tree "
                        "it was made for, and its residual policy unless --policy is given")
    p.add_argument("--json", action="store_true", help="print one JSON record on stdout")
    p.add_argument("--log", metavar="RUN.jsonl", help="write a per-tick log")
    p.add_argument("--live", action="store_true", help="show the tree with statuses as it ticks")
    p.add_argument("--video", metavar="OUT.mp4", help="record the episode offscreen")
    p.add_argument("--viewer", action="store_true", help="open MuJoCo's passive viewer")
    p.add_argument("--monitor", action="store_true",
                   help="serve the browser monitor live on localhost while the episode runs "
                        "(server-sent events; see bt_assembly.monitor)")
    p.add_argument("--port", type=int_range(0, 65535), default=8765, metavar="N",
                   help="--monitor's port on 127.0.0.1 (default 8765; 0 picks a free one)")
    p.add_argument("--monitor-wait", type=float_range(0.0, 3600.0), default=0.0, metavar="S",
                   help="with --monitor: wait up to S seconds for a browser to open the page "
                        "before the first tick (default 0: start at once)")
    p.set_defaults(func=cmd_run)


def cmd_run(args: argparse.Namespace) -> int:
    """``bt-assembly run``: one episode of ``--tree`` on the scenario (``--scenario``, ``--set``,
    ``--seed``) with the controller's gains and policies; optionally a tick log, the live monitor, a
    terminal tree, a video or the viewer. Prints the record (``--json``) or a summary; returns 0 on
    a successful insertion, 1 otherwise."""
    from bt_assembly.sim.scenario import default_scenario, load_scenario
    from bt_assembly.skills.runner import Runner

    if args.log:
        check_writable(args.log, "--log")
    if args.video:
        check_writable(args.video, "--video", make_parents=False)
    scenario = load_scenario(args.scenario) if args.scenario else default_scenario()
    if args.set:
        scenario = scenario.with_overrides(args.set)
    seed = args.seed if args.seed is not None else int(scenario["seed"])
    overlay = None
    if args.adapted:
        from bt_assembly.suites.adapted import load_adapted

        adapted = load_adapted(args.adapted)
        overlay, args.tree = adapted.overlay, adapted.tree or args.tree
        if args.policy == "auto":
            args.policy = adapted.policy
    policies, policy_name = load_policies(args.policy, args.tree)
    if scenario["fault_action"] != "none":
        from bt_assembly.learn.faults import policies_for_scenario

        policies = policies_for_scenario(policies, scenario["fault_action"], seed,
                                         policy_name if policies else "none")
    runner = Runner(args.tree, scenario, seed, args.gains, policies=policies, overlay=overlay)
    hooks: list[Callable[[Runner], Any]] = []
    logger = None
    if args.log:
        from bt_assembly.skills.ticklog import TickLogger

        logger = TickLogger(args.log, runner.root, values=lambda: _tick_values(runner))
        hooks.append(lambda r: logger.log(r.context.sim_time))
    monitor = None
    if args.monitor:
        monitor = _start_monitor(runner, args)
        hooks.append(lambda r: monitor.publish(r.context.sim_time))
    if args.live:
        import py_trees

        def live(r: Runner) -> None:
            sys.stderr.write("\x1b[2J\x1b[H" + py_trees.display.unicode_tree(
                r.root, show_status=True) + f"\nt = {r.context.sim_time:.2f} s\n")
        hooks.append(live)
    recorder = None
    if args.video:
        from bt_assembly.sim.video import VideoRecorder

        recorder = VideoRecorder(runner.episode.cell, args.video)  # type: ignore[union-attr]
        hooks.append(lambda r: recorder.capture())
    viewer = None
    if args.viewer:
        from bt_assembly.sim.video import open_viewer

        viewer = open_viewer(runner.episode.cell)  # type: ignore[union-attr]
        hooks.append(lambda r: viewer.sync())
    if hooks:
        def on_tick(r: Runner) -> None:
            for h in hooks:
                h(r)

        runner.on_tick = on_tick
    t0 = time.perf_counter()
    try:
        runner.run()
        rec = runner.record()
        rec["policy"] = policy_name
        rec["wall_time_s"] = round(time.perf_counter() - t0, 3)
        if logger is not None:
            logger.close(record=rec)
        if monitor is not None:
            monitor.finish(rec)
    finally:
        if logger is not None:
            logger.close()
        if recorder is not None:
            recorder.close()
        if monitor is not None:
            monitor.close()
    if args.json:
        print(json.dumps(rec))
    else:
        state = "SUCCESS" if rec["success"] else f"FAILED ({rec['failure']})"
        print(f"{state}: depth {rec['final_depth_m'] * 1e3:.2f} mm in {rec['sim_time_s']:.2f} s "
              f"sim, peak force {rec['peak_force_n']:.1f} N, policy {policy_name}")
        for s in rec["skills"]:
            print(f"  {s['name']}: {s['status']} ({s['ticks']} ticks)")
    return EXIT_OK if rec["success"] else EXIT_FAILED


def _tick_values(runner: Any) -> dict[str, Any]:
    """The ``values`` of a tick-log line (``run --log``, ``run --monitor``)."""
    return _format_values(_tick_raw(runner))


def _tick_raw(runner: Any) -> tuple[Any, ...]:
    """What :func:`_tick_values` reads from the episode, copied and not yet formatted (the
    live monitor formats it off the episode's thread)."""
    ctx = runner.context
    o = runner.loop.last_obs
    return (ctx.phase, ctx.sim_time, None if o is None else o.pos.copy(),
            None if o is None else o.wrench.copy(), runner.episode.cell.insertion_depth(),
            ctx.history.last().copy() if len(ctx.history) else None)


def _format_values(raw: tuple[Any, ...]) -> dict[str, Any]:
    phase, t, pos, wrench, depth, x_err = raw
    out: dict[str, Any] = {"phase": phase, "t": round(t, 4)}
    if pos is not None:
        out["tip_mm"] = [round(float(v) * 1e3, 3) for v in pos]
        out["wrench"] = [round(float(v), 3) for v in wrench]
    out["depth_true_mm"] = round(depth * 1e3, 3)
    if x_err is not None:  # the last action period's pose error X_e (task frame)
        out["pose_err_mm"] = [round(float(v) * 1e3, 3) for v in x_err[:3]]
        out["rot_err_mrad"] = [round(float(v) * 1e3, 3) for v in x_err[3:6]]
    return out


def _start_monitor(runner: Any, args: argparse.Namespace) -> Any:
    """The live browser monitor of ``run --monitor`` (started; waits for a browser when
    ``--monitor-wait`` asks)."""
    from bt_assembly.errors import ConfigError
    from bt_assembly.monitor.server import LiveMonitor

    try:
        monitor = LiveMonitor(runner.root, port=args.port,
                              values=lambda: _tick_raw(runner), format_values=_format_values,
                              meta={"tree": args.tree, "seed": runner.seed}).start()
    except OSError as exc:
        raise ConfigError(f"cannot listen on 127.0.0.1:{args.port}: {exc.strerror or exc} "
                          "(choose another with --port, or 0 for a free one)",
                          field="--port") from None
    print(f"monitor: {monitor.url}", file=sys.stderr, flush=True)
    if args.monitor_wait > 0:
        print(f"monitor: waiting up to {args.monitor_wait:g} s for a browser to open the page",
              file=sys.stderr, flush=True)
        monitor.wait_for_viewer(args.monitor_wait)
    return monitor


SUBCOMMAND_MODULES: dict[str, tuple[str, ...]] = {
    "bt_assembly.cli_trees": ("validate", "render", "replay"),
    "bt_assembly.learn.cli": ("train", "curves", "audit"),
    "bt_assembly.suites.cli": ("sweep", "eval"),
    "bt_assembly.monitor.cli": ("view",),
    "bt_assembly.cli_schema": ("schema",),
    "bt_assembly.adapt.cli": ("adapt",),
}
"""The modules that register the subcommands beside ``run``, and the subcommands each one
registers (named here so that a module that fails to import still leaves its subcommands
in place, each saying why it cannot run)."""


def _import_failure(module: str, exc: BaseException) -> tuple[str, bool]:
    """Why ``module`` failed to import, in one line, and whether a third-party package is
    missing (``ModuleNotFoundError`` for a module outside ``bt_assembly``: an optional
    dependency not installed) rather than the project's own code failing."""
    missing = exc.name if isinstance(exc, ModuleNotFoundError) else None
    if missing and missing.split(".")[0] != "bt_assembly":
        return (f"{module} needs the package {missing.split('.')[0]!r}, which is not "
                "installed (pip install -e '.[dev]' installs every optional dependency)"), True
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{module} failed to import: {type(exc).__name__}" + (f": {first}" if first else ""), \
        False


def _add_unavailable(sub: argparse._SubParsersAction, names: tuple[str, ...],  # type: ignore[type-arg]
                     why: str) -> None:
    """Registers each of ``names`` not yet registered as a subcommand that takes any
    arguments and exits 2 with ``why`` on one line."""
    for name in names:
        if name in sub.choices:
            continue
        # no option prefix: every argument (-h included) is one of the ignored ``args``
        p = sub.add_parser(name, help=f"(unavailable: {why})", add_help=False,
                           prefix_chars="\0")
        p.add_argument("args", nargs="*", help=argparse.SUPPRESS)
        p.set_defaults(func=lambda args, name=name: _unavailable(name, why))


def _unavailable(name: str, why: str) -> int:
    print(f"bt-assembly: error: {name} is unavailable: {why}", file=sys.stderr)
    return EXIT_BAD_INPUT


def build_parser() -> argparse.ArgumentParser:
    """The ``bt-assembly`` argument parser: ``run`` and the subcommands of the tree, training,
    suite, monitor and schema modules (:data:`SUBCOMMAND_MODULES`). A module that fails to import
    leaves its subcommands in place, each exiting 2 with the reason on one line; when the
    project's own code failed (not a missing optional package) that line is also printed on
    stderr now, as a warning."""
    import importlib

    parser = argparse.ArgumentParser(prog="bt-assembly", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    _add_run(sub)
    for extra, names in SUBCOMMAND_MODULES.items():
        try:
            mod = importlib.import_module(extra)
            register = getattr(mod, "add_tree_subcommands", None) or mod.add_subcommands
            register(sub)
        except Exception as exc:  # noqa: BLE001 - reported on one line, never a traceback
            why, optional = _import_failure(extra, exc)
            if not optional:
                print(f"bt-assembly: warning: {why} ({', '.join(names)} unavailable)",
                      file=sys.stderr)
            _add_unavailable(sub, names, why)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Runs the ``bt-assembly`` command on ``argv`` (default ``sys.argv[1:]``) and returns its exit
    code: a :class:`~bt_assembly.errors.BtAssemblyError` is one ``bt-assembly: error:`` line and
    exit 2, Ctrl-C exit 130."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except BtAssemblyError as exc:
        print(f"bt-assembly: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("bt-assembly: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
