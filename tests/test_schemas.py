"""One schema per YAML kind: the pydantic models of the Param tables validate (with the
project's one-line messages), the committed JSON Schema files and the reference tables of
docs/reference.md equal freshly generated ones, and every shipped YAML file satisfies its
kind's schema while broken ones do not."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest

from bt_assembly.cli import main
from bt_assembly.config import Param, check_params, declared, load_yaml, params_of, parse_yaml
from bt_assembly.errors import ConfigError
from bt_assembly.learn.train_config import to_plain
from bt_assembly.param_schema import model_of
from bt_assembly.schema_docs import BLOCKS, readme_block, update_readme
from bt_assembly.schemas import BUILDERS, FILES, schema_texts
from bt_assembly.validate import KINDS, validate_any

ROOT = Path(__file__).resolve().parents[1]
SCHEMAS = ROOT / "schemas"

PARAMS = (Param("a", "float", 1.0, "x", lo=0, hi=1),
          Param("v", "vec", (0.0,) * 3, "v", lo=0, hi=5, size=3),
          Param("r", "range", (0.0, 1.0), "r", lo=0, hi=2),
          Param("s", "str", "foo", choices=("foo", "bar")),
          Param("i", "int", 1, lo=-1, hi=5), Param("b", "bool", False),
          Param("q", "str", None, required=True))


@pytest.mark.parametrize("text, message", [
    ("q: z\na: 2", "f.yaml:2: p.a: 2 is out of range [0, 1]"),
    ("q: z\na: true", "f.yaml:2: p.a: True is not a number (expected a number in [0, 1])"),
    ("q: z\na: .nan", "f.yaml:2: p.a: nan is not finite"),
    ("q: z\nv: [1, 2]", "f.yaml:2: p.v: [1, 2] is not a list of 3 numbers (or one number)"),
    ("q: z\nv: [1, 9, 2]", "f.yaml:2: p.v[1]: 9 is out of range [0, 5]"),
    ("q: z\nv: -1", "f.yaml:2: p.v[0]: -1 is out of range [0, 5]"),
    ("q: z\nr: 3", "f.yaml:2: p.r: 3 is out of range [0, 2]"),
    ("q: z\nr: [1, 0.5]", "f.yaml:2: p.r: range [1, 0.5] has lo > hi"),
    ("q: z\nr: [1, 3]", "f.yaml:2: p.r[1]: 3 is out of range [0, 2]"),
    ("q: z\nr: abc", "f.yaml:2: p.r: 'abc' is neither a number nor a [lo, hi] pair"),
    ("q: z\ns: fo", "f.yaml:2: p.s: 'fo' is not one of 'foo', 'bar' (did you mean 'foo'?)"),
    ("q: z\ns: 1", "f.yaml:2: p.s: 1 is not a string"),
    ("q: z\ni: 3.0", "f.yaml:2: p.i: 3.0 is not an integer (expected an integer in [-1, 5])"),
    ("q: z\nb: 1", "f.yaml:2: p.b: 1 is not true or false"),
    ("a: 0.5", "f.yaml:1: p: missing required key 'q'"),
    ("q: z\na: 2\nzz: 1", "f.yaml:3: p: unknown key 'zz' (valid: a, b, i, q, r, s, v)"),
    ("q: z\n1: 2", "f.yaml:2: p: unknown key 1 (valid: a, b, i, q, r, s, v)"),
])
def test_pydantic_errors_read_as_one_line(text: str, message: str) -> None:
    with pytest.raises(ConfigError) as exc:
        check_params(parse_yaml(text, file="f.yaml"), PARAMS, where="p", file="f.yaml")
    assert str(exc.value) == message


def test_models_normalise_and_fill_defaults() -> None:
    got = check_params(parse_yaml("q: z\nv: 2\nr: 1\ni: 3", file="f.yaml"), PARAMS, where="")
    assert got == {"a": 1.0, "v": (2.0, 2.0, 2.0), "r": (1.0, 1.0), "s": "foo", "i": 3,
                   "b": False, "q": "z"}
    assert type(got["v"][0]) is float and type(got["i"]) is int
    model = model_of(PARAMS)
    assert model.model_config["extra"] == "forbid"
    assert model_of(PARAMS) is model  # cached per table


def test_declared_dataclass_fields_are_the_table() -> None:
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class Limits:
        speed: float = declared("float", 0.1, "top speed [m/s]", lo=0.0, hi=1.0)
        names: list[str] = declared("any", doc="labels", factory=list)

    table = params_of(Limits)
    assert [(p.name, p.kind, p.default, p.doc) for p in table] == [
        ("speed", "float", 0.1, "top speed [m/s]"), ("names", "any", [], "labels")]
    assert Limits().speed == 0.1 and Limits().names == [] and Limits().names is not table[1]
    from bt_assembly.learn.train_config import TRAIN_PARAMS, TrainConfig

    assert [p.name for p in TRAIN_PARAMS] == list(TrainConfig().to_dict())


def test_committed_schema_files_are_generated() -> None:
    texts = schema_texts()
    assert sorted(texts) == sorted(FILES.values()) and set(FILES) == set(KINDS)
    for name, text in texts.items():
        assert (SCHEMAS / name).read_text(encoding="utf-8") == text, (
            f"schemas/{name} is stale: run `bt-assembly schema`")
        jsonschema.Draft202012Validator.check_schema(json.loads(text))


def test_reference_tables_are_generated() -> None:
    text = (ROOT / "docs" / "reference.md").read_text(encoding="utf-8")
    for name, build in BLOCKS.items():
        assert readme_block(text, name) == build(), (
            f"docs/reference.md block {name} is stale: run "
            "`bt-assembly schema --readme docs/reference.md`")
    assert update_readme(text) == text
    assert "# yaml-language-server: $schema=" in text


def test_schema_command_writes_the_files(tmp_path: Path, capsys) -> None:
    assert main(["schema", "--out", str(tmp_path / "s")]) == 0
    for name in FILES.values():
        assert (tmp_path / "s" / name).read_text() == (SCHEMAS / name).read_text()
    assert capsys.readouterr().out.count("wrote ") == len(FILES)
    readme = tmp_path / "R.md"
    readme.write_text("x\n<!-- generated: scenario-fields -->\nold\n"
                      "<!-- end generated: scenario-fields -->\n")
    assert main(["schema", "--out", str(tmp_path / "t"), "--readme", str(readme)]) == 2
    assert "no block <!-- generated: node-params" in capsys.readouterr().err
    assert not (tmp_path / "t").exists()  # refused before anything is written
    readme.write_text(readme.read_text() + "<!-- generated: node-params -->\n"
                      "<!-- end generated: node-params -->\n")
    assert main(["schema", "--out", str(tmp_path / "s"), "--readme", str(readme)]) == 0
    assert readme_block(readme.read_text(), "node-params") == BLOCKS["node-params"]()
    assert capsys.readouterr().out.endswith(f"updated {readme}\n")
    assert main(["schema", "--out", str(readme)]) == 2
    assert f"{readme}: --out: is a file, not a folder" in capsys.readouterr().err


def test_schema_keys_are_the_loaders() -> None:
    from bt_assembly.skills import registry
    from bt_assembly.skills.tree_builder import BRANCH_KEYS, NODE_KEYS, SKILL_KEYS
    from bt_assembly.skills.tree_library import TOP_KEYS
    from bt_assembly.suites.suite import SCENARIO_KEYS, SUITE_KEYS

    tree = BUILDERS["tree"]()
    assert set(tree["properties"]) == set(TOP_KEYS)
    defs = tree["$defs"]
    assert sorted(k[5:] for k in defs if k.startswith("type.")) == registry.types()
    node_keys = {k for d in defs.values() for k in d.get("properties", {})
                 if d in [defs[f"type.{t}"] for t in registry.types()] + [defs["ref"],
                                                                        defs["skill"]]}
    assert node_keys == set(NODE_KEYS)
    assert tuple(defs["definition"]["properties"]) == SKILL_KEYS
    assert {k for b in defs["branch"]["oneOf"] for k in b["properties"]} == set(BRANCH_KEYS)
    suite = BUILDERS["suite"]()
    assert tuple(suite["properties"]) == SUITE_KEYS
    assert tuple(suite["$defs"]["scenario"]["properties"]) == SCENARIO_KEYS


def _shipped() -> list[Path]:
    out: list[Path] = []
    # experiments/ is not shipped, but its configs are read by the same loaders
    for pattern in ("trees/**/*.yaml", "controllers/*.yaml", "policies/**/*.yaml",
                    "suites/*.yaml", "assets/*.yaml", "experiments/*/*.yaml"):
        out += sorted(ROOT.glob(pattern))
    return out


def test_every_shipped_file_satisfies_its_schema() -> None:
    files = _shipped()
    assert len(files) >= 30
    validators = {kind: jsonschema.Draft202012Validator(build())
                  for kind, build in BUILDERS.items()}
    for path in files:
        kind = validate_any(path)
        errors = [e.message for e in validators[kind].iter_errors(to_plain(load_yaml(path)))]
        assert not errors, f"{path} ({kind}): {errors[:3]}"


@pytest.mark.parametrize("kind, text, fragment", [
    ("scenario", "time_budget_s: 900\n", "900 is greater than the maximum of 600"),
    ("scenario", "tilt_alpa_rad: 0.1\n", "'tilt_alpa_rad' was unexpected"),
    ("scenario", "robot: kuka\n", "'kuka' is not one of ['ur5e', 'panda']"),
    ("tree", "root: {type: Sequence, children: [{type: AboveHole, params: {radius: 1}}]}\n",
     "is not valid under any of the given schemas"),
    ("gains", "gains: {a: {kp_x: [1, 2]}}\n", "is not valid under any of the given schemas"),
    ("training config", "net_arch: [64, 0]\n", "0 is less than the minimum of 1"),
    ("training config", "gradient_steps: 0\n", "should not be valid under {'const': 0}"),
    ("training config", "env_kwargs: {history_len: 2}\n", "should not be valid under"),
    ("training config", "algo: crossq\ncritic_layer_norm: true\n", "'sac' was expected"),
    ("suite", "scenarios: {a: {episodes: 0}}\n", "0 is less than the minimum of 1"),
    ("policy manifest", "align: 3\n", "3 is not of type 'string'"),
])
def test_schemas_refuse_what_the_loaders_refuse(kind: str, text: str, fragment: str) -> None:
    validator = jsonschema.Draft202012Validator(BUILDERS[kind]())
    messages = [e.message for e in validator.iter_errors(to_plain(parse_yaml(text)))]
    assert any(fragment in m for m in messages), messages


def test_tree_schema_is_generated_from_the_declared_forms() -> None:
    from bt_assembly.skills import registry
    from bt_assembly.skills import tree_format as tf

    tree = BUILDERS["tree"]()
    assert {k: v["description"] for k, v in tree["properties"].items()} == {
        k.name: k.doc for k in tf.FILE.keys}
    defs = tree["$defs"]
    assert defs["definition"]["required"] == list(tf.SKILL.required) == ["action"]
    for t in registry.types():
        role = registry.get(t).ROLE
        node = defs[f"type.{t}"]
        assert list(node["properties"]) == [k.name for k in tf.TYPE_NODE.keys if k.takes(role)]
        assert node["required"] == ["type"]
    assert [b["required"] for b in defs["branch"]["oneOf"]] == [["when", "do"], ["else"]]
    # the loader's "must be" phrases are the declaration's
    with pytest.raises(ConfigError, match=f"include must be {tf.FILE.key('include').expect}"):
        from bt_assembly.skills.loader import build_tree_from_mapping

        build_tree_from_mapping(parse_yaml("include: 3\nroot: {type: Retract}\n", file="t.yaml"),
                                "t.yaml")


def test_training_rules_run_after_the_fields_in_declared_order() -> None:
    from bt_assembly.learn.train_config import TRAIN_PARAMS, TRAIN_RULES, TrainConfig

    assert [r.key for r in TRAIN_RULES] == ["net_arch", "env_kwargs", "ent_coef",
                                            "critic_layer_norm", "gradient_steps"]
    text = "gradient_steps: 0\nnet_arch: [0]\nbatch_size: 0\n"
    with pytest.raises(ConfigError) as exc:  # a field's own bounds first
        TrainConfig.from_mapping(parse_yaml(text, file="c.yaml"), file="c.yaml")
    assert str(exc.value) == "c.yaml:3: batch_size: 0 is out of range [1, inf]"
    with pytest.raises(ConfigError) as exc:  # then the rules, in their order
        TrainConfig.from_mapping(parse_yaml(text[:-14], file="c.yaml"), file="c.yaml")
    assert str(exc.value) == ("c.yaml:2: net_arch: [0] is not a non-empty list of positive "
                              "integers")
    got = check_params({"net_arch": [8, 4], "env_kwargs": None, "ent_coef": 2},
                       TRAIN_PARAMS, where="", rules=TRAIN_RULES)
    assert got["net_arch"] == (8, 4) and got["env_kwargs"] == {}  # normalised by the rules
    assert type(got["ent_coef"]) is float
    with pytest.raises(ConfigError, match="^w.critic_layer_norm: applies to algo 'sac' only"):
        check_params({"algo": "crossq", "critic_layer_norm": True}, TRAIN_PARAMS, where="w",
                     rules=TRAIN_RULES)
