"""Evaluation at scale: suites of scenarios, simulated operators, controllers side by
side (the operator alone, a Nav2-style zones baseline, the paper's presets, WallGuard),
metrics with confidence intervals, on one process or on Dask.

Modules: :mod:`~wallguard.evaluation.suite` (suites and the train/test split),
:mod:`~wallguard.evaluation.families` (scenario generators),
:mod:`~wallguard.evaluation.operators` (simulated operators),
:mod:`~wallguard.evaluation.planner` (grid shortest paths),
:mod:`~wallguard.evaluation.zones` (the Nav2 Collision Monitor baseline),
:mod:`~wallguard.evaluation.world` (vectorised scene geometry),
:mod:`~wallguard.evaluation.simulate` (the one adapter to the closed loop),
:mod:`~wallguard.evaluation.metrics`, :mod:`~wallguard.evaluation.runner`,
:mod:`~wallguard.evaluation.report`, :mod:`~wallguard.evaluation.plots`.
"""

from wallguard.evaluation.runner import Task, make_tasks, run_task, run_tasks
from wallguard.evaluation.simulate import ControllerSpec, controller_spec, run_one
from wallguard.evaluation.suite import Scenario, Suite, load_suite

__all__ = [
    "ControllerSpec",
    "Scenario",
    "Suite",
    "Task",
    "controller_spec",
    "load_suite",
    "make_tasks",
    "run_one",
    "run_task",
    "run_tasks",
]
