"""YAML loading with line numbers, and declared parameters validated with clear messages.

Every user-edited file (trees, scenarios, controller gains, policy configs) goes through
:func:`load_yaml` and :class:`Param`, so errors read the same everywhere::

    trees/assembly.yaml:12: root/children[1]/params.rate: 3.0 is out of range [0.0, 1.0]
"""

from __future__ import annotations

import dataclasses
import difflib
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from bt_assembly.errors import ConfigError
from bt_assembly.yaml_reader import LineDict, LineList, parse_yaml, read_yaml

__all__ = ["LineDict", "LineList", "Param", "Rule", "RuleBroken", "as_range", "check_params",
           "declared", "did_you_mean", "line_of", "load_yaml", "params_of", "parse_override",
           "parse_yaml"]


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


@dataclass(frozen=True)
class Param:
    """A declared parameter: name, type, default, range and a one-line description.

    ``kind`` is one of ``float``, ``int``, ``bool``, ``str``, ``vec`` (a list of ``size``
    floats, or one float broadcast), ``range`` (a number or a ``[lo, hi]`` pair; see
    :func:`as_range`), or ``any``. ``lo``/``hi`` bound numbers and every element of vectors
    and ranges; ``choices`` restricts strings. ``default`` of ``None`` with ``required`` set
    means the key must be given. ``schema`` is the JSON Schema of an ``any`` value (what the
    module that checks it accepts), for editors.

    A declaration is turned into a pydantic type (:func:`bt_assembly.param_schema.annotation`)
    and a table of them into a pydantic model with ``extra="forbid"``
    (:func:`bt_assembly.param_schema.model_of`); both validate, and pydantic's errors are
    translated into this project's one-line messages.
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
    schema: Mapping[str, Any] | None = None

    def range_text(self) -> str:
        """The allowed values for a message: ``one of 'a', 'b'`` or ``[lo, hi]`` (``-inf``/``inf``
        when unbounded)."""
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        return f"[{lo}, {hi}]"

    def check(self, value: Any, where: str, file: str | None = None,
              line: int | None = None) -> Any:
        """Returns the validated (and normalised) value or raises :class:`ConfigError`."""
        from bt_assembly.param_schema import check_value  # it imports this module

        return check_value(self, value, where, file, line)


class RuleBroken(ValueError):
    """Raised by a :attr:`Rule.check` with the reason of the refusal (the message's last part)."""


@dataclass(frozen=True)
class Rule:
    """A declared check of a table beyond each parameter's own type and bounds: an ``any``-kind
    value's shape, or one key against others.

    ``check(value, values)`` gets the validated value of ``key`` and all the table's validated
    values; it returns the value normalised (stored in its place) or raises
    :class:`RuleBroken` with the reason, which is reported at ``key`` (its line, ``where.key``).
    A table's rules run in their declared order, once every parameter is valid (pydantic
    ``model_validator(mode="after")`` on the table's model,
    :func:`bt_assembly.param_schema.model_of`). ``doc`` says what the rule requires. What
    JSON Schema can say of it goes into the table's schema: ``schema`` merged into ``key``'s
    property (e.g. ``{"not": {"const": 0}}``), ``across`` (a rule across keys, e.g.
    ``if``/``then``) appended to the table's ``allOf``; ``None`` where it cannot say more than
    the parameters' own schemas.
    """

    key: str
    check: Callable[[Any, Mapping[str, Any]], Any]
    doc: str = ""
    schema: Mapping[str, Any] | None = None
    across: Mapping[str, Any] | None = None


def declared(kind: str, default: Any = None, doc: str = "", *, lo: float | None = None,
             hi: float | None = None, choices: tuple[str, ...] | None = None,
             size: int | None = None, factory: Callable[[], Any] | None = None,
             schema: Mapping[str, Any] | None = None) -> Any:
    """A dataclass field declared as a :class:`Param` (the field's name is the parameter's):
    ``default`` is the field's default, or ``factory`` makes it for each instance (a mutable
    default; the parameter's default is then ``factory()``). :func:`params_of` reads the table
    back, so a dataclass and its YAML table are one declaration."""
    value = factory() if factory is not None else default
    param = Param("", kind, value, doc, lo=lo, hi=hi, choices=choices, size=size,
                  schema=schema)
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata={"param": param})
    return dataclasses.field(default=default, metadata={"param": param})


def params_of(cls: type) -> tuple[Param, ...]:
    """The :class:`Param` table of a dataclass whose fields are :func:`declared`, in field
    order."""
    return tuple(dataclasses.replace(f.metadata["param"], name=f.name)
                 for f in dataclasses.fields(cls) if "param" in f.metadata)


def check_params(values: Mapping[str, Any] | None, params: Sequence[Param], *, where: str,
                 file: str | None = None, rules: Sequence[Rule] = ()) -> dict[str, Any]:
    """Validates ``values`` against ``params``: unknown keys, missing keys, types and ranges,
    then the table's ``rules`` (:class:`Rule`).

    Returns a dict holding every declared parameter (defaults filled in, normalised by the
    rules). The first problem (unknown keys in file order first, then the parameters in
    declared order, then the rules in theirs) raises :class:`ConfigError` naming ``file``, the
    line and ``where.<name>``.
    """
    from bt_assembly.param_schema import check_mapping  # it imports this module

    values = values if values is not None else {}
    if not isinstance(values, Mapping):
        raise ConfigError(f"expected a mapping, got {type(values).__name__}", file=file,
                          line=line_of(values, 0), field=where)
    return check_mapping(values, params, where, file, rules)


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
