"""Tick-by-tick semantics of skills (guards, invariants), RecoverAndRetry and Choose, with
scripted leaves registered only here; and a YAML tree that loads and renders without MuJoCo."""

from __future__ import annotations

import shutil
import textwrap
from typing import Any, ClassVar

import py_trees
import pytest
from py_trees.common import Status

from bt_assembly.config import Param, parse_yaml
from bt_assembly.skills import registry
from bt_assembly.skills.base import ActionBehaviour, ConditionBehaviour
from bt_assembly.skills.composites import Choose, RecoverAndRetry
from bt_assembly.skills.guards import Skill, build_skill, skill_phases
from bt_assembly.skills.loader import LoadedTree, build_tree_from_mapping, load_tree


class FakeContext:
    """Flags the scripted leaves read and write, plus counters of what the tree asked for."""

    def __init__(self, **flags: bool) -> None:
        self.flags: dict[str, bool] = dict(flags)
        self.safe_holds = 0
        self.leaf_holds = 0
        self.violations: list[tuple[str, str]] = []
        self.trace: list[str] = []

    def safe_hold(self) -> None:
        self.safe_holds += 1

    def record_violation(self, kind: str, message: str) -> None:
        self.violations.append((kind, message))


class TFlag(ConditionBehaviour):
    """Holds iff ``context.flags[flag]`` is true."""

    PARAMS: ClassVar[tuple[Param, ...]] = (Param("flag", "str", None, "flag name",
                                                 required=True),)

    def __init__(self, name: str, **params: Any) -> None:
        super().__init__(name, **params)
        self.calls = 0

    def evaluate(self) -> tuple[bool, str]:
        self.calls += 1
        self.context.trace.append(f"eval {self.name}")
        value = bool(self.context.flags.get(self.params["flag"], False))
        return value, f"flag {self.params['flag']} is {value} (expected True)"


class TScripted(ConditionBehaviour):
    """Returns the scripted results one per evaluation; the last one repeats."""

    PARAMS: ClassVar[tuple[Param, ...]] = (Param("results", "any", [True], "results"),)

    def __init__(self, name: str, **params: Any) -> None:
        super().__init__(name, **params)
        self.calls = 0

    def evaluate(self) -> tuple[bool, str]:
        results = self.params["results"]
        value = bool(results[min(self.calls, len(results) - 1)])
        self.calls += 1
        return value, f"scripted result {self.calls} is {value}"


class TAction(ActionBehaviour):
    """Returns the scripted statuses, one per tick (the last repeats). ``sets`` is raised
    when it returns SUCCESS; ``breaks`` is lowered on tick ``break_tick`` (the robot moved)."""

    PARAMS: ClassVar[tuple[Param, ...]] = (
        Param("script", "any", ["SUCCESS"], "statuses"),
        Param("sets", "str", "", "flag set on SUCCESS"),
        Param("breaks", "str", "", "flag cleared on break_tick"),
        Param("break_tick", "int", 0, "tick on which breaks is cleared", lo=0),
    )

    def __init__(self, name: str, **params: Any) -> None:
        super().__init__(name, **params)
        self.terminated: list[Status] = []
        self.initialised = 0

    def initialise(self) -> None:
        self.initialised += 1

    def step(self) -> Status:
        script = self.params["script"]
        status = Status[script[min(self.tick_count - 1, len(script) - 1)]]
        self.context.trace.append(f"tick {self.name}")
        if self.params["breaks"] and self.tick_count == self.params["break_tick"]:
            self.context.flags[self.params["breaks"]] = False
        if status == Status.SUCCESS and self.params["sets"]:
            self.context.flags[self.params["sets"]] = True
        return status

    def terminate(self, new_status: Status) -> None:
        self.terminated.append(new_status)
        # stop(INVALID) also reaches leaves that already finished; only a halt of a RUNNING
        # leaf has motion to stop (a real leaf sets a hold set-point here)
        if new_status == Status.INVALID and self.status == Status.RUNNING:
            self.context.leaf_holds += 1


TEST_TYPES = {"TFlag": TFlag, "TScripted": TScripted, "TAction": TAction}


@pytest.fixture(scope="module", autouse=True)
def scripted_types():
    registry.load_builtin_types()
    for name, cls in TEST_TYPES.items():
        registry.register(name)(cls)
    yield
    for name in TEST_TYPES:
        registry.unregister(name)


def build(text: str, ctx: FakeContext | None = None) -> tuple[LoadedTree, FakeContext]:
    tree = build_tree_from_mapping(parse_yaml(textwrap.dedent(text), "<test>"), "<test>")
    ctx = ctx if ctx is not None else FakeContext()
    tree.setup(context=ctx)
    return tree, ctx


def find(root: py_trees.behaviour.Behaviour, name: str) -> Any:
    found = [n for n in root.iterate() if n.name == name]
    assert len(found) == 1, f"{len(found)} nodes named {name!r}"
    return found[0]


def tick(root: py_trees.behaviour.Behaviour) -> Status:
    root.tick_once()
    return root.status


SKILL = """
root:
  skill: S
skills:
  S:
    pre: [{type: TFlag, name: grasped, params: {flag: grasped}}]
    post: [{type: TFlag, name: done, params: {flag: done}}]
    invariants: [{type: TFlag, name: force_ok, params: {flag: force_ok}}]
    action: {type: TAction, name: Act, params: {script: %s, sets: %s}}
"""


def skill_tree(script: str = "[RUNNING, RUNNING, SUCCESS]", sets: str = "done",
               **flags: bool) -> tuple[Skill, TAction, FakeContext]:
    base = {"grasped": True, "force_ok": True, "done": False}
    base.update(flags)
    tree, ctx = build(SKILL % (script, sets or "''"), FakeContext(**base))
    skill = tree.root
    assert isinstance(skill, Skill) and skill.is_skill and skill.skill_name == "S"
    return skill, find(skill, "Act"), ctx


# -- the skill subtree ---------------------------------------------------------------------

def test_skill_structure_is_plain_py_trees():
    skill, act, _ = skill_tree()
    assert isinstance(skill, py_trees.composites.Selector) and not skill.memory
    post, run = skill.children
    assert post.name == "S.post" and isinstance(post, py_trees.composites.Sequence)
    assert not post.memory
    assert run.name == "S.run" and isinstance(run, py_trees.composites.Sequence) and run.memory
    assert [c.name for c in run.children] == ["S.pre", "S.inv[force_ok]", "S.done"]
    assert isinstance(run.children[1], py_trees.decorators.Decorator)
    assert run.children[1].decorated is act
    assert [c.name for c in run.children[2].children] == ["done"]
    assert run.children[2].children[0] is not post.children[0]  # one instance per use


def test_post_guard_true_skips_skill_on_first_tick():
    skill, act, ctx = skill_tree(done=True)
    assert tick(skill) == Status.SUCCESS
    assert act.tick_count == 0
    assert skill.phase == "skipped"
    assert skill.pre_guard.status == Status.INVALID  # pre not even evaluated
    assert ctx.trace == ["eval done"]


def test_pre_guard_false_fails_first_tick_with_message():
    skill, act, ctx = skill_tree(grasped=False)
    assert tick(skill) == Status.FAILURE
    assert act.tick_count == 0
    assert skill.phase == "pre_failed"
    msg = skill.pre_guard.feedback_message
    assert msg == "precondition grasped does not hold: flag grasped is False (expected True)"
    assert skill.feedback_message == msg
    assert ctx.safe_holds == 0 and ctx.violations == []


def test_tick_order_on_first_and_later_ticks():
    skill, act, ctx = skill_tree()
    assert tick(skill) == Status.RUNNING
    # post guard, pre guard, invariant before, action, invariant after
    assert ctx.trace == ["eval done", "eval grasped", "eval force_ok", "tick Act",
                         "eval force_ok"]
    ctx.trace.clear()
    assert tick(skill) == Status.RUNNING
    assert ctx.trace == ["eval done", "eval force_ok", "tick Act", "eval force_ok"]  # no pre
    ctx.trace.clear()
    assert tick(skill) == Status.SUCCESS  # action SUCCESS sets done; S.done checks it
    assert ctx.trace == ["eval done", "eval force_ok", "tick Act", "eval force_ok",
                         "eval done"]
    assert skill.phase == "done" and act.tick_count == 3


def test_invariant_violation_before_tick_stops_child_and_holds():
    skill, act, ctx = skill_tree(script="[RUNNING]")
    assert tick(skill) == Status.RUNNING
    assert tick(skill) == Status.RUNNING
    assert act.status == Status.RUNNING and act.terminated == []
    ctx.flags["force_ok"] = False
    assert tick(skill) == Status.FAILURE
    assert act.tick_count == 2  # not ticked on the violating tick
    assert act.terminated == [Status.INVALID] and act.status == Status.INVALID
    assert ctx.safe_holds == 1
    assert ctx.violations == [("invariant", "force_ok violated: flag force_ok is False "
                                            "(expected True)")]
    inv = skill.invariant
    assert inv.status == Status.FAILURE
    assert inv.feedback_message == ("invariant force_ok violated: flag force_ok is False "
                                    "(expected True)")
    assert skill.phase == "invariant_violated"
    assert skill.feedback_message == inv.feedback_message


def test_invariant_rechecked_after_the_child_moved():
    tree, ctx = build("""
        root: {skill: S}
        skills:
          S:
            invariants: [{type: TFlag, name: grasped, params: {flag: grasped}}]
            action: {type: TAction, name: Act,
                     params: {script: [RUNNING], breaks: grasped, break_tick: 2}}
        """, FakeContext(grasped=True))
    skill, act = tree.root, find(tree.root, "Act")
    assert tick(skill) == Status.RUNNING
    assert tick(skill) == Status.FAILURE  # the action's second tick dropped the peg
    assert act.tick_count == 2
    assert act.terminated == [Status.INVALID]
    assert ctx.safe_holds == 1 and len(ctx.violations) == 1
    assert skill.invariant.feedback_message.startswith("invariant grasped violated: ")


def test_invariant_violated_by_a_succeeding_action_still_fails():
    tree, ctx = build("""
        root: {skill: S}
        skills:
          S:
            invariants: [{type: TFlag, name: grasped, params: {flag: grasped}}]
            action: {type: TAction, name: Act,
                     params: {script: [SUCCESS], breaks: grasped, break_tick: 1}}
        """, FakeContext(grasped=True))
    assert tick(tree.root) == Status.FAILURE
    assert tree.root.phase == "invariant_violated"
    assert ctx.safe_holds == 1


def test_action_success_but_post_false_fails():
    skill, act, ctx = skill_tree(script="[SUCCESS]", sets="")
    assert tick(skill) == Status.FAILURE
    assert act.tick_count == 1
    assert skill.phase == "post_failed"
    assert skill.post_check.feedback_message == (
        "action returned SUCCESS but postcondition done does not hold: flag done is False "
        "(expected True)")
    assert skill.feedback_message == skill.post_check.feedback_message


def test_action_failure_fails_skill():
    skill, act, _ = skill_tree(script="[RUNNING, FAILURE]")
    assert tick(skill) == Status.RUNNING
    assert tick(skill) == Status.FAILURE
    assert skill.phase == "action_failed"
    assert skill.feedback_message.startswith("action Act failed")


def test_post_becoming_true_mid_run_halts_action():
    skill, act, ctx = skill_tree(script="[RUNNING]")
    assert tick(skill) == Status.RUNNING
    ctx.flags["done"] = True
    assert tick(skill) == Status.SUCCESS
    assert act.tick_count == 1
    assert act.terminated == [Status.INVALID] and ctx.leaf_holds == 1
    assert skill.phase == "done"


def test_skill_without_post_runs_and_succeeds():
    tree, _ = build("""
        root: {skill: S}
        skills:
          S: {action: {type: TAction, name: Act, params: {script: [RUNNING, SUCCESS]}}}
        """)
    skill, act = tree.root, find(tree.root, "Act")
    assert tick(skill) == Status.RUNNING
    assert skill.post_guard.feedback_message == "no postcondition: the skill always runs"
    assert tick(skill) == Status.SUCCESS and act.tick_count == 2


def test_setup_reaches_hidden_invariant_conditions():
    skill, _, ctx = skill_tree()
    (cond,) = skill.invariant.conditions
    assert cond.context is ctx and skill.invariant.context is ctx


# -- resume --------------------------------------------------------------------------------

RESUME = """
conditions:
  a_done: {type: TFlag, params: {flag: a_done}}
  b_done: {type: TFlag, params: {flag: b_done}}
skills:
  A:
    post: [{ref: a_done}]
    action: {type: TAction, name: ActA, params: {script: [RUNNING, SUCCESS], sets: a_done}}
  B:
    pre: [{ref: a_done}]
    post: [{ref: b_done}]
    action: {type: TAction, name: ActB, params: {script: [RUNNING]}}
root:
  type: Sequence
  name: Assembly
  params: {memory: true}
  children: [{skill: A}, {skill: B}]
"""


def test_resume_after_interrupt_skips_completed_skill():
    tree, ctx = build(RESUME)
    bt = py_trees.trees.BehaviourTree(tree.root)
    a, b = tree.skills
    act_a, act_b = find(tree.root, "ActA"), find(tree.root, "ActB")
    bt.tick()
    bt.tick()  # A finishes, B starts
    assert a.status == Status.SUCCESS and b.status == Status.RUNNING
    assert act_a.tick_count == 2 and act_b.tick_count == 1
    bt.interrupt()
    bt.root.stop(Status.INVALID)
    assert act_b.terminated == [Status.INVALID] and ctx.leaf_holds == 1
    assert b.phase == "halted"
    assert all(n.status == Status.INVALID for n in tree.root.iterate())
    bt.tick()
    assert act_a.tick_count == 2  # zero more ticks: A's post guard holds
    assert a.status == Status.SUCCESS and a.phase == "skipped"
    assert act_b.tick_count == 2 and b.status == Status.RUNNING
    assert skill_phases(tree.root) == {"A": "skipped", "B": "running"}


def test_behaviourtree_interrupt_alone_does_not_halt_nodes():
    # py_trees 2.6: interrupt() only ends tick_tock(); halting needs root.stop(INVALID).
    tree, _ = build(RESUME)
    bt = py_trees.trees.BehaviourTree(tree.root)
    bt.tick()
    act_a = find(tree.root, "ActA")
    bt.interrupt()
    assert act_a.status == Status.RUNNING and act_a.terminated == []


def test_undone_goal_runs_skill_again_on_resume():
    tree, ctx = build(RESUME)
    for _ in range(2):
        tick(tree.root)
    tree.root.stop(Status.INVALID)
    ctx.flags["a_done"] = False  # the goal of A was undone meanwhile
    tick(tree.root)
    assert find(tree.root, "ActA").tick_count == 3  # A's action ran again (and succeeded)
    assert tree.skills[0].phase == "done"
    assert find(tree.root, "ActB").tick_count == 2 and tree.skills[1].phase == "running"


# -- RecoverAndRetry -----------------------------------------------------------------------

def retry_tree(n: int, main: str, recovery: str) -> tuple[RecoverAndRetry, TAction, TAction]:
    tree, _ = build(f"""
        root:
          type: RecoverAndRetry
          params: {{max_attempts: {n}}}
          children:
            - {{type: TAction, name: Main, params: {{script: {main}}}}}
            - {{type: TAction, name: Recover, params: {{script: {recovery}}}}}
        """)
    root = tree.root
    assert isinstance(root, RecoverAndRetry)
    return root, find(root, "Main"), find(root, "Recover")


@pytest.mark.parametrize("n", [1, 2, 5])
def test_recover_and_retry_attempts_at_most_n(n):
    root, main, recover = retry_tree(n, "[FAILURE]", "[RUNNING, SUCCESS]")
    ticks = 0
    while tick(root) == Status.RUNNING:
        ticks += 1
        assert ticks < 100
    assert root.status == Status.FAILURE
    assert main.tick_count == n == root.attempts
    assert main.initialised == n
    assert recover.initialised == n - 1 == root.recoveries
    assert root.feedback_message.startswith(f"Main failed {n} times (max_attempts {n})")


def test_recover_and_retry_succeeds_on_second_attempt_within_one_tick():
    root, main, recover = retry_tree(3, "[FAILURE, SUCCESS]", "[SUCCESS]")
    assert tick(root) == Status.SUCCESS
    assert main.tick_count == 2 and recover.tick_count == 1
    assert root.feedback_message == "succeeded on attempt 2"


def test_recover_and_retry_fails_when_recovery_fails():
    root, main, recover = retry_tree(5, "[FAILURE]", "[FAILURE]")
    assert tick(root) == Status.FAILURE
    assert main.tick_count == 1 and recover.tick_count == 1
    assert root.feedback_message.startswith("recovery Recover failed after attempt 1")


def test_recover_and_retry_restarts_count_after_halt():
    root, main, _ = retry_tree(2, "[FAILURE]", "[RUNNING]")
    assert tick(root) == Status.RUNNING  # recovering
    root.stop(Status.INVALID)
    assert tick(root) == Status.RUNNING
    assert root.attempts == 1 and main.tick_count == 2


# -- Choose --------------------------------------------------------------------------------

CHOOSE = """
root:
  type: Choose
  name: Pick
  params: {memory: %s}
  children:
    - when: {type: TFlag, name: a, params: {flag: a}}
      do: {type: TAction, name: DoA, params: {script: [RUNNING]}}
    - when: {type: TFlag, name: b, params: {flag: b}}
      do: {type: TAction, name: DoB, params: {script: [RUNNING]}}
%s
"""
ELSE = "    - else: {type: TAction, name: DoElse, params: {script: [SUCCESS]}}"


def choose_tree(memory: bool = True, with_else: bool = True,
                **flags: bool) -> tuple[Choose, FakeContext]:
    tree, ctx = build(CHOOSE % ("true" if memory else "false", ELSE if with_else else ""),
                      FakeContext(**flags))
    assert isinstance(tree.root, Choose)
    return tree.root, ctx


def test_choose_picks_first_branch_whose_condition_holds():
    root, _ = choose_tree(a=False, b=True)
    assert tick(root) == Status.RUNNING
    assert find(root, "DoB").tick_count == 1
    assert find(root, "DoA").tick_count == 0 and find(root, "DoElse").tick_count == 0
    assert root.feedback_message == "when b -> DoB"

    root, _ = choose_tree(a=True, b=True)
    tick(root)
    assert find(root, "DoA").tick_count == 1 and find(root, "DoB").tick_count == 0


def test_choose_else_and_no_branch():
    root, _ = choose_tree()
    assert tick(root) == Status.SUCCESS
    assert find(root, "DoElse").tick_count == 1
    assert root.feedback_message == "else -> DoElse"

    root, _ = choose_tree(with_else=False)
    assert tick(root) == Status.FAILURE
    assert root.feedback_message.startswith("no branch condition holds (a: flag a is False")


def test_choose_memory_keeps_or_switches_branch():
    root, ctx = choose_tree(memory=True, b=True)
    tick(root)
    ctx.flags["a"] = True
    tick(root)
    assert find(root, "DoB").tick_count == 2 and find(root, "DoA").tick_count == 0

    root, ctx = choose_tree(memory=False, b=True)
    tick(root)
    ctx.flags["a"] = True
    tick(root)
    do_b = find(root, "DoB")
    assert do_b.tick_count == 1 and do_b.terminated == [Status.INVALID]
    assert find(root, "DoA").tick_count == 1
    assert root.feedback_message == "when a -> DoA"


def test_choose_setup_reaches_conditions():
    root, ctx = choose_tree(b=True)
    assert all(cond.context is ctx for cond, _ in root.branches)


# -- direct construction, and a YAML tree without a simulator ----------------------------

def test_build_skill_directly_without_yaml():
    ctx = FakeContext(done=False, ok=True)
    post = [TFlag("done", flag="done")]
    check = [TFlag("done", flag="done")]
    inv = [TScripted("ok", results=[True, True, False])]
    act = TAction("Act", script=["RUNNING"])
    skill = build_skill("S", action=act, post=post, post_check=check, invariants=inv)
    py_trees.trees.setup(skill, context=ctx)
    assert tick(skill) == Status.RUNNING  # 2 evaluations: True, True
    assert tick(skill) == Status.FAILURE  # third evaluation (before the tick): False
    assert act.tick_count == 1 and ctx.safe_holds == 1
    with pytest.raises(ValueError, match="post_check needs one instance"):
        build_skill("S", action=TAction("A"), post=post, post_check=[])


TREE_FILE = """\
conditions:
  ready: {type: TFlag, params: {flag: ready}}
  placed: {type: TFlag, params: {flag: placed}}
skills:
  Place:
    pre: [{ref: ready}]
    post: [{ref: placed}]
    invariants: [{ref: ready}]
    action:
      type: Sequence
      name: PlaceSteps
      children:
        - {type: TAction, name: Move, params: {script: [SUCCESS]}}
        - type: TickLimit
          params: {max_ticks: 5}
          child: {type: TAction, name: Settle, params: {script: [RUNNING, SUCCESS], sets: placed}}
root:
  type: Sequence
  name: Task
  children:
    - {skill: Place}
    - {type: Inverter, child: {ref: ready}}
"""


def test_yaml_tree_loads_renders_and_ticks_without_simulator(tmp_path):
    path = tmp_path / "task.yaml"
    path.write_text(TREE_FILE)
    tree = load_tree(path)
    assert tree.file == str(path) and [s.name for s in tree.skills] == ["Place"]
    assert all(getattr(n, "context", None) is None for n in tree.root.iterate())  # no setup
    text = py_trees.display.ascii_tree(tree.root)
    for name in ("Task", "Place", "Place.post", "Place.pre", "Place.inv[ready]", "PlaceSteps",
                 "Move", "TickLimit", "Settle", "Place.done", "Inverter"):
        assert name in text
    assert py_trees.display.unicode_tree(tree.root)
    graph = py_trees.display.dot_tree(tree.root)
    dot = tmp_path / "task.dot"
    graph.write(str(dot), format="raw")
    content = dot.read_text()
    assert "digraph" in content and '"Place.inv[ready]"' in content and "Settle" in content
    if shutil.which("dot"):
        files = py_trees.display.render_dot_tree(tree.root, name="task",
                                                 target_directory=str(tmp_path))
        assert set(files) == {"dot", "png", "svg"}
    # a plain BehaviourTree with a visitor ticks it
    bt = py_trees.trees.BehaviourTree(tree.root)
    snapshot = py_trees.visitors.SnapshotVisitor()
    bt.add_visitor(snapshot)
    ctx = FakeContext(ready=True)
    bt.setup(context=ctx)
    bt.tick()
    assert bt.root.status == Status.RUNNING and snapshot.visited
    bt.tick()
    # Place done; then Inverter(ready) fails since ready still holds
    assert tree.skills[0].status == Status.SUCCESS and bt.root.status == Status.FAILURE


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz 'dot' not installed")
def test_render_dot_tree_writes_all_formats(tmp_path):
    path = tmp_path / "task.yaml"
    path.write_text(TREE_FILE)
    files = py_trees.display.render_dot_tree(load_tree(path).root, name="t",
                                             target_directory=str(tmp_path))
    assert all((tmp_path / f"t.{ext}").exists() for ext in ("dot", "png", "svg")), files


def test_cli_render_dot_and_validate(tmp_path, capsys):
    import argparse

    from bt_assembly.cli_trees import add_tree_subcommands

    parser = argparse.ArgumentParser()
    add_tree_subcommands(parser.add_subparsers())
    path = tmp_path / "task.yaml"
    path.write_text(TREE_FILE)
    out = tmp_path / "out" / "task.dot"
    args = parser.parse_args(["render", str(path), "-o", str(out), "--ascii"])
    assert args.func(args) == 0
    assert "digraph" in out.read_text()
    printed = capsys.readouterr().out
    assert "Place.inv[ready]" in printed and f"wrote {out}" in printed
    args = parser.parse_args(["render", str(path), "-o", str(tmp_path / "x.pdf")])
    assert args.func(args) == 2
    assert "unsupported output format '.pdf'" in capsys.readouterr().err
    if shutil.which("dot") is None:  # the pure-Python layout draws it; only graphviz needs dot
        args = parser.parse_args(["render", str(path), "-o", str(tmp_path / "x.svg")])
        assert args.func(args) == 0
        assert "Place.inv[ready]" in (tmp_path / "x.svg").read_text()
        args = parser.parse_args(["render", str(path), "-o", str(tmp_path / "x.svg"),
                                  "--engine", "graphviz"])
        assert args.func(args) == 2
        assert "apt-get install graphviz" in capsys.readouterr().err
    args = parser.parse_args(["validate", str(path)])
    assert args.func(args) == 0
    assert capsys.readouterr().out == f"ok: {path} (tree)\n"
    bad = tmp_path / "bad.yaml"
    bad.write_text("root: {type: TActoin}\n")
    args = parser.parse_args(["validate", str(path), str(bad)])
    assert args.func(args) == 2
    captured = capsys.readouterr()
    assert captured.out == f"ok: {path} (tree)\n"
    assert captured.err == (f"{bad}:1: root: unknown node type 'TActoin' "
                            f"(did you mean 'TAction'?)\n")


def test_validate_accepts_scenarios(tmp_path):
    from bt_assembly.skills.loader import validate_file

    good = tmp_path / "s.yaml"
    good.write_text("name: test\nfriction_peg: [0.0, 0.3]\n")
    assert validate_file(good) == "scenario"
    library = tmp_path / "lib.yaml"
    library.write_text("skills:\n  S: {action: {type: TAction}}\n")
    assert validate_file(library) == "tree"


def test_shipped_trees_load_and_render_without_mujoco():
    # In a fresh interpreter, so that no other test's imports hide a MuJoCo import.
    import subprocess
    import sys
    from pathlib import Path

    trees = sorted((Path(__file__).resolve().parents[1] / "trees").glob("*.yaml"))
    assert trees, "no trees/*.yaml"
    script = textwrap.dedent("""
        import sys
        import py_trees
        from bt_assembly.skills.loader import load_tree, validate_file
        for path in sys.argv[1:]:
            assert validate_file(path) == "tree", path
            try:
                tree = load_tree(path)
            except Exception as exc:  # a skill library without root: validated above
                assert "no 'root:'" in str(exc), exc
                continue
            assert py_trees.display.ascii_tree(tree.root)
            assert py_trees.display.dot_tree(tree.root).to_string()
            print(path, [s.name for s in tree.skills])
        assert "mujoco" not in sys.modules, "loading a tree imported mujoco"
    """)
    proc = subprocess.run([sys.executable, "-c", script, *map(str, trees)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "assembly.yaml ['Retreat', 'Align', 'Insert']" in proc.stdout
