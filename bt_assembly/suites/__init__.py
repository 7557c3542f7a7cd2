"""Scenario suites: YAML sets of conditions, seeds and expectations per controller
(:mod:`~bt_assembly.suites.suite`), run in parallel and checked
(:mod:`~bt_assembly.suites.evaluate`: the controllers in :mod:`~bt_assembly.suites.controllers`,
one episode in :mod:`~bt_assembly.suites.episode`, a row's statistics in
:mod:`~bt_assembly.suites.summary` and its expectations in
:mod:`~bt_assembly.suites.expectations`, the per-seed comparison in
:mod:`~bt_assembly.suites.paired`), reported as Markdown, JSON and plots
(:mod:`~bt_assembly.suites.report`) by ``bt-assembly eval`` (:mod:`~bt_assembly.suites.cli`).
"""

from bt_assembly.suites.controllers import CONTROLLERS
from bt_assembly.suites.suite import load_suite
from bt_assembly.suites.suite_model import Suite, SuiteScenario

__all__ = ["CONTROLLERS", "Suite", "SuiteScenario", "load_suite"]
