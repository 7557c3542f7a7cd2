"""Refusal speed: how long the CLI takes to refuse each class of bad input at the size limit.

    python bench/input_refusal.py [--repeat 3]

Writes worst cases just under (or over) the reader's limits (``bt_assembly.reader``) into a
temporary folder and times ``bt_assembly.cli.main`` on each in this process (best of
``--repeat``), next to the baseline of validating the shipped ``trees/assembly.yaml``. Each
row checks that the command exits 2 with one error line. The issue's target: every refusal
under 1 s for files up to the size limit.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="timings per case (best is kept)")
    a = ap.parse_args()
    if a.repeat < 1:
        ap.error("--repeat must be positive")
    os.environ.setdefault("MENAGERIE_ROOT", str(REPO.parent / "shared" / "menagerie"))
    from bt_assembly import reader, yaml_reader
    from bt_assembly.cli import main as cli

    tmp = Path(tempfile.mkdtemp(prefix="bt-refusal-"))
    lim = reader.YAML_MAX_BYTES
    small = yaml_reader.PY_MESSAGE_MAX_BYTES

    def put(name: str, data: bytes | str) -> str:
        p = tmp / name
        p.write_bytes(data if isinstance(data, bytes) else data.encode())
        return str(p)

    def sparse(name: str, size: int) -> str:
        p = tmp / name
        with open(p, "wb") as fh:
            fh.truncate(size)
        return str(p)

    def sparse_after(name: str, head: bytes, size: int) -> str:
        p = tmp / name
        with open(p, "wb") as fh:
            fh.write(head)
            fh.truncate(size)
        return str(p)

    def fill(unit: str, budget: int, head: str = "", tail: str = "") -> str:
        n = (budget - len(head) - len(tail)) // len(unit)
        return head + unit * n + tail

    def bomb() -> str:
        rows = ["a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
        rows += [f"{chr(97 + i)}: &{chr(97 + i)} [" + ", ".join([f"*{chr(96 + i)}"] * 10) + "]"
                 for i in range(1, 9)]
        return "\n".join(rows) + "\n"

    cases: list[tuple[str, Callable[[], list[str]]]] = [
        ("baseline: validate trees/assembly.yaml (accepted)",
         lambda: ["validate", str(REPO / "trees" / "assembly.yaml")]),
        ("flow list at the limit, syntax error at the end",
         lambda: ["validate", put("flow.yaml", fill("1,", lim - 1, "[", "@"))]),
        (f"flow list at {small // 1024} KiB, syntax error at the end (Python message)",
         lambda: ["validate", put("flow32.yaml", fill("1,", small, "[", "@"))]),
        ("valid flow list at the limit given as a scenario",
         lambda: ["validate", put("list.yaml", fill("1,", lim - 1, "[", "]"))]),
        ("block mapping at the limit, unknown keys",
         lambda: ["run", "--scenario", put("keys.yaml", "".join(
             f"k{i}: {i}\n" for i in range(lim // 12)))]),
        ("tree at the limit: 1 root with thousands of children",
         lambda: ["validate", put("tree.yaml", fill("  - {type: Sequence, name: s}\n", lim,
                                                     "root:\n type: Sequence\n children:\n"))]),
        ("non-UTF-8 byte at the end of a file at the limit",
         lambda: ["validate", put("utf8.yaml", fill("a: 1\n", lim - 1).encode() + b"\xff")]),
        (f"nested {lim // 2} deep (flow), at the limit",
         lambda: ["validate", put("deep.yaml", "[" * (lim // 2) + "]" * (lim // 2))]),
        ("alias bomb (10^9 values)", lambda: ["validate", put("bomb.yaml", bomb())]),
        ("50 MiB YAML (over the limit)", lambda: ["validate", sparse("big.yaml", 50 << 20)]),
        ("tick log at the limit (256 MiB, sparse), bad first line",
         lambda: ["replay", sparse_after("log.jsonl", b"{not json\n", reader.LOG_MAX_BYTES)]),
        ("eval log at the limit, bad last line",
         lambda: ["curves", put("eval.jsonl", fill('{"step": 1, "mean_return": 0}\n',
                                                   reader.EVAL_LOG_MAX_BYTES, "", "x\n")),
                  "-o", str(tmp / "c.png")]),
    ]
    base = None
    print(f"{'case':<68s} {'exit':>4s} {'ms':>8s} {'x base':>7s}")
    worst = 0.0
    for name, argv_of in cases:
        argv = argv_of()
        best = float("inf")
        for _ in range(a.repeat):
            err = io.StringIO()
            t0 = time.perf_counter()
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                code = cli(argv)
            best = min(best, time.perf_counter() - t0)
        lines = err.getvalue().splitlines()
        if base is None:
            base = best
        else:
            worst = max(worst, best)
            if code != 2 or len(lines) != 1:
                print(f"  unexpected: exit {code}, stderr {err.getvalue()!r}", file=sys.stderr)
                return 1
        print(f"{name:<68s} {code:>4d} {best * 1e3:8.1f} {best / base:7.1f}")
    print(f"slowest refusal: {worst * 1e3:.0f} ms (target < 1000 ms)")
    return 0 if worst < 1.0 else 1


if __name__ == "__main__":
    sys.exit(main())
