"""Malformed tree files: each error is one line naming the file, the line, the node path and
the specific reason (with a did-you-mean where there is a near miss)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import pytest
from py_trees.common import Status

from bt_assembly.config import Param
from bt_assembly.errors import ConfigError
from bt_assembly.skills import registry
from bt_assembly.skills.base import ActionBehaviour, ConditionBehaviour
from bt_assembly.skills.loader import load_tree, validate_file


class ECond(ConditionBehaviour):
    """Always holds."""

    def evaluate(self) -> tuple[bool, str]:
        return True, "holds"


class EAct(ActionBehaviour):
    """Succeeds at once."""

    PARAMS: ClassVar[tuple[Param, ...]] = (
        Param("speed", "float", 0.5, "fraction of the maximum speed", lo=0.0, hi=1.0),
        Param("mode", "str", "fast", "how", choices=("fast", "careful")),
    )

    def step(self) -> Status:
        return Status.SUCCESS


@pytest.fixture(scope="module", autouse=True)
def scripted_types():
    registry.load_builtin_types()
    registry.register("ECond")(ECond)
    registry.register("EAct")(EAct)
    yield
    registry.unregister("ECond")
    registry.unregister("EAct")


def write(tmp_path: Path, text: str, name: str = "tree.yaml") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def error_of(path: str, fn: Any = load_tree) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        fn(path)
    return info.value


def check(err: ConfigError, file: str, line: int | None, path: str | None,
          *fragments: str) -> None:
    text = str(err)
    assert "\n" not in text, text
    assert err.file == file, text
    assert err.line == line, text
    assert err.field == path, text
    prefix = f"{file}:{line}: " if line else f"{file}: "
    prefix += f"{path}: " if path else ""
    assert text.startswith(prefix), text
    for fragment in fragments:
        assert fragment in err.reason, text


def test_unknown_type_did_you_mean(tmp_path):
    f = write(tmp_path, """\
root:
  type: Sequence
  children:
    - {type: EAct}
    - {type: EAtc}
""")
    check(error_of(f), f, 5, "root/children[1]",
          "unknown node type 'EAtc' (did you mean 'EAct'?)")


def test_unknown_type_in_included_skill_names_its_file_and_expansion_path(tmp_path):
    lib = write(tmp_path, """\
# skills for the test
skills:
  Align:
    action:
      type: Sequence
      children:
        - {type: EAct}
        - {type: EActt}
""", "align.yaml")
    main = write(tmp_path, """\
include: [align.yaml]
root:
  type: Sequence
  children:
    - {type: EAct}
    - {skill: Align}
""")
    err = error_of(main)
    check(err, lib, 8, "root/children[1]/skill Align/action/children[1]",
          "unknown node type 'EActt' (did you mean 'EAct'?)")
    assert str(err).startswith(f"{tmp_path / 'align.yaml'}:8: ")


def test_unknown_key_in_node(tmp_path):
    f = write(tmp_path, """\
root:
  type: Sequence
  chidren: [{type: EAct}]
""")
    check(error_of(f), f, 3, "root", "unknown key 'chidren' in a node (did you mean 'children'?)")


def test_unknown_param(tmp_path):
    f = write(tmp_path, """\
root:
  type: Sequence
  children:
    - type: EAct
      params: {sped: 0.4}
""")
    check(error_of(f), f, 5, "root/children[0]/params",
          "unknown key 'sped' (did you mean 'speed'?)")


@pytest.mark.parametrize(("value", "reason"), [
    ("3.0", "3.0 is out of range [0, 1]"),
    ("fast", "'fast' is not a number (expected a number in [0, 1])"),
])
def test_param_wrong_type_or_range(tmp_path, value, reason):
    f = write(tmp_path, f"""\
root:
  type: EAct
  params:
    mode: careful
    speed: {value}
""")
    check(error_of(f), f, 5, "root/params.speed", reason)


def test_param_not_among_choices(tmp_path):
    f = write(tmp_path, """\
root:
  type: EAct
  params: {mode: carefull}
""")
    check(error_of(f), f, 3, "root/params.mode",
          "'carefull' is not one of 'fast', 'careful' (did you mean 'careful'?)")


def test_missing_type(tmp_path):
    f = write(tmp_path, """\
root:
  type: Sequence
  children:
    - {type: EAct}
    - {name: Second, params: {speed: 0.1}}
""")
    check(error_of(f), f, 5, "root/children[1]", "node has no 'type'")


def test_both_type_and_ref(tmp_path):
    f = write(tmp_path, """\
conditions:
  ready: {type: ECond}
root:
  type: Sequence
  children:
    - {type: ECond, ref: ready}
""")
    check(error_of(f), f, 6, "root/children[0]",
          "both 'type' and 'ref' given; a node has exactly one of type, ref, skill")


def test_unknown_ref_did_you_mean(tmp_path):
    f = write(tmp_path, """\
conditions:
  grasped: {type: ECond}
skills:
  Align:
    pre: [{ref: grasped}, {ref: grasp}]
    action: {type: EAct}
root: {skill: Align}
""")
    check(error_of(f), f, 5, "root/skill Align/pre[1]",
          "unknown condition ref 'grasp' (did you mean 'grasped'?)")


def test_unknown_skill_did_you_mean(tmp_path):
    f = write(tmp_path, """\
skills:
  Align: {action: {type: EAct}}
root:
  type: Sequence
  children:
    - {skill: Algn}
""")
    check(error_of(f), f, 6, "root/children[0]", "unknown skill 'Algn' (did you mean 'Align'?)")


def test_yaml_syntax_error(tmp_path):
    f = write(tmp_path, """\
root:
  type: Sequence
 children: []
""")
    check(error_of(f), f, 3, None, "YAML syntax error")


def test_condition_where_action_needed(tmp_path):
    f = write(tmp_path, """\
skills:
  Align:
    post: [{type: ECond}]
    action: {type: ECond}
root: {skill: Align}
""")
    check(error_of(f), f, 4, "root/skill Align/action",
          "'ECond' is a condition; an action is needed here")


def test_condition_ref_as_root(tmp_path):
    f = write(tmp_path, """\
conditions:
  ready: {type: ECond}
root: {ref: ready}
""")
    check(error_of(f), f, 3, "root", "ref 'ready' names a condition; an action is needed here")


def test_action_where_condition_needed(tmp_path):
    f = write(tmp_path, """\
skills:
  Align:
    post:
      - {type: ECond}
      - {type: EAct}
    action: {type: EAct}
root: {skill: Align}
""")
    check(error_of(f), f, 5, "root/skill Align/post[1]",
          "'EAct' is an action; a condition is needed here")


def test_skill_used_as_condition(tmp_path):
    f = write(tmp_path, """\
skills:
  Align: {action: {type: EAct}}
  Insert:
    pre: [{skill: Align}]
    action: {type: EAct}
root: {skill: Insert}
""")
    check(error_of(f), f, 4, "root/skill Insert/pre[0]",
          "skill 'Align' cannot be used as a condition")


def test_children_on_a_leaf(tmp_path):
    f = write(tmp_path, """\
root:
  type: EAct
  params: {speed: 0.2}
  children: [{type: EAct}]
""")
    check(error_of(f), f, 4, "root", "'EAct' is an action leaf and takes no children")


def test_decorator_without_child(tmp_path):
    f = write(tmp_path, """\
root:
  type: Sequence
  children:
    - {type: EAct}
    - type: Inverter
      name: NotReady
""")
    check(error_of(f), f, 5, "root/children[1]",
          "decorator 'Inverter' takes exactly one child (child: NODE), got none")


def test_decorator_with_two_children(tmp_path):
    f = write(tmp_path, """\
root:
  type: TickLimit
  params: {max_ticks: 10}
  children: [{type: EAct}, {type: EAct}]
""")
    check(error_of(f), f, 4, "root", "decorator 'TickLimit' takes exactly one child, got 2")


def test_empty_root(tmp_path):
    f = write(tmp_path, """\
conditions:
  ready: {type: ECond}
root:
""")
    check(error_of(f), f, 3, "root", "empty root")


def test_missing_root(tmp_path):
    f = write(tmp_path, """\
skills:
  Align: {action: {type: EAct}}
""")
    check(error_of(f), f, 1, None, "no 'root:'")
    assert validate_file(f) == "tree"  # a skill library is valid on its own


def test_include_cycle(tmp_path):
    a = write(tmp_path, "include: [b.yaml]\nroot: {type: EAct}\n", "a.yaml")
    b = write(tmp_path, "# b\ninclude:\n  - a.yaml\n", "b.yaml")
    check(error_of(a), b, 3, "include[0]", f"include cycle: {a} -> {b} -> {a}")


def test_include_missing(tmp_path):
    write(tmp_path, "conditions: {ready: {type: ECond}}\n", "lib.yaml")
    f = write(tmp_path, """\
include:
  - lib.yaml
  - sub/missing.yaml
root: {type: EAct}
""")
    check(error_of(f), f, 3, "include[1]",
          f"include 'sub/missing.yaml': file not found (looked for "
          f"{tmp_path / 'sub' / 'missing.yaml'})")


def test_definition_twice_across_include(tmp_path):
    lib = write(tmp_path, "conditions:\n  ready: {type: ECond}\n", "lib.yaml")
    f = write(tmp_path, """\
include: [lib.yaml]
conditions:
  ready: {type: ECond}
root: {type: EAct}
""")
    check(error_of(f), f, 3, "conditions/ready",
          f"condition 'ready' is defined twice: here and at {lib}:2")


def test_diamond_include_is_read_once(tmp_path):
    write(tmp_path, "conditions:\n  ready: {type: ECond}\n", "common.yaml")
    write(tmp_path, "include: [common.yaml]\nskills:\n  A: {pre: [{ref: ready}], action: "
          "{type: EAct}}\n", "a.yaml")
    write(tmp_path, "include: [common.yaml]\nskills:\n  B: {pre: [{ref: ready}], action: "
          "{type: EAct}}\n", "b.yaml")
    f = write(tmp_path, "include: [a.yaml, b.yaml]\nroot: {type: Sequence, children: "
              "[{skill: A}, {skill: B}]}\n")
    tree = load_tree(f)
    assert [s.name for s in tree.skills] == ["A", "B"]
    assert len(tree.files) == 4


def test_top_level_unknown_key(tmp_path):
    f = write(tmp_path, """\
conditions:
  ready: {type: ECond}
skils:
  Align: {action: {type: EAct}}
root: {type: EAct}
""")
    check(error_of(f), f, 3, None, "unknown top-level key 'skils' (did you mean 'skills'?)")


def test_skill_missing_action(tmp_path):
    f = write(tmp_path, """\
conditions:
  ready: {type: ECond}
skills:
  Align:
    pre: [{ref: ready}]
    post: [{ref: ready}]
root: {skill: Align}
""")
    check(error_of(f), f, 4, "root/skill Align", "skill 'Align' has no 'action'")


def test_unknown_key_in_skill(tmp_path):
    f = write(tmp_path, """\
skills:
  Align:
    invariant: []
    action: {type: EAct}
root: {skill: Align}
""")
    check(error_of(f), f, 3, "root/skill Align",
          "unknown key 'invariant' in skill 'Align' (did you mean 'invariants'?)")


def test_skill_cycle(tmp_path):
    f = write(tmp_path, """\
skills:
  A: {action: {skill: B}}
  B: {action: {type: Sequence, children: [{type: EAct}, {skill: A}]}}
root: {skill: A}
""")
    check(error_of(f), f, 3, "root/skill A/action/skill B/action/children[1]",
          "skill cycle: A -> B -> A")


def test_unreferenced_skill_is_checked_too(tmp_path):
    f = write(tmp_path, """\
skills:
  Used: {action: {type: EAct}}
  Spare: {action: {type: EAct, params: {speed: -1}}}
root: {skill: Used}
""")
    check(error_of(f), f, 3, "skills/Spare/action/params.speed",
          "-1 is out of range [0, 1]")


def test_condition_definition_with_bad_params(tmp_path):
    f = write(tmp_path, """\
conditions:
  ready: {type: ECond, params: {tol: 1}}
root: {type: EAct}
""")
    check(error_of(f), f, 2, "conditions/ready/params", "unknown key 'tol'")


def test_ref_with_params(tmp_path):
    f = write(tmp_path, """\
conditions:
  ready: {type: ECond}
skills:
  S:
    pre:
      - ref: ready
        params: {tol: 2}
    action: {type: EAct}
root: {skill: S}
""")
    check(error_of(f), f, 7, "root/skill S/pre[0]",
          "a 'ref' node takes only 'name' besides 'ref'; 'params' belongs in the definition "
          "conditions/ready")


def test_composite_without_children_and_with_child(tmp_path):
    f = write(tmp_path, "root:\n  type: Selector\n  name: Fallback\n")
    check(error_of(f), f, 2, "root", "composite 'Selector' needs children: [NODE, ...]")
    f = write(tmp_path, "root:\n  type: Sequence\n  child: {type: EAct}\n", "b.yaml")
    check(error_of(f), f, 3, "root", "'Sequence' is a composite: give its children as "
                                     "'children:' (a list), not 'child:'")


def test_recover_and_retry_needs_main_and_recovery(tmp_path):
    f = write(tmp_path, """\
root:
  type: RecoverAndRetry
  params: {max_attempts: 2}
  children: [{type: EAct}, {type: EAct}, {type: EAct}]
""")
    check(error_of(f), f, 4, "root",
          "'RecoverAndRetry' needs exactly 2 children (main, recovery), got 3")


def test_choose_else_not_last_and_bad_branch_key(tmp_path):
    f = write(tmp_path, """\
root:
  type: Choose
  children:
    - else: {type: EAct}
    - when: {type: ECond}
      do: {type: EAct}
""")
    check(error_of(f), f, 4, "root/children[0]", "'else' must be the last branch")
    f = write(tmp_path, """\
root:
  type: Choose
  children:
    - when: {type: ECond}
      then: {type: EAct}
""", "b.yaml")
    check(error_of(f), f, 5, "root/children[0]",
          "unknown key 'then' in a Choose branch (a branch is {when: COND, do: NODE} or "
          "{else: NODE})")


def test_choose_when_must_be_condition(tmp_path):
    f = write(tmp_path, """\
root:
  type: Choose
  children:
    - when: {type: EAct}
      do: {type: EAct}
""")
    check(error_of(f), f, 4, "root/children[0]/when",
          "'EAct' is an action; a condition is needed here")


def test_node_not_a_mapping(tmp_path):
    f = write(tmp_path, """\
root:
  type: Sequence
  children:
    - EAct
""")
    check(error_of(f), f, 4, "root/children[0]",
          "expected a node mapping such as {type: Sequence, children: [...]}, got a string "
          "'EAct'")


def test_validate_scenario_error(tmp_path):
    f = write(tmp_path, "name: rough\nfriction_peg: [0.0, 2.0]\n", "scenario.yaml")
    check(error_of(f, validate_file), f, 2, "friction_peg[1]", "2.0 is out of range [0, 1]")


def test_validate_tree_with_misspelt_top_key_is_read_as_tree(tmp_path):
    f = write(tmp_path, "rooot: {type: EAct}\n")
    check(error_of(f, validate_file), f, 1, None,
          "unknown top-level key 'rooot' (did you mean 'root'?)")


def test_registry_errors_and_describe():
    with pytest.raises(ValueError, match="already registered"):
        registry.register("EAct")(EAct)
    with pytest.raises(ConfigError, match=r"unknown node type 'Sequnce' \(did you mean "
                                          r"'Sequence'\?\)"):
        registry.get("Sequnce", file="t.yaml", path="root", line=2)

    class NoRole:
        PARAMS = ()

    with pytest.raises(ValueError, match="ROLE must be one of"):
        registry.register("NoRoleType")(NoRole)
    assert "EAct" in registry.types("action") and "EAct" not in registry.types("condition")
    assert {"Sequence", "Selector", "RecoverAndRetry", "Choose"} <= set(
        registry.types("composite"))
    text = registry.describe("EAct")
    assert text.splitlines()[0] == "EAct (action): Succeeds at once."
    assert "speed  float  default 0.5  [0, 1]  -- fraction of the maximum speed" in text
    assert "mode  str  default 'fast'  one of 'fast', 'careful'  -- how" in text
