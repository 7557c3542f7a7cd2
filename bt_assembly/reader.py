"""The one reader for every file the CLI reads, and the check for every file it writes.

Every input file (trees, scenarios, suites, controller gains, training configs, policy
manifests and artefacts, tick logs, eval logs) is read through :func:`read_bytes`, so each
is refused the same way, before any parsing, with a one-line :class:`ConfigError` in the
project's ``<file>:<line>: <field path>: <reason>`` form:

* **size**: a YAML file over :data:`YAML_MAX_BYTES` (a tree or scenario is a few kilobytes),
  a log over :data:`LOG_MAX_BYTES`, a JSON record over :data:`JSON_MAX_BYTES`, a policy
  artefact over :data:`POLICY_MAX_BYTES` (see :data:`LIMITS`). The size is taken from
  ``stat`` and at most ``limit + 1`` bytes are ever read, so a huge file (or ``/dev/zero``)
  is refused at once;
* **encoding**: text must be UTF-8 (a leading BOM is allowed); the message names the line
  and column of the first bad byte;
* **nesting**: YAML and JSON values nest at most :data:`MAX_DEPTH` levels (the message names
  the path), and YAML aliases may not expand a document beyond :data:`MAX_NODES` values nor
  refer to their own enclosing node, so nothing downstream recurses or loops without end.

YAML is parsed with the YAML 1.1 resolvers of PyYAML's ``SafeLoader`` plus the YAML 1.2
float forms: ``1e-4``, ``1E5``, ``.5e3`` and ``-.5`` are floats (YAML 1.1 reads them as
strings); integers, booleans and nulls are unchanged. libyaml's parser is used when PyYAML
has it (about 5x faster, which keeps a refusal at the size limit under a second); a syntax
error in a file up to :data:`PY_MESSAGE_MAX_BYTES` is re-parsed with the pure-Python parser,
whose messages name the offending character.

:func:`check_writable` is called for every output path before any work starts, so an hour
of simulation is never lost to an output folder that cannot be written.
"""

from __future__ import annotations

import json
import os
import re
import stat
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from typing import Any, BinaryIO

import yaml
from yaml.composer import Composer
from yaml.constructor import SafeConstructor
from yaml.events import AliasEvent, CollectionStartEvent
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode
from yaml.resolver import Resolver

from bt_assembly.errors import ConfigError

KiB = 1024
MiB = 1024 * KiB

YAML_MAX_BYTES = 64 * KiB
"""Largest YAML input (the shipped files are at most 4.2 KiB)."""
LOG_MAX_BYTES = 256 * MiB
"""Largest tick log (read line by line; a 16 s episode logs 1.7 MiB, the longest time budget,
600 s, about 65 MiB)."""
EVAL_LOG_MAX_BYTES = 1 * MiB
"""Largest training eval log (one line of about 250 bytes per evaluation: 4000 evaluations)."""
JSON_MAX_BYTES = 1 * MiB
"""Largest single JSON file (``nominal.json``, ``best.json``)."""
POLICY_MAX_BYTES = 64 * MiB
"""Largest policy artefact (the shipped ones are 0.35 MiB)."""
MAX_DEPTH = 64
"""Deepest nesting of YAML/JSON values (the shipped trees nest 13 levels)."""
MAX_NODES = 100_000
"""Most values a YAML document may expand to through aliases."""
PY_MESSAGE_MAX_BYTES = 16 * KiB
"""Syntax errors in YAML up to this size are reported with the pure-Python parser's message."""

LIMITS: dict[str, int] = {
    "tick log": LOG_MAX_BYTES,
    "eval log": EVAL_LOG_MAX_BYTES,
    "JSON file": JSON_MAX_BYTES,
    "policy": POLICY_MAX_BYTES,
}
"""Size limit by kind of input (``what``); every other kind is YAML (:data:`YAML_MAX_BYTES`)."""


def limit_for(what: str) -> int:
    """The size limit in bytes of an input of kind ``what``."""
    return LIMITS.get(what, YAML_MAX_BYTES)


def _size_text(n: int) -> str:
    if n >= MiB:
        return f"{n / MiB:.1f} MiB"
    if n >= KiB:
        return f"{n / KiB:.1f} KiB"
    return f"{n} bytes"


def _a(what: str) -> str:
    return f"{'an' if what[:1].lower() in 'aeiou' else 'a'} {what}"


def _too_big(what: str, limit: int, size: int | None) -> str:
    lim = _size_text(limit)
    if size is None:
        got = f"more than {lim}"
    else:
        got = _size_text(size)
        if got == lim:  # just over: the rounded sizes read the same
            got, lim = f"{size} bytes", f"{limit} bytes"
    return f"too large for {_a(what)}: {got} (the limit is {lim}; is this the right file?)"


def _open_checked(p: str, what: str, limit: int) -> BinaryIO:
    """``p`` opened for binary reading, refused when missing, unreadable, a folder, or (a
    regular file) over ``limit`` bytes."""
    try:
        fh = open(p, "rb")  # closed by the caller
    except FileNotFoundError:
        raise ConfigError("file not found", file=p) from None
    except IsADirectoryError:
        raise ConfigError(f"is a folder, not {_a(what)}", file=p) from None
    except OSError as exc:
        raise ConfigError(f"cannot read: {exc.strerror or exc}", file=p) from None
    try:
        st = os.fstat(fh.fileno())
        if stat.S_ISDIR(st.st_mode):
            raise ConfigError(f"is a folder, not {_a(what)}", file=p)
        if stat.S_ISREG(st.st_mode) and st.st_size > limit:
            raise ConfigError(_too_big(what, limit, st.st_size), file=p)
    except BaseException:
        fh.close()
        raise
    return fh


def read_bytes(path: str | os.PathLike[str], what: str = "YAML file",
               limit: int | None = None) -> bytes:
    """The bytes of ``path`` (a file of kind ``what``), refused with a one-line
    :class:`ConfigError` when missing, unreadable, a folder, or over the size limit (at most
    ``limit + 1`` bytes are read, so a pipe or device cannot make it hang)."""
    p = os.fspath(path)
    limit = limit_for(what) if limit is None else limit
    with _open_checked(p, what, limit) as fh:
        try:
            data = fh.read(limit + 1)
        except OSError as exc:
            raise ConfigError(f"cannot read: {exc.strerror or exc}", file=p) from None
    if len(data) > limit:
        raise ConfigError(_too_big(what, limit, None), file=p)
    return data


def decode_text(data: bytes, file: str, what: str = "YAML file") -> str:
    """``data`` as UTF-8 text (a leading BOM dropped); a bad byte raises a
    :class:`ConfigError` naming its line and column."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise ConfigError(f"not UTF-8 text: byte 0x{data[exc.start]:02x} at column {col} "
                          f"(save the {what} as UTF-8)", file=file, line=line) from None
    return text[1:] if text.startswith("\ufeff") else text


def read_text(path: str | os.PathLike[str], what: str = "YAML file",
              limit: int | None = None) -> str:
    """The UTF-8 text of ``path`` (see :func:`read_bytes` and :func:`decode_text`)."""
    p = os.fspath(path)
    return decode_text(read_bytes(p, what, limit), p, what)


def iter_lines(path: str | os.PathLike[str], what: str = "tick log",
               limit: int | None = None) -> Iterator[tuple[int, str]]:
    """``(line number, line)`` for each line of the UTF-8 text file ``path``, read one at a
    time (so a bad first line of a large log is refused at once); each line keeps its
    ``\\n``, so only a last line cut off mid-write lacks it. The checks of :func:`read_bytes`
    come first; a line that is not UTF-8 raises a :class:`ConfigError` naming it."""
    p = os.fspath(path)
    limit = limit_for(what) if limit is None else limit
    with _open_checked(p, what, limit) as fh:
        total = 0
        for i, raw in enumerate(fh, start=1):
            total += len(raw)
            if total > limit:  # grew since the check, or not a regular file
                raise ConfigError(_too_big(what, limit, None), file=p)
            try:
                yield i, raw.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise ConfigError(f"not UTF-8 text: byte 0x{raw[exc.start]:02x} at column "
                                  f"{exc.start + 1} (save the {what} as UTF-8)", file=p,
                                  line=i) from None


# --- YAML ---------------------------------------------------------------------------------

class LineDict(dict):  # type: ignore[type-arg]
    """A mapping from YAML that remembers the line (1-based) of itself and of each key."""

    line: int | None = None
    key_lines: dict[Any, int]

    def line_of(self, key: Any) -> int | None:
        return getattr(self, "key_lines", {}).get(key, self.line)


class LineList(list):  # type: ignore[type-arg]
    """A sequence from YAML that remembers its line and the line of each item."""

    line: int | None = None
    item_lines: list[int]

    def line_of(self, index: int) -> int | None:
        lines = getattr(self, "item_lines", [])
        return lines[index] if 0 <= index < len(lines) else self.line


_FLOAT_11_12 = re.compile(r"""^(?:
     [-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
    |[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+\.[0-9_]*
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""", re.X)
"""YAML 1.1 floats (PyYAML's pattern) plus the YAML 1.2 core forms without a dot
(``1e-4``, ``1E5``) or with an unsigned exponent or a signed leading dot (``1.5e3``,
``-.5``)."""


class _Resolver12(Resolver):
    """PyYAML's resolvers with :data:`_FLOAT_11_12` in place of the YAML 1.1 float."""


_Resolver12.yaml_implicit_resolvers = {
    first: [(tag, _FLOAT_11_12 if tag == "tag:yaml.org,2002:float" else regexp)
            for tag, regexp in resolvers]
    for first, resolvers in Resolver.yaml_implicit_resolvers.items()
}


class _LimitedComposer(Composer):
    """PyYAML's composer with the nesting and alias limits (:data:`MAX_DEPTH`,
    :data:`MAX_NODES`, no recursive alias); a violation raises :class:`ConfigError` with
    the line and the path of the offending value."""

    def __init__(self) -> None:
        super().__init__()
        self._bt_path: list[str] = []
        self._bt_open: list[str | None] = []
        self._bt_weight: dict[int, int] = {}

    def _bt_where(self) -> str | None:
        parts = [p for p in self._bt_path if p]
        if len(parts) > 8:
            parts = [*parts[:4], "...", *parts[-3:]]
        text = ""
        for p in parts:
            glued = p.startswith("[") or p == "..." or not text or text.endswith("...")
            text += p if glued else f".{p}"
        return text or None

    def compose_node(self, parent: Node | None, index: Any) -> Node | None:
        event = self.peek_event()  # type: ignore[attr-defined]  # the parser's
        line = event.start_mark.line + 1 if event.start_mark is not None else None
        if isinstance(index, ScalarNode):
            label = str(index.value)
        elif isinstance(index, int):
            label = f"[{index}]"
        else:  # the document, or a mapping key (its path is the mapping's)
            label = ""
        self._bt_path.append(label)
        if isinstance(event, AliasEvent) and event.anchor in self._bt_open:
            raise ConfigError(f"alias *{event.anchor} refers to the value that contains it "
                              "(a recursive structure)", line=line, field=self._bt_where())
        if len(self._bt_path) > MAX_DEPTH:
            raise ConfigError(f"nested deeper than {MAX_DEPTH} levels", line=line,
                              field=self._bt_where())
        anchor = getattr(event, "anchor", None) if isinstance(event, CollectionStartEvent) \
            else None
        self._bt_open.append(anchor)
        try:
            node = super().compose_node(parent, index)
        finally:
            self._bt_open.pop()
            self._bt_path.pop()
        key = id(node)
        if key not in self._bt_weight:
            if isinstance(node, SequenceNode):
                weight = 1 + sum(self._bt_weight.get(id(c), 1) for c in node.value)
            elif isinstance(node, MappingNode):
                weight = 1 + sum(self._bt_weight.get(id(k), 1) + self._bt_weight.get(id(v), 1)
                                 for k, v in node.value)
            else:
                weight = 1
            if weight > MAX_NODES:
                self._bt_path.append(label)
                where = self._bt_where()
                self._bt_path.pop()
                raise ConfigError(f"expands to more than {MAX_NODES} values (through aliases)",
                                  line=line, field=where)
            self._bt_weight[key] = weight
        return node


def _construct_mapping(loader: Any, node: yaml.MappingNode) -> LineDict:
    loader.flatten_mapping(node)
    out = LineDict()
    out.line = node.start_mark.line + 1
    out.key_lines = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            kind = "mapping" if isinstance(key, dict) else "list"
            raise ConfigError(f"a {kind} cannot be a key",
                              line=key_node.start_mark.line + 1) from None
        if key in out:
            raise ConfigError(f"duplicate key {key!r}", line=key_node.start_mark.line + 1)
        out[key] = loader.construct_object(value_node, deep=True)
        out.key_lines[key] = key_node.start_mark.line + 1
    return out


def _construct_sequence(loader: Any, node: yaml.SequenceNode) -> LineList:
    out = LineList(loader.construct_object(child, deep=True) for child in node.value)
    out.line = node.start_mark.line + 1
    out.item_lines = [child.start_mark.line + 1 for child in node.value]
    return out


class PyValueLoader(yaml.reader.Reader, yaml.scanner.Scanner, yaml.parser.Parser,
                    _LimitedComposer, SafeConstructor, _Resolver12):
    """Safe loading of plain values, pure-Python parser, with the limits and YAML 1.2 floats."""

    def __init__(self, stream: Any) -> None:
        yaml.reader.Reader.__init__(self, stream)
        yaml.scanner.Scanner.__init__(self)
        yaml.parser.Parser.__init__(self)
        _LimitedComposer.__init__(self)
        SafeConstructor.__init__(self)
        _Resolver12.__init__(self)


class PyLineLoader(PyValueLoader):
    """:class:`PyValueLoader` building :class:`LineDict` / :class:`LineList`."""


PyLineLoader.add_constructor(Resolver.DEFAULT_MAPPING_TAG, _construct_mapping)
PyLineLoader.add_constructor(Resolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)

ValueLoader: type = PyValueLoader
LineLoader: type = PyLineLoader
if getattr(yaml, "__with_libyaml__", False):
    from yaml._yaml import CParser

    class CValueLoader(_LimitedComposer, CParser, SafeConstructor, _Resolver12):
        """:class:`PyValueLoader` on libyaml's parser (the composer stays Python, so the
        limits hold)."""

        def __init__(self, stream: Any) -> None:
            CParser.__init__(self, stream)
            _LimitedComposer.__init__(self)
            SafeConstructor.__init__(self)
            _Resolver12.__init__(self)

    class CLineLoader(CValueLoader):
        """:class:`PyLineLoader` on libyaml's parser."""

    CLineLoader.add_constructor(Resolver.DEFAULT_MAPPING_TAG, _construct_mapping)
    CLineLoader.add_constructor(Resolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)
    ValueLoader, LineLoader = CValueLoader, CLineLoader


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _yaml_error(exc: yaml.YAMLError, text: str) -> tuple[str, int | None]:
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else None
        problem = _one_line(exc.problem or exc.context or "invalid YAML")
        return f"YAML syntax error: {problem}", line
    if isinstance(exc, yaml.reader.ReaderError):
        pos = max(0, min(int(exc.position), len(text)))
        char = exc.character
        code = ord(char) if isinstance(char, str) else int(char)
        return f"character #x{code:04x} is not allowed in YAML text", text.count("\n", 0, pos) + 1
    return f"YAML error: {_one_line(str(exc))}", None


def _load(text: str, loader: type, py_loader: type) -> Any:
    try:
        return yaml.load(text, Loader=loader)  # noqa: S506 - SafeConstructor loaders
    except yaml.YAMLError:
        if loader is py_loader or len(text) > PY_MESSAGE_MAX_BYTES:
            raise
    return yaml.load(text, Loader=py_loader)  # noqa: S506 - the same, for its message


def parse_yaml(text: str, file: str = "<string>", *, lines: bool = True) -> Any:
    """Parses YAML text (mappings and lists as :class:`LineDict` / :class:`LineList`, or
    plain with ``lines=False``); every problem becomes a one-line :class:`ConfigError`
    naming ``file`` and the line."""
    loader, py_loader = (LineLoader, PyLineLoader) if lines else (ValueLoader, PyValueLoader)
    try:
        return _load(text, loader, py_loader)
    except ConfigError as exc:
        raise ConfigError(exc.reason, file=file, line=exc.line, field=exc.field) from None
    except yaml.YAMLError as exc:
        reason, line = _yaml_error(exc, text)
        raise ConfigError(reason, file=file, line=line) from None
    except RecursionError:  # not reached within MAX_DEPTH; kept so no traceback can escape
        raise ConfigError(f"nested deeper than {MAX_DEPTH} levels", file=file) from None


def read_yaml(path: str | os.PathLike[str], what: str = "YAML file") -> Any:
    """Reads (size, UTF-8) and parses (nesting, aliases, YAML 1.2 floats) a YAML file."""
    p = os.fspath(path)
    return parse_yaml(read_text(p, what), file=p)


# --- JSON ---------------------------------------------------------------------------------

def json_depth_error(value: Any, max_depth: int = MAX_DEPTH) -> str | None:
    """The path of the first value nested deeper than ``max_depth``, or ``None``."""
    stack: list[tuple[Any, int, str]] = [(value, 1, "")]
    while stack:
        v, depth, where = stack.pop()
        if depth > max_depth:
            return where or "(top)"
        if isinstance(v, Mapping):
            stack.extend((c, depth + 1, f"{where}.{k}".lstrip(".")) for k, c in v.items())
        elif isinstance(v, Sequence) and not isinstance(v, str):
            stack.extend((c, depth + 1, f"{where}[{i}]") for i, c in enumerate(v))
    return None


def json_loads(text: str | bytes, file: str, line: int | None = None,
               max_depth: int = MAX_DEPTH) -> Any:
    """``json.loads`` with a nesting limit (a :class:`ConfigError` naming file and line);
    malformed JSON raises ``json.JSONDecodeError`` as before, so callers keep their own
    torn-line handling. A tick log's header nests two levels per tree level, so its reader
    passes a larger ``max_depth``."""
    try:
        value = json.loads(text)
    except RecursionError:
        raise ConfigError(f"nested deeper than {max_depth} levels", file=file,
                          line=line) from None
    where = json_depth_error(value, max_depth)
    if where is not None:
        short = where if len(where) <= 60 else where[:40] + "..." + where[-17:]
        raise ConfigError(f"nested deeper than {max_depth} levels", file=file, line=line,
                          field=short)
    return value


def read_json(path: str | os.PathLike[str], what: str = "JSON file") -> Any:
    """One JSON document from ``path`` (size, UTF-8, syntax, nesting): a one-line
    :class:`ConfigError` for any problem."""
    p = os.fspath(path)
    text = read_text(p, what)
    try:
        return json_loads(text, p)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"not JSON: {exc.msg}", file=p, line=exc.lineno) from None


# --- outputs ------------------------------------------------------------------------------

def check_writable(path: str | os.PathLike[str], flag: str, *, folder: bool = False,
                   make_parents: bool = True) -> None:
    """Checks that the output ``path`` given as ``flag`` (a file, or with ``folder`` a
    folder) can be written, before any work starts: raises a one-line :class:`ConfigError`
    (``<path>: <flag>: <reason>``) when it is a folder where a file is wanted (or the
    reverse), lies under a regular file, is in a folder that cannot be written, or (without
    ``make_parents``, for writers that do not create folders) is in a missing folder.
    Nothing is left behind: the test file written into the folder is removed."""
    p = os.fspath(path)
    full = os.path.abspath(p)

    def fail(reason: str) -> ConfigError:
        return ConfigError(reason, file=p, field=flag)

    if folder:
        if os.path.exists(full) and not os.path.isdir(full):
            raise fail("is a file, not a folder")
        target = full
    else:
        if os.path.isdir(full):
            raise fail("is a folder, not a file")
        if os.path.exists(full) and not os.access(full, os.W_OK):
            raise fail("the file exists and is read-only")
        target = os.path.dirname(full)
    existing = target
    while not os.path.exists(existing):
        parent = os.path.dirname(existing)
        if parent == existing:
            break
        existing = parent
    if existing != target and not make_parents:
        raise fail(f"the folder {os.path.dirname(p) or '.'} does not exist")
    if not os.path.isdir(existing):
        raise fail(f"{existing} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".bt-assembly-write-test-", dir=existing)
    except OSError as exc:
        raise fail(f"cannot write in the folder {existing} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)
