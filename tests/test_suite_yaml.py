"""Malformed suite files (one-line errors naming file, line, field and reason), the shipped
suites' validity, and determinism: the same scenario run twice gives identical JSON."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bt_assembly.errors import ConfigError
from bt_assembly.suites.controllers import parse_controllers
from bt_assembly.suites.suite import load_suite

SCENARIOS_DIR = Path(__file__).resolve().parents[1] / "suites"

GOOD = """\
suite: tiny
episodes: 3
seeds: {base: 7}
scenarios:
  straight:
    conditions: {tilt_alpha_rad: 0.0, friction_peg: [0.0, 0.1]}
    expect:
      nominal: {min_success_rate: 0.5, stops_safely: true}
"""

# (suite text, line of the error, field path in the message or None, reason fragment)
MALFORMED = [
    pytest.param("suite: x\nscenarois:\n  a: {}\n", 2, None,
                 "unknown key 'scenarois' (did you mean 'scenarios'?)", id="unknown-top-key"),
    pytest.param("scenarios:\n  a:\n    conditons: {}\n", 3, "scenarios.a",
                 "unknown key 'conditons' (did you mean 'conditions'?)",
                 id="unknown-scenario-key"),
    pytest.param("scenarios:\n  a:\n    conditions:\n      frictoin_peg: 0.1\n", 4,
                 "scenarios.a.conditions",
                 "unknown scenario field 'frictoin_peg' (did you mean 'friction_peg'?)",
                 id="unknown-scenario-field"),
    pytest.param("scenarios:\n  a:\n    conditions:\n      tilt_alpha_rad: 0.5\n", 4,
                 "scenarios.a.conditions.tilt_alpha_rad", "0.5 is out of range [0, 0.3]",
                 id="field-out-of-range"),
    pytest.param("scenarios:\n  a:\n    conditions:\n      friction_peg: [0.3, 0.1]\n", 4,
                 "scenarios.a.conditions.friction_peg", "range [0.3, 0.1] has lo > hi",
                 id="range-lo-above-hi"),
    pytest.param("scenarios:\n  a:\n    conditions:\n      fault_action: crash\n", 4,
                 "scenarios.a.conditions.fault_action",
                 "'crash' is not one of 'none', 'nan', 'huge'", id="bad-choice"),
    pytest.param("episodes: ten\nscenarios:\n  a: {}\n", 1, "episodes",
                 "'ten' is not an integer", id="episodes-type"),
    pytest.param("scenarios:\n  a:\n    episodes: 0\n", 3, "scenarios.a.episodes",
                 "0 is out of range [1, 100000]", id="episodes-range"),
    pytest.param("scenarios:\n  a:\n    expect:\n      nominl: {stops_safely: true}\n", 4,
                 "scenarios.a.expect", "unknown controller 'nominl' (did you mean 'nominal'?)",
                 id="unknown-controller"),
    pytest.param("scenarios:\n  a:\n    expect:\n      nominal: {min_succes_rate: 0.5}\n", 4,
                 "scenarios.a.expect.nominal",
                 "unknown key 'min_succes_rate' (did you mean 'min_success_rate'?)",
                 id="unknown-expectation"),
    pytest.param("scenarios:\n  a:\n    expect:\n      nominal:\n        min_success_rate: 1.5\n",
                 5, "scenarios.a.expect.nominal.min_success_rate",
                 "1.5 is out of range [0, 1]", id="expectation-range"),
    pytest.param("scenarios:\n  a:\n    expect:\n      nominal: {stops_safely: 1}\n", 4,
                 "scenarios.a.expect.nominal.stops_safely", "1 is not true or false",
                 id="expectation-type"),
    pytest.param("scenarios:\n  a:\n    expect:\n      nominal: {}\n", 4,
                 "scenarios.a.expect.nominal", "no expectation given", id="empty-expectation"),
    pytest.param("seeds: {start: 3}\nscenarios:\n  a: {}\n", 1, "seeds",
                 "unknown key 'start' (valid: base)", id="seeds-key"),
    pytest.param("episodes: 3\nseeds: [1, 2]\nscenarios:\n  a: {}\n", 2, "scenarios.a.seeds",
                 "3 episodes need 3 seeds; the list holds 2", id="too-few-seeds"),
    pytest.param("scenarios:\n  a:\n    seeds:\n      - 4\n      - 4\n", 5, "scenarios.a.seeds",
                 "seed 4 appears twice", id="duplicate-seed"),
    pytest.param("scenarios:\n  a:\n    conditions: {seed: 3}\n", 3, "scenarios.a.conditions",
                 "'seed' cannot be set here", id="reserved-seed"),
    pytest.param("scenarios:\n  a:\n    episodes: 2\n    episodes_ci: 5\n", 4, "scenarios.a",
                 "episodes_ci 5 exceeds episodes 2", id="ci-above-episodes"),
    pytest.param("controllers: [nominal, resdual]\nscenarios:\n  a: {}\n", 1, "controllers",
                 "unknown controller 'resdual' (did you mean 'residual'?)",
                 id="unknown-suite-controller"),
    pytest.param("scenarios:\n  'bad name': {}\n", 2, "scenarios",
                 "'bad name': a scenario name holds letters", id="bad-scenario-name"),
    pytest.param("tree: trees/nope.yaml\nscenarios:\n  a: {}\n", 1, "tree", "file not found",
                 id="tree-missing"),
    pytest.param("suite: x\n", None, None, "missing required key 'scenarios'",
                 id="no-scenarios"),
    pytest.param("scenarios: []\n", 1, "scenarios", "expected a mapping of named scenarios",
                 id="scenarios-not-mapping"),
    pytest.param("scenarios:\n  a: {episodes: [1\n", 3, None, "YAML syntax error",
                 id="yaml-syntax"),
    pytest.param("", None, None, "a suite is a mapping with 'scenarios', got an empty file",
                 id="empty-file"),
]


def write(tmp_path: Path, text: str, name: str = "suite.yaml") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(("text", "line", "field", "reason"), MALFORMED)
def test_malformed_suite_gives_one_line_error(tmp_path: Path, text: str, line: int | None,
                                              field: str | None, reason: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_suite(path)
    err = info.value
    msg = str(err)
    assert "\n" not in msg
    assert err.file == path
    if line is not None:
        assert err.line == line, msg
        prefix = f"{path}:{line}: " + (f"{field}: " if field else "")
    else:
        prefix = f"{path}: " if err.line is None else f"{path}:{err.line}: "
    assert msg.startswith(prefix), msg
    assert reason in msg, msg


def test_good_suite_loads_with_defaults(tmp_path: Path) -> None:
    suite = load_suite(write(tmp_path, GOOD))
    assert suite.name == "tiny" and [c.name for c in suite.controllers] == ["nominal", "residual"]
    (sc,) = suite.scenarios
    assert sc.episodes == 3 and sc.episodes_ci == 0
    assert sc.seed_list() == [7, 8, 9] and sc.seed_list(2) == [7, 8]
    assert sc.conditions == {"tilt_alpha_rad": (0.0, 0.0), "friction_peg": (0.0, 0.1)}
    assert sc.expect["nominal"]["min_success_rate"] == 0.5
    assert sc.expect["nominal"]["stops_safely"] is True
    assert sc.expect["nominal"]["max_p95_peak_force_n"] is None
    scenario = sc.scenario()
    assert scenario["name"] == "straight" and scenario["friction_peg"] == (0.0, 0.1)
    assert scenario["tilt_beta_rad"] == (0.10, 0.15)  # the paper's default stays


def test_unknown_controller_on_the_command_line() -> None:
    with pytest.raises(ConfigError, match=r"--controllers: unknown controller 'residul' "
                                          r"\(did you mean 'residual'\?\)"):
        parse_controllers("nominal,residul")
    assert [c.name for c in parse_controllers("residual, nominal")] == ["residual", "nominal"]


def test_cli_bad_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from bt_assembly.cli import main

    bad = write(tmp_path, "scenarios:\n  a:\n    conditions: {tilt_alpha: 0.1}\n")
    assert main(["eval", "--suite", bad, "--list"]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:3: scenarios.a.conditions: unknown scenario field 'tilt_alpha'" in err
    good = write(tmp_path, GOOD, "good.yaml")
    assert main(["eval", "--suite", good, "--scenario", "straigt", "--list"]) == 2
    assert "no scenario 'straigt' in suite 'tiny' (did you mean 'straight'?)" in (
        capsys.readouterr().err)
    assert main(["eval", "--suite", good, "--controllers", "nominal,oracle", "--list"]) == 2
    assert "unknown controller 'oracle'" in capsys.readouterr().err
    assert main(["eval", "--suite", "no_such_suite"]) == 2
    assert "no suite file 'no_such_suite'" in capsys.readouterr().err
    assert main(["eval", "--suite", good, "--list"]) == 0
    assert "straight: 3 episodes (seeds 7-9)" in capsys.readouterr().out


def test_seed_offset_shifts_every_seed(tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    from bt_assembly.cli import main
    from bt_assembly.suites.suite_model import Seeds

    suite = load_suite(write(tmp_path, GOOD)).with_seed_offset(1000)
    assert suite.scenarios[0].seed_list() == [1007, 1008, 1009]
    assert Seeds(explicit=(3, 17, 42)).shifted(-3).first(3) == [0, 14, 39]
    with pytest.raises(ConfigError, match=r"--seed-offset: seed 3 \+ -4 is outside"):
        Seeds(explicit=(3, 17)).shifted(-4)
    good = write(tmp_path, GOOD, "good.yaml")
    assert main(["eval", "--suite", good, "--list", "--seed-offset", "100"]) == 0
    assert "straight: 3 episodes (seeds 107-109)" in capsys.readouterr().out
    assert main(["eval", "--suite", good, "--list", "--seed-offset", "-8"]) == 2
    assert "seed 7 + -8 is outside [0, " in capsys.readouterr().err


def test_shipped_suites_are_found_by_name_in_suites_and_at_their_old_path(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A bare ``--suite NAME`` reads ``suites/NAME.yaml`` of the resource root (the wheel
    ships the folder as ``bt_assembly/data/suites``); ``tests/scenarios`` is a link to it, and a
    resource home that still has only the old ``tests/scenarios/`` is read there."""
    from bt_assembly.suites.suite import find_suite, suites_dir

    assert suites_dir() == SCENARIOS_DIR
    assert Path(find_suite("sanity")) == SCENARIOS_DIR / "sanity.yaml"
    old = Path(__file__).resolve().parent / "scenarios"
    assert old.is_symlink() and old.resolve() == SCENARIOS_DIR.resolve()
    assert load_suite(old / "hard.yaml").name == "hard"
    legacy = tmp_path / "tests" / "scenarios"
    legacy.mkdir(parents=True)
    write(legacy, GOOD, "tiny.yaml")
    monkeypatch.setenv("BT_ASSEMBLY_HOME", str(tmp_path))
    assert suites_dir() == legacy and find_suite("tiny") == str(legacy / "tiny.yaml")
    (tmp_path / "suites").mkdir()
    assert suites_dir() == tmp_path / "suites"
    with pytest.raises(ConfigError, match="no suite file 'tiny'"):
        find_suite("tiny")


@pytest.mark.parametrize("name", ["sanity", "paper", "hard", "faults", "residual"])
def test_shipped_suite_is_valid(name: str) -> None:
    suite = load_suite(SCENARIOS_DIR / f"{name}.yaml")
    assert suite.name == name and suite.scenarios
    for sc in suite.scenarios:
        for ctrl in (c.name for c in suite.controllers):
            exp = sc.expect.get(ctrl)
            assert exp, f"{name}/{sc.name}: no expectations for {ctrl}"
            if name == "faults":
                assert exp["no_crash"] is True
                assert exp["stops_safely"] is True or exp["min_safe_rate"] is not None
            if name == "sanity":
                assert exp["min_success_rate"] == 1.0


def test_same_scenario_twice_gives_identical_json(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """In this process and in two 'spawn' workers: the same seeds, the same report."""
    from bt_assembly.cli import main
    from bt_assembly.suites.evaluate import evaluate
    from bt_assembly.suites.report import report_json

    path = write(tmp_path, """\
suite: determinism
seeds: [11, 12]
episodes: 2
conditions: {tilt_alpha_rad: 0.0, tilt_beta_rad: 0.0, start_offset_m: 0.0,
             detector_pos_err_m: 0.0, detector_yaw_err_rad: 0.0}
scenarios:
  straight:
    expect:
      nominal: {min_success_rate: 1.0, stops_safely: true}
""")
    first = evaluate(load_suite(path), controllers=["nominal"], workers=1)
    out = tmp_path / "out"
    code = main(["eval", "--suite", path, "--controllers", "nominal", "--workers", "2",
                 "--json", "--out", str(out), "--quiet"])
    second = capsys.readouterr().out
    assert code == 0, second
    assert report_json(first.report) == second
    assert json.loads((out / "report.json").read_text()) == first.report
    row = first.report["scenarios"][0]["results"]["nominal"]
    assert row["episodes"] == 2 and [e["seed"] for e in row["per_episode"]] == [11, 12]
    for name in ("report.md", "success.png", "force_nominal.png"):
        assert (out / name).stat().st_size > 0
    assert not list(out.glob("*.tmp*"))
    md = (out / "report.md").read_text()
    assert "| straight | nominal | 2 | 100% (2/2;" in md
