"""Compares two ``bt-assembly eval`` reports episode by episode.

    python bench/compare_reports.py A B [--stats]

``A`` and ``B`` are ``report.json`` files, or the ``--out`` folders that hold them. Each
episode is found by scenario, controller and seed (``report["scenarios"][i]["results"][ctrl]
["per_episode"]``), and every field of its record is compared for exact equality, except the
wall-clock ones (:data:`WALL_CLOCK`: ``wall_s`` and any ``*_wall_s``), which depend on the
machine and not on the seeds. An episode in only one report is a difference too. With
``--stats`` the rest of each row (success rate, interval, percentiles, expectations, status:
everything but ``per_episode``), the paired comparisons and the report's ``failed``, ``ok``
and ``notes`` are compared as well (paths in those relative to each report's checkout, so
reports made in two checkouts compare equal).

Prints ``identical: N episodes ...`` and exits 0, or one line per difference
(``<scenario>/<controller>/seed <s>: <field>: <A value> != <B value>``) and exits 1; a file
that cannot be read or is not an eval report exits 2 with one line naming it.

Use: run the same suite on two versions of the code (``bt-assembly eval --suite sanity
--workers 2 --out DIR``) and compare the two folders; a change of structure that changes no
behaviour leaves every episode the same.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

from bt_assembly.errors import ConfigError  # noqa: E402
from bt_assembly.reader import read_json  # noqa: E402

WALL_CLOCK = ("wall_s",)
"""Record fields measured on the wall clock (also any field ending in ``_wall_s``)."""

Key = tuple[str, str, int]


def is_wall_clock(name: str) -> bool:
    return name in WALL_CLOCK or name.endswith("_wall_s")


def load_report(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The report at ``path`` (a ``report.json``, or a folder holding one), checked for the
    parts this script reads; a one-line :class:`ConfigError` otherwise."""
    p = Path(path)
    if p.is_dir():
        p = p / "report.json"
    data = read_json(p, "eval report")
    if not isinstance(data, dict) or not isinstance(data.get("scenarios"), list):
        raise ConfigError("not a bt-assembly eval report (no 'scenarios' list)", file=str(p))
    for i, sc in enumerate(data["scenarios"]):
        if not (isinstance(sc, dict) and isinstance(sc.get("name"), str)
                and isinstance(sc.get("results"), dict)):
            raise ConfigError("expected an object with 'name' and 'results'", file=str(p),
                              field=f"scenarios[{i}]")
        for ctrl, row in sc["results"].items():
            eps = row.get("per_episode", []) if isinstance(row, dict) else None
            if not isinstance(eps, list) or not all(
                    isinstance(e, dict) and isinstance(e.get("seed"), int) for e in eps):
                raise ConfigError("expected a list of records with an integer 'seed'",
                                  file=str(p), field=f"scenarios[{i}].results.{ctrl}"
                                                     ".per_episode")
    return data


def episodes(report: Mapping[str, Any]) -> dict[Key, dict[str, Any]]:
    """``{(scenario, controller, seed): record}`` of every episode in the report."""
    out: dict[Key, dict[str, Any]] = {}
    for sc in report["scenarios"]:
        for ctrl, row in sc["results"].items():
            for e in row.get("per_episode", []):
                out[(sc["name"], ctrl, e["seed"])] = e
    return out


def _field_diffs(where: str, a: Mapping[str, Any], b: Mapping[str, Any],
                 skip: tuple[str, ...] = ()) -> Iterator[str]:
    for name in sorted(set(a) | set(b), key=str):
        if name in skip or is_wall_clock(name):
            continue
        if name not in a:
            yield f"{where}: {name}: missing in A (B: {b[name]!r})"
        elif name not in b:
            yield f"{where}: {name}: missing in B (A: {a[name]!r})"
        elif a[name] != b[name]:
            yield f"{where}: {name}: {a[name]!r} != {b[name]!r}"


def episode_diffs(a: Mapping[str, Any], b: Mapping[str, Any]) -> tuple[int, list[str]]:
    """The number of episodes in both reports and one line per difference between them."""
    ea, eb = episodes(a), episodes(b)
    lines = []
    for key in sorted(set(ea) | set(eb)):
        where = f"{key[0]}/{key[1]}/seed {key[2]}"
        if key not in eb:
            lines.append(f"{where}: only in A")
        elif key not in ea:
            lines.append(f"{where}: only in B")
        else:
            lines.extend(_field_diffs(where, ea[key], eb[key]))
    return len(set(ea) & set(eb)), lines


def checkout_root(report: Mapping[str, Any]) -> str | None:
    """The checkout a report was made in: the part of its tree path before ``/trees/`` (the
    report names files by absolute path, so two checkouts differ there and nowhere else)."""
    tree = report.get("tree")
    if isinstance(tree, str) and "/trees/" in tree:
        return tree.split("/trees/", 1)[0]
    return None


def _relative(value: Any, root: str | None) -> Any:
    """``value`` with every occurrence of ``root`` in its strings replaced by ``<root>``."""
    if root is None:
        return value
    if isinstance(value, str):
        return value.replace(root, "<root>")
    if isinstance(value, list):
        return [_relative(v, root) for v in value]
    if isinstance(value, dict):
        return {k: _relative(v, root) for k, v in value.items()}
    return value


def stats_diffs(a: Mapping[str, Any], b: Mapping[str, Any]) -> list[str]:
    """Differences of the rows' statistics, the paired comparisons and the verdict (file
    paths in the verdict's notes compared relative to each report's checkout)."""
    keys = ("failed", "ok", "notes")
    lines = list(_field_diffs("report", _relative({k: a.get(k) for k in keys}, checkout_root(a)),
                              _relative({k: b.get(k) for k in keys}, checkout_root(b))))
    sa = {sc["name"]: sc for sc in a["scenarios"]}
    sb = {sc["name"]: sc for sc in b["scenarios"]}
    for name in sorted(set(sa) & set(sb)):
        ra, rb = sa[name]["results"], sb[name]["results"]
        for ctrl in sorted(set(ra) | set(rb)):
            if ctrl not in ra or ctrl not in rb:
                lines.append(f"{name}/{ctrl}: row only in {'A' if ctrl in ra else 'B'}")
                continue
            lines.extend(_field_diffs(f"{name}/{ctrl}", ra[ctrl], rb[ctrl],
                                      skip=("per_episode",)))
        pa, pb = sa[name].get("paired") or {}, sb[name].get("paired") or {}
        lines.extend(_field_diffs(f"{name}/paired", pa, pb))
    for name in sorted(set(sa) ^ set(sb)):
        lines.append(f"{name}: scenario only in {'A' if name in sa else 'B'}")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", metavar="A", help="report.json, or an eval --out folder")
    ap.add_argument("b", metavar="B", help="report.json, or an eval --out folder")
    ap.add_argument("--stats", action="store_true",
                    help="also compare the rows' statistics, the paired comparisons and the "
                         "verdict")
    args = ap.parse_args(argv)
    try:
        a, b = load_report(args.a), load_report(args.b)
    except ConfigError as exc:
        print(f"compare_reports: {exc}", file=sys.stderr)
        return 2
    n, lines = episode_diffs(a, b)
    if args.stats:
        lines += stats_diffs(a, b)
    if lines:
        for line in lines:
            print(line)
        print(f"{len(lines)} difference(s) (A: {args.a}, B: {args.b})")
        return 1
    what = " and the statistics" if args.stats else ""
    print(f"identical: {n} episodes{what} (wall-clock fields left out)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
