"""Named parameter sets (``param_sets:`` and ``use:``): a node that uses a set builds as the
node with the set's values written out, the node's own keys win, an edit of the set reaches
every node that uses it, and each misuse is one line naming the file, line and field."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, ClassVar

import pytest
from py_trees.common import Status

from bt_assembly.config import Param
from bt_assembly.errors import ConfigError
from bt_assembly.paths import resource
from bt_assembly.skills import registry
from bt_assembly.skills.base import ActionBehaviour
from bt_assembly.skills.loader import load_tree


class PAct(ActionBehaviour):
    """Succeeds at once."""

    PARAMS: ClassVar[tuple[Param, ...]] = (
        Param("speed", "float", 0.5, "fraction of the maximum speed", lo=0.0, hi=1.0),
        Param("mode", "str", "fast", "how", choices=("fast", "careful")),
        Param("tries", "int", 1, "attempts", lo=1, hi=9),
    )

    def step(self) -> Status:
        return Status.SUCCESS


class QAct(PAct):
    """Another type with the same parameters."""


@pytest.fixture(scope="module", autouse=True)
def scripted_types():
    registry.load_builtin_types()
    registry.register("PAct")(PAct)
    registry.register("QAct")(QAct)
    yield
    registry.unregister("PAct")
    registry.unregister("QAct")


SETS = """\
param_sets:
  slow: {type: PAct, params: {speed: 0.1, mode: careful}}
  many: {type: PAct, params: {tries: 5, speed: 0.2}}
"""


def write(tmp_path: Path, text: str, name: str = "tree.yaml") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def leaf_params(path: str) -> dict[str, dict[str, Any]]:
    tree = load_tree(path)
    return {n.name: dict(n.params) for n in tree.root.iterate() if isinstance(n, PAct)}


def error_of(path: str) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        load_tree(path)
    text = str(info.value)
    assert "\n" not in text, text
    return info.value


def test_a_set_builds_as_its_values_written_out(tmp_path):
    used = write(tmp_path, SETS + """\
root:
  type: Sequence
  children:
    - {type: PAct, name: A, params: {use: slow}}
    - {type: PAct, name: B, params: {use: slow, speed: 0.3}}
    - {type: PAct, name: C, params: {use: [slow, many]}}
    - {type: PAct, name: D, params: {use: [many, slow], tries: 2}}
""", "used.yaml")
    written = write(tmp_path, """\
root:
  type: Sequence
  children:
    - {type: PAct, name: A, params: {speed: 0.1, mode: careful}}
    - {type: PAct, name: B, params: {speed: 0.3, mode: careful}}
    - {type: PAct, name: C, params: {speed: 0.2, mode: careful, tries: 5}}
    - {type: PAct, name: D, params: {speed: 0.1, mode: careful, tries: 2}}
""", "written.yaml")
    assert leaf_params(used) == leaf_params(written)
    assert leaf_params(used)["B"]["speed"] == 0.3  # the node's own key wins
    assert leaf_params(used)["C"]["speed"] == 0.2  # a later set's key wins
    assert leaf_params(used)["D"]["speed"] == 0.1


def test_sets_come_from_included_files(tmp_path):
    write(tmp_path, SETS, "sets.yaml")
    f = write(tmp_path, """\
include: [sets.yaml]
root: {type: PAct, name: A, params: {use: many}}
""")
    assert leaf_params(f)["A"] == {"speed": 0.2, "mode": "fast", "tries": 5}


@pytest.mark.parametrize(("tree", "line", "field", "fragment"), [
    ("root: {type: PAct, params: {use: slwo}}", 4, "root/params.use",
     "no parameter set 'slwo' (did you mean 'slow'?)"),
    ("root: {type: QAct, params: {use: slow}}", 4, "root/params.use",
     "parameter set 'slow' is for 'PAct' nodes, not 'QAct'"),
    ("root: {type: PAct, params: {use: 3}}", 4, "root/params.use",
     "use must be a parameter set name or a list of them"),
    ("root: {type: PAct, params: {use: [slow, ''], speed: 0.2}}", 4, "root/params.use",
     "use must be a parameter set name"),
])
def test_a_bad_use_is_one_line_at_the_node(tmp_path, tree, line, field, fragment):
    f = write(tmp_path, SETS + tree + "\n")
    err = error_of(f)
    assert (err.file, err.line, err.field) == (f, line, field), str(err)
    assert fragment in err.reason, str(err)


@pytest.mark.parametrize(("sets", "line", "field", "fragment"), [
    ("  bad: {type: PAct, params: {sped: 0.1}}", 2, "param_sets/bad/params",
     "unknown key 'sped' (did you mean 'speed'?)"),
    ("  bad: {type: PAct, params: {speed: 1.5}}", 2, "param_sets/bad/params.speed", ""),
    ("  bad: {type: PAct, params: {use: slow}}", 2, "param_sets/bad/params.use",
     "cannot use another set"),
    ("  bad: {type: PAct, parms: {speed: 0.1}}", 2, "param_sets/bad",
     "unknown key 'parms' (did you mean 'params'?)"),
    ("  bad: {type: PAct}", 2, "param_sets/bad/params", "params must be a mapping"),
    ("  bad: [1, 2]", 2, "param_sets/bad", "a parameter set is a mapping"),
])
def test_a_bad_set_is_one_line_at_the_set(tmp_path, sets, line, field, fragment):
    write(tmp_path, "param_sets:\n" + sets + "\n", "sets.yaml")
    f = write(tmp_path, "include: [sets.yaml]\nroot: {type: PAct, params: {use: bad}}\n")
    err = error_of(f)
    assert (err.file, err.line, err.field) == (str(tmp_path / "sets.yaml"), line, field), str(err)
    assert fragment in err.reason, str(err)


def test_a_set_defined_twice_is_refused(tmp_path):
    write(tmp_path, SETS, "sets.yaml")
    f = write(tmp_path, "include: [sets.yaml]\n" + SETS + "root: {type: PAct}\n")
    err = error_of(f)
    assert "param_set 'slow' is defined twice" in err.reason, str(err)


def _shipped_leaves(align_text: str, tmp_path: Path) -> dict[str, dict[str, Any]]:
    folder = tmp_path / "trees"
    folder.mkdir(exist_ok=True)
    for name in ("conditions.yaml", "insert.yaml", "retreat.yaml", "recovery.yaml",
                 "assembly.yaml"):
        (folder / name).write_text(resource("trees", name).read_text())
    (folder / "align.yaml").write_text(align_text)
    tree = load_tree(folder / "assembly.yaml")
    return {n.name: json.loads(json.dumps(dict(n.params), default=str))
            for n in tree.root.iterate() if getattr(n, "params", None) is not None}


def test_an_edit_of_a_shipped_set_reaches_every_node_that_uses_it(tmp_path):
    text = resource("trees", "align.yaml").read_text()
    assert "max_rot_lead_rad: 0.04," in text
    before = _shipped_leaves(text, tmp_path)
    after = _shipped_leaves(text.replace("max_rot_lead_rad: 0.04,", "max_rot_lead_rad: 0.06,", 1),
                            tmp_path)
    changed = sorted(k for k in before if before[k] != after[k])
    assert changed == ["ProbeAgain", "ProbeMirroredTilt", "ProbeOnceMore", "ProbeTilt"]
    for name in changed:
        assert after[name]["max_rot_lead_rad"] == 0.06
        assert {k: v for k, v in after[name].items() if k != "max_rot_lead_rad"} == \
               {k: v for k, v in before[name].items() if k != "max_rot_lead_rad"}
