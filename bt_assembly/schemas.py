"""JSON Schema files of the project's YAML kinds, generated from their declarations.

One document per kind of :data:`bt_assembly.validate.KINDS` (:data:`FILES`), built from the
same :class:`~bt_assembly.config.Param` tables the loaders validate with (through their
pydantic models, :func:`bt_assembly.param_schema.json_schema`):

``tree``             the forms of :mod:`bt_assembly.skills.tree_format` (the top-level keys,
                     the nodes, skills and branches): one definition per registered node type
                     (``type`` as the discriminator, its ``params``, children or child by role),
                     plus ``ref:`` and ``skill:`` nodes; conditions where conditions go
``scenario``         :data:`bt_assembly.sim.scenario.SCENARIO_PARAMS`
``suite``            the suite's keys, each scenario's, conditions as scenario fields and the
                     expectations of :data:`bt_assembly.suites.suite.EXPECT_PARAMS`
``gains``            :data:`bt_assembly.control.gains.GAINS_FILE_PARAMS` and its tables
``training config``  :data:`bt_assembly.learn.train_config.TRAIN_PARAMS` and what JSON Schema
                     can say of its :data:`~bt_assembly.learn.train_config.TRAIN_RULES`
``policy manifest``  :data:`bt_assembly.learn.runtime.MANIFEST_PARAMS`
``adapt space``      the keys of :mod:`bt_assembly.adapt.space` (``only``, ``freeze``,
                     ``ranges``)
``overlay``          an adapted skill's ``overlay.yaml`` (:mod:`bt_assembly.skills.overlay`)

The schemas describe what each loader accepts key by key (types, bounds, choices, defaults,
descriptions); a few checks across keys stay with the loaders (a scenario's depth against its
bore, a suite's files and seed counts, a tree's names). ``bt-assembly schema`` writes them
(:func:`write_schemas`); editors that speak the YAML language server's
``# yaml-language-server: $schema=...`` line then complete and check while one types.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from bt_assembly.config import Param, Rule
from bt_assembly.param_schema import json_schema

DIALECT = "https://json-schema.org/draft/2020-12/schema"

FILES: dict[str, str] = {
    "tree": "tree.schema.json",
    "scenario": "scenario.schema.json",
    "suite": "suite.schema.json",
    "gains": "gains.schema.json",
    "training config": "training-config.schema.json",
    "policy manifest": "policy-manifest.schema.json",
    "adapt space": "adapt-space.schema.json",
    "overlay": "overlay.schema.json",
}
"""The file name of each kind's schema (in ``schemas/`` of the checkout)."""


def table(params: Sequence[Param], title: str, description: str = "",
          rules: Sequence[Rule] = ()) -> dict[str, Any]:
    """The JSON Schema object of a parameter table (its pydantic model's, with what its
    ``rules`` add), without the per-property titles pydantic adds."""
    out = json_schema(params, title, rules)
    for prop in out.get("properties", {}).values():
        prop.pop("title", None)
    if description:
        out["description"] = description
    return out


def _document(kind: str, body: dict[str, Any]) -> dict[str, Any]:
    head = {"$schema": DIALECT, "$id": FILES[kind],
            "title": f"bt-assembly {kind}"}
    return head | {k: v for k, v in body.items() if k != "title"}


def _string(description: str) -> dict[str, Any]:
    return {"type": "string", "description": description}


def scenario_schema() -> dict[str, Any]:
    """The scenario file's JSON Schema document (:data:`SCENARIO_PARAMS`)."""
    from bt_assembly.sim.scenario import SCENARIO_PARAMS

    return _document("scenario", table(SCENARIO_PARAMS, "scenario",
                                       "A scenario: a flat mapping of its fields; a range field "
                                       "takes a number or [lo, hi], sampled per episode."))


def training_schema() -> dict[str, Any]:
    """The training config's JSON Schema document (:data:`TRAIN_PARAMS`)."""
    from bt_assembly.learn.train_config import TRAIN_PARAMS, TRAIN_RULES

    return _document("training config", table(TRAIN_PARAMS, "training config",
                                              "The hyperparameters of one training (a flat "
                                              "mapping).", TRAIN_RULES))


def manifest_schema() -> dict[str, Any]:
    """The policy manifest's JSON Schema document (:data:`MANIFEST_PARAMS`)."""
    from bt_assembly.learn.runtime import MANIFEST_PARAMS

    return _document("policy manifest", table(MANIFEST_PARAMS, "policy manifest",
                                              "Per-skill residual models, each a .npz path "
                                              "relative to the manifest or none."))


def gains_schema() -> dict[str, Any]:
    """The controller gain file's JSON Schema document: its top-level table with the
    ``limits``, ``free_space`` and ``redundancy`` tables and the gain sets in place."""
    from bt_assembly.control.gains import (
        FREE_SPACE_PARAMS,
        GAIN_PARAMS,
        GAINS_FILE_PARAMS,
        LIMIT_PARAMS,
        REDUNDANCY_PARAMS,
    )

    out = table(GAINS_FILE_PARAMS, "gains", "A controller gain table: named gain sets and "
                "the command limits.")
    props = out["properties"]
    for key, params in (("limits", LIMIT_PARAMS), ("free_space", FREE_SPACE_PARAMS),
                        ("redundancy", REDUNDANCY_PARAMS)):
        props[key] = table(params, key, props[key]["description"])
    props["gains"] = {**props["gains"], "additionalProperties": table(GAIN_PARAMS, "gain set")}
    return _document("gains", out)


def suite_schema() -> dict[str, Any]:
    """The suite file's JSON Schema document: :data:`SUITE_PARAMS`, with the definitions its
    fields refer to (conditions, seeds, one scenario, the expectations)."""
    from bt_assembly.sim.scenario import SCENARIO_PARAMS
    from bt_assembly.suites import suite as s

    fields = [p for p in SCENARIO_PARAMS if p.name not in s._RESERVED_FIELDS]
    seed = table([s._SEED], "seed")["properties"]["seed"]
    seeds = {"anyOf": [{"type": "object", "properties": {"base": seed}, "required": ["base"],
                        "additionalProperties": False},
                       {"type": "array", "items": seed, "minItems": 1, "uniqueItems": True}]}
    out = table(s.SUITE_PARAMS, "suite", "A scenario suite (format: "
                "bt_assembly/suites/suite.py).")
    out["$defs"] = {"conditions": table(fields, "conditions"), "seeds": seeds,
                    "scenario": table(s.SUITE_SCENARIO_PARAMS, "scenario"),
                    "expectations": table(s.EXPECT_PARAMS, "expectations")}
    return _document("suite", out)


def _node_ref(slot: str) -> dict[str, Any]:
    return {"$ref": f"#/$defs/{slot}"}


_NAMED = {"type": "string", "minLength": 1}

_VALUE_SCHEMAS: dict[str, dict[str, Any]] = {
    "node": _node_ref("node"),
    "condition": _node_ref("condition"),
    "action": _node_ref("action"),
    "conditions": {"type": "array", "items": _node_ref("condition")},
    "name": _NAMED,
    "paths": {"type": "array", "items": _NAMED},
    "condition definitions": {"type": "object", "additionalProperties": _node_ref("condition")},
    "skill definitions": {"type": "object", "additionalProperties": _node_ref("definition")},
    "param set definitions": {"type": "object", "additionalProperties": _node_ref("param_set")},
    "condition name": _NAMED,
    "skill name": _NAMED,
    "child": _node_ref("node"),
}
"""The JSON Schema of each :data:`~bt_assembly.skills.tree_format.VALUES` entry that does not
depend on the node type (``type``, ``params`` and ``children`` do)."""


def _form(form: Any, values: dict[str, dict[str, Any]] | None = None,
          keys: tuple[Any, ...] | None = None) -> dict[str, Any]:
    """The JSON Schema object of a :class:`~bt_assembly.skills.tree_format.Form` (``keys``: a
    subset of its keys; ``values``: the schemas of the type-dependent values)."""
    chosen = form.keys if keys is None else keys
    props = {k.name: {**((values or {}).get(k.value) or _VALUE_SCHEMAS[k.value]),
                      "description": k.doc} for k in chosen}
    out: dict[str, Any] = {"type": "object", "properties": props}
    required = [k.name for k in chosen if k.required]
    if required:
        out["required"] = required
    out["additionalProperties"] = False
    return out


_USE_SCHEMA: dict[str, Any] = {
    "description": "the parameter set(s) whose values this node takes first "
                   "(bt_assembly/skills/param_sets.py)",
    "anyOf": [_NAMED, {"type": "array", "items": _NAMED, "minItems": 1}]}


def _param_set(type_name: str) -> dict[str, Any]:
    """A parameter set for ``type_name`` nodes: its ``type`` const and a ``params`` table of
    that type's parameters, none required."""
    from bt_assembly.skills import registry

    params = table(registry.get(type_name).PARAMS,  # type: ignore[attr-defined]
                   f"{type_name} parameter set")
    params.pop("required", None)
    return {"type": "object", "properties": {"type": {"const": type_name}, "params": params},
            "required": ["type", "params"], "additionalProperties": False}


def _typed_node(type_name: str) -> dict[str, Any]:
    """One registered node type: the keys of :data:`~bt_assembly.skills.tree_format.TYPE_NODE`
    its role takes, with its ``type`` const, its ``params`` table and its children count."""
    from bt_assembly.skills import registry
    from bt_assembly.skills.param_sets import USE
    from bt_assembly.skills.tree_format import TYPE_NODE

    cls = registry.get(type_name)
    role = cls.ROLE  # type: ignore[attr-defined]
    doc = (cls.__doc__ or "").strip().splitlines()
    params = table(cls.PARAMS, f"{type_name} params")  # type: ignore[attr-defined]
    params["properties"][USE] = _USE_SCHEMA
    if params.get("required"):
        # a set named by use: may give the required keys
        params["anyOf"] = [{"required": params.pop("required")}, {"required": [USE]}]
    values: dict[str, dict[str, Any]] = {"type": {"const": type_name}, "params": params}
    if role == "composite":
        lo, hi = getattr(cls, "CHILDREN", (1, None))
        item = _node_ref("branch") if getattr(cls, "BRANCHES", False) else _node_ref("node")
        values["children"] = {"type": "array", "items": item, "minItems": lo}
        if hi is not None:
            values["children"]["maxItems"] = hi
    else:
        values["children"] = {"type": "array", "items": _node_ref("node"), "minItems": 1,
                              "maxItems": 1}
    out = _form(TYPE_NODE, values, tuple(k for k in TYPE_NODE.keys if k.takes(role)))
    if doc:
        out["description"] = f"{doc[0]} ({role})"
    return out


def tree_schema() -> dict[str, Any]:
    """The tree file's JSON Schema document, generated from the forms of
    :mod:`bt_assembly.skills.tree_format`: the top-level keys, a definition per registered
    node type (``type.NAME``), the ``ref``/``skill`` nodes, a skill ``definition``, a
    ``branch``, and ``node``/``condition``/``action`` unions for the places that take any
    node, a condition, or anything else."""
    from bt_assembly.skills import registry
    from bt_assembly.skills import tree_format as tf

    registry.load_builtin_types()
    names = registry.types()
    conditions = registry.types("condition")
    defs: dict[str, Any] = {f"type.{t}": _typed_node(t) for t in names}
    for key, form in (("ref", tf.REF_NODE), ("skill", tf.SKILL_NODE)):
        defs[key] = {"description": form.doc, **_form(form)}
    refs = [{"$ref": f"#/$defs/type.{t}"} for t in names]
    defs["node"] = {"oneOf": [*refs, _node_ref("ref"), _node_ref("skill")]}
    defs["condition"] = {"oneOf": [*({"$ref": f"#/$defs/type.{t}"} for t in conditions),
                                   _node_ref("ref")]}
    defs["action"] = {"oneOf": [*({"$ref": f"#/$defs/type.{t}"} for t in names
                                  if t not in conditions), _node_ref("skill")]}
    defs["definition"] = {"description": tf.SKILL.doc, **_form(tf.SKILL)}
    defs["param_set"] = {"description": "a named parameter set (bt_assembly/skills/"
                                        "param_sets.py)",
                         "oneOf": [_param_set(t) for t in names if t not in conditions]}
    defs["branch"] = {"oneOf": [{"description": f.doc, **_form(f)} for f in tf.BRANCH_FORMS]}
    return _document("tree", {"description": tf.FILE.doc, **_form(tf.FILE),
                              "$defs": defs})


def space_schema() -> dict[str, Any]:
    """The space file of ``bt-assembly adapt`` (:mod:`bt_assembly.adapt.space`)."""
    names = {"anyOf": [{"type": "string"}, {"type": "array", "items": {"type": "string"}}]}
    return _document("adapt space", {
        "type": "object", "additionalProperties": False,
        "description": "narrows the search space of bt-assembly adapt",
        "properties": {
            "only": names | {"description": "dimension names or globs: these alone"},
            "freeze": names | {"description": "dimension names or globs held at nominal"},
            "ranges": {"type": "object", "description": "narrower [lo, hi] or allowed values",
                       "additionalProperties": {"type": "array", "minItems": 1}}}})


def overlay_schema() -> dict[str, Any]:
    """An adapted skill's overlay (:mod:`bt_assembly.skills.overlay`)."""
    entries = {"type": "object", "additionalProperties": {"type": "object"}}
    return _document("overlay", {
        "type": "object", "additionalProperties": False,
        "description": "what an adapted skill changes against the tree and gains in base",
        "properties": {
            "tree": {"type": "object", "additionalProperties": False,
                     "properties": {"param_sets": entries, "nodes": entries,
                                    "conditions": entries}},
            "gains": entries,
            "base": {"type": "object", "additionalProperties": False,
                     "properties": {"tree": {"type": "string"}, "gains": {"type": "string"}}}}})


BUILDERS: dict[str, Callable[[], dict[str, Any]]] = {
    "tree": tree_schema, "scenario": scenario_schema, "suite": suite_schema,
    "gains": gains_schema, "training config": training_schema,
    "policy manifest": manifest_schema, "adapt space": space_schema,
    "overlay": overlay_schema,
}


def schema_texts() -> dict[str, str]:
    """``{file name: JSON text}`` of every kind's schema (2-space indent, final newline)."""
    return {FILES[kind]: json.dumps(build(), indent=2, ensure_ascii=False) + "\n"
            for kind, build in BUILDERS.items()}


def write_schemas(out: str | os.PathLike[str]) -> list[Path]:
    """Writes every schema file into the folder ``out`` (created if missing); returns the
    paths."""
    from bt_assembly.atomic import atomic_write_text

    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, text in schema_texts().items():
        atomic_write_text(folder / name, text)
        paths.append(folder / name)
    return paths
