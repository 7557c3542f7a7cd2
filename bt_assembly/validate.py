"""``bt-assembly validate``: recognise which of the project's YAML kinds a file is, and check it
with that kind's own loader.

Kinds (:data:`KINDS`) and the top-level keys that identify them:

``tree``              ``root``, ``skills``, ``conditions``, ``include``
                      (:mod:`bt_assembly.skills.loader`)
``scenario``          the fields of :data:`bt_assembly.sim.scenario.SCENARIO_PARAMS`
``suite``             :data:`bt_assembly.suites.suite.SUITE_KEYS` (``suite``, ``scenarios``,
                      ...); the tree and gain files it names are loaded too
``gains``             ``gains``, ``limits``, ``free_space`` (``controllers/*.yaml``,
                      :mod:`bt_assembly.control.gains`)
``training config``   :data:`bt_assembly.learn.train_config.TRAIN_PARAMS` (``policies/*.yaml``)
``policy manifest``   ``shared``, ``align``, ``insert`` (per-skill models,
                      :mod:`bt_assembly.learn.runtime`); each model file must exist and load
                      with the observation shape of its history length
``adapt space``       ``only``, ``freeze``, ``ranges`` (:mod:`bt_assembly.adapt.space`),
                      checked against the default tree and gains
``overlay``           ``tree``, ``gains``, ``base`` (an adapted skill's ``overlay.yaml``,
                      :mod:`bt_assembly.skills.overlay`), applied to the tree and gains of
                      its ``base`` (default: the shipped ones)

A file's kind is the one that claims most of its top-level keys (``seed`` is a scenario and
a training field, ``conditions`` a tree and a suite key); the file's folder (``trees/``,
``controllers/``, ``policies/``, ``suites/`` or ``scenarios/``) breaks ties, then the order of
:data:`KINDS`. A file whose keys all miss is read as the kind of the closest key (so a
misspelt key gets that kind's did-you-mean); with no close key it is an error that lists the
kinds. Every error is one :class:`~bt_assembly.errors.ConfigError` line, ``file:line: field:
reason``.

This module sits at the command-line layer: it imports the loaders of every layer.
"""

from __future__ import annotations

import difflib
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from bt_assembly.config import load_yaml
from bt_assembly.errors import BtAssemblyError, ConfigError

KINDS = ("tree", "scenario", "suite", "gains", "training config", "policy manifest",
         "adapt space", "overlay")
_GAINS_KEYS = ("gains", "limits", "free_space")


def kind_keys() -> dict[str, tuple[str, ...]]:
    """The identifying top-level keys of each kind."""
    from bt_assembly.learn.runtime import KEYS as MANIFEST_KEYS
    from bt_assembly.learn.train_config import TRAIN_PARAMS
    from bt_assembly.sim.scenario import SCENARIO_PARAMS
    from bt_assembly.skills.tree_format import TOP_KEYS
    from bt_assembly.suites.suite import SUITE_KEYS

    return {"tree": tuple(TOP_KEYS), "scenario": tuple(p.name for p in SCENARIO_PARAMS),
            "suite": tuple(SUITE_KEYS), "gains": _GAINS_KEYS,
            "training config": tuple(p.name for p in TRAIN_PARAMS),
            "policy manifest": tuple(MANIFEST_KEYS), "adapt space": ("only", "freeze", "ranges"),
            "overlay": ("tree", "gains", "base")}


_SIGNATURES = {"tree": "root, skills, conditions, include",
               "scenario": "fields such as tilt_alpha_rad, friction_peg, seed",
               "suite": "suite, scenarios, seeds, ...", "gains": "gains, limits, free_space",
               "training config": "algo, total_steps, learning_rate, ...",
               "policy manifest": "shared, align, insert",
               "adapt space": "only, freeze, ranges", "overlay": "tree, gains, base"}


def kinds_text() -> str:
    """The kinds with their identifying keys, for messages."""
    return "; ".join(f"{kind} ({_SIGNATURES[kind]})" for kind in KINDS)


def _folder_hint(path: str) -> tuple[str, ...]:
    parts = set(Path(os.path.abspath(path)).parts[:-1])
    if "controllers" in parts:
        return ("gains",)
    if "policies" in parts:
        return ("training config", "policy manifest")
    if "trees" in parts:
        return ("tree",)
    if "suites" in parts or "scenarios" in parts:  # scenarios: the suites' old folder
        return ("suite",)
    if "adapted" in parts:
        return ("overlay",)
    return ()


def detect_kind(data: Any, path: str) -> str:
    """The kind of the parsed YAML ``data`` read from ``path``; raises :class:`ConfigError`
    when no kind fits."""
    keys = kind_keys()
    if not isinstance(data, Mapping) or not data:
        if data is None or data == {}:
            what = "an empty file"
        else:
            what = "a list" if isinstance(data, list) else f"a {type(data).__name__}"
        raise ConfigError(f"not a file of a known kind: got {what}, expected a mapping; the "
                          f"kinds are {kinds_text()}", file=path)
    top = [str(k) for k in data]
    hint = _folder_hint(path)
    scores = {kind: sum(k in ks for k in top) for kind, ks in keys.items()}
    if isinstance(data.get("gains"), Mapping):  # a suite's 'gains' names a file
        scores["suite"] -= 1
    best = max(scores.values())
    if best > 0:
        tied = [k for k in KINDS if scores[k] == best]
        for kind in hint:
            if kind in tied:
                return kind
        return tied[0]
    # No key belongs to any kind: go by the closest key, so its kind's loader names it.
    near: list[tuple[float, str]] = []
    for k in top:
        for kind, ks in keys.items():
            for cand in difflib.get_close_matches(k, ks, n=1, cutoff=0.6):
                near.append((difflib.SequenceMatcher(None, k, cand).ratio(), kind))
    if near:
        near.sort(key=lambda r: (-r[0], KINDS.index(r[1])))
        return near[0][1]
    shown = ", ".join(repr(k) for k in top[:5]) + (", ..." if len(top) > 5 else "")
    raise ConfigError(f"not a file of a known kind: no kind has the top-level keys {shown}; "
                      f"the kinds are {kinds_text()}", file=path)


def _validate_manifest(path: str, data: Mapping[str, Any]) -> None:
    """A per-skill policy manifest: known keys with string values, each model present and
    loadable with the observation shape of the default history length."""
    from bt_assembly.config import check_params, line_of
    from bt_assembly.learn.runtime import KEYS, MANIFEST_PARAMS, _check_shape, _load_one

    spec = check_params(data, MANIFEST_PARAMS, where="", file=path)
    named = 0
    base = os.path.dirname(path)
    for key, rel in spec.items():
        if not rel or rel.strip().lower() == "none":
            named += rel.strip().lower() == "none"
            continue
        named += 1
        model = os.path.join(base, rel)
        line = line_of(data, key)
        if not os.path.isfile(model):
            raise ConfigError(f"model file {rel!r} not found (looked for {model})", file=path,
                              line=line, field=key)
        try:
            _, cp = _load_one(model)
            _check_shape(cp, (18 * 4,))
        except BtAssemblyError as exc:
            raise ConfigError(str(exc), file=path, line=line, field=key) from None
    if not named:
        raise ConfigError(f"the manifest names no model (keys: {', '.join(KEYS)})", file=path)


def _validators() -> dict[str, Callable[[str, Any], object]]:
    def tree(path: str, data: Any) -> object:
        from bt_assembly.skills.loader import validate_file

        return validate_file(path)

    def scenario(path: str, data: Any) -> object:
        from bt_assembly.sim.scenario import scenario_from_mapping

        return scenario_from_mapping(data, file=path)

    def suite(path: str, data: Any) -> object:
        from bt_assembly.control.gains import load_gains
        from bt_assembly.skills.loader import load_tree
        from bt_assembly.suites.suite import suite_from_mapping

        s = suite_from_mapping(data, file=path)
        load_tree(s.tree)  # the files it names are checked too, each with its own errors
        load_gains(s.gains)
        return s

    def gains(path: str, data: Any) -> object:
        from bt_assembly.control.gains import load_gains

        return load_gains(path)

    def training(path: str, data: Any) -> object:
        from bt_assembly.learn.train_config import TrainConfig

        return TrainConfig.from_mapping(data, file=path)

    def space(path: str, data: Any) -> object:
        from bt_assembly.adapt.space import build_space
        from bt_assembly.paths import resource

        return build_space(os.fspath(resource("trees", "assembly.yaml")),
                           os.fspath(resource("controllers", "nominal.yaml")), path)

    def overlay(path: str, data: Any) -> object:
        from bt_assembly.control.gains import load_gains
        from bt_assembly.paths import resource
        from bt_assembly.skills.loader import load_tree
        from bt_assembly.skills.overlay import load_overlay
        from bt_assembly.suites.adapted import base_path

        ov = load_overlay(path)
        tree = ov.base.get("tree", os.fspath(resource("trees", "assembly.yaml")))
        gains = ov.base.get("gains", os.fspath(resource("controllers", "nominal.yaml")))
        load_gains(base_path(gains), ov.gains, path)
        return load_tree(base_path(tree), overlay=ov)

    return {"tree": tree, "scenario": scenario, "suite": suite, "gains": gains,
            "training config": training, "policy manifest": _validate_manifest,
            "adapt space": space, "overlay": overlay}


def validate_any(path: str | os.PathLike[str]) -> str:
    """Checks ``path`` fully as the kind it is and returns that kind (one of :data:`KINDS`);
    raises :class:`ConfigError` (one line) when it is malformed or of no known kind."""
    path = os.fspath(path)
    data = load_yaml(path)
    kind = detect_kind(data, path)
    _validators()[kind](path, data)
    return kind
