"""``bt-assembly adapt``: learned adaptation of the composite skill to a new condition.

The top layer of the package (over :mod:`bt_assembly.suites` and :mod:`bt_assembly.learn`):
the search space (:mod:`~bt_assembly.adapt.space`), the Optuna study
(:mod:`~bt_assembly.adapt.study`), the held-out verdict (:mod:`~bt_assembly.adapt.verdict`),
the Pareto plot (:mod:`~bt_assembly.adapt.plots`), the run (:mod:`~bt_assembly.adapt.pipeline`)
and the command (:mod:`~bt_assembly.adapt.cli`). What an adapted skill is on disk and how it
is applied lives below: :mod:`bt_assembly.skills.overlay`, :mod:`bt_assembly.suites.adapted`.
"""
