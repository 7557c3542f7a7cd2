"""Tick logs: JSON lines per tick, written to .part and renamed on close; replay as trees."""

from __future__ import annotations

import argparse
import io
import json
from typing import Any

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from bt_assembly.errors import ConfigError
from bt_assembly.skills.base import ActionBehaviour, ConditionBehaviour
from bt_assembly.skills.guards import build_skill
from bt_assembly.skills.ticklog import TickLogger, node_paths, replay


class Flag(ConditionBehaviour):
    def evaluate(self) -> tuple[bool, str]:
        value = bool(self.context[self.params["flag"]])
        return value, f"{self.params['flag']} is {value}"


class Steps(ActionBehaviour):
    """RUNNING for ``n - 1`` ticks, then SUCCESS, raising flag ``done``."""

    def step(self) -> Status:
        if self.tick_count >= self.params["n"]:
            self.context["done"] = True
            return Status.SUCCESS
        return Status.RUNNING


def make_tree() -> tuple[py_trees.behaviour.Behaviour, dict[str, bool]]:
    skill = build_skill("S", action=Steps("Act", n=3),
                        post=[Flag("done", flag="done")],
                        post_check=[Flag("done", flag="done")],
                        invariants=[Flag("ok", flag="ok")])
    root = py_trees.composites.Sequence("Root", memory=True, children=[skill])
    ctx = {"done": False, "ok": True}
    py_trees.trees.setup(root, context=ctx)
    return root, ctx


def read_lines(path: Any) -> list[dict[str, Any]]:
    with open(path, encoding="utf-8") as fh:
        return [json.loads(line) for line in fh]


def test_log_writes_header_ticks_footer_and_renames_on_close(tmp_path):
    root, _ = make_tree()
    path = tmp_path / "logs" / "run.jsonl"
    logger = TickLogger(path, root, meta={"seed": np.int64(7)},
                        values=lambda: {"err": np.array([1.5, np.nan]), "n": np.int64(3),
                                        "pair": (1, 2), "phase": "align"})
    part = tmp_path / "logs" / "run.jsonl.part"
    for k in range(3):
        root.tick_once()
        logger.log(0.025 * (k + 1))
        assert part.exists() and not path.exists()
        assert len(read_lines(part)) == k + 2  # flushed per line
    logger.close()
    logger.close()  # twice is harmless
    assert path.exists() and not part.exists()
    with pytest.raises(ValueError, match="closed"):
        logger.log(1.0)

    lines = read_lines(path)
    header, ticks, footer = lines[0]["header"], lines[1:-1], lines[-1]["footer"]
    assert header["format"] == 1 and header["meta"] == {"seed": 7}
    tree = header["tree"]
    assert (tree["name"], tree["type"], tree["kind"], tree["path"]) == (
        "Root", "Sequence", "sequence_with_memory", "Root")
    skill = tree["children"][0]
    assert (skill["name"], skill["type"], skill["kind"]) == ("S", "Skill",
                                                            "selector_without_memory")
    assert [c["path"] for c in skill["children"]] == ["Root/S/S.post", "Root/S/S.run"]
    assert footer == {"ticks": 3, "status": "SUCCESS"}

    first = ticks[0]
    assert first["tick"] == 1 and first["t"] == 0.025 and first["status"] == "RUNNING"
    act = "Root/S/S.run/S.inv[ok]/Act"
    assert first["statuses"] == {
        "Root": "RUNNING", "Root/S": "RUNNING", "Root/S/S.post": "FAILURE",
        "Root/S/S.post/done": "FAILURE", "Root/S/S.run": "RUNNING",
        "Root/S/S.run/S.pre": "SUCCESS", "Root/S/S.run/S.inv[ok]": "RUNNING", act: "RUNNING"}
    assert "Root/S/S.run/S.done" not in first["statuses"]  # INVALID nodes are left out
    assert first["feedback"]["Root/S/S.post"] == "not yet: done: done is False"
    assert first["feedback"]["Root/S"] == "running Act"
    assert all(first["feedback"].values())  # only non-empty messages
    assert first["values"] == {"err": [1.5, None], "n": 3, "pair": [1, 2], "phase": "align"}
    assert [t["tick"] for t in ticks] == [1, 2, 3]
    assert ticks[-1]["statuses"]["Root/S/S.run/S.done"] == "SUCCESS"


def test_sibling_names_repeated_get_suffixes():
    root = py_trees.composites.Sequence("R", memory=False, children=[
        py_trees.behaviours.Success("A"), py_trees.behaviours.Success("A"),
        py_trees.behaviours.Success("B")])
    assert [p for _, p in node_paths(root)] == ["R", "R/A", "R/A#2", "R/B"]


def test_post_tick_handler_with_clock(tmp_path):
    root, _ = make_tree()
    clock = iter([0.5, 1.0])
    bt = py_trees.trees.BehaviourTree(root)
    path = tmp_path / "run.jsonl"
    with TickLogger(path, root, clock=lambda: next(clock)) as logger:
        bt.add_post_tick_handler(logger)
        bt.tick()
        bt.tick()
    lines = read_lines(path)
    assert [(r["tick"], r["t"]) for r in lines[1:-1]] == [(1, 0.5), (2, 1.0)]
    assert lines[1]["values"] == {}


def test_exception_leaves_part_file_and_replay_reads_it(tmp_path):
    root, _ = make_tree()
    path = tmp_path / "run.jsonl"
    with pytest.raises(RuntimeError), TickLogger(path, root) as logger:
        root.tick_once()
        logger.log(0.025)
        raise RuntimeError("simulation blew up")
    assert not path.exists() and (tmp_path / "run.jsonl.part").exists()
    out = io.StringIO()
    assert replay(path, out=out) == 1
    assert out.getvalue().endswith(f"(no footer: {path}.part is incomplete)\n")


EXPECTED_FIRST_TICK = """\
--- tick 1  t=0.025 s  RUNNING ---
{-} Root [*]
    [o] S [*] -- running Act
        [-] S.post [x] -- not yet: done: done is False
            --> done [x] -- done is False
        {-} S.run [*]
            [-] S.pre [o] -- preconditions hold
            -^- S.inv[ok] [*]
                --> Act [*]
            [-] S.done [-]
                --> done [-]
values: {"phase": "align", "err_mm": 1.25}
"""


def test_replay_prints_each_tick_as_a_tree(tmp_path):
    root, _ = make_tree()
    path = tmp_path / "run.jsonl"
    with TickLogger(path, root, values=lambda: {"phase": "align", "err_mm": 1.25}) as logger:
        for k in range(3):
            root.tick_once()
            logger.log(0.025 * (k + 1))
    out = io.StringIO()
    assert replay(path, out=out) == 3
    text = out.getvalue()
    assert text.startswith(EXPECTED_FIRST_TICK)
    assert "--- tick 3  t=0.075 s  SUCCESS ---" in text
    assert "            [-] S.done [o] -- postcondition holds" in text
    assert text.endswith("--- end: 3 ticks, root SUCCESS ---\n")


def test_replay_stops_at_a_truncated_last_line(tmp_path):
    root, _ = make_tree()
    path = tmp_path / "run.jsonl"
    logger = TickLogger(path, root)
    root.tick_once()
    logger.log(0.025)
    logger.close(complete=False)
    part = tmp_path / "run.jsonl.part"
    with open(part, "a", encoding="utf-8") as fh:
        fh.write('{"tick": 2, "statu')
    out = io.StringIO()
    assert replay(part, out=out) == 1
    assert "(log ends mid-line at line 3: the run was cut off)" in out.getvalue()


def test_replay_rejects_files_that_are_not_tick_logs(tmp_path):
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"tick": 1, "statuses": {}}\n')
    with pytest.raises(ConfigError, match="bad.jsonl:1: tick before the header"):
        replay(bad, out=io.StringIO())
    bad.write_text('{"header": {"tree": {"name": "R", "path": "R"}}}\nnot json\n{}\n')
    with pytest.raises(ConfigError, match="bad.jsonl:2: not a JSON line"):
        replay(bad, out=io.StringIO())
    with pytest.raises(ConfigError, match="file not found"):
        replay(tmp_path / "missing.jsonl", out=io.StringIO())


def test_cli_replay(tmp_path, capsys):
    from bt_assembly.cli_trees import add_tree_subcommands

    root, _ = make_tree()
    path = tmp_path / "run.jsonl"
    with TickLogger(path, root) as logger:
        root.tick_once()
        logger.log(0.025)
    parser = argparse.ArgumentParser()
    add_tree_subcommands(parser.add_subparsers())
    args = parser.parse_args(["replay", str(path), "--delay", "0"])
    assert args.func(args) == 0
    assert "--- tick 1  t=0.025 s  RUNNING ---" in capsys.readouterr().out
    args = parser.parse_args(["replay", str(tmp_path / "nope.jsonl")])
    assert args.func(args) == 2
    assert "file not found" in capsys.readouterr().err
