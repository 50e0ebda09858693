"""A person walking at the chair: the chair is at rest before they meet, not still moving."""

from pathlib import Path

import numpy as np
import pytest

from avoidance.safety.prediction import (
    MOVING_SPEED,
    stop_horizon,
    walks_into_footprint,
    with_predicted_positions,
)
from avoidance.safety.profile import load_profile
from datasets.scene import load_scene
from wallguard.evaluation.simulate import controller_spec, run_one, scene_path
from wallguard.evaluation.suite import load_suite, resolve_suite


def test_static_points_are_left_as_they_are() -> None:
    points = np.array([[1.0, 0.0], [2.0, 1.0]])
    still = np.array([[0.0, 0.0], [0.5 * MOVING_SPEED, 0.0]])
    assert np.array_equal(with_predicted_positions(points, still, 2.0), points)
    assert np.array_equal(with_predicted_positions(points, np.zeros((0, 2)), 2.0), points)


def test_a_moving_point_is_also_where_it_will_be_after_the_stop() -> None:
    points = np.array([[3.0, 0.0], [0.0, 2.0]])
    velocities = np.array([[-1.2, 0.0], [0.0, 0.0]])
    out = with_predicted_positions(points, velocities, 1.5, samples=3)
    assert out.shape == (5, 2)
    assert np.allclose(out[:2], points)
    assert np.allclose(out[2:], [[3.0 - 0.6, 0.0], [3.0 - 1.2, 0.0], [3.0 - 1.8, 0.0]])


def test_a_walker_whose_path_crosses_the_footprint_holds_the_robot() -> None:
    chair = load_profile("wheelchair")
    pose = (0.0, 0.0, 0.0)
    coming = np.array([[3.0, 0.1]])
    assert walks_into_footprint(chair, pose, coming, np.array([[-1.4, 0.0]]), 2.0)
    assert not walks_into_footprint(chair, pose, coming, np.array([[-1.4, 0.0]]), 1.0)
    passing_wide = np.array([[3.0, 2.0]])
    assert not walks_into_footprint(chair, pose, passing_wide, np.array([[-1.4, 0.0]]), 4.0)
    assert not walks_into_footprint(chair, pose, coming, np.zeros((1, 2)), 4.0)


def test_the_horizon_is_reaction_then_a_comfortable_stop_from_the_commanded_speed() -> None:
    chair = load_profile("wheelchair")
    a, j = chair.limits.comfort_acceleration, chair.limits.comfort_jerk
    assert stop_horizon(chair, 0.8, 0.01) == pytest.approx(
        chair.safety.latency_budget + 0.8 / a + a / j
    )
    assert stop_horizon(chair, 0.8, 0.4) == pytest.approx(0.4 + 0.8 / a + a / j)


@pytest.mark.parametrize("seed", [2, 4])
def test_a_walker_coming_head_on_meets_the_chair_at_rest_if_at_all(
    seed: int, tmp_path: Path
) -> None:
    # regression: with the stopping rule for static points only, the chair was still moving
    # when the walker of the default suite's walker-approaching training seeds 2 and 4
    # reached it (1.2-1.4 m/s, not giving way)
    suite = load_suite(resolve_suite("default"))
    family = next(f for f in suite.families if f.name == "walker-approaching")
    scenario = suite._materialise(family, "train", seed, tmp_path)
    scene = load_scene(scenario.scene_file)
    out = run_one(
        scene,
        controller_spec("wallguard", suite.wallguard_params),
        "path",
        seed,
        profile="wheelchair",
        perception="oracle",
        robot="pointmass",
        path=scene_path(scene),
    )
    assert not out.metrics["collision"], out.metrics
