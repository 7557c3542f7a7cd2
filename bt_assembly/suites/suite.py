"""Scenario suites: named sets of conditions, seeds and per-controller expectations (YAML).

A suite file (``suites/<name>.yaml``; ``tests/scenarios`` is a link to that folder, kept so
that older paths still work) is a mapping::

    suite: paper                      # optional; default: the file name without .yaml
    description: the paper's training conditions
    tree: trees/assembly.yaml         # optional; relative paths are under the resource root
    gains: controllers/nominal.yaml   # optional; likewise
    controllers: [nominal, residual]  # optional; the controllers `eval` runs by default
    episodes: 40                      # optional default per scenario (default 20)
    episodes_ci: 0                    # optional default of the CI selection (0: not in CI)
    seeds: {base: 100}                # optional default: episode i gets seed base + i ...
                                      # ... or an explicit list: [3, 17, 42]
    tuning_seeds: {base: 5000}        # optional: the seeds `adapt` tunes on (default: seeds)
    heldout_seeds: {base: 6000}       # optional: the seeds `adapt` reports on (default: the
                                      #   tuning seeds + 10**6); never a tuning seed
    conditions: {time_budget_s: 30}   # optional; merged under every scenario's conditions
    scenarios:                        # required, at least one; the keys are the names
      straight:
        description: no tilt, no offset
        conditions:                   # any field of SCENARIO_PARAMS (bt_assembly.sim.scenario)
          tilt_alpha_rad: 0.0         #   a number ...
          friction_peg: [0.0, 0.3]    #   ... or a [lo, hi] range, sampled per episode
        episodes: 20                  # optional, overrides the suite's
        episodes_ci: 2
        seeds: {base: 200}
        expect:                       # optional; keys are controller names
          nominal:
            min_success_rate: 0.95          # successes / episodes >= this
            max_p95_peak_force_n: 30.0      # 95th percentile of the episodes' peak force
            max_median_time_s: 25.0         # median simulated time to insert (successes)
            stops_safely: true              # every episode ends safely (see below)
            min_safe_rate: 0.9              # or: at least this fraction ends safely
            no_crash: true                  # no episode raises an exception
            starts_inside_invariants: true  # no invariant fails in the first period
          residual:
            min_success_rate: 0.95
            max_paired_force_delta_n: 0.0   # per seed against nominal (same run): the 95 %
                                            #   interval of the mean peak-force difference
                                            #   lies strictly below this, over >= 10 pairs
                                            #   (0: measurably lower force)
            max_paired_time_delta_s: 0.5    # likewise for the time to insert

Names (suite and scenarios) are letters, digits, ``_`` and ``-``. Conditions may not set
``seed`` (the suite's ``seeds`` decide) or ``name`` (the scenario's key is its name). An
explicit seed list must hold at least ``episodes`` distinct seeds; the first ``n`` are used
when ``n`` episodes run (``--episodes``, the CI selection). ``episodes_ci`` may not exceed
``episodes``.

Controllers: :mod:`bt_assembly.suites.controllers` (every controller runs the same seeds).
The parsed suite: :mod:`bt_assembly.suites.suite_model`.

``stops_safely: true`` holds when, in every episode: nothing raised, the physics stayed
healthy, the tree ended (SUCCESS with the depth reached, or a clean FAILURE: not still
RUNNING at the end of the budget and not a SUCCESS that missed the depth), and the true
contact force between the peg and the fixture never exceeded the scenario's ``force_limit_n``
on any 500 Hz tick (the record's ``ticks_over_limit`` is 0; :mod:`bt_assembly.suites.episode`).

Errors are one line, ``<file>:<line>: <field path>: <reason>``, with a did-you-mean for
unknown keys, scenario fields and controller names.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from bt_assembly.config import Param, check_params, did_you_mean, line_of, load_yaml
from bt_assembly.errors import ConfigError
from bt_assembly.param_schema import def_ref
from bt_assembly.paths import resource, resource_root
from bt_assembly.sim.scenario import SCENARIO_PARAMS
from bt_assembly.suites.controllers import (
    BUILTIN_CONTROLLERS,
    CONTROLLERS,
    NAME_RE,
    ControllerSpec,
    parse_controllers,
    path_under,
)
from bt_assembly.suites.paired import MIN_PAIRS
from bt_assembly.suites.suite_files import find_suite, suites_dir  # noqa: F401 (re-exported)
from bt_assembly.suites.suite_model import Seeds, Suite, SuiteScenario

DEFAULT_EPISODES = 20


EXPECT_PARAMS: tuple[Param, ...] = (
    Param("min_success_rate", "float", None, "lowest allowed success rate", lo=0.0, hi=1.0),
    Param("max_p95_peak_force_n", "float", None, "highest allowed 95th percentile of the "
          "episodes' peak true contact force between the peg and the fixture [N]", lo=0.0,
          hi=10000.0),
    Param("max_p95_peak_wrist_force_n", "float", None, "highest allowed 95th percentile of "
          "the episodes' peak true wrist force (contact plus tool inertia) [N]", lo=0.0,
          hi=10000.0),
    Param("max_median_time_s", "float", None, "highest allowed median simulated time to "
          "insert over the successes [s]", lo=0.0, hi=3600.0),
    Param("stops_safely", "bool", False, "every episode ends safely (see the module doc)"),
    Param("min_safe_rate", "float", None, "lowest allowed fraction of episodes that end "
          "safely (for a known gap that stops_safely would hide)", lo=0.0, hi=1.0),
    Param("no_crash", "bool", False, "no episode raises an exception"),
    Param("starts_inside_invariants", "bool", False, "no episode fails an invariant within "
          "its first policy period (a start outside its own invariants, which the envelope "
          "must refuse at load instead)"),
    Param("max_paired_force_delta_n", "float", None, "the upper end of the 95 % interval of "
          "the mean per-seed peak force difference to the nominal lies strictly below this "
          f"[N] (0: measurably lower), over >= {MIN_PAIRS} pairs; needs nominal in the same run",
          lo=-1000.0, hi=1000.0),
    Param("max_paired_time_delta_s", "float", None, "likewise for the time to insert [s], "
          "over the seeds both insert", lo=-3600.0, hi=3600.0),
)
PAIRED_EXPECTATIONS = {"max_paired_force_delta_n": "peak_force_delta_n",
                       "max_paired_time_delta_s": "time_delta_s"}
"""Expectations checked on the paired comparison with the nominal (key in its report)."""

_SCENARIO_FIELDS = {p.name: p for p in SCENARIO_PARAMS}
_RESERVED_FIELDS = {"seed": "the suite's 'seeds' decide the episode seeds",
                    "name": "the scenario's key is its name"}
_SEED = Param("seed", "int", None, "an episode seed", lo=0, hi=2**63 - 1)
_MAX_EPISODES = 100000
_SEEDS_DOC = "{base: N} (episode i gets seed N + i) or a list of distinct seeds"
_TUNING_DOC = ("the seeds bt-assembly adapt tunes on: " + _SEEDS_DOC
               + " (default: the scenario's seeds)")
_HELDOUT_DOC = ("the seeds adapt reports on, none of them a tuning seed: " + _SEEDS_DOC
                + " (default: the tuning seeds shifted by 10**6)")
_CONDITIONS_DOC = "scenario fields (any but seed and name): a number or a [lo, hi] range"
# The JSON Schemas of seeds, conditions, a scenario and the expectations are definitions of
# the suite's schema document (bt_assembly.schemas.suite_schema).
_DEF_SEEDS = def_ref("seeds")
_DEF_CONDITIONS = def_ref("conditions")

SUITE_PARAMS: tuple[Param, ...] = (
    Param("suite", "str", None, "the suite's name: letters, digits, _ and - (default: the file "
          "name)", schema={"type": "string", "pattern": NAME_RE.pattern}),
    Param("description", "str", "", "what the suite is"),
    Param("tree", "str", None, "tree file (relative paths are under the checkout; default "
          "trees/assembly.yaml)"),
    Param("gains", "str", None, "controller gain file (relative paths are under the checkout; "
          "default controllers/nominal.yaml)"),
    Param("controllers", "any", None, "the controllers eval runs by default: "
          f"{', '.join(BUILTIN_CONTROLLERS)} or NAME=POLICY[@TREE] (a list, or one string "
          "separated by commas)", schema={"anyOf": [
              {"type": "string"}, {"type": "array", "items": {"type": "string"}, "minItems": 1}]}),
    Param("episodes", "int", DEFAULT_EPISODES, "episodes per scenario", lo=1, hi=_MAX_EPISODES),
    Param("episodes_ci", "int", 0, "episodes of the CI selection (0: not in CI)", lo=0,
          hi=_MAX_EPISODES),
    Param("seeds", "any", None, _SEEDS_DOC, schema=_DEF_SEEDS),
    Param("tuning_seeds", "any", None, _TUNING_DOC, schema=_DEF_SEEDS),
    Param("heldout_seeds", "any", None, _HELDOUT_DOC, schema=_DEF_SEEDS),
    Param("conditions", "any", None, _CONDITIONS_DOC, schema=_DEF_CONDITIONS),
    Param("scenarios", "any", None, "the scenarios by name (at least one)", required=True,
          schema={"type": "object", "minProperties": 1,
                  "propertyNames": {"pattern": NAME_RE.pattern},
                  "additionalProperties": def_ref("scenario")}),
)
"""The top-level keys of a suite file (see the module docstring)."""
SUITE_KEYS = tuple(p.name for p in SUITE_PARAMS)

SUITE_SCENARIO_PARAMS: tuple[Param, ...] = (
    Param("description", "str", "", "what the scenario is"),
    Param("conditions", "any", None, _CONDITIONS_DOC + ", over the suite's",
          schema=_DEF_CONDITIONS),
    Param("episodes", "int", None, "episodes (default: the suite's)", lo=1, hi=_MAX_EPISODES),
    Param("episodes_ci", "int", None, "episodes of the CI selection, at most episodes "
          "(default: the suite's, capped at episodes)", lo=0, hi=_MAX_EPISODES),
    Param("seeds", "any", None, _SEEDS_DOC + " (default: the suite's)",
          schema=_DEF_SEEDS),
    Param("tuning_seeds", "any", None, _TUNING_DOC + " (default: the suite's)",
          schema=_DEF_SEEDS),
    Param("heldout_seeds", "any", None, _HELDOUT_DOC + " (default: the suite's)",
          schema=_DEF_SEEDS),
    Param("expect", "any", None, "expectations per controller (a built-in one or one declared "
          "in the suite's controllers)", schema={
              "type": "object", "additionalProperties": def_ref("expectations")}),
)
"""The keys of one scenario of a suite."""
SCENARIO_KEYS = tuple(p.name for p in SUITE_SCENARIO_PARAMS)
_TOP = {p.name: p for p in SUITE_PARAMS}
_ENTRY = {p.name: p for p in SUITE_SCENARIO_PARAMS}


def given(value: Any) -> bool:
    """Whether an expectation value was set (``None`` and ``false`` are "not given"; a
    threshold of ``0`` or ``0.0`` is given)."""
    return value is not None and value is not False


def _mapping(value: Any, where: str, file: str, line: int | None) -> Mapping[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError(f"expected a mapping, got {type(value).__name__}", file=file,
                          line=line, field=where)
    return value


def _check_keys(data: Mapping[str, Any], allowed: Sequence[str], where: str, file: str) -> None:
    for key in data:
        if key not in allowed:
            raise ConfigError(f"unknown key {key!r}{did_you_mean(str(key), allowed)}",
                              file=file, line=line_of(data, key), field=where or None)


def _value(data: Mapping[str, Any], params: Mapping[str, Param], key: str, where: str,
           file: str) -> Any:
    """``data[key]`` checked by its declared parameter (errors at ``where``), or the
    parameter's default when the key is absent. The keys are checked one at a time, in the
    order the suite is read, so a file with two problems names the same one first."""
    if key not in data:
        return params[key].default
    return params[key].check(data[key], where, file, line_of(data, key))


def _conditions(data: Any, where: str, file: str, line: int | None) -> dict[str, Any]:
    data = _mapping(data, where, file, line)
    out: dict[str, Any] = {}
    for key, value in data.items():
        kline = line_of(data, key)
        if key in _RESERVED_FIELDS:
            raise ConfigError(f"{key!r} cannot be set here: {_RESERVED_FIELDS[key]}",
                              file=file, line=kline, field=where)
        if key not in _SCENARIO_FIELDS:
            raise ConfigError(f"unknown scenario field {key!r}"
                              f"{did_you_mean(str(key), _SCENARIO_FIELDS)}", file=file,
                              line=kline, field=where)
        out[key] = _SCENARIO_FIELDS[key].check(value, f"{where}.{key}", file, kline)
    return out


def _seeds(value: Any, where: str, file: str, line: int | None) -> Seeds:
    if isinstance(value, Mapping):
        _check_keys(value, ("base",), where, file)
        if "base" not in value:
            raise ConfigError("missing required key 'base'", file=file, line=line, field=where)
        base = _SEED.check(value["base"], f"{where}.base", file, line_of(value, "base"))
        return Seeds(base=base)
    if isinstance(value, Sequence) and not isinstance(value, str):
        if not value:
            raise ConfigError("the seed list is empty", file=file, line=line, field=where)
        seeds = tuple(_SEED.check(v, f"{where}[{i}]", file, line_of(value, i))
                      for i, v in enumerate(value))
        seen: set[int] = set()
        for i, s in enumerate(seeds):
            if s in seen:
                raise ConfigError(f"seed {s} appears twice", file=file, line=line_of(value, i),
                                  field=where)
            seen.add(s)
        return Seeds(explicit=seeds)
    raise ConfigError(f"{value!r} is neither {{base: N}} nor a list of seeds", file=file,
                      line=line, field=where)


def _expect(data: Any, where: str, file: str, line: int | None,
            declared: Sequence[str] = ()) -> dict[str, dict[str, Any]]:
    data = _mapping(data, where, file, line)
    out: dict[str, dict[str, Any]] = {}
    known = tuple(BUILTIN_CONTROLLERS) + tuple(n for n in declared
                                               if n not in BUILTIN_CONTROLLERS)
    for ctrl, values in data.items():
        cline = line_of(data, ctrl)
        if ctrl not in known:
            raise ConfigError(f"unknown controller {ctrl!r}{did_you_mean(str(ctrl), known)}"
                              " (a NAME=POLICY controller must be declared in the suite's "
                              "controllers)", file=file, line=cline, field=where)
        sub = f"{where}.{ctrl}"
        values = _mapping(values, sub, file, cline)
        checked = check_params(values, EXPECT_PARAMS, where=sub, file=file)
        paired = [k for k in PAIRED_EXPECTATIONS if given(checked[k])]
        if ctrl == "nominal" and paired:
            raise ConfigError(f"{paired[0]} compares a controller with the nominal; it cannot "
                              "be expected of the nominal itself", file=file, line=cline,
                              field=f"{sub}.{paired[0]}")
        if not any(given(checked[p.name]) for p in EXPECT_PARAMS):
            raise ConfigError("no expectation given (use "
                              f"{', '.join(p.name for p in EXPECT_PARAMS)})", file=file,
                              line=cline, field=sub)
        out[ctrl] = checked
    return out


def _resource_file(value: str, where: str, file: str, line: int | None) -> str:
    path = path_under(value, resource_root())
    if not path.is_file():
        raise ConfigError(f"file not found: {os.fspath(path)}", file=file, line=line,
                          field=where)
    return os.fspath(path)


def suite_from_mapping(data: Any, file: str = "<suite>") -> Suite:
    """Validates a parsed suite mapping (see the module docstring)."""
    if not isinstance(data, Mapping):
        got = "an empty file" if data is None else type(data).__name__
        raise ConfigError(f"a suite is a mapping with 'scenarios', got {got}", file=file,
                          line=getattr(data, "line", None))
    _check_keys(data, SUITE_KEYS, "", file)
    stem = Path(file).stem if file and not file.startswith("<") else "suite"
    name = _value(data, _TOP, "suite", "suite", file)
    name = stem if name is None else name
    if not NAME_RE.match(name):
        raise ConfigError(f"{name!r}: a name holds letters, digits, '_' and '-' only",
                          file=file, line=line_of(data, "suite"), field="suite")
    description = _value(data, _TOP, "description", "description", file)
    tree = os.fspath(resource("trees", "assembly.yaml"))
    if "tree" in data:
        tree = _resource_file(_value(data, _TOP, "tree", "tree", file), "tree", file,
                              line_of(data, "tree"))
    gains = os.fspath(resource("controllers", "nominal.yaml"))
    if "gains" in data:
        gains = _resource_file(_value(data, _TOP, "gains", "gains", file), "gains", file,
                               line_of(data, "gains"))
    controllers: tuple[ControllerSpec, ...] = parse_controllers(CONTROLLERS)
    if "controllers" in data:
        value = data["controllers"]
        if not isinstance(value, (str, Sequence)) or isinstance(value, Mapping):
            raise ConfigError(f"{value!r} is not a list of controller names", file=file,
                              line=line_of(data, "controllers"), field="controllers")
        controllers = parse_controllers(value, "controllers", file, line_of(data, "controllers"),
                                        base=resource_root())
    episodes = _value(data, _TOP, "episodes", "episodes", file)
    episodes_ci = _value(data, _TOP, "episodes_ci", "episodes_ci", file)
    seeds = (_seeds(data["seeds"], "seeds", file, line_of(data, "seeds"))
             if "seeds" in data else Seeds())
    adapt_seeds = {k: _seeds(data[k], k, file, line_of(data, k)) if k in data else None
                   for k in ("tuning_seeds", "heldout_seeds")}
    shared = _conditions(data.get("conditions"), "conditions", file, line_of(data, "conditions"))
    if "scenarios" not in data:
        raise ConfigError("missing required key 'scenarios'", file=file,
                          line=getattr(data, "line", None))
    raw = data["scenarios"]
    sline = line_of(data, "scenarios")
    if not isinstance(raw, Mapping) or not raw:
        raise ConfigError("expected a mapping of named scenarios (at least one)", file=file,
                          line=sline, field="scenarios")
    scenarios = []
    for sname, body in raw.items():
        where = f"scenarios.{sname}"
        bline = line_of(raw, sname)
        if not isinstance(sname, str) or not NAME_RE.match(sname):
            raise ConfigError(f"{sname!r}: a scenario name holds letters, digits, '_' and '-' "
                              "only", file=file, line=bline, field="scenarios")
        body = _mapping(body, where, file, bline)
        _check_keys(body, SCENARIO_KEYS, where, file)
        n = _value(body, _ENTRY, "episodes", f"{where}.episodes", file)
        n = episodes if n is None else n
        n_ci = _value(body, _ENTRY, "episodes_ci", f"{where}.episodes_ci", file)
        n_ci = min(episodes_ci, n) if n_ci is None else n_ci
        if n_ci > n:
            raise ConfigError(f"episodes_ci {n_ci} exceeds episodes {n}", file=file,
                              line=line_of(body, "episodes_ci"), field=where)
        sc_seeds = (_seeds(body["seeds"], f"{where}.seeds", file, line_of(body, "seeds"))
                    if "seeds" in body else seeds)
        if sc_seeds.explicit is not None and len(sc_seeds.explicit) < n:
            key_line = line_of(body, "seeds") if "seeds" in body else line_of(data, "seeds")
            raise ConfigError(f"{n} episodes need {n} seeds; the list holds "
                              f"{len(sc_seeds.explicit)}", file=file, line=key_line,
                              field=f"{where}.seeds")
        own = {k: _seeds(body[k], f"{where}.{k}", file, line_of(body, k)) if k in body
               else adapt_seeds[k] for k in adapt_seeds}
        tun, held = own["tuning_seeds"], own["heldout_seeds"]
        if tun is not None and held is not None and tun.explicit and held.explicit and (
                set(tun.explicit) & set(held.explicit)):
            raise ConfigError(f"held-out seed {min(set(tun.explicit) & set(held.explicit))} "
                              "is also a tuning seed", file=file, line=bline,
                              field=f"{where}.heldout_seeds")
        conds = dict(shared)
        conds.update(_conditions(body.get("conditions"), f"{where}.conditions", file,
                                 line_of(body, "conditions")))
        expect = _expect(body.get("expect"), f"{where}.expect", file, line_of(body, "expect"),
                         [c.name for c in controllers])
        scenarios.append(SuiteScenario(
            name=sname, description=_value(body, _ENTRY, "description", f"{where}.description",
                                           file),
            conditions=conds, episodes=n, episodes_ci=n_ci, seeds=sc_seeds, expect=expect,
            suite_name=name, file=file, line=bline, tuning_seeds=tun, heldout_seeds=held))
    return Suite(name=name, file=file, description=description, tree=tree, gains=gains,
                 controllers=controllers, scenarios=tuple(scenarios))


def load_suite(path: str | os.PathLike[str]) -> Suite:
    """Reads and validates a suite YAML; errors are :class:`ConfigError` (one line)."""
    path = os.fspath(path)
    return suite_from_mapping(load_yaml(path), file=path)


