"""Named parameter sets: a node's ``params`` taken from a set the tree file defines once.

A tree file (or a file it includes) may define ``param_sets:``, each a node type and the
parameters it fixes::

    param_sets:
      probe: {type: ProbeTilt, params: {timeout_s: 9.0, max_rot_lead_rad: 0.04}}

A ``type:`` node of that type takes a set with ``use:`` among its ``params``; the set's
values come first and the node's own keys override them::

    - {type: ProbeTilt, name: ProbeAgain, params: {use: probe, keep_tip_model: true}}

``use:`` takes one set name or a list of names (applied in order, a later set's keys over an
earlier one's). The rules, each refused with a one-line
:class:`~bt_assembly.errors.ConfigError` naming the file, line and field:

- a set is a mapping with exactly ``type:`` (a registered node type) and ``params:`` (a
  mapping); its keys must be parameters of that type and its values in their ranges, checked
  where the set is defined;
- a node uses only sets of its own type, and only sets that are defined;
- a set does not itself ``use:`` another set.

A set changes nothing but where a value is written: a node that uses a set builds exactly as
the node with the set's values written into its ``params``. The search space of
``bt-assembly adapt`` ties the nodes that share a set to one parameter.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from bt_assembly.config import LineDict, did_you_mean, line_of
from bt_assembly.errors import ConfigError
from bt_assembly.skills.tree_library import Definition, Library, what_of

USE = "use"
"""The ``params`` key that names the set(s) a node takes."""


def _set_error(d: Definition, reason: str, line: int | None, where: str = "") -> ConfigError:
    return ConfigError(reason, file=d.file, line=line,
                       field=f"param_sets/{d.name}{('/' + where) if where else ''}")


def set_params(d: Definition) -> tuple[str, Mapping[str, Any]]:
    """The node type and the parameters of the set ``d``, its shape checked (not its values:
    :func:`check_set` does that once the type's parameters are known)."""
    data = d.data
    if not isinstance(data, Mapping):
        raise _set_error(d, f"a parameter set is a mapping {{type: NODE_TYPE, params: {{...}}}}, "
                            f"got {what_of(data)}", d.line)
    for key in data:
        if key not in ("type", "params"):
            raise _set_error(d, f"unknown key {key!r}{did_you_mean(str(key), ['type', 'params'])}"
                                " (a parameter set has type: and params:)", line_of(data, key))
    type_name = data.get("type")
    if not isinstance(type_name, str) or not type_name:
        raise _set_error(d, f"type must be a registered node type, got {what_of(type_name)}",
                         line_of(data, "type"), "type")
    params = data.get("params")
    if not isinstance(params, Mapping):
        raise _set_error(d, f"params must be a mapping, got {what_of(params)}",
                         line_of(data, "params"), "params")
    if USE in params:
        raise _set_error(d, "a parameter set cannot use another set (write its values out)",
                         line_of(params, USE), f"params.{USE}")
    return type_name, params


def check_set(d: Definition, params: Mapping[str, Any], params_decl: tuple[Any, ...]) -> None:
    """Every key of ``params`` (the parameters of the set ``d``, :func:`set_params`) is a
    declared parameter and every value is in range."""
    from bt_assembly.param_schema import check_value

    by_name = {p.name: p for p in params_decl}
    for key, value in params.items():
        line = line_of(params, key)
        if key not in by_name:
            raise _set_error(d, f"unknown key {key!r}{did_you_mean(str(key), list(by_name))}",
                             line, "params")
        check_value(by_name[key], value, where=f"param_sets/{d.name}/params.{key}",
                    file=d.file, line=line)


def names_used(raw: Mapping[str, Any], file: str, where: str) -> list[str]:
    """The set names of a node's ``use:`` (one name or a list of names)."""
    value = raw[USE]
    names = [value] if isinstance(value, str) else value
    if not isinstance(names, list) or not names or not all(
            isinstance(n, str) and n for n in names):
        raise ConfigError(f"{USE} must be a parameter set name or a list of them, got "
                          f"{what_of(value)}", file=file, line=line_of(raw, USE),
                          field=f"{where}.{USE}")
    return names


def resolve(raw: Mapping[str, Any], lib: Library, type_name: str, params_decl: tuple[Any, ...],
            file: str, where: str) -> Mapping[str, Any]:
    """A node's ``params`` with its ``use:`` sets written in (``raw`` itself when it uses
    none). Keys from a set carry the line of the node's ``use:``."""
    if USE not in raw:
        return raw
    use_line = line_of(raw, USE)
    merged = LineDict()
    merged.line = getattr(raw, "line", None)
    merged.key_lines = {}
    for name in names_used(raw, file, where):
        d = lib.param_sets.get(name)
        if d is None:
            known = sorted(lib.param_sets)
            raise ConfigError(f"no parameter set {name!r}{did_you_mean(name, known)}"
                              f" (defined: {', '.join(known) or 'none'})", file=file,
                              line=use_line, field=f"{where}.{USE}")
        set_type, params = set_params(d)
        if set_type != type_name:
            raise ConfigError(f"parameter set {name!r} is for {set_type!r} nodes, not "
                              f"{type_name!r}", file=file, line=use_line, field=f"{where}.{USE}")
        check_set(d, params, params_decl)
        for key, value in params.items():
            merged[key] = value
            _mark(merged, key, use_line)
    for key, value in raw.items():
        if key != USE:
            merged[key] = value
            _mark(merged, key, line_of(raw, key))
    return merged


def _mark(d: LineDict, key: str, line: int | None) -> None:
    if line is None:
        d.key_lines.pop(key, None)
    else:
        d.key_lines[key] = line


__all__ = ["USE", "check_set", "names_used", "resolve", "set_params"]
