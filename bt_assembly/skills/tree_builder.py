"""Building behaviours from a tree file's node mappings (see :mod:`bt_assembly.skills.loader`
for the format).

:class:`Builder` turns each node mapping (``type:``, ``ref:`` or ``skill:``) into a py_trees
behaviour: a registered type constructed with its checked ``params`` (and its children, child
or branches), a fresh instance of a named condition, or an expansion of a named skill into
its guarded subtree (:func:`~bt_assembly.skills.guards.build_skill`). ``slot`` says what a
place takes: ``condition``, ``action`` (anything but a condition) or ``any``. Every problem is
a one-line :class:`~bt_assembly.errors.ConfigError` naming the file, the line and the node
path. The keys each form takes, which must be given and the "must be" phrases are read from
:mod:`bt_assembly.skills.tree_format`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from py_trees.behaviour import Behaviour

from bt_assembly.config import LineDict, check_params, did_you_mean, line_of
from bt_assembly.errors import ConfigError
from bt_assembly.skills import param_sets, registry
from bt_assembly.skills.guards import Skill, build_skill
from bt_assembly.skills.tree_format import (
    BRANCH_KEYS,
    ELSE_BRANCH,
    NODE_HEADS,
    NODE_KEYS,
    SKILL,
    SKILL_KEYS,
    TYPE_NODE,
    WHEN_BRANCH,
    fits,
    node_form,
)
from bt_assembly.skills.tree_library import Definition, Library, must_be, what_of

_REFERS = {
    # head: where the definition's keys belong, what an unknown name is called, the
    # definitions' plural, the other kind and its head
    "ref": ("the definition conditions/{}", "condition ref", "conditions", "a skill", "skill"),
    "skill": ("the definition of skill {!r}", "skill", "skills", "a condition", "ref"),
}


def _article(word: str) -> str:
    return ("an " if word[:1] in "aeiou" else "a ") + word


class Builder:
    """Turns node mappings into behaviours; ``slot`` is condition, action or any."""

    def __init__(self, lib: Library) -> None:
        self.lib = lib
        self.expanding: list[str] = []
        self.expanded: set[str] = set()

    # -- nodes -------------------------------------------------------------------------
    def node(self, data: Any, file: str, path: str, slot: str, container: Any = None,
             key: Any = None, line: int | None = None,
             default_name: str | None = None) -> Behaviour:
        """The behaviour of one node mapping ``data`` at ``path`` of ``file``: checks its keys and
        that it has exactly one head (``type``, ``ref`` or ``skill``), then builds it for ``slot``.
        ``container``/``key`` or ``line`` give the line for messages; ``default_name`` names a node
        that has no ``name:``."""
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
            raise ConfigError(f"expected a node mapping such as {example}, got {what_of(data)}",
                              file=file, line=line, field=path)
        for k in data:
            if k not in NODE_KEYS:
                raise ConfigError(f"unknown key {k!r} in a node{did_you_mean(str(k), NODE_KEYS)}",
                                  file=file, line=line_of(data, k), field=path)
        heads = [h for h in NODE_HEADS if h in data]
        if not heads:
            raise ConfigError("node has no 'type' (give type: T, or ref: NAME for a named "
                              "condition, or skill: NAME for a named skill)", file=file,
                              line=line, field=path)
        if len(heads) > 1:
            raise ConfigError(f"both {heads[0]!r} and {heads[1]!r} given; a node has exactly "
                              f"one of type, ref, skill", file=file,
                              line=line_of(data, heads[1]), field=path)
        name = data.get("name")
        if name is not None and not fits(TYPE_NODE.key("name"), name):
            raise must_be(TYPE_NODE.key("name"), name, file, line_of(data, "name"), path)
        if heads[0] == "ref":
            return self.ref(data, file, path, slot, name)
        if heads[0] == "skill":
            return self.skill_ref(data, file, path, slot, name)
        return self.typed(data, file, path, slot, name or default_name)

    def _only(self, data: Mapping[str, Any], head: str, file: str, path: str,
              where_defined: str) -> None:
        keys = node_form(head).names
        others = ", ".join(repr(k) for k in keys if k != head)
        for k in data:
            if k not in keys:
                raise ConfigError(f"a {head!r} node takes only {others} besides {head!r}; "
                                  f"{k!r} belongs in {where_defined}", file=file,
                                  line=line_of(data, k), field=path)

    def _named(self, data: Mapping[str, Any], head: str, file: str,
               path: str) -> tuple[str, int | None]:
        """The definition name a ``ref:`` or ``skill:`` node gives, and its line; refused when
        it is not a string or the node holds more than it and ``name``."""
        value = data[head]
        line = line_of(data, head)
        key = node_form(head).key(head)
        if not fits(key, value):
            raise must_be(key, value, file, line, path)
        self._only(data, head, file, path, _REFERS[head][0].format(value))
        return value, line

    def _lookup(self, value: str, head: str, file: str, line: int | None,
                path: str) -> Definition:
        """The definition ``value`` names (a condition for ``ref``, a skill for ``skill``);
        an unknown name is refused with a did-you-mean, or a hint when it names the other
        kind."""
        store, other = ((self.lib.conditions, self.lib.skills) if head == "ref"
                        else (self.lib.skills, self.lib.conditions))
        _, unknown, kinds, other_kind, other_head = _REFERS[head]
        if value not in store:
            if value in other:
                hint = f" ({value!r} is {other_kind}: use {other_head}: {value})"
            else:
                hint = did_you_mean(value, store) if store else f" (no {kinds} are defined)"
            raise ConfigError(f"unknown {unknown} {value!r}{hint}", file=file, line=line,
                              field=path)
        return store[value]

    def ref(self, data: Mapping[str, Any], file: str, path: str, slot: str,
            name: str | None) -> Behaviour:
        """A fresh instance of the named condition of a ``ref:`` node (refused where an action is
        needed)."""
        ref, line = self._named(data, "ref", file, path)
        if slot == "action":
            raise ConfigError(f"ref {ref!r} names a condition; an action is needed here "
                              f"(conditions belong in pre/post/invariants/when or among a "
                              f"composite's children)", file=file, line=line, field=path)
        return self.condition_def(self._lookup(ref, "ref", file, line, path), name)

    def condition_def(self, d: Definition, name: str | None = None) -> Behaviour:
        """A fresh instance of the condition definition ``d`` (a ``type:`` node), named ``name``
        when given, else after the definition."""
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
        """The expansion of the named skill of a ``skill:`` node (refused where a condition is
        needed; a skill that expands itself is a cycle error)."""
        skill, line = self._named(data, "skill", file, path)
        if slot == "condition":
            raise ConfigError(f"skill {skill!r} cannot be used as a condition (a condition is "
                              f"needed here: type: T with a condition type, or ref: NAME)",
                              file=file, line=line, field=path)
        d = self._lookup(skill, "skill", file, line, path)
        if skill in self.expanding:
            cycle = self.expanding[self.expanding.index(skill):] + [skill]
            raise ConfigError(f"skill cycle: {' -> '.join(cycle)}", file=file, line=line,
                              field=path)
        return self.skill(d, f"{path}/skill {skill}", name)

    def skill(self, d: Definition, path: str, name: str | None = None) -> Skill:
        """The guarded subtree of skill definition ``d`` (:func:`~.guards.build_skill`): its
        ``pre``, ``post`` (twice: the guard and the check), ``invariants`` and ``action``, built
        from the definition; named ``name`` when given."""
        data, file = d.data, d.file
        if not isinstance(data, Mapping):
            raise ConfigError(f"skill {d.name!r} must be a mapping with "
                              f"{', '.join(SKILL_KEYS)}; got {what_of(data)}", file=file,
                              line=d.line, field=path)
        for k in data:
            if k not in SKILL_KEYS:
                raise ConfigError(f"unknown key {k!r} in skill {d.name!r}"
                                  f"{did_you_mean(str(k), SKILL_KEYS)}", file=file,
                                  line=line_of(data, k), field=path)
        for k in SKILL.required:
            if k not in data:
                raise ConfigError(f"skill {d.name!r} has no {k!r} ({SKILL.key(k).doc})",
                                  file=file, line=d.line or getattr(data, "line", None),
                                  field=path)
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
        """The condition nodes of the list ``data[key]`` (``pre``, ``post`` or ``invariants``); none
        when it is absent."""
        items = data.get(key)
        if items is None:
            return []
        if not fits(SKILL.key(key), items):
            raise must_be(SKILL.key(key), items, file, line_of(data, key), f"{path}/{key}")
        return [self.node(item, file, f"{path}/{key}[{i}]", "condition", items, i)
                for i, item in enumerate(items)]

    # -- typed nodes ---------------------------------------------------------------------
    def typed(self, data: Mapping[str, Any], file: str, path: str, slot: str,
              name: str | None) -> Behaviour:
        """A registered ``type:`` node: its role checked against ``slot``, its ``params`` validated,
        then constructed as its role says (with children, child or branches)."""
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
        elif not fits(TYPE_NODE.key("params"), raw):
            raise must_be(TYPE_NODE.key("params"), raw, file, line_of(data, "params"),
                          f"{path}/params")
        decl = cls.PARAMS  # type: ignore[attr-defined]
        raw = param_sets.resolve(raw, self.lib, type_name, decl, file, f"{path}/params")
        values = check_params(raw, decl, where=f"{path}/params", file=file)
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

        refused = TYPE_NODE.refused_by(role)
        if role in ("condition", "action", "skill"):
            for key in refused:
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
        for key in refused:
            if key in data:
                raise ConfigError(f"{type_name!r} is a composite: give its children as "
                                  f"'children:' (a list), not '{key}:'", file=file,
                                  line=line_of(data, key), field=path)
        kids = data.get("children")
        if kids is None:
            raise ConfigError(f"composite {type_name!r} needs children: [NODE, ...]", file=file,
                              line=line, field=path)
        if not fits(TYPE_NODE.key("children"), kids):
            raise must_be(TYPE_NODE.key("children"), kids, file, line_of(data, "children"), path)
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
                n = len(kids) if isinstance(kids, list) else what_of(kids)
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
                                  f"{{else: NODE}}, got {what_of(item)}", file=file, line=iline,
                                  field=ipath)
            for k in item:
                if k not in BRANCH_KEYS:
                    raise ConfigError(f"unknown key {k!r} in a {type_name} branch (a branch "
                                      f"is {{when: COND, do: NODE}} or {{else: NODE}})",
                                      file=file, line=line_of(item, k), field=ipath)
            if ELSE_BRANCH.head in item:
                if any(k in item for k in WHEN_BRANCH.names):
                    raise ConfigError("an else branch has only 'else:' (no when:/do:)",
                                      file=file, line=line_of(item, "else"), field=ipath)
                if i != len(kids) - 1:
                    raise ConfigError(f"'else' must be the last branch (found at {i} of "
                                      f"{len(kids)})", file=file, line=line_of(item, "else"),
                                      field=ipath)
                otherwise = self.node(item["else"], file, f"{ipath}/else", "action", item,
                                      "else")
                continue
            for k in WHEN_BRANCH.required:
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
