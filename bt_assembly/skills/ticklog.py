"""Tick logs: one JSON line per tree tick, and a replay that prints them as trees.

Format (``.jsonl``, one JSON object per line)::

    {"header": {"format": 1, "tree": {"name": "Assembly", "type": "Sequence",
                "kind": "sequence_with_memory", "path": "Assembly", "children": [...]},
                "meta": {...}}}
    {"tick": 1, "t": 0.025, "status": "RUNNING",
     "statuses": {"Assembly": "RUNNING", "Assembly/Align": "RUNNING", ...},
     "feedback": {"Assembly/Align/Align.post": "not yet: aligned: ..."},
     "values": {"phase": "approach", "wrench": [0.1, ...]}}
    ...
    {"footer": {"ticks": 412, "status": "SUCCESS", "record": {...}}}

* ``tick`` counts from 1; ``t`` is the simulated time passed to :meth:`TickLogger.log` (or
  returned by ``clock``), ``null`` if none; ``status`` is the root's status.
* Nodes are named by *path*: the names from the root down joined by ``/``; a name repeated
  among siblings gets ``#2``, ``#3``. ``statuses`` holds every node that is not INVALID,
  ``feedback`` every non-empty ``feedback_message``.
* ``values`` is what the ``values`` callback returned. Numpy arrays and scalars become lists
  and numbers, tuples lists, NaN and infinities ``null``, anything else its ``str``.
* The tree's shape is recorded once in the header; it must not change while logging.
* The footer's ``record``, where present, is the episode record (``run --json``).

The log is written to ``<file>.part``, flushed after every line, and renamed to ``<file>``
by :meth:`TickLogger.close`, so a log that exists under its final name is complete; a
crashed run leaves ``<file>.part`` (which :func:`replay` reads too). Leaving a ``with
TickLogger(...)`` block by an exception also leaves the ``.part`` file.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from typing import Any, TextIO

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import Status

from bt_assembly.errors import ConfigError
from bt_assembly.reader import iter_lines, json_loads

FORMAT = 1
STATUS_SYMBOLS = {"RUNNING": "*", "SUCCESS": "o", "FAILURE": "x", "INVALID": "-"}
KIND_SYMBOLS = {
    "sequence_with_memory": "{-}",
    "sequence_without_memory": "[-]",
    "selector_with_memory": "{o}",
    "selector_without_memory": "[o]",
    "parallel": "/_/",
    "decorator": "-^-",
    "behaviour": "-->",
}


def display_kind(node: Behaviour) -> str:
    """The py_trees display category of a node (the keys of :data:`KIND_SYMBOLS`)."""
    if isinstance(node, py_trees.composites.Parallel):
        return "parallel"
    if isinstance(node, py_trees.decorators.Decorator):
        return "decorator"
    if isinstance(node, py_trees.composites.Sequence):
        return "sequence_with_memory" if node.memory else "sequence_without_memory"
    if isinstance(node, py_trees.composites.Selector):
        return "selector_with_memory" if node.memory else "selector_without_memory"
    return "behaviour"


def node_paths(root: Behaviour) -> list[tuple[Behaviour, str]]:
    """``(node, path)`` for every node, parents before children."""
    out: list[tuple[Behaviour, str]] = []

    def walk(node: Behaviour, path: str) -> None:
        out.append((node, path))
        used: dict[str, int] = {}
        for child in node.children:
            k = used.get(child.name, 0) + 1
            used[child.name] = k
            label = child.name if k == 1 else f"{child.name}#{k}"
            walk(child, f"{path}/{label}")

    walk(root, root.name)
    return out


def tree_structure(root: Behaviour) -> dict[str, Any]:
    """The nested ``{name, type, kind, path, children}`` description kept in the header."""
    paths = {id(n): p for n, p in node_paths(root)}

    def describe(node: Behaviour) -> dict[str, Any]:
        return {"name": node.name, "type": type(node).__name__, "kind": display_kind(node),
                "path": paths[id(node)], "children": [describe(c) for c in node.children]}

    return describe(root)


def jsonable(value: Any) -> Any:
    """``value`` made JSON-safe (see the module docstring)."""
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Status):
        return value.name
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    tolist = getattr(value, "tolist", None)
    if callable(tolist):  # numpy arrays and scalars
        return jsonable(tolist())
    return str(value)


def tick_record(paths: list[tuple[Behaviour, str]], root: Behaviour, tick: int,
                t: float | None, values: Mapping[str, Any] | None) -> dict[str, Any]:
    """One tick line (see the module docstring) from the nodes' current statuses and
    feedback; ``paths`` is :func:`node_paths` of ``root``."""
    statuses: dict[str, str] = {}
    feedback: dict[str, str] = {}
    for node, path in paths:
        if node.status != Status.INVALID:
            statuses[path] = node.status.name
        if node.feedback_message:
            feedback[path] = str(node.feedback_message)
    return {"tick": tick, "t": jsonable(None if t is None else float(t)),
            "status": root.status.name, "statuses": statuses,
            "feedback": feedback, "values": jsonable(dict(values or {}))}


class TickLogger:
    """Writes one JSON line per tick of the tree under ``root`` to ``path``.

    Call :meth:`log` after each tick (``logger.log(sim_time)``), or register the logger as a
    post-tick handler (``tree.add_post_tick_handler(logger)``; the time then comes from
    ``clock``). ``values()`` supplies the ``values`` of each line; ``meta`` goes into the
    header. :meth:`close` (or leaving a ``with`` block normally) completes the file.
    """

    def __init__(self, path: str | os.PathLike[str], root: Behaviour, *,
                 values: Callable[[], Mapping[str, Any]] | None = None,
                 clock: Callable[[], float] | None = None,
                 meta: Mapping[str, Any] | None = None) -> None:
        self.path = os.fspath(path)
        self.part_path = self.path + ".part"
        self.root = root
        self.values = values
        self.clock = clock
        self.ticks = 0
        self._paths = node_paths(root)
        parent = os.path.dirname(self.path)
        if parent:
            os.makedirs(parent, exist_ok=True)
        self._fh: TextIO | None = open(self.part_path, "w", encoding="utf-8")
        self._write({"header": {"format": FORMAT, "tree": tree_structure(root),
                                "meta": jsonable(dict(meta or {}))}})

    @property
    def closed(self) -> bool:
        """Whether the log file is closed (:meth:`close` ran)."""
        return self._fh is None

    def _write(self, record: Mapping[str, Any]) -> None:
        if self._fh is None:
            raise ValueError(f"tick log {self.path} is closed")
        self._fh.write(json.dumps(record, separators=(",", ":")) + "\n")
        self._fh.flush()

    def log(self, t: float | None = None, *,
            values: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Appends the current statuses as one line and returns the record. ``t`` defaults to
        ``clock()``; ``values`` to ``values()``."""
        if t is None and self.clock is not None:
            t = self.clock()
        if values is None and self.values is not None:
            values = self.values()
        self.ticks += 1
        record = tick_record(self._paths, self.root, self.ticks, t, values)
        self._write(record)
        return record

    def __call__(self, tree: py_trees.trees.BehaviourTree) -> None:
        """Post-tick handler form."""
        self.log()

    def close(self, complete: bool = True, record: Mapping[str, Any] | None = None) -> None:
        """Writes the footer and renames ``<file>.part`` to ``<file>`` (``complete=False``:
        only closes, leaving the ``.part`` file). ``record`` (the episode record, ``run
        --json``) goes into the footer as ``record``. Closing twice does nothing."""
        if self._fh is None:
            return
        try:
            if complete:
                foot: dict[str, Any] = {"ticks": self.ticks, "status": self.root.status.name}
                if record is not None:
                    foot["record"] = jsonable(dict(record))
                self._write({"footer": foot})
        finally:
            self._fh.close()
            self._fh = None
        if complete:
            os.replace(self.part_path, self.path)

    def __enter__(self) -> TickLogger:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.close(complete=exc_type is None)


LOG_MAX_DEPTH = 256
"""Deepest JSON nesting a tick log line may have (the header's tree nests two levels per tree
level)."""


def _check_header_tree(tree: Any, path: str, lineno: int) -> None:
    """Every node of the header's tree is an object with a string ``name`` and ``path`` and a
    list of ``children``, so :func:`render_tick` can walk it."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if not isinstance(node, dict) or not isinstance(node.get("name"), str) \
                or not isinstance(node.get("path"), str) \
                or not isinstance(node.get("children", []), list):
            raise ConfigError("header tree: every node needs a string 'name' and 'path' and "
                              "a list of 'children'", file=path, line=lineno)
        stack.extend(node.get("children", []))


def read_records(path: str) -> Iterator[tuple[int, dict[str, Any] | None, str]]:
    """``(line number, record or None if truncated, raw)`` for each non-blank line of a tick
    log; a line that is not a JSON object raises :class:`ConfigError` (file and line), except
    a last line cut off mid-write, which gives ``None``."""
    for i, raw in iter_lines(path, "tick log"):
        if not raw.strip():
            continue
        try:
            rec = json_loads(raw, path, i, max_depth=LOG_MAX_DEPTH)
        except json.JSONDecodeError as exc:
            if not raw.endswith("\n"):  # only the last line can lack its newline
                yield i, None, raw  # the writer was cut off mid-line
                return
            raise ConfigError(f"not a JSON line: {exc.msg}", file=path, line=i) from None
        if not isinstance(rec, dict):
            raise ConfigError("expected a JSON object per line", file=path, line=i)
        yield i, rec, raw


def log_file(path: str | os.PathLike[str]) -> str:
    """``path``, or ``<path>.part`` when only that exists (a run still logging, or cut off)."""
    path = os.fspath(path)
    if not os.path.exists(path) and os.path.exists(path + ".part"):
        path = path + ".part"
    return path


def log_lines(path: str) -> Iterator[tuple[str, int, Any]]:
    """The lines of the tick log at ``path`` by kind, as ``(kind, line number, value)``:
    ``("header", i, header)``, ``("tick", i, record)``, ``("footer", i, footer)`` and, for a
    last line cut off mid-write, ``("torn", i, None)`` (the last item). A line that is no
    header, tick or footer, or a tick before any header, raises :class:`ConfigError`."""
    header_seen = False
    for lineno, rec, _ in read_records(path):
        if rec is None:
            yield "torn", lineno, None
            return
        if "header" in rec:
            header_seen = True
            yield "header", lineno, rec["header"]
            continue
        if "footer" in rec:
            yield "footer", lineno, rec["footer"]
            continue
        if "tick" not in rec:
            raise ConfigError("expected a header, tick or footer line", file=path, line=lineno)
        if not header_seen:
            raise ConfigError("tick before the header: not a tick log", file=path, line=lineno)
        yield "tick", lineno, rec


def render_tick(tree: Mapping[str, Any], record: Mapping[str, Any]) -> str:
    """One tick as an ASCII tree: ``<kind> name [status] -- feedback`` per node (status
    ``*`` RUNNING, ``o`` SUCCESS, ``x`` FAILURE, ``-`` INVALID), then the values line."""
    statuses = record.get("statuses", {})
    feedback = record.get("feedback", {})
    t = record.get("t")
    head = f"--- tick {record.get('tick')}" + (f"  t={t:.3f} s" if isinstance(t, (int, float))
                                                 else "") + f"  {record.get('status', '?')} ---"
    lines = [head]

    def walk(node: Mapping[str, Any], depth: int) -> None:
        path = node["path"]
        status = statuses.get(path, "INVALID")
        line = (f"{'    ' * depth}{KIND_SYMBOLS.get(node.get('kind', ''), '-->')} "
                f"{node['name']} [{STATUS_SYMBOLS.get(status, '?')}]")
        if path in feedback:
            line += f" -- {feedback[path]}"
        lines.append(line)
        for child in node.get("children", []):
            walk(child, depth + 1)

    walk(tree, 0)
    values = record.get("values") or {}
    lines.append("values: " + (json.dumps(values, separators=(", ", ": ")) if values else "{}"))
    return "\n".join(lines) + "\n"


def replay(path: str | os.PathLike[str], out: TextIO | None = None, delay: float = 0.0) -> int:
    """Prints every tick of the log at ``path`` as an ASCII tree with statuses, feedback and
    values, sleeping ``delay`` seconds between ticks. Reads ``<path>.part`` when only that
    exists. Returns the number of ticks printed; raises :class:`ConfigError` for a file that
    is not a tick log."""
    out = sys.stdout if out is None else out
    path = log_file(path)
    tree: Mapping[str, Any] | None = None
    n = 0
    finished = False
    for kind, lineno, rec in log_lines(path):
        if kind == "torn":
            out.write(f"(log ends mid-line at line {lineno}: the run was cut off)\n")
            break
        if kind == "header":
            header = rec
            if not isinstance(header, dict) or not isinstance(header.get("tree"), dict):
                raise ConfigError("header has no tree structure", file=path, line=lineno)
            _check_header_tree(header["tree"], path, lineno)
            tree = header["tree"]
            continue
        if kind == "footer":
            foot = rec if isinstance(rec, dict) else {}
            out.write(f"--- end: {foot.get('ticks')} ticks, root {foot.get('status')} ---\n")
            finished = True
            continue
        assert tree is not None  # log_lines refuses a tick before the header
        for key in ("statuses", "feedback", "values"):
            if not isinstance(rec.get(key) or {}, dict):
                raise ConfigError(f"{key!r} is not an object", file=path, line=lineno)
        if n and delay > 0:
            time.sleep(delay)
        out.write(render_tick(tree, rec))
        n += 1
    if tree is None:
        raise ConfigError("no header line: not a tick log", file=path)
    if not finished:
        out.write(f"(no footer: {path} is incomplete)\n")
    out.flush()
    return n
