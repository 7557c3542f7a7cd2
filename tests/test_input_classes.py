"""Every class of bad input the CLI can meet ends in one clear line and exit 2, never a
traceback: files that are not UTF-8, too large, nested too deep, alias bombs, folders given as
files, unwritable output paths, integer arguments out of range; and YAML 1.2 numbers parse.

The table drives ``bt_assembly.cli.main`` in-process on paths that fail before any episode
starts (``validate``, a bad ``--scenario``/``--tree``/``--log``, argparse), so it is fast.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import pytest

from bt_assembly import reader, yaml_reader
from bt_assembly.cli import main
from bt_assembly.config import parse_override, parse_yaml
from bt_assembly.errors import ConfigError

REPO = Path(__file__).resolve().parent.parent
TREE = str(REPO / "trees" / "assembly.yaml")
SCENARIO_OK = "name: t\nnoise_force_n: 1e-1\nnoise_joint_pos_rad: 1E-4\nforce_limit_n: 4e1\n"


def _file(tmp: Path, name: str, data: str | bytes) -> str:
    p = tmp / name
    p.write_bytes(data if isinstance(data, bytes) else data.encode())
    return str(p)


def _sparse(tmp: Path, name: str, size: int) -> str:
    """A file of ``size`` bytes that costs no disk (the reader must refuse it from its size,
    without reading it)."""
    p = tmp / name
    with open(p, "wb") as fh:
        fh.truncate(size)
    return str(p)


def _readonly_folder(tmp: Path) -> str:
    """A folder this process cannot write in: a chmod-ed one, or ``/proc`` for root (which
    ignores permission bits)."""
    if os.geteuid() == 0:
        if not os.path.isdir("/proc"):
            pytest.skip("root without /proc: no folder that root cannot write")
        return "/proc"
    d = tmp / "ro"
    d.mkdir()
    d.chmod(0o555)
    return str(d)


def _deep(levels: int) -> str:
    return "a: " + "[" * levels + "1" + "]" * levels + "\n"


def _alias_bomb() -> str:
    lines = ["a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for i in range(1, 8):
        prev, cur = chr(ord("a") + i - 1), chr(ord("a") + i)
        lines.append(f"{cur}: &{cur} [" + ", ".join([f"*{prev}"] * 10) + "]")
    return "\n".join(lines) + "\n"


def _eval_run(tmp: Path) -> str:
    d = tmp / "run"
    d.mkdir()
    (d / "eval.jsonl").write_text('{"step": 10, "mean_return": 1.0, "success_rate": 0.5}\n')
    return str(d)


# (id, argv from the tmp folder, expected fragment(s) of the error line). Every case must
# exit 2.
Case = tuple[str, Callable[[Path], list[str]], str | tuple[str, ...]]
CASES: list[Case] = [
    # --- not UTF-8 ---
    ("utf8-validate", lambda t: ["validate", _file(t, "t.yaml", b"root:\n  name: \xff\xfe\n")],
     "t.yaml:2: not UTF-8 text: byte 0xff at column 9"),
    ("utf16-scenario", lambda t: ["run", "--scenario",
                                  _file(t, "s.yaml", "name: x\n".encode("utf-16"))],
     "s.yaml:1: not UTF-8 text: byte 0xff at column 1"),
    ("utf8-tree", lambda t: ["run", "--tree", _file(t, "t.yaml", b"root: {type: Seq\xe9}\n")],
     "t.yaml:1: not UTF-8 text: byte 0xe9"),
    ("utf8-replay", lambda t: ["replay", _file(t, "r.jsonl", b'{"header": {"tree": {"name": '
                                                b'"a", "path": "a"}}}\n{"\x80": 2}\n')],
     "r.jsonl:2: not UTF-8 text: byte 0x80 at column 3"),
    ("utf8-suite", lambda t: ["eval", "--suite", _file(t, "s.yaml", b"suite: \xc3\x28\n"),
                              "--list"], "s.yaml:1: not UTF-8 text: byte 0xc3"),
    ("utf8-gains", lambda t: ["run", "--gains", _file(t, "g.yaml", b"\n\ngains: \xff\n")],
     "g.yaml:3: not UTF-8 text"),
    ("utf8-train-config", lambda t: ["train", "--config", _file(t, "c.yaml", b"algo: \xff\n")],
     "c.yaml:1: not UTF-8 text"),
    ("utf8-manifest", lambda t: ["run", "--policy", _file(t, "m.yaml", b"align: \xff\n")],
     "m.yaml:1: not UTF-8 text"),
    ("utf8-eval-log", lambda t: ["curves", _file(t, "eval.jsonl", b'{"step": 1}\xff\n'),
                                 "-o", str(t / "c.png")], "eval.jsonl:1: not UTF-8 text"),
    ("control-char", lambda t: ["validate", _file(t, "t.yaml", "a: 1\nb: x\x00\n")],
     "t.yaml:2: character #x0000 is not allowed in YAML text"),
    # --- size ---
    ("size-validate", lambda t: ["validate", _sparse(t, "big.yaml", 50 * reader.MiB)],
     "big.yaml: too large for a YAML file: 50.0 MiB (the limit is 64.0 KiB"),
    ("size-just-over", lambda t: ["validate", _file(t, "b.yaml",
                                                    "- 1\n" * (reader.YAML_MAX_BYTES // 4 + 1))],
     "b.yaml: too large for a YAML file: 65540 bytes (the limit is 65536 bytes"),
    ("size-scenario", lambda t: ["run", "--scenario", _sparse(t, "s.yaml", 5 * reader.MiB)],
     "s.yaml: too large for a YAML file: 5.0 MiB"),
    ("size-tick-log", lambda t: ["replay", _sparse(t, "r.jsonl", reader.LOG_MAX_BYTES + 1)],
     "r.jsonl: too large for a tick log: 268435457 bytes (the limit is 268435456 bytes"),
    ("size-eval-log", lambda t: ["curves", _sparse(t, "eval.jsonl", 3 * reader.MiB), "-o",
                                 str(t / "c.png")],
     "eval.jsonl: too large for an eval log: 3.0 MiB (the limit is 1.0 MiB"),
    ("size-nominal", lambda t: ["curves", _eval_run(t), "-o", str(t / "c.png"), "--nominal",
                                _sparse(t, "n.json", 2 * reader.MiB)],
     "n.json: too large for a JSON file: 2.0 MiB (the limit is 1.0 MiB"),
    ("bad-nominal", lambda t: ["curves", _eval_run(t), "-o", str(t / "c.png"), "--nominal",
                               _file(t, "n.json", '{"success_rate": "high"}')],
     "n.json: not a nominal baseline"),
    ("bad-eval-row", lambda t: ["curves", _file(t, "eval.jsonl", '{"step": "1", '
                                                '"mean_return": 0}\n'), "-o", str(t / "c.png")],
     "eval.jsonl:1: 'step' must be an integer"),
    ("replay-bad-header", lambda t: ["replay", _file(t, "r.jsonl", '{"header": {"tree": '
                                                     '{"name": "a"}}}\n')],
     "r.jsonl:1: header tree: every node needs a string 'name' and 'path'"),
    ("replay-bad-statuses", lambda t: ["replay", _file(t, "r.jsonl", '{"header": {"tree": '
                                                       '{"name": "a", "path": "a"}}}\n'
                                                       '{"tick": 1, "statuses": [1]}\n')],
     "r.jsonl:2: 'statuses' is not an object"),
    ("size-policy", lambda t: ["run", "--policy", _sparse(t, "p.npz", 65 * reader.MiB)],
     "p.npz: too large for a policy: 65.0 MiB"),
    ("folder-as-file", lambda t: ["validate", str(t)], "is a folder, not a YAML file"),
    ("missing-file", lambda t: ["validate", str(t / "nope.yaml")], "nope.yaml: file not found"),
    # --- nesting and aliases ---
    ("deep-flow", lambda t: ["validate", _file(t, "d.yaml", _deep(500))],
     "d.yaml:1: a[0][0][0]...[0][0][0]: nested deeper than 64 levels"),
    ("deep-block", lambda t: ["run", "--scenario", _file(t, "d.yaml", "".join(
        "  " * i + f"k{i}:\n" for i in range(100)))],
     "d.yaml:64: k0.k1.k2.k3...k60.k61.k62: nested deeper than 64 levels"),
    ("deep-tree", lambda t: ["run", "--tree", _file(t, "d.yaml", "root:\n  children:\n" + "".join(
        "    " * i + "  - children:\n" for i in range(1, 80)))], "nested deeper than 64 levels"),
    ("deep-json-log", lambda t: ["replay", _file(t, "r.jsonl", "[" * 100_000 + "]" * 100_000
                                                 + "\n")],
     "r.jsonl:1: nested deeper than 256 levels"),
    ("alias-bomb", lambda t: ["validate", _file(t, "b.yaml", _alias_bomb())],
     "b.yaml:5: e: expands to more than 100000 values (through aliases)"),
    ("alias-recursive", lambda t: ["validate", _file(t, "r.yaml", "a: &x [1, [*x]]\n")],
     "r.yaml:1: a[1][0]: alias *x refers to the value that contains it"),
    ("list-as-key", lambda t: ["validate", _file(t, "k.yaml", "? [1, 2]\n: 3\n")],
     "k.yaml:1: a list cannot be a key"),
    # --- YAML 1.2 numbers: parsed as numbers, so a range error says so ---
    ("float-1e9-file", lambda t: ["validate", _file(t, "s.yaml", "noise_force_n: 1e9\n")],
     "s.yaml:1: noise_force_n: 1000000000.0 is out of range [0, 10]"),
    ("float-1e9-set", lambda t: ["run", "--set", "noise_force_n=1E9"],
     "noise_force_n: 1000000000.0 is out of range [0, 10]"),
    # --- output paths, checked before anything runs ---
    ("log-under-file", lambda t: ["run", "--log", os.path.join(_file(t, "f", ""), "run.jsonl")],
     ("run.jsonl: --log: ", "f is a file, not a folder")),
    ("log-readonly", lambda t: ["run", "--log", os.path.join(_readonly_folder(t), "r.jsonl")],
     "r.jsonl: --log: cannot write in the folder"),
    ("log-is-folder", lambda t: ["run", "--log", str(t)], "--log: is a folder, not a file"),
    ("video-missing-folder", lambda t: ["run", "--video", str(t / "no" / "v.mp4")],
     ("v.mp4: --video: the folder ", "no does not exist")),
    ("render-under-file", lambda t: ["render", TREE, "-o", os.path.join(_file(t, "f", ""),
                                                                        "x.dot")],
     ("x.dot: -o: ", "f is a file, not a folder")),
    ("render-readonly", lambda t: ["render", TREE, "-o", os.path.join(_readonly_folder(t),
                                                                      "x.dot")],
     "x.dot: -o: cannot write in the folder"),
    ("eval-out-is-file", lambda t: ["eval", "--suite", "sanity", "--out", _file(t, "f", ""),
                                    "--quiet"], "f: --out: is a file, not a folder"),
    ("eval-out-readonly", lambda t: ["eval", "--suite", "sanity", "--quiet", "--out",
                                     os.path.join(_readonly_folder(t), "o")],
     "--out: cannot write in the folder"),
    ("train-out-under-file", lambda t: ["train", "--config", "fast", "--out",
                                        os.path.join(_file(t, "f", ""), "o")],
     ("o: --out: ", "f is a file, not a folder")),
    ("curves-missing-folder", lambda t: ["curves", _eval_run(t), "-o", str(t / "no" / "c.png")],
     ("c.png: -o: the folder ", "no does not exist")),
    ("curves-readonly", lambda t: ["curves", _eval_run(t), "-o",
                                   os.path.join(_readonly_folder(t), "c.png")],
     "c.png: -o: cannot write in the folder"),
    # --- integer (and number) arguments, refused by argparse ---
    ("seed-negative", lambda t: ["run", "--seed", "-1"],
     "argument --seed: -1 is out of range [0, 9223372036854775807]"),
    ("seed-huge", lambda t: ["run", "--seed", str(2**64)], "argument --seed: 1844"),
    ("seed-not-int", lambda t: ["run", "--seed", "1.5"], "argument --seed: '1.5' is not an int"),
    ("steps-zero", lambda t: ["train", "--config", "fast", "--steps", "0"],
     "argument --steps: 0 is out of range [1, 10000000000]"),
    ("episodes-zero", lambda t: ["eval", "--suite", "sanity", "--episodes", "0"],
     "argument --episodes: 0 is out of range [1, 1000000]"),
    ("workers-huge", lambda t: ["eval", "--suite", "sanity", "--workers", "100000"],
     "argument --workers: 100000 is out of range [1, 256]"),
    ("port-huge", lambda t: ["run", "--monitor", "--port", "70000"],
     "argument --port: 70000 is out of range [0, 65535]"),
    ("view-port-negative", lambda t: ["view", "x.jsonl", "--port", "-1"],
     "argument --port: -1 is out of range [0, 65535]"),
    ("monitor-wait-nan", lambda t: ["run", "--monitor-wait", "nan"],
     "argument --monitor-wait: nan is out of range [0, 3600]"),
    ("view-out-under-file", lambda t: ["view", "x.jsonl", "-o",
                                       os.path.join(_file(t, "f", ""), "p.html")],
     ("p.html: -o: ", "f is a file, not a folder")),
    ("delay-negative", lambda t: ["replay", "x.jsonl", "--delay", "-1"],
     "argument --delay: -1 is out of range [0, 3600]"),
    ("delay-inf", lambda t: ["replay", "x.jsonl", "--delay", "inf"],
     "argument --delay: inf is out of range [0, 3600]"),
]


@pytest.mark.parametrize("argv_of, fragment", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                      argv_of: Callable[[Path], list[str]],
                                      fragment: str | tuple[str, ...]) -> None:
    argv = argv_of(tmp_path)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    lines = err.splitlines()
    if "argument " in lines[-1]:  # argparse: its usage, then the one error line
        assert lines[0].startswith("usage: "), err
    else:
        assert len(lines) == 1, err
    for part in (fragment,) if isinstance(fragment, str) else fragment:
        assert part in lines[-1], err


def test_output_checks_leave_nothing_behind(tmp_path: Path) -> None:
    """The writability probe removes its test file; a missing folder is not created."""
    reader.check_writable(tmp_path / "a" / "b" / "run.jsonl", "--log")
    reader.check_writable(tmp_path / "out", "--out", folder=True)
    assert list(tmp_path.iterdir()) == []


def test_yaml_12_numbers() -> None:
    data = parse_yaml("a: [1e-4, 1E5, -2.5e-3, .5e1, -.5, 1.0e+3, 12, 0x1f, 1_000, 1e, e5, "
                      "1.2.3, yes, .inf]\n")
    assert data["a"] == [1e-4, 1e5, -2.5e-3, 5.0, -0.5, 1000.0, 12, 31, 1000, "1e", "e5",
                         "1.2.3", True, float("inf")]
    assert [type(v) for v in data["a"][:6]] == [float] * 6
    assert parse_override("noise_force_n=1e-4") == ("noise_force_n", 1e-4)
    assert parse_override("friction_peg=[0, 2E-1]") == ("friction_peg", [0, 0.2])


def test_scenario_with_yaml_12_numbers_is_valid(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    path = _file(tmp_path, "s.yaml", SCENARIO_OK)
    assert main(["validate", path]) == 0, capsys.readouterr().err
    from bt_assembly.sim.scenario import load_scenario

    sc = load_scenario(path)
    assert sc["noise_joint_pos_rad"] == (1e-4, 1e-4) and sc["force_limit_n"] == 40.0


def test_lines_are_kept_and_limits_hold_at_the_edge() -> None:
    """Line numbers come through the (libyaml or Python) parser; the depth limit counts every
    level, so a document nested exactly MAX_DEPTH levels still loads."""
    data = parse_yaml("a: 1\nb:\n  - x\n  - {c: 2}\n")
    assert data.line_of("b") == 2 and data["b"].line_of(1) == 4
    edge = "[" * (reader.MAX_DEPTH - 1) + "1" + "]" * (reader.MAX_DEPTH - 1)
    parse_yaml(edge)
    with pytest.raises(ConfigError, match="nested deeper than 64 levels"):
        parse_yaml("[" + edge + "]")


def test_python_parser_message_for_small_files() -> None:
    """A syntax error in a small file reads as the pure-Python parser words it (naming the
    character), with the same line from either parser."""
    with pytest.raises(ConfigError, match=r"^f\.yaml:2: YAML syntax error: found character "
                                          r"'@' that cannot start any token$"):
        parse_yaml("a: 1\nb: @x\n", file="f.yaml")
    big = "a: 1\n" + "#" * (yaml_reader.PY_MESSAGE_MAX_BYTES + 10) + "\nb: @x\n"
    with pytest.raises(ConfigError, match=r"^f\.yaml:3: YAML syntax error: "):
        parse_yaml(big, file="f.yaml")
