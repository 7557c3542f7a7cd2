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
inspected without a simulator. The definitions and includes are read by
:mod:`bt_assembly.skills.tree_library`, the nodes built by :mod:`bt_assembly.skills.tree_builder`;
the keys of every form above (which are required, what each value must be) are declared once in
:mod:`bt_assembly.skills.tree_format`, which both read and ``schemas/tree.schema.json`` is
generated from.
"""

from __future__ import annotations

import difflib
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import py_trees
from py_trees.behaviour import Behaviour

from bt_assembly.config import line_of, load_yaml
from bt_assembly.errors import ConfigError
from bt_assembly.skills import composites as _composites  # noqa: F401  (registers types)
from bt_assembly.skills import decorators as _decorators  # noqa: F401  (registers types)
from bt_assembly.skills import registry
from bt_assembly.skills.guards import Skill, skills_in
from bt_assembly.skills.tree_builder import Builder
from bt_assembly.skills.tree_format import TOP_KEYS
from bt_assembly.skills.tree_library import Library, collect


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
        """A py_trees ``BehaviourTree`` over :attr:`root` (not set up)."""
        return py_trees.trees.BehaviourTree(self.root)


def _build(data: Any, file: str, *, require_root: bool,
           context_factory: Callable[[], Any] | None = None,
           overlay: Any = None) -> LoadedTree | None:
    lib = Library()
    collect(data, file, lib, [], set())
    if overlay is not None:  # an adapted skill's changes (bt_assembly.skills.overlay)
        from bt_assembly.skills.overlay import apply_tree_overlay

        apply_tree_overlay(overlay, lib, data.get("root") if isinstance(data, Mapping) else None)
    builder = Builder(lib)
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
                            context_factory: Callable[[], Any] | None = None,
                            overlay: Any = None) -> LoadedTree:
    """Builds a tree from parsed YAML (``file`` names it in messages and anchors includes),
    with an :class:`~bt_assembly.skills.overlay.Overlay`'s changes when given."""
    registry.load_builtin_types()
    tree = _build(data, file, require_root=True, context_factory=context_factory,
                  overlay=overlay)
    assert tree is not None  # require_root raised otherwise
    return tree


def load_tree(path: str | os.PathLike[str], *,
              context_factory: Callable[[], Any] | None = None,
              overlay: Any = None) -> LoadedTree:
    """Loads, validates and builds the tree file ``path`` (see the module docstring), with
    the tree part of ``overlay`` (:mod:`bt_assembly.skills.overlay`) applied when given."""
    path = os.fspath(path)
    return build_tree_from_mapping(load_yaml(path), path, context_factory=context_factory,
                                   overlay=overlay)


class SkillLibrary(Behaviour):
    """The root of a skill library's diagram (:func:`load_skills`): it only holds the skills
    as its children, to be drawn; it is not a tree to run (it never ticks them)."""

    def __init__(self, name: str, children: list[Behaviour]) -> None:
        super().__init__(name)
        for child in children:
            child.parent = self
            self.children.append(child)

    def update(self) -> py_trees.common.Status:
        """FAILURE: a library is drawn, not run."""
        return py_trees.common.Status.FAILURE


def load_skills(path: str | os.PathLike[str]) -> LoadedTree:
    """The tree of ``path`` to draw: its ``root:`` when it has one (as :func:`load_tree`),
    else the skills the file defines (its own ``skills:``; those of its includes when it
    defines none), each built as a tree's use of it would build it. One skill is the
    diagram's root; several hang, in file order, under a :class:`SkillLibrary` named after
    the file. A file with neither is a :class:`ConfigError`."""
    path = os.fspath(path)
    data = load_yaml(path)
    if isinstance(data, Mapping) and "root" in data:
        return build_tree_from_mapping(data, path)
    registry.load_builtin_types()
    _build(data, path, require_root=False)  # checks the whole file, as validate does
    lib = Library()
    collect(data, path, lib, [], set())
    own = [d for d in lib.skills.values() if os.path.abspath(d.file) == os.path.abspath(path)]
    defs = own or list(lib.skills.values())
    if not defs:
        raise ConfigError("no 'root:' and no skills: nothing to draw (a file of conditions "
                          "only is drawn where a tree uses them)", file=path,
                          line=getattr(data, "line", None))
    builder = Builder(lib)
    for d in lib.conditions.values():
        builder.condition_def(d)
    built: list[Behaviour] = [builder.skill(d, f"skills/{d.name}") for d in defs]
    root = (built[0] if len(built) == 1
            else SkillLibrary(f"skills of {os.path.basename(path)}", built))
    return LoadedTree(root=root, skills=skills_in(root), file=path, files=lib.files)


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
