"""The shipped residual policies as the CLI uses them: the per-skill manifest gives each skill
its own model, and each skill's residual leaves consult only that one."""

from __future__ import annotations

import py_trees

from bt_assembly.paths import resource
from bt_assembly.sim.scenario import default_scenario
from bt_assembly.skills.runner import Runner

GAINS = str(resource("controllers", "nominal.yaml"))
Status = py_trees.common.Status


def test_shipped_per_skill_models_drive_their_own_skills() -> None:
    """policies/shipped/per_skill.yaml gives Align and Insert their own models, and each
    skill's residual leaves consult only its own (the tree is the per-skill one)."""
    from bt_assembly.learn.runtime import policies_from_file

    pols = policies_from_file(str(resource("policies", "shipped", "per_skill.yaml")))
    assert set(pols) == {"align", "insert"}
    calls = {"align": 0, "insert": 0}

    def counting(key):  # type: ignore[no-untyped-def]
        def policy(obs, nominal):  # type: ignore[no-untyped-def]
            calls[key] += 1
            return pols[key](obs, nominal)
        return policy

    tree = str(resource("trees", "per_skill", "assembly.yaml"))
    r = Runner(tree, default_scenario(), 5003, GAINS,
               policies={k: counting(k) for k in calls})
    assert r.run() == Status.SUCCESS, r.failure_reason()
    assert r.success()
    assert calls["align"] > 50 and calls["insert"] > 20, calls
