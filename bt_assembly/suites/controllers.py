"""Which policy and tree each controller of a suite runs, and the per-process policy cache.

A controller is parsed from the suite or ``--controllers``
(:class:`~bt_assembly.suites.suite.ControllerSpec`): ``nominal`` runs no policy on the suite's
tree; ``residual`` and ``per_skill`` are the shipped policies, each on the tree it was trained
on; ``NAME=POLICY[@TREE]`` is any policy file. :func:`resolve_controller` turns a spec into
the ``(policy, tree, note)`` a task carries; :func:`cached_policies` loads a policy spec once
per process (every episode of a worker reuses it).
"""

from __future__ import annotations

import os
from typing import Any

from bt_assembly.errors import ConfigError, PolicyError
from bt_assembly.paths import resource, shipped_policy_tree
from bt_assembly.suites.suite import ControllerSpec


def shipped_policy_path(name: str = "policy.npz") -> str:
    return os.fspath(resource("policies", "shipped", name))


def per_skill_tree_path() -> str:
    return os.fspath(resource("trees", "per_skill", "assembly.yaml"))


def resolve_controller(spec: ControllerSpec,
                       suite_tree: str) -> tuple[str | None, str, str | None]:
    """``(policy, tree, note)`` of a parsed controller: the policy spec for ``load_policies``
    (``"none"`` for the nominal; ``None`` with a ``note`` when a shipped file is absent) and
    the tree it runs on."""
    name = spec.name
    if spec.policy is not None:
        return spec.policy, spec.tree or suite_tree, None
    if name == "nominal":
        return "none", suite_tree, None
    if name in ("residual", "per_skill"):
        path = shipped_policy_path("policy.npz" if name == "residual" else "per_skill.yaml")
        if not os.path.exists(path):
            return None, suite_tree, (f"{name}: {path} not found; {name} rows skipped (not "
                                      "counted as passes)")
        # each shipped policy runs on the tree it was trained on
        tree = per_skill_tree_path() if name == "per_skill" else os.fspath(shipped_policy_tree())
        return path, tree, None
    raise ConfigError(f"unknown controller {name!r}", field="controllers")


_POLICY_CACHE: dict[tuple[str, str], dict[str, Any]] = {}


def cached_policies(spec: str, tree: str) -> dict[str, Any]:
    """The policies of ``spec`` for ``tree`` (:func:`bt_assembly.cli.load_policies`), loaded
    once per process; a missing optional dependency is a :class:`PolicyError`."""
    key = (spec, tree)
    if key not in _POLICY_CACHE:
        from bt_assembly.cli import load_policies

        try:
            policies, _ = load_policies(spec, tree)
        except ImportError as exc:
            raise PolicyError(f"cannot load the residual policy {spec}: {exc}") from None
        _POLICY_CACHE[key] = policies
    return _POLICY_CACHE[key]


__all__ = ["cached_policies", "per_skill_tree_path", "resolve_controller", "shipped_policy_path"]
