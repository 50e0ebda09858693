"""Run metrics and their intervals: contacts while moving and at rest, BARN, intervals."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from wallguard.evaluation.families import RobotDefaults, generate
from wallguard.evaluation.metrics import (
    MEAN_FIELDS,
    aggregate,
    barn_score,
    mean_interval,
    wilson_interval,
)
from wallguard.evaluation.simulate import controller_spec, run_one

ROBOT = RobotDefaults(radius=0.17, speed=0.5, max_speed=0.5)


def _walker_into_parked_chair():
    # aimed at the chair's centre from straight ahead: it walks into the chair
    params = {"lateral": 0.0, "bearing": 0.0, "distance": 2.0, "walker_speed": 1.0, "duration": 6.0}
    return generate("parked", np.random.default_rng(0), params, ROBOT, 0.05)


def test_a_walker_walking_into_a_chair_at_rest_is_counted_apart_from_collisions():
    m = run_one(_walker_into_parked_chair(), controller_spec("none"), "path", 0).metrics
    assert m["collision_at_rest"] and not m["collision"]
    assert not m["success"] and not m["timeout"]
    assert m["contact_obstacle"] == "walker"
    assert m["unintended_motion_m"] == 0.0


def test_the_paper_model_moves_a_parked_chair_the_operator_did_not_move():
    m = run_one(_walker_into_parked_chair(), controller_spec("paper-exp1"), "path", 0).metrics
    assert m["unintended_motion_m"] > 0.05
    assert m["intervention"] == 0.0  # nothing was asked, so no share of it was changed


def test_barn_score_is_half_at_best_and_zero_on_failure():
    assert barn_score(True, 1.0, 1.0) == pytest.approx(0.5)  # faster than 2 OT is clipped
    assert barn_score(True, 100.0, 1.0) == pytest.approx(1.0 / 8.0)
    assert barn_score(False, 1.0, 1.0) == 0.0


def test_wilson_interval_brackets_the_rate_and_narrows_with_more_runs():
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and 0.2 < hi < 0.35
    small = wilson_interval(5, 10)
    large = wilson_interval(50, 100)
    assert small[0] < 0.5 < small[1]
    assert large[1] - large[0] < small[1] - small[0]
    # the score interval's defining equation holds at its ends: |p - x| = z sqrt(x(1-x)/n)
    z, p, n = 1.959964, 0.5, 10
    for x in small:
        assert abs(p - x) == pytest.approx(z * math.sqrt(x * (1 - x) / n))


def test_the_mean_interval_covers_the_sample_mean():
    mean, lo, hi = mean_interval([1.0, 2.0, 3.0, 4.0])
    assert lo < mean == 2.5 < hi
    assert math.isnan(mean_interval([1.0])[1])


def test_aggregates_group_rows_and_count_rates():
    rows = [
        {
            "family": "f",
            "controller": c,
            "operator": "path",
            "success": s,
            "collision": not s,
            "collision_at_rest": False,
            "timeout": False,
            **dict.fromkeys(
                MEAN_FIELDS,
                1.0,
            ),
        }
        for c, s in (("a", True), ("a", False), ("b", True))
    ]
    groups = {e["controller"]: e for e in aggregate(rows)}
    assert groups["a"]["n"] == 2 and groups["a"]["success"] == 0.5
    assert groups["b"]["collision"] == 0.0


def test_the_wheelchair_is_evaluated_as_its_rectangle_on_a_differential_drive():
    # issue 14 §8: the evaluation's chair was a 0.33 m disc on a holonomic point mass
    from avoidance.safety import load_profile
    from wallguard.runtime.guarding import footprint_clearances

    chair = RobotDefaults(radius=0.33, speed=0.8, max_speed=1.5, goal_tolerance=0.2)
    params = {"door": 0.9, "door_offset": 0.3}
    scene = generate("doorway", np.random.default_rng(0), params, chair, 0.05)
    scene = replace(scene, duration=6.0)
    out = run_one(scene, controller_spec("wallguard"), "path", 0, profile="wheelchair")
    assert out.robot == "diffdrive"
    rows = out.trajectory
    rectangle = footprint_clearances(scene, load_profile("wheelchair"), rows[:, 1:4], rows[:, 0])
    np.testing.assert_allclose(rows[:, 9], rectangle, atol=1e-12)
    assert out.metrics["min_clearance_m"] == pytest.approx(float(rectangle.min()))
    assert np.ptp(rows[:, 3]) > 0.0  # the base turned (a point mass's heading is the command's)
