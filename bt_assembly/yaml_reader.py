"""The YAML reader: every YAML input is parsed here, with line numbers and limits.

YAML is parsed with the YAML 1.1 resolvers of PyYAML's ``SafeLoader`` plus the YAML 1.2
float forms: ``1e-4``, ``1E5``, ``.5e3`` and ``-.5`` are floats (YAML 1.1 reads them as
strings); integers, booleans and nulls are unchanged. libyaml's parser is used when PyYAML
has it (about 5x faster, which keeps a refusal at the size limit under a second); a syntax
error in a file up to :data:`PY_MESSAGE_MAX_BYTES` is re-parsed with the pure-Python parser,
whose messages name the offending character.

Mappings and lists come back as :class:`LineDict` / :class:`LineList`, which remember the line
of every key and item, so a later check can name it. Nesting is limited to
:data:`~bt_assembly.reader.MAX_DEPTH` levels and alias expansion to :data:`MAX_NODES` values
(see :mod:`bt_assembly.reader`, which reads the file's bytes first).
"""

from __future__ import annotations

import os
import re
from typing import Any

import yaml
from yaml.composer import Composer
from yaml.constructor import SafeConstructor
from yaml.events import AliasEvent, CollectionStartEvent
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode
from yaml.resolver import Resolver

from bt_assembly.errors import ConfigError
from bt_assembly.reader import MAX_DEPTH, KiB, read_text

MAX_NODES = 100_000
"""Most values a YAML document may expand to through aliases."""
PY_MESSAGE_MAX_BYTES = 16 * KiB
"""Syntax errors in YAML up to this size are reported with the pure-Python parser's message."""


class LineDict(dict):  # type: ignore[type-arg]
    """A mapping from YAML that remembers the line (1-based) of itself and of each key."""

    line: int | None = None
    key_lines: dict[Any, int]

    def line_of(self, key: Any) -> int | None:
        """The 1-based line of ``key``, else the mapping's own line."""
        return getattr(self, "key_lines", {}).get(key, self.line)


class LineList(list):  # type: ignore[type-arg]
    """A sequence from YAML that remembers its line and the line of each item."""

    line: int | None = None
    item_lines: list[int]

    def line_of(self, index: int) -> int | None:
        """The 1-based line of item ``index``, else the list's own line."""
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

    def compose_node(self, parent: Node | None, index: Any) -> Node | None:  # type: ignore[override]  # stubs differ by version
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


def _init_safe(loader: Any) -> None:
    """The state of a loader's limited composer, safe constructor and YAML 1.2 resolver (its
    parser's is the caller's)."""
    _LimitedComposer.__init__(loader)
    SafeConstructor.__init__(loader)
    _Resolver12.__init__(loader)


def _build_lines(loader: type[SafeConstructor]) -> None:
    """Makes the loader class build :class:`LineDict` / :class:`LineList`."""
    loader.add_constructor(Resolver.DEFAULT_MAPPING_TAG, _construct_mapping)
    loader.add_constructor(Resolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)


class PyValueLoader(yaml.reader.Reader, yaml.scanner.Scanner, yaml.parser.Parser,
                    _LimitedComposer, SafeConstructor, _Resolver12):
    """Safe loading of plain values, pure-Python parser, with the limits and YAML 1.2 floats."""

    def __init__(self, stream: Any) -> None:
        yaml.reader.Reader.__init__(self, stream)
        yaml.scanner.Scanner.__init__(self)
        yaml.parser.Parser.__init__(self)
        _init_safe(self)


class PyLineLoader(PyValueLoader):
    """:class:`PyValueLoader` building :class:`LineDict` / :class:`LineList`."""


_build_lines(PyLineLoader)

ValueLoader: type = PyValueLoader
LineLoader: type = PyLineLoader
if getattr(yaml, "__with_libyaml__", False):
    from yaml._yaml import CParser

    class CValueLoader(_LimitedComposer, CParser, SafeConstructor, _Resolver12):
        """:class:`PyValueLoader` on libyaml's parser (the composer stays Python, so the
        limits hold)."""

        def __init__(self, stream: Any) -> None:
            CParser.__init__(self, stream)
            _init_safe(self)

    class CLineLoader(CValueLoader):
        """:class:`PyLineLoader` on libyaml's parser."""

    _build_lines(CLineLoader)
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
