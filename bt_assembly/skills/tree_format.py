"""The structure of a tree file, declared once: which keys each form of mapping takes.

A tree file is made of seven forms of mapping (:data:`FORMS`): the file itself, the three
kinds of node (``type:``, ``ref:``, ``skill:``), a skill definition and a ``Choose`` branch
(``when``/``do`` or ``else``). Each :class:`Form` lists its :class:`Key` entries: the name, what
the value is (:attr:`Key.value`, one of :data:`VALUES`), the value in words for messages
(:attr:`Key.expect`), a description, whether the key must be given and, for a ``type:`` node,
which node roles take it.

Both readers of a tree file read this table: the loader
(:mod:`bt_assembly.skills.tree_library`, :mod:`bt_assembly.skills.tree_builder`) takes its
key sets, required keys and "must be" phrases from it, and the tree's JSON Schema
(:func:`bt_assembly.schemas.tree_schema`) is generated from it, so the two cannot drift. The
node ``params`` are declared by each node type (its ``PARAMS``), the children counts by its
``CHILDREN``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

VALUES: tuple[str, ...] = (
    "node", "condition", "action", "conditions", "name", "paths", "condition definitions",
    "skill definitions", "param set definitions", "type", "condition name", "skill name",
    "params", "children", "child")
"""What a key's value may be: any node, a condition node, a node that is no condition, a list
of conditions, a non-empty string, a list of file paths, a mapping of names to condition
definitions, to skill definitions or to parameter sets
(:mod:`bt_assembly.skills.param_sets`), a registered node type, the name of a defined condition
or skill, the node type's parameters, its children, its one child."""


@dataclass(frozen=True)
class Key:
    """One key of a form: its ``name``, what its ``value`` is (:data:`VALUES`), the value in
    words (``expect``: messages read "<name> must be <expect>"), a one-line ``doc``, whether
    it is ``required``, and for a ``type:`` node the node ``roles`` that take it (empty:
    every role)."""

    name: str
    value: str
    expect: str
    doc: str
    required: bool = False
    roles: tuple[str, ...] = ()

    def takes(self, role: str) -> bool:
        """Whether a node of ``role`` takes this key."""
        return not self.roles or role in self.roles


@dataclass(frozen=True)
class Form:
    """One form of mapping: its ``name``, its ``keys`` in file order, a one-line ``doc`` and,
    for the forms a node or a branch can take, the ``head`` key that says which form it is."""

    name: str
    keys: tuple[Key, ...]
    doc: str
    head: str = ""

    @property
    def names(self) -> tuple[str, ...]:
        """The key names, in declared order."""
        return tuple(k.name for k in self.keys)

    @property
    def required(self) -> tuple[str, ...]:
        """The names of the keys that must be given."""
        return tuple(k.name for k in self.keys if k.required)

    def key(self, name: str) -> Key:
        """The key ``name`` (``KeyError`` when the form has none)."""
        for k in self.keys:
            if k.name == name:
                return k
        raise KeyError(name)

    def refused_by(self, role: str) -> tuple[str, ...]:
        """The names of the keys a ``type:`` node of ``role`` does not take."""
        return tuple(k.name for k in self.keys if not k.takes(role))


_NAME = Key("name", "name", "a non-empty string", "the node's name (default: the type, or the "
            "condition's definition name)")

FILE = Form("file", (
    Key("conditions", "condition definitions", "a mapping of name -> definition",
        "named condition definitions"),
    Key("include", "paths", "a list of file paths",
        "files whose conditions and skills are merged in (relative to this file)"),
    Key("skills", "skill definitions", "a mapping of name -> definition", "named skills"),
    Key("param_sets", "param set definitions",
        "a mapping of name -> {type: NODE_TYPE, params: {...}}",
        "named parameter sets that a node's params take with use: NAME "
        "(bt_assembly/skills/param_sets.py)"),
    Key("root", "action", "a node", "the tree's root node"),
), "A behaviour-tree file (format: bt_assembly/skills/loader.py).")
"""The file's top-level keys."""

TYPE_NODE = Form("type node", (
    Key("type", "type", "a registered node type", "the node type", required=True),
    _NAME,
    Key("params", "params", "a mapping", "the node type's parameters"),
    Key("children", "children", "a list of nodes", "the child nodes (a decorator: one)",
        roles=("composite", "decorator")),
    Key("child", "child", "one node", "the one child node", roles=("decorator",)),
), "a registered node type", head="type")
"""A node of a registered type."""

REF_NODE = Form("ref node", (
    Key("ref", "condition name", "a condition name", "the condition's definition name",
        required=True),
    _NAME,
), "an instance of a named condition", head="ref")
"""An instance of a named condition."""

SKILL_NODE = Form("skill node", (
    Key("skill", "skill name", "a skill name", "the skill's definition name", required=True),
    _NAME,
), "an expansion of a named skill", head="skill")
"""An expansion of a named skill."""

SKILL = Form("skill", (
    Key("pre", "conditions", "a list of conditions, e.g. [{ref: grasped}]",
        "preconditions (C_pre)"),
    Key("post", "conditions", "a list of conditions, e.g. [{ref: grasped}]",
        "postconditions (C_post)"),
    Key("invariants", "conditions", "a list of conditions, e.g. [{ref: grasped}]",
        "conditions that hold while the action runs"),
    Key("action", "action", "a node", "the node that does the work", required=True),
), "a skill definition")
"""A skill definition (:mod:`bt_assembly.skills.guards`)."""

WHEN_BRANCH = Form("when branch", (
    Key("when", "condition", "a condition node", "the branch's condition", required=True),
    Key("do", "action", "a node", "the node run when the condition holds", required=True),
), "a Choose branch", head="when")
"""A ``Choose`` branch with a condition."""

ELSE_BRANCH = Form("else branch", (
    Key("else", "action", "a node", "the node run when no condition holds", required=True),
), "Choose's last branch", head="else")
"""A ``Choose`` branch without a condition (the last one)."""

NODE_FORMS: tuple[Form, ...] = (TYPE_NODE, REF_NODE, SKILL_NODE)
"""The forms a node takes, in the order their heads are looked for."""

BRANCH_FORMS: tuple[Form, ...] = (WHEN_BRANCH, ELSE_BRANCH)
"""The forms a ``Choose`` branch takes."""

FORMS: tuple[Form, ...] = (FILE, *NODE_FORMS, SKILL, *BRANCH_FORMS)
"""Every form of mapping in a tree file."""


def _union(forms: tuple[Form, ...], first: tuple[str, ...] = ()) -> tuple[str, ...]:
    out = list(first)
    for form in forms:
        out += [n for n in form.names if n not in out]
    return tuple(out)


NODE_HEADS: tuple[str, ...] = tuple(f.head for f in NODE_FORMS)
"""The keys that say which form a node is (``type``, ``ref``, ``skill``)."""

TOP_KEYS: tuple[str, ...] = FILE.names
"""The file's top-level keys."""

NODE_KEYS: tuple[str, ...] = _union(NODE_FORMS, NODE_HEADS)
"""Every key a node may have (heads first)."""

SKILL_KEYS: tuple[str, ...] = SKILL.names
"""The keys of a skill definition."""

BRANCH_KEYS: tuple[str, ...] = _union(BRANCH_FORMS)
"""Every key a ``Choose`` branch may have."""


def node_form(head: str) -> Form:
    """The node form whose head is ``head``."""
    return next(f for f in NODE_FORMS if f.head == head)


def fits(key: Key, value: Any) -> bool:
    """Whether ``value`` has the shape ``key`` takes, for the keys whose value is checked
    where it is read (lists, mappings, strings); nodes are checked when they are built."""
    v = key.value
    if v in ("conditions", "paths", "children"):
        return isinstance(value, list)
    if v in ("condition definitions", "skill definitions", "param set definitions", "params"):
        return isinstance(value, Mapping)
    if v == "name":
        return isinstance(value, str) and bool(value.strip())
    if v in ("condition name", "skill name"):
        return isinstance(value, str)
    return True


__all__ = ["BRANCH_FORMS", "BRANCH_KEYS", "ELSE_BRANCH", "FILE", "FORMS", "Form", "Key",
           "NODE_FORMS", "NODE_HEADS", "NODE_KEYS", "REF_NODE", "SKILL", "SKILL_KEYS",
           "SKILL_NODE", "TOP_KEYS", "TYPE_NODE", "VALUES", "WHEN_BRANCH", "fits",
           "node_form"]
