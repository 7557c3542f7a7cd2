"""The bt-assembly command: exit codes, validate, render, the tick log and its replay."""

from __future__ import annotations

import json
import os

import pytest

from bt_assembly.cli import main
from bt_assembly.paths import resource

STRAIGHT = ["--set", "tilt_alpha_rad=0", "--set", "tilt_beta_rad=0", "--set",
            "start_offset_m=0", "--set", "detector_pos_err_m=0"]


def test_bad_input_exits_2(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    bad = tmp_path / "scenario.yaml"
    bad.write_text("tilt_alpha_rad: [0.1, 0.15]\nfriction_pegg: 0.1\n")
    assert main(["run", "--scenario", str(bad), "--policy", "none"]) == 2
    err = capsys.readouterr().err
    assert "scenario.yaml:2" in err and "friction_pegg" in err and "friction_peg" in err
    assert main(["run", "--set", "tilt_alpha_rad=9", "--policy", "none"]) == 2
    assert "out of range" in capsys.readouterr().err
    assert main(["run", "--policy", str(tmp_path / "missing.npz")]) == 2
    assert "missing.npz" in capsys.readouterr().err


def test_validate_tree_and_scenario(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["validate", str(resource("trees", "assembly.yaml"))]) == 0
    assert main(["validate", str(resource("assets", "paper.yaml"))]) == 0
    bad = tmp_path / "t.yaml"
    bad.write_text("root:\n  type: Sequense\n")
    assert main(["validate", str(bad)]) == 2
    assert "did you mean 'Sequence'" in capsys.readouterr().err


def test_render_dot_and_ascii(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "tree.dot"
    assert main(["render", str(resource("trees", "assembly.yaml")), "-o", str(out)]) == 0
    text = out.read_text()
    assert "Align" in text and "Insert" in text and "digraph" in text
    assert main(["render", str(resource("trees", "assembly.yaml")), "--ascii"]) == 0
    assert "ProbeTilt" in capsys.readouterr().out


def test_render_draws_the_skills_of_a_file_without_root(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    # trees/insert.yaml defines one skill and no root: the skill is the diagram's root.
    svg = tmp_path / "insert.svg"
    assert main(["render", str(resource("trees", "insert.yaml")), "-o", str(svg),
                 "--engine", "python"]) == 0
    text = svg.read_text()
    assert text.startswith("<svg") or "<svg" in text[:200]
    assert "PushAlongBore" in text and "Insert" in text
    capsys.readouterr()
    # Several skills (the file's own, not those of its includes): one diagram, each skill a
    # subtree of a root named after the file, in file order.
    lib = tmp_path / "lib.yaml"
    lib.write_text(f"include: [{resource('trees', 'align.yaml')}]\n"
                   "skills:\n"
                   "  Touch: {action: {type: MakeContact}}\n"
                   "  Press: {pre: [{ref: grasped}], action: {type: Push, name: P}}\n")
    assert main(["render", str(lib)]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert "skills of lib.yaml" in lines[0]
    assert "Touch" in out and "Press" in out and "MakeContact" in out
    assert out.index("Touch") < out.index("Press") and "ProbeTilt" not in out
    # Nothing to draw: conditions only.
    assert main(["render", str(resource("trees", "conditions.yaml"))]) == 2
    assert "no 'root:' and no skills: nothing to draw" in capsys.readouterr().err


def test_run_failed_insertion_exits_1_and_logs(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    log = tmp_path / "run.jsonl"
    code = main(["run", "--json", "--policy", "none", "--seed", "1", *STRAIGHT,
                 "--set", "time_budget_s=1.0", "--log", str(log)])
    rec = json.loads(capsys.readouterr().out)
    assert code == 1 and rec["success"] is False and rec["failure"]
    lines = [json.loads(x) for x in log.read_text().splitlines()]
    ticks = [x for x in lines if "tick" in x]
    assert len(ticks) == rec["policy_steps"]
    assert "tip_mm" in ticks[-1]["values"] and "wrench" in ticks[-1]["values"]
    assert main(["replay", str(log)]) == 0
    shown = capsys.readouterr().out
    assert "Assembly" in shown and "Align" in shown


def test_video_records_frames(tmp_path) -> None:  # type: ignore[no-untyped-def]
    os.environ.setdefault("MUJOCO_GL", "osmesa")
    try:
        import mujoco

        from bt_assembly.sim.cell import make_cell

        mujoco.Renderer(make_cell().model, 48, 64).close()
    except Exception as exc:  # no offscreen GL on this machine
        pytest.skip(f"no offscreen OpenGL: {exc}")
    out = tmp_path / "ep.mp4"
    code = main(["run", "--policy", "none", *STRAIGHT, "--set", "time_budget_s=0.5",
                 "--video", str(out)])
    assert code == 1  # 0.5 s is too short to insert; the video is still written
    assert out.exists() and out.stat().st_size > 1000


def test_every_subcommand_module_registers_the_names_the_parser_lists() -> None:
    # SUBCOMMAND_MODULES names each module's subcommands so that a module that fails to
    # import still leaves them in place; it must name what the modules really register.
    from bt_assembly.cli import SUBCOMMAND_MODULES, build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    listed = [n for names in SUBCOMMAND_MODULES.values() for n in names]
    assert list(sub.choices) == ["run", *listed]  # type: ignore[union-attr]


def _broken_module(tmp_path, monkeypatch, name: str, body: str) -> None:  # type: ignore[no-untyped-def]
    """Points the eval/sweep entry of SUBCOMMAND_MODULES at a module ``name`` whose import
    runs ``body``."""
    import sys

    from bt_assembly import cli

    (tmp_path / f"{name}.py").write_text(body)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, name, raising=False)
    table = {(name if m == "bt_assembly.suites.cli" else m): names
             for m, names in cli.SUBCOMMAND_MODULES.items()}
    monkeypatch.setattr(cli, "SUBCOMMAND_MODULES", table)


@pytest.mark.parametrize("body, reason", [
    ("x = undefined_name\n", "failed to import: NameError: name 'undefined_name' is not defined"),
    ("from bt_assembly import no_such_module\n", "failed to import: ImportError: cannot import"),
    ("import bt_assembly.no_such_module\n", "failed to import: ModuleNotFoundError: No module"),
])
def test_a_broken_subcommand_module_is_a_one_line_error_not_a_vanished_command(
        tmp_path, monkeypatch, capsys, body: str, reason: str) -> None:  # type: ignore[no-untyped-def]
    # A bug in the suites' CLI module must not make `eval` vanish (argparse would answer
    # "invalid choice"): the warning names the module and the reason on one line, and
    # `eval` itself exits 2 with that reason.
    _broken_module(tmp_path, monkeypatch, "broken_suites_cli", body)
    assert main(["eval", "--suite", "sanity", "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 2 and "Traceback" not in err, err
    assert lines[0].startswith("bt-assembly: warning: broken_suites_cli " + reason)
    assert lines[0].endswith("(sweep, eval unavailable)")
    assert lines[1].startswith("bt-assembly: error: eval is unavailable: broken_suites_cli "
                               + reason)


def test_a_missing_optional_package_is_named_when_its_subcommand_runs(
        tmp_path, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    _broken_module(tmp_path, monkeypatch, "needs_extra_cli", "import not_installed_pkg_xyz\n")
    assert main(["sweep", "--grid", "a=0:1:2"]) == 2
    err = capsys.readouterr().err
    assert err == ("bt-assembly: error: sweep is unavailable: needs_extra_cli needs the package "
                   "'not_installed_pkg_xyz', which is not installed (pip install -e '.[dev]' "
                   "installs every optional dependency)\n")
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "(unavailable: needs_extra_cli needs the package" in capsys.readouterr().out
