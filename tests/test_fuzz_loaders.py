"""Fuzz the tree, scenario and suite loaders with random structural corruption of the shipped
files (fixed seed): every corrupted file is accepted or refused with exit 2 and one line per
file, never a traceback and never a hang.

Half the mutants are edits of the parsed document (a value deleted, replaced by a value of
another type or magnitude, wrapped, nested 70 deep, a key misspelt, two values swapped), dumped
back to YAML; the other half are edits of the bytes (truncated, a line deleted, duplicated,
swapped or re-indented, a YAML indicator, a control character or a non-UTF-8 byte inserted).
Trees run through ``validate`` in a copy of ``trees/`` (so includes resolve, and a corrupted
included file is also met through ``assembly.yaml``), the scenario through ``validate``, suites
through ``eval --suite FILE --list`` (parsed and checked, nothing run).
"""

from __future__ import annotations

import random
import shutil
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from bt_assembly.cli import main

REPO = Path(__file__).resolve().parent.parent
SEED = 20261216
CASES = 240
HANG_S = 30  # a hang guard, not a speed target (bench/input_refusal.py measures speed)

EVIL: list[Any] = [None, "", "x", "none", -1, 0, 1, 10**30, -1e308, 1e308, float("nan"),
                   float("inf"), True, [], {}, [1, 2, 3], {"type": "Sequence"}, "1e-4", 1e-4,
                   "../../nowhere.yaml", "a" * 5000, "\t", "{", "*x", 0.5, [[0.1, 0.2]],
                   {"a": {"b": {"c": None}}}, "Sequence", "Align", -0.0]
INSERTS = [b"\xff", b"\x00", b"\t", b"\xc3", b"&a ", b"*a ", b"!!python/object:os.system ",
           b"<<: *a\n", b"%YAML 1.1\n", b"---\n", b"? ", b"|\n", b">", b"@", b"`", b"[", b"{",
           b"}", b"]", b": ", b"- ", b"'", b'"', b"#", b"\r", b"\xef\xbb\xbf", b"1e9",
           b"!!binary ", b"!!set ", b"~", b"\\u0000", b"[" * 2000,
           b"[" * 1000 + b"1" + b"]" * 1000, b"\xfe\xff", b"\x80", b"\x1b"]


def _slots(doc: Any) -> Iterator[tuple[Any, Any]]:
    """Every (container, key or index) of the document, depth first."""
    stack = [doc]
    while stack:
        node = stack.pop()
        if isinstance(node, dict):
            for k, v in node.items():
                yield node, k
                stack.append(v)
        elif isinstance(node, list):
            for i, v in enumerate(node):
                yield node, i
                stack.append(v)


def _typo(word: str, rng: random.Random) -> str:
    if len(word) < 2:
        return word + "x"
    i = rng.randrange(len(word) - 1)
    op = rng.randrange(3)
    if op == 0:
        return word[:i] + word[i + 1] + word[i] + word[i + 2:]
    if op == 1:
        return word[:i] + word[i + 1:]
    return word[:i] + rng.choice("aeiouxz_") + word[i:]


def _nest(value: Any, levels: int) -> Any:
    for _ in range(levels):
        value = [value]
    return value


def mutate_document(text: str, rng: random.Random) -> bytes:
    doc = yaml.safe_load(text)
    slots = list(_slots(doc))
    if not slots:
        return text.encode()
    for _ in range(rng.choice((1, 1, 2, 3))):
        parent, key = rng.choice(slots)
        gone = key not in parent if isinstance(parent, dict) else key >= len(parent)
        if gone:  # removed by an earlier edit of this mutant
            continue
        op = rng.randrange(8)
        if op == 0:
            del parent[key]
            slots = list(_slots(doc))
            if not slots:
                break
        elif op == 1:
            parent[key] = rng.choice(EVIL)
        elif op == 2:
            parent[key] = [parent[key]] if rng.random() < 0.5 else {"x": parent[key]}
        elif op == 3:
            parent[key] = _nest(parent[key], 70)
        elif op == 4 and isinstance(parent, dict) and isinstance(key, str):
            parent[_typo(key, rng)] = parent.pop(key)
        elif op == 5:
            other, okey = rng.choice(slots)
            try:
                parent[key], other[okey] = other[okey], parent[key]
            except (KeyError, IndexError):
                pass
        elif op == 6 and isinstance(parent, list):
            parent.append(parent[key])
        else:
            value = parent[key]
            if isinstance(value, str):
                parent[key] = _typo(value, rng)
            elif isinstance(value, (int, float)) and not isinstance(value, bool):
                parent[key] = value * rng.choice((-1, 1000, 1e-9, 0))
            else:
                parent[key] = rng.choice(EVIL)
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True).encode()


def mutate_bytes(data: bytes, rng: random.Random) -> bytes:
    lines = data.split(b"\n")
    op = rng.randrange(8)  # 5, 6, 7: an insertion
    if op == 0:
        return data[:rng.randrange(len(data) + 1)]
    if op in (1, 2, 3):
        i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
        if op == 1:
            del lines[i]
        elif op == 2:
            lines.insert(i, lines[j])
        else:
            lines[i], lines[j] = lines[j], lines[i]
        return b"\n".join(lines)
    if op == 4:
        i = rng.randrange(len(lines))
        shift = rng.choice((-3, -2, -1, 1, 2, 3))
        lines[i] = lines[i][-shift:] if shift < 0 else b" " * shift + lines[i]
        return b"\n".join(lines)
    at = rng.randrange(len(data) + 1)
    return data[:at] + rng.choice(INSERTS) + data[at:]


@pytest.fixture(scope="module")
def sandbox(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("fuzz")
    shutil.copytree(REPO / "trees", root / "trees")
    (root / "suites").mkdir()
    for f in sorted((REPO / "suites").glob("*.yaml")):
        shutil.copy(f, root / "suites" / f.name)
    shutil.copy(REPO / "assets" / "paper.yaml", root / "scenario.yaml")
    return root


def _targets(root: Path) -> list[tuple[str, Path]]:
    trees = sorted((root / "trees").rglob("*.yaml"))
    suites = sorted((root / "suites").glob("*.yaml"))
    return ([("tree", p) for p in trees] + [("scenario", root / "scenario.yaml")] * 3
            + [("suite", p) for p in suites])


class Hang(Exception):
    pass


def _on_alarm(signum: int, frame: Any) -> None:
    raise Hang(f"a loader ran for more than {HANG_S} s")


def test_corrupted_shipped_files_never_traceback(sandbox: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    rng = random.Random(SEED)
    targets = _targets(sandbox)
    assembly = sandbox / "trees" / "assembly.yaml"
    outcomes = {0: 0, 2: 0}
    old = signal.signal(signal.SIGALRM, _on_alarm)
    try:
        for case in range(CASES):
            kind, path = rng.choice(targets)
            original = path.read_bytes()
            if rng.random() < 0.5:
                mutant = mutate_document(original.decode(), rng)
            else:
                mutant = mutate_bytes(original, rng)
            path.write_bytes(mutant)
            if kind == "suite":
                argv = ["eval", "--suite", str(path), "--list"]
            else:
                argv = ["validate", str(path)]
                if kind == "tree" and path != assembly:
                    argv.append(str(assembly))  # meet it as an include too
            signal.alarm(HANG_S)
            try:
                code = main(argv)
            except Exception as exc:  # noqa: BLE001 - the failure being hunted
                raise AssertionError(f"case {case}: {argv} raised {exc!r} on:\n"
                                     f"{mutant[:2000]!r}") from exc
            finally:
                signal.alarm(0)
                path.write_bytes(original)
            err = capsys.readouterr().err
            assert code in (0, 2), (case, argv, err)
            outcomes[code] += 1
            lines = err.splitlines()
            if code == 2:
                assert lines, (case, argv)
                n_files = len(argv) - 1 if argv[0] == "validate" else 1
                assert len(lines) <= n_files, (case, argv, err)
                assert all(str(sandbox) in line for line in lines), (case, argv, err)
    finally:
        signal.signal(signal.SIGALRM, old)
    # The corruption must actually bite (most mutants refused) without refusing everything.
    assert outcomes[2] > CASES // 2 and outcomes[0] > 0, outcomes
