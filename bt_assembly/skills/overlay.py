"""Overlays: what an adapted skill changes against the shipped tree and gains.

An overlay file (``overlay.yaml`` of an adapted skill folder, written by ``bt-assembly
adapt``) holds only the values that differ from the tree and gain files it was made for::

    tree:
      param_sets: {probe: {max_rot_lead_rad: 0.06}}   # a value of a named parameter set
      nodes: {EngageEntrance: {timeout_s: 2.0}}        # a node's own parameter, by node name
      conditions: {aligned: {max_lateral_force_n: 16}} # a named condition's parameter
    gains:
      engage: {f_des: [0, 0, -6, 0, 0, 0]}             # a field of a gain set (6 values)
    base: {tree: trees/assembly.yaml, gains: controllers/nominal.yaml}  # what it was made for

It is applied on load (:func:`bt_assembly.skills.loader.load_tree` with ``overlay=``,
:func:`bt_assembly.control.gains.load_gains` with ``overlay=``): a set's value changes every
node that uses the set (unless the node writes the key itself); a node's value changes that
node only; a named condition's value changes every ``ref:`` to it. ``base`` is provenance
(the adapted controller runs on that tree); loading ignores it. An empty overlay builds
exactly the shipped tree and gains.

Refused, each with one line naming the overlay file and field: an unknown top-level key, a
set, node or gain set the tree or gain file does not have, a key that is not a declared
parameter of the set's or node's type (or ``use``), a value out of its declared range, a node
name that names more than one node. Node names are the nodes' ``name:`` (default: the type)
among the action nodes of the tree's skills and root.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from bt_assembly.config import did_you_mean, line_of, load_yaml
from bt_assembly.errors import ConfigError

TOP = ("tree", "gains", "base")
TREE_KEYS = ("param_sets", "nodes", "conditions")


@dataclass(frozen=True)
class Overlay:
    """The changes of an overlay file: ``param_sets``, ``nodes`` and ``conditions`` of the
    tree (name -> key -> value), ``gains`` (gain set -> field -> value), ``base`` (the files
    it was made for, as written), ``file`` (for messages)."""

    param_sets: dict[str, dict[str, Any]] = field(default_factory=dict)
    nodes: dict[str, dict[str, Any]] = field(default_factory=dict)
    gains: dict[str, dict[str, Any]] = field(default_factory=dict)
    base: dict[str, str] = field(default_factory=dict)
    file: str = "<overlay>"
    conditions: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def empty(self) -> bool:
        """Whether it changes nothing."""
        return not (any(self.param_sets.values()) or any(self.nodes.values())
                    or any(self.gains.values()) or any(self.conditions.values()))

    def as_data(self) -> dict[str, Any]:
        """The overlay as plain data (its YAML, and what an episode task carries)."""
        tree: dict[str, Any] = {}
        if self.param_sets:
            tree["param_sets"] = _plain(self.param_sets)
        if self.nodes:
            tree["nodes"] = _plain(self.nodes)
        if self.conditions:
            tree["conditions"] = _plain(self.conditions)
        out: dict[str, Any] = {}
        if tree:
            out["tree"] = tree
        if self.gains:
            out["gains"] = _plain(self.gains)
        if self.base:
            out["base"] = dict(self.base)
        return out


def _plain(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if hasattr(v, "tolist"):
        return v.tolist()
    return v


def _table(value: Any, file: str, line: int | None, where: str,
           what: str) -> dict[str, dict[str, Any]]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError(f"expected a mapping of {what}", file=file, line=line, field=where)
    out = {}
    for name, entry in value.items():
        if not isinstance(entry, Mapping):
            raise ConfigError(f"expected a mapping of parameters, got {type(entry).__name__}",
                              file=file, line=line_of(value, name), field=f"{where}.{name}")
        out[str(name)] = dict(entry)
    return out


def overlay_from_mapping(data: Any, file: str = "<overlay>") -> Overlay:
    """An :class:`Overlay` from parsed YAML (its shape checked; the names and values are
    checked against a tree by :func:`apply_tree_overlay` and the gain loader)."""
    if data is None:
        return Overlay(file=file)
    if not isinstance(data, Mapping):
        raise ConfigError(f"an overlay is a mapping with keys {', '.join(TOP)}", file=file)
    for key in data:
        if key not in TOP:
            raise ConfigError(f"unknown key {key!r}{did_you_mean(str(key), TOP)}", file=file,
                              line=line_of(data, key), field=str(key))
    tree = data.get("tree") or {}
    if not isinstance(tree, Mapping):
        raise ConfigError("expected a mapping with param_sets: and nodes:", file=file,
                          line=line_of(data, "tree"), field="tree")
    for key in tree:
        if key not in TREE_KEYS:
            raise ConfigError(f"unknown key {key!r}{did_you_mean(str(key), TREE_KEYS)}",
                              file=file, line=line_of(tree, key), field=f"tree.{key}")
    base = data.get("base") or {}
    if not isinstance(base, Mapping) or any(
            k not in ("tree", "gains") or not isinstance(v, str) for k, v in base.items()):
        raise ConfigError("expected {tree: FILE, gains: FILE}", file=file,
                          line=line_of(data, "base"), field="base")
    return Overlay(
        param_sets=_table(tree.get("param_sets"), file, line_of(tree, "param_sets"),
                          "tree.param_sets", "parameter sets"),
        nodes=_table(tree.get("nodes"), file, line_of(tree, "nodes"), "tree.nodes", "nodes"),
        gains=_table(data.get("gains"), file, line_of(data, "gains"), "gains", "gain sets"),
        base=dict(base), file=file,
        conditions=_table(tree.get("conditions"), file, line_of(tree, "conditions"),
                          "tree.conditions", "named conditions"))


def load_overlay(path: str | os.PathLike[str]) -> Overlay:
    """Reads an overlay file (module docstring); its shape errors are one line."""
    path = os.fspath(path)
    return overlay_from_mapping(load_yaml(path, "overlay file"), path)


def action_nodes(data: Any) -> Iterator[Mapping[str, Any]]:
    """Every ``type:`` node mapping under ``data`` (a tree's skills and root), depth first."""
    if isinstance(data, Mapping):
        if isinstance(data.get("type"), str):
            yield data
        for key, value in data.items():
            if key != "params":
                yield from action_nodes(value)
    elif isinstance(data, list):
        for item in data:
            yield from action_nodes(item)


def node_index(lib: Any, root: Any) -> dict[str, list[Mapping[str, Any]]]:
    """The tree's action nodes by name (a skill's definition counts once, however often it
    is used)."""
    from bt_assembly.skills import registry

    out: dict[str, list[Mapping[str, Any]]] = {}
    for data in [d.data for d in lib.skills.values()] + [root]:
        for node in action_nodes(data):
            t = node["type"]
            if registry.is_registered(t) and registry.role_of(t) != "condition":
                out.setdefault(str(node.get("name") or t), []).append(node)
    return out


def _check_keys(ov: Overlay, changes: Mapping[str, Any], decl: tuple[Any, ...],
                where: str) -> dict[str, Any]:
    from bt_assembly.param_schema import check_value

    by_name = {p.name: p for p in decl}
    out = {}
    for key, value in changes.items():
        if key not in by_name:
            raise ConfigError(f"unknown parameter {key!r}{did_you_mean(str(key), by_name)}",
                              file=ov.file, field=f"{where}.{key}")
        check_value(by_name[key], value, where=f"{where}.{key}", file=ov.file)
        out[key] = value  # as written: the builder checks and normalises it again
    return out


def apply_tree_overlay(ov: Overlay, lib: Any, root: Any) -> None:
    """Writes the overlay's tree values into the definitions ``lib`` (a
    :class:`~bt_assembly.skills.tree_library.Library` just read) and the ``root`` node data,
    after checking every name, key and value (module docstring)."""
    from bt_assembly.skills import registry
    from bt_assembly.skills.param_sets import set_params

    for name, changes in ov.param_sets.items():
        d = lib.param_sets.get(name)
        where = f"tree.param_sets.{name}"
        if d is None:
            known = sorted(lib.param_sets)
            raise ConfigError(f"the tree has no parameter set {name!r}"
                              f"{did_you_mean(name, known)}", file=ov.file, field=where)
        type_name, params = set_params(d)
        decl = registry.get(type_name).PARAMS  # type: ignore[attr-defined]
        checked = _check_keys(ov, changes, decl, where)
        params.update(checked)  # type: ignore[attr-defined]
    for name, changes in ov.conditions.items():
        cd = lib.conditions.get(name)
        where = f"tree.conditions.{name}"
        if cd is None or not isinstance(cd.data, Mapping) or "type" not in cd.data:
            known = sorted(lib.conditions)
            raise ConfigError(f"the tree has no named condition {name!r}"
                              f"{did_you_mean(name, known)}", file=ov.file, field=where)
        decl = registry.get(cd.data["type"]).PARAMS  # type: ignore[attr-defined]
        _set_params(cd.data, _check_keys(ov, changes, decl, where))
    index = node_index(lib, root) if ov.nodes else {}
    for name, changes in ov.nodes.items():
        where = f"tree.nodes.{name}"
        found = index.get(name, [])
        if not found:
            raise ConfigError(f"the tree has no action node named {name!r}"
                              f"{did_you_mean(name, index)}", file=ov.file, field=where)
        if len(found) > 1:
            raise ConfigError(f"{len(found)} nodes are named {name!r}; an overlay changes a "
                              "node with a name of its own", file=ov.file, field=where)
        node = found[0]
        checked = _check_keys(ov, changes, registry.get(node["type"]).PARAMS,  # type: ignore[attr-defined]
                              where)
        _set_params(node, checked)


def _set_params(node: Any, values: Mapping[str, Any]) -> None:
    """Writes ``values`` into a node mapping's ``params`` (made when it has none)."""
    own: Any = node.get("params")
    if own is None:
        from bt_assembly.config import LineDict

        own = LineDict()
        own.line = getattr(node, "line", None)
        own.key_lines = {}
        node["params"] = own
    own.update(values)


__all__ = ["Overlay", "action_nodes", "apply_tree_overlay", "load_overlay", "node_index",
           "overlay_from_mapping"]
