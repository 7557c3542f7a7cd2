"""`bt-assembly validate` recognises every YAML kind the project reads and checks each fully:
trees, scenarios, suites, controller gains, training configs, per-skill policy manifests,
adapt space files and overlays.
Malformed files give one `file:line: field: reason` line and exit 2."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from bt_assembly.cli import main
from bt_assembly.errors import ConfigError
from bt_assembly.paths import resource
from bt_assembly.validate import KINDS, validate_any

ROOT = resource()
SHIPPED = {
    "tree": ["trees/assembly.yaml", "trees/conditions.yaml", "trees/per_skill/assembly.yaml"],
    "scenario": ["assets/paper.yaml"],
    "suite": ["suites/hard.yaml", "suites/sanity.yaml", "suites/faults.yaml",
              # the folder's old path, a link to suites/ kept so that older commands still work
              "tests/scenarios/hard.yaml"],
    "gains": ["controllers/nominal.yaml"],
    "training config": ["policies/paper.yaml", "policies/fast.yaml", "policies/fast_wide.yaml",
                        "policies/fast_wide_fused.yaml", "policies/panda_finetune.yaml",
                        "policies/shipped/align.config.yaml"],
    "policy manifest": ["policies/shipped/per_skill.yaml"],
    "adapt space": ["experiments/adapt/space_entrance.yaml"],
    "overlay": ["experiments/adapt/overlay_example.yaml"],
}


@pytest.mark.parametrize("kind,rel", [(k, r) for k, rs in SHIPPED.items() for r in rs])
def test_shipped_files_are_recognised(kind: str, rel: str, capsys) -> None:
    path = ROOT / rel
    if not path.exists():
        pytest.skip(f"{rel} is not in this checkout")
    assert validate_any(path) == kind
    assert main(["validate", str(path)]) == 0
    assert capsys.readouterr().out == f"ok: {path} ({kind})\n"


def test_every_yaml_in_the_checkout_has_a_kind() -> None:
    dirs = ["trees", "controllers", "policies", "assets", "suites", "experiments"]
    files = sorted(p for d in dirs for p in (ROOT / d).rglob("*.yaml"))
    assert len(files) > 10
    kinds = {validate_any(p) for p in files}
    assert kinds == set(KINDS)


def _bad(tmp_path: Path, text: str, name: str = "file.yaml", sub: str = "") -> Path:
    d = tmp_path / sub if sub else tmp_path
    d.mkdir(parents=True, exist_ok=True)
    p = d / name
    p.write_text(text)
    return p


def _one_line(path: Path, capsys) -> str:
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    return err.strip()


CASES = [
    # (kind, file text, expected line, field, reason fragment)
    ("suite", "suite: s\nscenarios:\n  a:\n    episodes: 0\n", 4, "scenarios.a.episodes",
     "out of range"),
    ("suite", "suite: s\nscenarios:\n  a:\n    expect: {nominal: {min_sucess_rate: 1}}\n", 4,
     None, "min_sucess_rate"),
    ("suite", "suite: s\nepisodes: 2\n", 1, None, "missing required key 'scenarios'"),
    ("gains", "limits: {v_max: 0.05}\ngains:\n  approach: {kp_x: 900}\n", 3,
     "gains.approach.kp_x[0]", "out of range"),
    ("gains", "gains:\n  approach: {kd_x: 1}\n", 2, None, "unknown key 'kd_x'"),
    ("training config", "algo: sac\ntotal_steps: 10\nbatch_size: -1\n", 3, "batch_size",
     "out of range"),
    ("training config", "algo: ppo\n", 1, "algo", "ppo"),
    ("policy manifest", "align: align.npz\ninsert: 3\n", 2, "insert", "is not a string"),
    ("policy manifest", "align: missing.npz\n", 1, "align", "not found"),
]


@pytest.mark.parametrize("kind,text,line,field,reason", CASES)
def test_malformed_files_of_each_kind(tmp_path, capsys, kind, text, line, field,
                                      reason) -> None:
    path = _bad(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        validate_any(path)
    exc = info.value
    assert exc.file == str(path)
    assert exc.line == line, str(exc)
    if field is not None:
        assert exc.field == field, str(exc)
    assert reason in str(exc)
    msg = _one_line(path, capsys)
    assert msg.startswith(f"{path}:{line}: " if line else f"{path}: ") and reason in msg


def test_manifest_model_of_the_wrong_shape(tmp_path, capsys) -> None:
    shipped = ROOT / "policies" / "shipped"
    if not (shipped / "align.npz").exists():
        pytest.skip("no shipped per-skill models")
    shutil.copy(shipped / "align.npz", tmp_path / "align.npz")
    ok = _bad(tmp_path, "align: align.npz\ninsert: none\n", "m.yaml")
    assert validate_any(ok) == "policy manifest"
    (tmp_path / "broken.npz").write_bytes(b"not a zip")
    bad = _bad(tmp_path, "align: align.npz\ninsert: broken.npz\n", "m2.yaml")
    msg = _one_line(bad, capsys)
    assert msg.startswith(f"{bad}:2: insert: ") and "broken.npz" in msg


def test_misspelt_keys_go_to_the_nearest_kind(tmp_path, capsys) -> None:
    for text, reason in [("gainz: {}\n", "did you mean 'gains'"),
                         ("algo: sac\ntotal_stepz: 5\n", "did you mean 'total_steps'"),
                         ("suite: s\nscenarioz: {}\n", "scenarioz"),
                         ("rooot: {type: Sequence}\n", "did you mean 'root'")]:
        path = _bad(tmp_path, text)
        assert reason in _one_line(path, capsys)


def test_a_file_of_no_known_kind_lists_the_kinds(tmp_path, capsys) -> None:
    for text in ("foo: 1\nbar: 2\n", "- 1\n- 2\n", ""):
        path = _bad(tmp_path, text)
        msg = _one_line(path, capsys)
        assert "not a file of a known kind" in msg
        for kind in KINDS:
            assert kind in msg


def test_folder_breaks_ties(tmp_path) -> None:
    # 'seed' alone is both a scenario and a training field
    assert validate_any(_bad(tmp_path, "seed: 3\n")) == "scenario"
    assert validate_any(_bad(tmp_path, "seed: 3\n", sub="policies")) == "training config"
