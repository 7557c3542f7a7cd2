"""The search space of ``bt-assembly adapt``: the tree's declared leaf parameters and the
gain sets, within their declared bounds, narrowed by an optional ``--space`` file.

Dimensions (:class:`Dim`), each named by the overlay key it writes:

* ``param_sets.SET.KEY``: one per key a named parameter set writes (the nodes that use the
  set share it: tied), bounds and type from the set's node type's declared ``Param``;
* ``nodes.NODE.KEY``: one per key an action node writes itself (not through ``use:``);
* ``conditions.NAME.KEY``: one per key a named condition writes (every ``ref:`` to it
  shares it: tied);
* ``gains.SET.kp_x`` (the motion stiffness, when one value for all axes), ``gains.SET.kp_f.I``
  and ``gains.SET.f_des.I`` (each non-zero force gain and set-point element): bounds from
  :data:`~bt_assembly.control.hybrid.GAIN_PARAMS`; the selection ``sigma`` is structure,
  not tuned.

Only numbers (``float``, ``int``) with both bounds declared, booleans and strings with
declared choices are dimensions; left out are names (``gains``, ``dwell_gains``,
``policy_key``), the residual switches (``residual``, ``residual_selection``), vectors
(``offset_m``) and composites' parameters. The nominal of each dimension is the shipped
value.

A space file narrows it (every key a dimension's name or a glob of names)::

    only: [param_sets.spiral.*, nodes.EngageDirect.timeout_s]  # optional: these alone
    freeze: [gains.*]                                          # optional: held at nominal
    ranges:                                                    # optional: narrower bounds
      param_sets.spiral.max_radius_m: [0.003, 0.01]            #   [lo, hi] within declared
      param_sets.probe.follow_rotation: [true]                 #   or the allowed values

Refused with one line naming the file and field: an unknown key, a pattern that matches no
dimension, bounds outside the declared ones or reversed, a value that is not allowed.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from bt_assembly.config import did_you_mean, line_of, load_yaml
from bt_assembly.errors import ConfigError

SKIPPED = ("gains", "dwell_gains", "policy_key", "residual", "residual_selection")
"""Leaf parameters that are never dimensions (names and residual switches)."""
SPACE_KEYS = ("only", "freeze", "ranges")


@dataclass(frozen=True)
class Dim:
    """One dimension: its overlay ``key``, ``kind`` (``float``, ``int``, ``bool``,
    ``choice``), bounds or ``choices``, the shipped ``nominal``, and ``log`` (sampled on a
    log scale: a positive range over two decades or more)."""

    key: str
    kind: str
    nominal: Any
    lo: float | None = None
    hi: float | None = None
    choices: tuple[Any, ...] | None = None

    @property
    def log(self) -> bool:
        """Sampled on a log scale."""
        return (self.kind == "float" and self.lo is not None and self.hi is not None
                and self.lo > 0 and self.hi / self.lo >= 100)

    def text(self) -> str:
        """``key [lo, hi] (nominal v)`` for listings."""
        rng = (f"[{self.lo:g}, {self.hi:g}]" if self.choices is None
               else "{" + ", ".join(str(c) for c in self.choices) + "}")
        return f"{self.key} {self.kind} {rng} (nominal {self.nominal})"


def _leaf_dim(key: str, p: Any, value: Any) -> Dim | None:
    if p.name in SKIPPED:
        return None
    if p.kind == "bool":
        return Dim(key, "bool", bool(value), choices=(False, True))
    if p.kind == "str" and p.choices:
        return Dim(key, "choice", value, choices=tuple(p.choices))
    if p.kind in ("float", "int") and p.lo is not None and p.hi is not None:
        cast = float if p.kind == "float" else int
        return Dim(key, p.kind, cast(value), lo=cast(p.lo), hi=cast(p.hi))
    return None


def _library(tree_file: str) -> tuple[Any, Any]:
    from bt_assembly.skills import registry
    from bt_assembly.skills.loader import load_tree
    from bt_assembly.skills.tree_library import Library, collect

    registry.load_builtin_types()
    load_tree(tree_file)  # the tree is valid
    data = load_yaml(tree_file)
    lib = Library()
    collect(data, tree_file, lib, [], set())
    return lib, data.get("root") if isinstance(data, Mapping) else None


def tree_dims(tree_file: str) -> list[Dim]:
    """The tree's dimensions: its parameter sets' keys (tied), its named conditions' keys
    (tied), then its action nodes' own keys (module docstring)."""
    from bt_assembly.skills import registry
    from bt_assembly.skills.overlay import node_index
    from bt_assembly.skills.param_sets import USE, set_params

    lib, root = _library(tree_file)
    out = []
    for name, d in lib.param_sets.items():
        type_name, params = set_params(d)
        decl = {p.name: p for p in registry.get(type_name).PARAMS}  # type: ignore[attr-defined]
        for key, value in params.items():
            dim = _leaf_dim(f"param_sets.{name}.{key}", decl[key], value)
            if dim is not None:
                out.append(dim)
    for name, cd in lib.conditions.items():
        if not isinstance(cd.data, Mapping) or not isinstance(cd.data.get("type"), str):
            continue
        decl = {p.name: p for p in registry.get(cd.data["type"]).PARAMS}  # type: ignore[attr-defined]
        for key, value in (cd.data.get("params") or {}).items():
            if key in decl:
                dim = _leaf_dim(f"conditions.{name}.{key}", decl[key], value)
                if dim is not None:
                    out.append(dim)
    for name, nodes in node_index(lib, root).items():
        if len(nodes) != 1:  # a name the overlay cannot address
            continue
        node = nodes[0]
        if registry.role_of(node["type"]) != "action":  # composites: structure, not tuned
            continue
        decl = {p.name: p for p in registry.get(node["type"]).PARAMS}  # type: ignore[attr-defined]
        for key, value in (node.get("params") or {}).items():
            if key != USE and key in decl:
                dim = _leaf_dim(f"nodes.{name}.{key}", decl[key], value)
                if dim is not None:
                    out.append(dim)
    return out


def gain_dims(gains_file: str) -> list[Dim]:
    """The gain sets' dimensions (module docstring)."""
    from bt_assembly.control.gains import load_gains
    from bt_assembly.control.hybrid import GAIN_PARAMS

    bounds = {p.name: (float(p.lo), float(p.hi)) for p in GAIN_PARAMS}  # type: ignore[arg-type]
    out = []
    for name, g in load_gains(gains_file).gains.items():
        kp_x = [float(v) for v in g.kp_x]
        if len(set(kp_x)) == 1:
            out.append(Dim(f"gains.{name}.kp_x", "float", kp_x[0], *bounds["kp_x"]))
        for field in ("kp_f", "f_des"):
            for i, v in enumerate(getattr(g, field)):
                if float(v) != 0.0:
                    out.append(Dim(f"gains.{name}.{field}.{i}", "float", float(v),
                                   *bounds[field]))
    return out


def build_space(tree_file: str, gains_file: str, space_file: str | None = None) -> list[Dim]:
    """The search space of the tree and gains, narrowed by ``space_file`` when given."""
    dims = tree_dims(tree_file) + gain_dims(gains_file)
    return narrow(dims, load_yaml(space_file, "space file"), space_file) if space_file \
        else dims


def _patterns(value: Any, keys: Sequence[str], file: str, field: str,
              line: int | None) -> set[str]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigError("expected a list of dimension names or globs", file=file, line=line,
                          field=field)
    out: set[str] = set()
    for i, pat in enumerate(value):
        hit = fnmatch.filter(keys, pat)
        if not hit:
            raise ConfigError(f"{pat!r} matches no dimension{did_you_mean(pat, keys)}",
                              file=file, line=line_of(value, i) or line, field=f"{field}[{i}]")
        out.update(hit)
    return out


def _ranged(d: Dim, value: Any, file: str, field: str, line: int | None) -> Dim:
    if d.choices is not None:
        allowed = value if isinstance(value, list) else [value]
        bad = [v for v in allowed if v not in d.choices]
        if not allowed or bad:
            raise ConfigError(f"expected values among {list(d.choices)}, got {value!r}",
                              file=file, line=line, field=field)
        return replace(d, choices=tuple(allowed))
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise ConfigError(f"expected [lo, hi], got {value!r}", file=file, line=line,
                          field=field)
    lo, hi = float(value[0]), float(value[1])
    assert d.lo is not None and d.hi is not None
    if not d.lo <= lo <= hi <= d.hi:
        raise ConfigError(f"[{lo:g}, {hi:g}] is not within the declared [{d.lo:g}, {d.hi:g}] "
                          "(or lo > hi)", file=file, line=line, field=field)
    if d.kind == "int":
        return replace(d, lo=int(lo), hi=int(hi))
    return replace(d, lo=lo, hi=hi)


def narrow(dims: list[Dim], data: Any, file: str) -> list[Dim]:
    """``dims`` narrowed by a parsed space file (module docstring)."""
    if data is None:
        return dims
    if not isinstance(data, Mapping):
        raise ConfigError(f"a space file is a mapping with keys {', '.join(SPACE_KEYS)}",
                          file=file)
    for key in data:
        if key not in SPACE_KEYS:
            raise ConfigError(f"unknown key {key!r}{did_you_mean(str(key), SPACE_KEYS)}",
                              file=file, line=line_of(data, key), field=str(key))
    keys = [d.key for d in dims]
    keep = set(keys)
    if "only" in data:
        keep = _patterns(data["only"], keys, file, "only", line_of(data, "only"))
    if "freeze" in data:
        keep -= _patterns(data["freeze"], keys, file, "freeze", line_of(data, "freeze"))
    ranges = data.get("ranges") or {}
    if not isinstance(ranges, Mapping):
        raise ConfigError("expected a mapping of dimension: [lo, hi]", file=file,
                          line=line_of(data, "ranges"), field="ranges")
    by_key = {d.key: d for d in dims}
    for key, value in ranges.items():
        if key not in by_key:
            raise ConfigError(f"no dimension {key!r}{did_you_mean(str(key), keys)}", file=file,
                              line=line_of(ranges, key), field=f"ranges.{key}")
        by_key[key] = _ranged(by_key[key], value, file, f"ranges.{key}", line_of(ranges, key))
    out = [by_key[k] for k in keys if k in keep]
    if not out:
        raise ConfigError("the space file leaves no dimension to search", file=file)
    return out


def overlay_of(dims: Sequence[Dim], values: Mapping[str, Any], gains_file: str,
               base: Mapping[str, str] | None = None, file: str = "<adapt>") -> Any:
    """The :class:`~bt_assembly.skills.overlay.Overlay` of the dimension ``values`` (keys
    absent from ``values`` are at their nominal): only values that differ from the nominal."""
    from bt_assembly.control.gains import load_gains
    from bt_assembly.skills.overlay import Overlay

    sets: dict[str, dict[str, Any]] = {}
    nodes: dict[str, dict[str, Any]] = {}
    conds: dict[str, dict[str, Any]] = {}
    gains: dict[str, dict[str, Any]] = {}
    gtable = None
    for d in dims:
        v = values.get(d.key, d.nominal)
        if v == d.nominal:
            continue
        head, name, rest = d.key.split(".", 2)
        if head == "gains":
            gtable = gtable or load_gains(gains_file)
            field, _, index = rest.partition(".")
            vec = gains.setdefault(name, {}).setdefault(
                field, [float(x) for x in getattr(gtable.gains[name], field)])
            if index:
                vec[int(index)] = float(v)
            else:
                gains[name][field] = [float(v)] * 6
        else:
            table_of = {"param_sets": sets, "nodes": nodes, "conditions": conds}[head]
            table_of.setdefault(name, {})[rest] = v
    return Overlay(sets, nodes, gains, dict(base or {}), file, conds)


def nominal_values(dims: Sequence[Dim]) -> dict[str, Any]:
    """Every dimension at its shipped value (the first trial)."""
    return {d.key: d.nominal for d in dims}


__all__ = ["SKIPPED", "Dim", "build_space", "gain_dims", "narrow", "nominal_values",
           "overlay_of", "tree_dims"]

