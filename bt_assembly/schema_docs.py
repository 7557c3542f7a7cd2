"""The documentation's reference tables, generated from the JSON Schemas
(:mod:`bt_assembly.schemas`).

A Markdown page (the YAML reference, ``docs/reference.md``) holds each table between two
markers, e.g. ::

    <!-- generated: scenario-fields -->
    ...
    <!-- end generated: scenario-fields -->

:data:`BLOCKS` names the tables (``scenario-fields``: the scenario fields; ``node-params``: the
node types of a tree file with their parameters); :func:`update_readme` rewrites the text
between the markers (``bt-assembly schema --readme docs/reference.md``), and a test checks that
the committed page equals the generated one, so the tables cannot drift from the declarations.
The functions keep their ``readme`` names, as does the command's ``--readme`` flag.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

from bt_assembly.errors import ConfigError


def _number(x: Any) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        return f"{x:g}"
    return str(x)


def _value(x: Any) -> str:
    """A default as YAML would read it (a ``[v, v]`` range as ``v``)."""
    if x is None:
        return "null"
    if isinstance(x, list):
        if len(x) == 2 and x[0] == x[1] and not isinstance(x[0], (list, dict)):
            return _number(x[0])
        return "[" + ", ".join(_value(v) for v in x) + "]"
    if isinstance(x, dict):
        return "{}" if not x else "{" + ", ".join(f"{k}: {_value(v)}" for k, v in x.items()) + "}"
    if isinstance(x, str):
        return repr(x)
    return _number(x)


def _type(prop: dict[str, Any]) -> str:
    if "enum" in prop:
        return "one of " + ", ".join(f"`{v}`" for v in prop["enum"])
    branches = prop.get("anyOf")
    if branches:
        arrays = [b for b in branches if b.get("type") == "array" and "title" in b]
        if len(branches) == 2 and arrays:
            return f"number or {arrays[0]['title']}"
        return " or ".join(_type(b) for b in branches)
    names = {"number": "number", "integer": "integer", "boolean": "true/false",
             "string": "string", "array": "list", "object": "mapping"}
    return names.get(prop.get("type", ""), "any")


def _bounds(prop: dict[str, Any]) -> str:
    number = next((b for b in prop.get("anyOf", []) if b.get("type") in ("number", "integer")),
                  prop)
    lo, hi = number.get("minimum"), number.get("maximum")
    if lo is None and hi is None:
        return ""
    return f"[{'-inf' if lo is None else _number(lo)}, {'inf' if hi is None else _number(hi)}]"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(_cell(c) for c in cells) + " |"


def _param_cells(name: str, prop: dict[str, Any], required: bool) -> list[str]:
    default = "(required)" if required else _value(prop.get("default"))
    return [f"`{name}`", _type(prop), default, _bounds(prop), prop.get("description", "")]


def scenario_fields() -> str:
    """The scenario fields as a Markdown table (name, type, default, bounds, description)."""
    from bt_assembly.schemas import scenario_schema

    schema = scenario_schema()
    lines = ["| field | type | default | bounds | description |", "|---|---|---|---|---|"]
    for name, prop in schema["properties"].items():
        lines.append(_row(_param_cells(name, prop, name in schema.get("required", []))))
    return "\n".join(lines)


def node_params() -> str:
    """Every node type of a tree file with its parameters, as a Markdown table."""
    from bt_assembly.schemas import tree_schema

    defs = tree_schema()["$defs"]
    lines = ["| node type | parameter | type | default | bounds | description |",
             "|---|---|---|---|---|---|"]
    for key, node in defs.items():
        if not key.startswith("type."):
            continue
        params = node["properties"]["params"]
        # use: (a parameter set) is every type's key, documented once with the tree format
        props = {k: v for k, v in params.get("properties", {}).items() if k != "use"}
        head = f"`{key[5:]}`"
        if not props:
            lines.append(_row([head, "–", "", "", "", node.get("description", "")]))
            continue
        required = [r for alt in params.get("anyOf", [params]) for r in alt.get("required", [])]
        for name, prop in props.items():
            lines.append(_row([head, *_param_cells(name, prop, name in required)]))
            head = ""
    return "\n".join(lines)


BLOCKS: dict[str, Callable[[], str]] = {"scenario-fields": scenario_fields,
                                        "node-params": node_params}
"""The generated blocks by marker name."""


def _pattern(name: str) -> re.Pattern[str]:
    return re.compile(rf"(<!-- generated: {re.escape(name)} [^>]*-->\n)(.*?)"
                      rf"(<!-- end generated: {re.escape(name)} -->)", re.S)


def readme_block(text: str, name: str, file: str = "README.md") -> str:
    """The body of the marked block ``name`` in ``text``; :class:`ConfigError` if absent."""
    m = _pattern(name).search(text)
    if m is None:
        raise ConfigError(f"no block <!-- generated: {name} ... --> ... <!-- end generated: "
                          f"{name} -->", file=file)
    return m.group(2).removesuffix("\n")


def update_readme(text: str, file: str = "README.md") -> str:
    """``text`` with every block of :data:`BLOCKS` regenerated."""
    for name, build in BLOCKS.items():
        readme_block(text, name, file)
        body = build()

        def fill(m: re.Match[str], body: str = body) -> str:
            return m.group(1) + body + "\n" + m.group(3)
        text = _pattern(name).sub(fill, text)
    return text
