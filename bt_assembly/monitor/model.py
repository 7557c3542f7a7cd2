"""The browser monitor's data: a tick log (or live ticks) in the compact form the page reads.

The page gets one JSON object::

    {"format": 1, "source": "run.jsonl", "live": false, "complete": true, "notes": [...],
     "tree": {...header tree...}, "meta": {...}, "layout": {"width", "height", "nodes": [...]},
     "skills": [node index, ...], "ticks": [compact tick, ...], "record": {...} | null}

``layout.nodes`` (:meth:`bt_assembly.treelayout.Layout.to_dict`) lists the tree's nodes
parents first in child order, the order of :func:`bt_assembly.skills.ticklog.node_paths`;
a node's index is its position there. A compact tick is::

    {"k": 12, "t": 0.3, "r": "R", "s": "RRF-S...", "f": {"3": "not yet: ..."}, "v": {...}}

``s`` holds one character per node (``R`` RUNNING, ``S`` SUCCESS, ``F`` FAILURE, ``-``
INVALID), ``r`` the root's; ``f`` holds only the feedback messages that changed since the
previous tick (``""`` when a message was cleared); ``v`` is the log line's ``values``. Sending
changes keeps a 10,000-tick page small, and the same form streams to a live page.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

from bt_assembly.errors import ConfigError

FORMAT = 1
STATUS_CODES = {"RUNNING": "R", "SUCCESS": "S", "FAILURE": "F", "INVALID": "-"}


def _flatten(tree: Mapping[str, Any], file: str | None,
             line: int | None) -> list[Mapping[str, Any]]:
    out: list[Mapping[str, Any]] = []

    def walk(node: Any, where: str) -> None:
        if not isinstance(node, Mapping) or not isinstance(node.get("path"), str) \
                or not isinstance(node.get("name"), str):
            raise ConfigError(f"header.tree{where}: expected a node with 'name' and 'path'",
                              file=file, line=line)
        out.append(node)
        kids = node.get("children", [])
        if not isinstance(kids, list):
            raise ConfigError(f"header.tree{where}.children: expected a list", file=file,
                              line=line)
        for i, c in enumerate(kids):
            walk(c, f"{where}.children[{i}]")

    walk(tree, "")
    return out


class Encoder:
    """Turns tick-log records of one tree into compact ticks (see the module docstring)."""

    def __init__(self, tree: Mapping[str, Any], *, file: str | None = None,
                 line: int | None = None) -> None:
        from bt_assembly import treelayout

        self.tree = tree
        self.file = file
        flat = _flatten(tree, file, line)
        self.paths = [str(n["path"]) for n in flat]
        self.index = {p: i for i, p in enumerate(self.paths)}
        if len(self.index) != len(self.paths):
            raise ConfigError("header.tree: two nodes share a path", file=file, line=line)
        self.skills = [i for i, n in enumerate(flat) if n.get("type") == "Skill"]
        lay = treelayout.layout(treelayout.from_structure(tree))
        self.layout = lay.to_dict()
        keys = [n["key"] for n in self.layout["nodes"]]
        assert keys == self.paths, "layout order differs from the node order"
        self._feedback: dict[int, str] = {}

    def encode(self, rec: Mapping[str, Any], line: int | None = None) -> dict[str, Any]:
        """The compact form of one tick record; raises :class:`ConfigError` naming the line
        and the field when the record does not fit the tree."""
        def bad(field: str, reason: str) -> ConfigError:
            return ConfigError(reason, file=self.file, line=line, field=field)

        statuses = rec.get("statuses", {})
        feedback = rec.get("feedback", {})
        values = rec.get("values", {})
        if not isinstance(statuses, Mapping):
            raise bad("statuses", "expected a mapping of node path to status")
        if not isinstance(feedback, Mapping):
            raise bad("feedback", "expected a mapping of node path to message")
        if values is None:
            values = {}
        if not isinstance(values, Mapping):
            raise bad("values", "expected a mapping")
        t = rec.get("t")
        if t is not None and (isinstance(t, bool) or not isinstance(t, (int, float))):
            raise bad("t", f"expected a number or null, got {t!r}")
        codes = ["-"] * len(self.paths)
        for path, status in statuses.items():
            i = self.index.get(path)
            if i is None:
                raise bad("statuses", f"unknown node path {path!r} (not in the header's tree)")
            code = STATUS_CODES.get(status) if isinstance(status, str) else None
            if code is None:
                raise bad(f"statuses.{path}", f"unknown status {status!r} (expected one of "
                                              f"{', '.join(STATUS_CODES)})")
            codes[i] = code
        root = rec.get("status", "INVALID")
        if not isinstance(root, str) or root not in STATUS_CODES:
            raise bad("status", f"unknown status {root!r}")
        changes: dict[str, str] = {}
        now: dict[int, str] = {}
        for path, msg in feedback.items():
            i = self.index.get(path)
            if i is None:
                raise bad("feedback", f"unknown node path {path!r} (not in the header's tree)")
            now[i] = str(msg)
        for i, msg in now.items():
            if self._feedback.get(i) != msg:
                changes[str(i)] = msg
        for i in self._feedback:
            if i not in now:
                changes[str(i)] = ""
        self._feedback = now
        tick = rec.get("tick")
        return {"k": tick, "t": t, "r": STATUS_CODES[root], "s": "".join(codes), "f": changes,
                "v": dict(values)}

    def model(self, ticks: list[dict[str, Any]], *, source: str = "", live: bool = False,
              meta: Any = None, record: Any = None, complete: bool = True,
              notes: list[str] | None = None) -> dict[str, Any]:
        """The page's data object (see the module docstring)."""
        return {"format": FORMAT, "source": source, "live": live, "complete": complete,
                "notes": list(notes or []), "tree": self.tree, "meta": meta or {},
                "layout": self.layout, "skills": self.skills, "ticks": ticks,
                "record": record}


def read_log(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The page data of the tick log at ``path`` (``<path>.part`` when only that exists).

    A log cut off (no footer, or a torn last line) loads with a note; a line that is not a
    tick log's raises :class:`ConfigError` (``file:line: field: reason``)."""
    from bt_assembly.skills.ticklog import log_file, log_lines

    path = log_file(path)
    enc: Encoder | None = None
    meta: Any = {}
    ticks: list[dict[str, Any]] = []
    record = None
    notes: list[str] = []
    finished = False
    for kind, lineno, rec in log_lines(path):
        if kind == "torn":
            notes.append(f"the log ends mid-line at line {lineno}: the run was cut off")
            break
        if kind == "header":
            header = rec
            if enc is not None:
                raise ConfigError("a second header line", file=path, line=lineno)
            if not isinstance(header, Mapping) or not isinstance(header.get("tree"), Mapping):
                raise ConfigError("header has no tree structure", file=path, line=lineno,
                                  field="header.tree")
            enc = Encoder(header["tree"], file=path, line=lineno)
            meta = header.get("meta") or {}
            continue
        if kind == "footer":
            foot = rec
            if isinstance(foot, Mapping) and isinstance(foot.get("record"), Mapping):
                record = foot["record"]
            finished = True
            continue
        assert enc is not None  # log_lines refuses a tick before the header
        ticks.append(enc.encode(rec, lineno))
    if enc is None:
        raise ConfigError("no header line: not a tick log", file=path)
    if not finished and not notes:
        notes.append("no footer: the log is incomplete (the run was cut off or is still "
                     "running)")
    return enc.model(ticks, source=os.path.basename(path), meta=meta, record=record,
                     complete=finished, notes=notes)
