"""Leaves and conditions read the cell only through the skill context's narrow views.

A leaf sees the declared part and its sensing (``context.part``, :mod:`bt_assembly.skills.part`),
the estimates (``context.estimates``), the loop and the last period; the whole
``sim.episode.Episode`` (which holds the true state a real robot cannot see) is reached only by
the context, the estimates and the part description themselves. This test reads the node
modules' source and fails on any attribute access named ``episode`` there, or an import of the
simulation's episode or cell.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SKILLS = Path(__file__).resolve().parent.parent / "bt_assembly" / "skills"

# the modules that define node types (leaves, conditions, composites, decorators)
NODE_MODULES = ("actions.py", "base.py", "composites.py", "conditions.py", "decorators.py",
                "entrance.py", "guards.py", "motion_leaves.py", "planned_move.py", "push.py",
                "tilt_probe.py", "touch.py", "force_scaling.py", "interrupts.py")

# the views that are allowed to hold the episode
VIEWS = ("context.py", "estimates.py", "part.py", "runner.py")


def _violations(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr == "episode":
            out.append(f"{path.name}:{node.lineno}: .episode")
        if isinstance(node, ast.ImportFrom) and node.module in ("bt_assembly.sim.episode",
                                                                  "bt_assembly.sim.cell"):
            out.append(f"{path.name}:{node.lineno}: import from {node.module}")
    return out


@pytest.mark.parametrize("name", NODE_MODULES)
def test_node_modules_do_not_reach_the_episode(name: str) -> None:
    path = SKILLS / name
    assert path.is_file(), f"{name} is gone: update NODE_MODULES"
    assert _violations(path) == []


def test_every_skills_module_is_classified() -> None:
    """A new module under skills/ must be listed as a node module or a view (or as loading
    and logging code), so the rule above cannot be skipped by adding a file."""
    other = ("__init__.py", "contact_leaves.py", "envelope.py", "loader.py", "obs.py",
             "overlay.py", "param_sets.py", "registry.py", "run_log.py", "ticklog.py",
             "tree_builder.py", "tree_format.py", "tree_library.py")
    known = set(NODE_MODULES) | set(VIEWS) | set(other)
    assert sorted(p.name for p in SKILLS.glob("*.py") if p.name not in known) == []


def test_the_check_sees_an_episode_access(tmp_path: Path) -> None:
    bad = tmp_path / "leaf.py"
    bad.write_text("def f(self):\n    return self.context.episode.plant\n")
    assert _violations(bad) == ["leaf.py:2: .episode"]
