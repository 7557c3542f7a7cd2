"""Behaviour trees from YAML: named conditions, reusable skills, includes, one root.

File format
-----------
A tree file is a mapping with these top-level keys (all optional, but a tree to run needs
``root``)::

    conditions:                  # named condition definitions, used with {ref: NAME}
      aligned: {type: Aligned, params: {pos_tol_m: 0.0015}}
      grasped: {type: PegGrasped}
    include:                     # files whose conditions:/skills: are merged in
      - align.yaml               #   (relative to this file)
    skills:                      # named skills, used with {skill: NAME}
      Align:
        pre: [{ref: grasped}, {type: AboveHole}]
        post: [{ref: aligned}]
        invariants: [{ref: grasped}, {type: ForceBelowLimit, params: {limit_n: 40}}]
        action: {type: Sequence, children: [{type: Approach}, {type: AlignAction}]}
    root:
      type: Sequence
      name: Assembly
      children: [{skill: Align}, {skill: Insert}]

**Nodes.** Every node is a mapping with exactly one of

``type: T``   a registered node type (:func:`bt_assembly.skills.registry.types`), with
              optional ``name:`` (default: the type, or the condition's definition name),
              ``params:`` (checked against T's declared ``PARAMS``: unknown keys, types,
              ranges), ``children: [NODE, ...]`` for composites, ``child: NODE`` for
              decorators (``children:`` with one item is accepted too);
``ref: C``    an instance of the named condition ``C`` (optional ``name:``);
``skill: S``  an expansion of the named skill ``S`` (optional ``name:`` renames its root).

**Where nodes may go.** ``pre``, ``post``, ``invariants`` and ``when`` take conditions
(role ``condition``, or ``ref``). ``root``, a skill's ``action``, and ``do``/``else`` take
anything but a condition. Composite children and a decorator's child take anything
(a condition in a Sequence is a guard).

**Skills.** ``pre``, ``post`` and ``invariants`` are lists of conditions (each optional),
``action`` (required) is one node. A skill expands to the subtree documented in
:mod:`bt_assembly.skills.guards`. Every ``ref`` and every ``skill`` use builds new behaviour
instances from the one definition (a py_trees node has one parent), so ``aligned`` may be
C_post of Align and C_pre of Insert.

**Choose** takes branches as children: ``children: [{when: COND, do: NODE}, ...,
{else: NODE}]``; **RecoverAndRetry** takes ``children: [main, recovery]``.

**Includes.** Paths are relative to the including file; included files may include others.
Only their ``conditions:`` and ``skills:`` are used (their ``root:`` is ignored). A name
defined twice (in any two files) is an error; a file reached twice through different
includes is read once; an include cycle is an error.

**Errors** are :class:`~bt_assembly.errors.ConfigError` with one line
``<file>:<line>: <node path>: <reason>``, e.g. ::

    trees/align.yaml:9: root/children[0]/skill Align/action/children[1]: unknown node type
    'AlignActon' (did you mean 'AlignAction'?)

(one line; wrapped here). Node paths read ``root``, ``children[i]``, ``child``, ``skill S``,
``pre[i]``, ``post[i]``, ``invariants[i]``, ``action``, ``when``, ``do``, ``else``,
``params.NAME``. Condition definitions are checked where they are defined
(``conditions/NAME``), skills where they are used and, if never used, under ``skills/NAME``.

Loading constructs behaviours only (no ``setup()``), so a tree loads, renders and can be
inspected without a simulator.
"""

from __future__ import annotations

import difflib
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import py_trees
from py_trees.behaviour import Behaviour

from bt_assembly.config import LineDict, check_params, did_you_mean, line_of, load_yaml
from bt_assembly.errors import ConfigError
from bt_assembly.skills import composites as _composites  # noqa: F401  (registers types)
from bt_assembly.skills import decorators as _decorators  # noqa: F401  (registers types)
from bt_assembly.skills import registry
from bt_assembly.skills.guards import Skill, build_skill, skills_in

TOP_KEYS: tuple[str, ...] = ("conditions", "include", "skills", "root")
NODE_KEYS: tuple[str, ...] = ("type", "ref", "skill", "name", "params", "children", "child")
SKILL_KEYS: tuple[str, ...] = ("pre", "post", "invariants", "action")
BRANCH_KEYS: tuple[str, ...] = ("when", "do", "else")
_HEADS = ("type", "ref", "skill")


@dataclass
class LoadedTree:
    """A tree built from YAML: a plain py_trees ``root``, its ``skills`` in tick order, the
    ``file`` it came from and every file read (``files``, includes included)."""

    root: Behaviour
    skills: list[Skill]
    file: str
    files: list[str] = field(default_factory=list)
    context_factory: Callable[[], Any] | None = None
    context: Any = None

    def setup(self, context: Any = None, **kwargs: Any) -> Any:
        """Calls ``setup(context=..., **kwargs)`` on every node (py_trees.trees.setup). With no
        ``context``, one is made by ``context_factory()``. Returns the context."""
        if context is None and self.context_factory is not None:
            context = self.context_factory()
        py_trees.trees.setup(self.root, context=context, **kwargs)
        self.context = context
        return context

    def behaviour_tree(self) -> py_trees.trees.BehaviourTree:
        return py_trees.trees.BehaviourTree(self.root)


def _what(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    if isinstance(value, bool):
        return f"a boolean {value!r}"
    if isinstance(value, (int, float)):
        return f"a number {value!r}"
    if isinstance(value, str):
        return f"a string {value!r}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, Mapping):
        return "a mapping"
    return type(value).__name__


def _article(word: str) -> str:
    return ("an " if word[:1] in "aeiou" else "a ") + word


@dataclass
class _Def:
    name: str
    data: Any
    file: str
    line: int | None


@dataclass
class _Library:
    conditions: dict[str, _Def] = field(default_factory=dict)
    skills: dict[str, _Def] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)


def _collect(data: Any, file: str, lib: _Library, stack: list[tuple[str, str]],
             seen: set[str]) -> None:
    """Reads the definitions of ``data`` (from ``file``) and of its includes into ``lib``."""
    real = os.path.realpath(file)
    seen.add(real)
    lib.files.append(file)
    if data is None:
        return
    if not isinstance(data, Mapping):
        raise ConfigError(f"a tree file is a mapping with keys {', '.join(TOP_KEYS)}; got "
                          f"{_what(data)}", file=file, line=getattr(data, "line", None))
    for key in data:
        if key not in TOP_KEYS:
            raise ConfigError(f"unknown top-level key {key!r}{did_you_mean(str(key), TOP_KEYS)}",
                              file=file, line=line_of(data, key))
    includes = data.get("include")
    if includes is not None:
        if not isinstance(includes, list):
            raise ConfigError(f"include must be a list of file paths, got {_what(includes)}",
                              file=file, line=line_of(data, "include"), field="include")
        chain = stack + [(real, file)]
        for i, item in enumerate(includes):
            where, line = f"include[{i}]", line_of(includes, i)
            if not isinstance(item, str) or not item.strip():
                raise ConfigError(f"expected a file path, got {_what(item)}", file=file,
                                  line=line, field=where)
            target = os.path.normpath(os.path.join(os.path.dirname(file), item))
            target_real = os.path.realpath(target)
            if any(target_real == r for r, _ in chain):
                start = next(k for k, (r, _) in enumerate(chain) if r == target_real)
                names = [shown for _, shown in chain[start:]] + [target]
                raise ConfigError(f"include cycle: {' -> '.join(names)}", file=file, line=line,
                                  field=where)
            if target_real in seen:
                continue
            if not os.path.isfile(target):
                raise ConfigError(f"include {item!r}: file not found (looked for {target})",
                                  file=file, line=line, field=where)
            _collect(load_yaml(target), target, lib, chain, seen)
    for section, store in (("conditions", lib.conditions), ("skills", lib.skills)):
        block = data.get(section)
        if block is None:
            continue
        if not isinstance(block, Mapping):
            raise ConfigError(f"{section} must be a mapping of name -> definition, got "
                              f"{_what(block)}", file=file, line=line_of(data, section),
                              field=section)
        for name, node in block.items():
            line = line_of(block, name)
            if not isinstance(name, str) or not name or "/" in name:
                raise ConfigError(f"{section[:-1]} name must be a non-empty string without '/', "
                                  f"got {name!r}", file=file, line=line, field=section)
            if name in store:
                prev = store[name]
                raise ConfigError(f"{section[:-1]} {name!r} is defined twice: here and at "
                                  f"{prev.file}:{prev.line}", file=file, line=line,
                                  field=f"{section}/{name}")
            store[name] = _Def(name, node, file, line)


class _Builder:
    """Turns node mappings into behaviours; ``slot`` is condition, action or any."""

    def __init__(self, lib: _Library) -> None:
        self.lib = lib
        self.expanding: list[str] = []
        self.expanded: set[str] = set()

    # -- nodes -------------------------------------------------------------------------
    def node(self, data: Any, file: str, path: str, slot: str, container: Any = None,
             key: Any = None, line: int | None = None,
             default_name: str | None = None) -> Behaviour:
        if isinstance(data, LineDict) and data.line is not None:
            line = data.line
        elif line is None:
            line = line_of(container, key)
        if isinstance(data, Mapping) and not data:
            raise ConfigError("empty node {}: give type: T, ref: NAME or skill: NAME",
                              file=file, line=line, field=path)
        if not isinstance(data, Mapping):
            example = ("{ref: grasped}" if slot == "condition"
                       else "{type: Sequence, children: [...]}")
            raise ConfigError(f"expected a node mapping such as {example}, got {_what(data)}",
                              file=file, line=line, field=path)
        for k in data:
            if k not in NODE_KEYS:
                raise ConfigError(f"unknown key {k!r} in a node{did_you_mean(str(k), NODE_KEYS)}",
                                  file=file, line=line_of(data, k), field=path)
        heads = [h for h in _HEADS if h in data]
        if not heads:
            raise ConfigError("node has no 'type' (give type: T, or ref: NAME for a named "
                              "condition, or skill: NAME for a named skill)", file=file,
                              line=line, field=path)
        if len(heads) > 1:
            raise ConfigError(f"both {heads[0]!r} and {heads[1]!r} given; a node has exactly "
                              f"one of type, ref, skill", file=file,
                              line=line_of(data, heads[1]), field=path)
        name = data.get("name")
        if name is not None and (not isinstance(name, str) or not name.strip()):
            raise ConfigError(f"name must be a non-empty string, got {_what(name)}", file=file,
                              line=line_of(data, "name"), field=path)
        if heads[0] == "ref":
            return self.ref(data, file, path, slot, name)
        if heads[0] == "skill":
            return self.skill_ref(data, file, path, slot, name)
        return self.typed(data, file, path, slot, name or default_name)

    def _only(self, data: Mapping[str, Any], head: str, file: str, path: str,
              where_defined: str) -> None:
        for k in data:
            if k not in (head, "name"):
                raise ConfigError(f"a {head!r} node takes only 'name' besides {head!r}; "
                                  f"{k!r} belongs in {where_defined}", file=file,
                                  line=line_of(data, k), field=path)

    def ref(self, data: Mapping[str, Any], file: str, path: str, slot: str,
            name: str | None) -> Behaviour:
        ref = data["ref"]
        line = line_of(data, "ref")
        if not isinstance(ref, str):
            raise ConfigError(f"ref must be a condition name, got {_what(ref)}", file=file,
                              line=line, field=path)
        self._only(data, "ref", file, path, f"the definition conditions/{ref}")
        if slot == "action":
            raise ConfigError(f"ref {ref!r} names a condition; an action is needed here "
                              f"(conditions belong in pre/post/invariants/when or among a "
                              f"composite's children)", file=file, line=line, field=path)
        if ref not in self.lib.conditions:
            if ref in self.lib.skills:
                hint = f" ({ref!r} is a skill: use skill: {ref})"
            else:
                hint = did_you_mean(ref, self.lib.conditions) if self.lib.conditions else \
                    " (no conditions are defined)"
            raise ConfigError(f"unknown condition ref {ref!r}{hint}", file=file, line=line,
                              field=path)
        return self.condition_def(self.lib.conditions[ref], name)

    def condition_def(self, d: _Def, name: str | None = None) -> Behaviour:
        path = f"conditions/{d.name}"
        data = d.data
        if isinstance(data, Mapping) and "type" not in data and ("ref" in data or
                                                                 "skill" in data):
            head = "ref" if "ref" in data else "skill"
            raise ConfigError(f"a condition definition needs 'type:' ({head!r} cannot be used "
                              f"here)", file=d.file, line=line_of(data, head), field=path)
        node = self.node(data, d.file, path, "condition", line=d.line, default_name=d.name)
        if name is not None:
            node.name = name
        return node

    def skill_ref(self, data: Mapping[str, Any], file: str, path: str, slot: str,
                  name: str | None) -> Behaviour:
        skill = data["skill"]
        line = line_of(data, "skill")
        if not isinstance(skill, str):
            raise ConfigError(f"skill must be a skill name, got {_what(skill)}", file=file,
                              line=line, field=path)
        self._only(data, "skill", file, path, f"the definition of skill {skill!r}")
        if slot == "condition":
            raise ConfigError(f"skill {skill!r} cannot be used as a condition (a condition is "
                              f"needed here: type: T with a condition type, or ref: NAME)",
                              file=file, line=line, field=path)
        if skill not in self.lib.skills:
            if skill in self.lib.conditions:
                hint = f" ({skill!r} is a condition: use ref: {skill})"
            else:
                hint = did_you_mean(skill, self.lib.skills) if self.lib.skills else \
                    " (no skills are defined)"
            raise ConfigError(f"unknown skill {skill!r}{hint}", file=file, line=line,
                              field=path)
        if skill in self.expanding:
            cycle = self.expanding[self.expanding.index(skill):] + [skill]
            raise ConfigError(f"skill cycle: {' -> '.join(cycle)}", file=file, line=line,
                              field=path)
        return self.skill(self.lib.skills[skill], f"{path}/skill {skill}", name)

    def skill(self, d: _Def, path: str, name: str | None = None) -> Skill:
        data, file = d.data, d.file
        if not isinstance(data, Mapping):
            raise ConfigError(f"skill {d.name!r} must be a mapping with "
                              f"{', '.join(SKILL_KEYS)}; got {_what(data)}", file=file,
                              line=d.line, field=path)
        for k in data:
            if k not in SKILL_KEYS:
                raise ConfigError(f"unknown key {k!r} in skill {d.name!r}"
                                  f"{did_you_mean(str(k), SKILL_KEYS)}", file=file,
                                  line=line_of(data, k), field=path)
        if "action" not in data:
            raise ConfigError(f"skill {d.name!r} has no 'action' (the node that does the work)",
                              file=file, line=d.line or getattr(data, "line", None), field=path)
        self.expanding.append(d.name)
        try:
            pre = self.conditions(data, "pre", file, path)
            post = self.conditions(data, "post", file, path)
            post_check = self.conditions(data, "post", file, path)
            invariants = self.conditions(data, "invariants", file, path)
            action = self.node(data["action"], file, f"{path}/action", "action", data, "action")
        finally:
            self.expanding.pop()
        self.expanded.add(d.name)
        return build_skill(name or d.name, action=action, pre=pre, post=post,
                           post_check=post_check, invariants=invariants, skill_name=d.name)

    def conditions(self, data: Mapping[str, Any], key: str, file: str,
                   path: str) -> list[Behaviour]:
        items = data.get(key)
        if items is None:
            return []
        if not isinstance(items, list):
            raise ConfigError(f"{key} must be a list of conditions, e.g. [{{ref: grasped}}], "
                              f"got {_what(items)}", file=file, line=line_of(data, key),
                              field=f"{path}/{key}")
        return [self.node(item, file, f"{path}/{key}[{i}]", "condition", items, i)
                for i, item in enumerate(items)]

    # -- typed nodes ---------------------------------------------------------------------
    def typed(self, data: Mapping[str, Any], file: str, path: str, slot: str,
              name: str | None) -> Behaviour:
        type_name = data["type"]
        tline = line_of(data, "type")
        cls = registry.get(type_name, file=file, path=path, line=tline)
        role = cls.ROLE  # type: ignore[attr-defined]
        if slot == "condition" and role != "condition":
            raise ConfigError(f"{type_name!r} is {_article(role)}; a condition is needed here "
                              f"(pre/post/invariants/when take conditions)", file=file,
                              line=tline, field=path)
        if slot == "action" and role == "condition":
            raise ConfigError(f"{type_name!r} is a condition; an action is needed here "
                              f"(conditions belong in pre/post/invariants/when or among a "
                              f"composite's children)", file=file, line=tline, field=path)
        raw = data.get("params")
        if raw is None:
            raw = LineDict()
            raw.line = getattr(data, "line", None)
            raw.key_lines = {}
        elif not isinstance(raw, Mapping):
            raise ConfigError(f"params must be a mapping, got {_what(raw)}", file=file,
                              line=line_of(data, "params"), field=f"{path}/params")
        values = check_params(raw, cls.PARAMS, where=f"{path}/params",  # type: ignore[attr-defined]
                              file=file)
        name = name or type_name
        line = getattr(data, "line", None)

        def build(**kwargs: Any) -> Behaviour:
            factory = kwargs.pop("_factory", cls)
            try:
                return factory(**kwargs)
            except ConfigError:
                raise
            except (TypeError, ValueError) as exc:
                raise ConfigError(f"cannot build {type_name!r}: {exc}", file=file, line=line,
                                  field=path) from exc

        if role in ("condition", "action", "skill"):
            for key in ("children", "child"):
                if key in data:
                    what = "a skill node" if role == "skill" else f"{_article(role)} leaf"
                    raise ConfigError(f"{type_name!r} is {what} and takes no children "
                                      f"(remove {key}:)", file=file, line=line_of(data, key),
                                      field=path)
            return build(name=name, **values)
        if role == "decorator":
            child = self._decorated(data, type_name, file, path)
            return build(name=name, child=child, **values)
        # composite
        if "child" in data:
            raise ConfigError(f"{type_name!r} is a composite: give its children as 'children:' "
                              f"(a list), not 'child:'", file=file, line=line_of(data, "child"),
                              field=path)
        kids = data.get("children")
        if kids is None:
            raise ConfigError(f"composite {type_name!r} needs children: [NODE, ...]", file=file,
                              line=line, field=path)
        if not isinstance(kids, list):
            raise ConfigError(f"children must be a list of nodes, got {_what(kids)}", file=file,
                              line=line_of(data, "children"), field=path)
        lo, hi = getattr(cls, "CHILDREN", (1, None))
        if len(kids) < lo or (hi is not None and len(kids) > hi):
            names = getattr(cls, "CHILD_NAMES", ())
            want = (f"exactly {lo}" if lo == hi else
                    f"at least {lo}" if hi is None else f"{lo} to {hi}")
            want += " child" if (hi == 1 or (hi is None and lo == 1)) else " children"
            if names:
                want += f" ({', '.join(names)})"
            raise ConfigError(f"{type_name!r} needs {want}, got {len(kids)}", file=file,
                              line=line_of(data, "children"), field=path)
        if getattr(cls, "BRANCHES", False):
            branches, otherwise = self._branches(kids, type_name, file, path)
            return build(name=name, branches=branches, otherwise=otherwise, **values)
        children = [self.node(kid, file, f"{path}/children[{i}]", "any", kids, i)
                    for i, kid in enumerate(kids)]
        factory = getattr(cls, "from_children", cls)
        return build(_factory=factory, name=name, children=children, **values)

    def _decorated(self, data: Mapping[str, Any], type_name: str, file: str,
                   path: str) -> Behaviour:
        line = getattr(data, "line", None)
        if "child" in data and "children" in data:
            raise ConfigError(f"decorator {type_name!r} takes exactly one child; give child: "
                              f"or children:, not both", file=file,
                              line=line_of(data, "children"), field=path)
        if "children" in data:
            kids = data["children"]
            if not isinstance(kids, list) or len(kids) != 1:
                n = len(kids) if isinstance(kids, list) else _what(kids)
                raise ConfigError(f"decorator {type_name!r} takes exactly one child, got {n} "
                                  f"(give it as child: NODE)", file=file,
                                  line=line_of(data, "children"), field=path)
            return self.node(kids[0], file, f"{path}/children[0]", "any", kids, 0)
        if "child" in data:
            kid = data["child"]
            if isinstance(kid, list):
                raise ConfigError(f"decorator {type_name!r} takes exactly one child: child: is "
                                  f"one node, got a list of {len(kid)}", file=file,
                                  line=line_of(data, "child"), field=path)
            return self.node(kid, file, f"{path}/child", "any", data, "child")
        raise ConfigError(f"decorator {type_name!r} takes exactly one child (child: NODE), "
                          f"got none", file=file, line=line, field=path)

    def _branches(self, kids: list[Any], type_name: str, file: str,
                  path: str) -> tuple[list[tuple[Behaviour, Behaviour]], Behaviour | None]:
        branches: list[tuple[Behaviour, Behaviour]] = []
        otherwise: Behaviour | None = None
        for i, item in enumerate(kids):
            ipath, iline = f"{path}/children[{i}]", line_of(kids, i)
            if not isinstance(item, Mapping):
                raise ConfigError(f"a {type_name} branch is {{when: COND, do: NODE}} or "
                                  f"{{else: NODE}}, got {_what(item)}", file=file, line=iline,
                                  field=ipath)
            for k in item:
                if k not in BRANCH_KEYS:
                    raise ConfigError(f"unknown key {k!r} in a {type_name} branch (a branch "
                                      f"is {{when: COND, do: NODE}} or {{else: NODE}})",
                                      file=file, line=line_of(item, k), field=ipath)
            if "else" in item:
                if "when" in item or "do" in item:
                    raise ConfigError("an else branch has only 'else:' (no when:/do:)",
                                      file=file, line=line_of(item, "else"), field=ipath)
                if i != len(kids) - 1:
                    raise ConfigError(f"'else' must be the last branch (found at {i} of "
                                      f"{len(kids)})", file=file, line=line_of(item, "else"),
                                      field=ipath)
                otherwise = self.node(item["else"], file, f"{ipath}/else", "action", item,
                                      "else")
                continue
            for k in ("when", "do"):
                if k not in item:
                    raise ConfigError(f"a {type_name} branch needs {k!r} "
                                      f"({{when: COND, do: NODE}})", file=file,
                                      line=getattr(item, "line", iline), field=ipath)
            cond = self.node(item["when"], file, f"{ipath}/when", "condition", item, "when")
            node = self.node(item["do"], file, f"{ipath}/do", "action", item, "do")
            branches.append((cond, node))
        if not branches:
            raise ConfigError(f"{type_name!r} needs at least one {{when: COND, do: NODE}} "
                              f"branch before else", file=file, line=line_of(kids, 0),
                              field=path)
        return branches, otherwise


def _build(data: Any, file: str, *, require_root: bool,
           context_factory: Callable[[], Any] | None = None) -> LoadedTree | None:
    lib = _Library()
    _collect(data, file, lib, [], set())
    builder = _Builder(lib)
    for d in lib.conditions.values():
        builder.condition_def(d)
    root: Behaviour | None = None
    if isinstance(data, Mapping) and "root" in data:
        node = data["root"]
        if node is None or (isinstance(node, Mapping) and not node):
            raise ConfigError("empty root: give one node, e.g. root: {type: Sequence, "
                              "children: [{skill: Align}, {skill: Insert}]}", file=file,
                              line=line_of(data, "root"), field="root")
        root = builder.node(node, file, "root", "action", data, "root")
    elif require_root:
        raise ConfigError("no 'root:' (a tree to run needs root: NODE; a file with only "
                          "conditions:/skills: can be included or validated)", file=file,
                          line=getattr(data, "line", None))
    for name, d in lib.skills.items():
        if name not in builder.expanded:
            builder.skill(d, f"skills/{name}")
    if root is None:
        return None
    return LoadedTree(root=root, skills=skills_in(root), file=file, files=lib.files,
                      context_factory=context_factory)


def build_tree_from_mapping(data: Any, file: str = "<mapping>", *,
                            context_factory: Callable[[], Any] | None = None) -> LoadedTree:
    """Builds a tree from parsed YAML (``file`` names it in messages and anchors includes)."""
    registry.load_builtin_types()
    tree = _build(data, file, require_root=True, context_factory=context_factory)
    assert tree is not None  # require_root raised otherwise
    return tree


def load_tree(path: str | os.PathLike[str], *,
              context_factory: Callable[[], Any] | None = None) -> LoadedTree:
    """Loads, validates and builds the tree file ``path`` (see the module docstring)."""
    path = os.fspath(path)
    return build_tree_from_mapping(load_yaml(path), path, context_factory=context_factory)


def _looks_like_tree(data: Any) -> bool:
    if not isinstance(data, Mapping) or not data:
        return False
    keys = [str(k) for k in data]
    if any(k in TOP_KEYS for k in keys):
        return True
    from bt_assembly.sim.scenario import SCENARIO_PARAMS
    fields = {p.name for p in SCENARIO_PARAMS}
    if any(k in fields for k in keys):
        return False
    return any(difflib.get_close_matches(k, TOP_KEYS, n=1, cutoff=0.6) for k in keys)


def validate_file(path: str | os.PathLike[str]) -> str:
    """Checks a tree file (it has root:, skills:, conditions: or include:) or a scenario file
    (a flat mapping of scenario fields). Returns ``"tree"`` or ``"scenario"``; raises
    :class:`ConfigError`. A tree file without ``root:`` (a library of skills) is valid."""
    path = os.fspath(path)
    data = load_yaml(path)
    if _looks_like_tree(data):
        registry.load_builtin_types()
        _build(data, path, require_root=False)
        return "tree"
    from bt_assembly.sim.scenario import load_scenario
    load_scenario(path)
    return "scenario"
