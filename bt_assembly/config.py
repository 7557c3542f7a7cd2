"""YAML loading with line numbers, and declared parameters validated with clear messages.

Every user-edited file (trees, scenarios, controller gains, policy configs) goes through
:func:`load_yaml` and :class:`Param`, so errors read the same everywhere::

    trees/assembly.yaml:12: root/children[1]/params.rate: 3.0 is out of range [0.0, 1.0]
"""

from __future__ import annotations

import difflib
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from bt_assembly.errors import ConfigError
from bt_assembly.yaml_reader import LineDict, LineList, parse_yaml, read_yaml

__all__ = ["LineDict", "LineList", "Param", "as_range", "check_params", "did_you_mean",
           "line_of", "load_yaml", "parse_override", "parse_yaml"]


def load_yaml(path: str | os.PathLike[str], what: str = "YAML file") -> Any:
    """Reads and parses a YAML file through :mod:`bt_assembly.yaml_reader` (size, UTF-8,
    nesting and alias limits, YAML 1.2 floats); any problem raises :class:`ConfigError`."""
    return read_yaml(path, what)


def did_you_mean(word: str, options: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest option, or the list of valid ones."""
    opts = sorted(options)
    close = difflib.get_close_matches(str(word), opts, n=1, cutoff=0.6)
    if close:
        return f" (did you mean {close[0]!r}?)"
    return f" (valid: {', '.join(opts)})" if opts else ""


def line_of(container: Any, key: Any) -> int | None:
    """The line of ``key`` in a YAML mapping or list (:class:`LineDict`/:class:`LineList`), or
    ``None`` for plain data."""
    if isinstance(container, (LineDict, LineList)):
        return container.line_of(key)
    return None


_TYPE_NAMES = {float: "a number", int: "an integer", bool: "true or false", str: "a string",
               list: "a list", dict: "a mapping"}


@dataclass(frozen=True)
class Param:
    """A declared parameter: name, type, default, range and a one-line description.

    ``kind`` is one of ``float``, ``int``, ``bool``, ``str``, ``vec`` (a list of ``size``
    floats, or one float broadcast), ``range`` (a number or a ``[lo, hi]`` pair; see
    :func:`as_range`), or ``any``. ``lo``/``hi`` bound numbers and every element of vectors
    and ranges; ``choices`` restricts strings. ``default`` of ``None`` with ``required`` set
    means the key must be given.
    """

    name: str
    kind: str
    default: Any = None
    doc: str = ""
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] | None = None
    size: int | None = None
    required: bool = False

    def range_text(self) -> str:
        """The allowed values for a message: ``one of 'a', 'b'`` or ``[lo, hi]`` (``-inf``/``inf``
        when unbounded)."""
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        return f"[{lo}, {hi}]"

    def _number(self, value: Any, where: str, file: str | None, line: int | None) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{value!r} is not a number (expected a number in "
                              f"{self.range_text()})", file=file, line=line, field=where)
        v = float(value)
        if not math.isfinite(v):
            raise ConfigError(f"{value!r} is not finite", file=file, line=line, field=where)
        if (self.lo is not None and v < self.lo) or (self.hi is not None and v > self.hi):
            raise ConfigError(f"{value!r} is out of range {self.range_text()}", file=file,
                              line=line, field=where)
        return v

    def check(self, value: Any, where: str, file: str | None = None,
              line: int | None = None) -> Any:
        """Returns the validated (and normalised) value or raises :class:`ConfigError`."""
        k = self.kind
        if k == "any":
            return value
        if k == "float":
            return self._number(value, where, file, line)
        if k == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"{value!r} is not an integer (expected an integer in "
                                  f"{self.range_text()})", file=file, line=line, field=where)
            return int(self._number(value, where, file, line))
        if k == "bool":
            if not isinstance(value, bool):
                raise ConfigError(f"{value!r} is not true or false", file=file, line=line,
                                  field=where)
            return value
        if k == "str":
            if not isinstance(value, str):
                raise ConfigError(f"{value!r} is not a string", file=file, line=line,
                                  field=where)
            if self.choices and value not in self.choices:
                raise ConfigError(f"{value!r} is not {self.range_text()}"
                                  f"{did_you_mean(value, self.choices)}", file=file, line=line,
                                  field=where)
            return value
        if k == "vec":
            n = self.size or 1
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                value = [value] * n
            if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != n:
                raise ConfigError(f"{value!r} is not a list of {n} numbers (or one number)",
                                  file=file, line=line, field=where)
            return tuple(self._number(v, f"{where}[{i}]", file, line)
                         for i, v in enumerate(value))
        if k == "range":
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                v = self._number(value, where, file, line)
                return (v, v)
            if (not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2):
                raise ConfigError(f"{value!r} is neither a number nor a [lo, hi] pair",
                                  file=file, line=line, field=where)
            lo = self._number(value[0], f"{where}[0]", file, line)
            hi = self._number(value[1], f"{where}[1]", file, line)
            if lo > hi:
                raise ConfigError(f"range [{lo:g}, {hi:g}] has lo > hi", file=file, line=line,
                                  field=where)
            return (lo, hi)
        raise ConfigError(f"internal: unknown parameter kind {k!r}", field=where)


def check_params(values: Mapping[str, Any] | None, params: Sequence[Param], *, where: str,
                 file: str | None = None) -> dict[str, Any]:
    """Validates ``values`` against ``params``: unknown keys, missing keys, types and ranges.

    Returns a dict holding every declared parameter (defaults filled in).
    """
    values = values if values is not None else {}
    if not isinstance(values, Mapping):
        raise ConfigError(f"expected a mapping, got {type(values).__name__}", file=file,
                          line=line_of(values, 0), field=where)
    by_name = {p.name: p for p in params}
    for key in values:
        if key not in by_name:
            raise ConfigError(f"unknown key {key!r}{did_you_mean(str(key), by_name)}", file=file,
                              line=line_of(values, key), field=where)
    out: dict[str, Any] = {}
    for p in params:
        sub = f"{where}.{p.name}" if where else p.name
        if p.name in values:
            out[p.name] = p.check(values[p.name], sub, file, line_of(values, p.name))
        elif p.required:
            raise ConfigError(f"missing required key {p.name!r}", file=file,
                              line=getattr(values, "line", None), field=where or None)
        else:
            out[p.name] = p.default
    return out


def as_range(value: tuple[float, float] | float) -> tuple[float, float]:
    """A ``(lo, hi)`` pair from a number or a pair."""
    if isinstance(value, (int, float)):
        return (float(value), float(value))
    return (float(value[0]), float(value[1]))


def parse_override(text: str) -> tuple[str, Any]:
    """``key=value`` from the command line; the value is parsed as YAML (``[0.1, 0.2]`` works)."""
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected key=value")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ConfigError(f"--set {text!r}: empty key")
    try:
        value = parse_yaml(raw, file="--set", lines=False) if raw.strip() else ""
    except ConfigError as exc:
        raise ConfigError(f"--set {key}: cannot parse value {raw!r} ({exc.reason})") from None
    return key, value
