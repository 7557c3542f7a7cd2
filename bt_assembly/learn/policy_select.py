"""Which residual policies a tree runs with: ``--policy none``, a policy file, or ``auto``.

``auto`` means the shipped policy (``policies/shipped/policy.npz``), and only on the tree it
was trained on (``trees/probe/assembly.yaml``): a residual trained on one skill is not known
to help another, so elsewhere ``auto`` is the nominal controller. The ``bt-assembly`` command
(``run --policy``) and the suites' controllers (:mod:`bt_assembly.suites.controllers`) both
resolve a spec here.
"""

from __future__ import annotations

import os
from typing import Any

from bt_assembly.paths import resource, shipped_policy_tree


def default_policy() -> str:
    """The path of the shipped policy that ``auto`` means (whether or not the file exists)."""
    return str(resource("policies", "shipped", "policy.npz"))


def trained_on(tree_file: str) -> bool:
    """Whether ``tree_file`` is the tree the shipped policy was trained on (the probing
    strategy, trees/probe/assembly.yaml): 'auto' uses the shipped policy only there, since
    a residual trained on one skill is not known to help another."""
    try:
        return os.path.samefile(tree_file, shipped_policy_tree())
    except OSError:
        return False


def load_policies(spec: str, tree_file: str) -> tuple[dict[str, Any], str]:
    """Policies for the tree's residual leaves from ``spec`` ('none', 'auto' or a path), and
    the name the record gives them."""
    if spec == "none":
        return {}, "none"
    path = default_policy() if spec == "auto" else spec
    if spec == "auto" and not os.path.exists(path):
        return {}, "none (no shipped policy)"
    if spec == "auto" and not trained_on(tree_file):
        return {}, "none (the shipped policy was trained on trees/probe/assembly.yaml)"
    from bt_assembly.learn.runtime import policies_from_file

    return policies_from_file(path), path


__all__ = ["default_policy", "load_policies", "trained_on"]
