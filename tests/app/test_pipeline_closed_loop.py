"""Perception in the loop: the camera rendered at the simulated robot's pose every tick."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from avoidance import resolve_params
from datasets.geometry import Clearance, nearest_point_xy
from datasets.scene import load_scene
from perception.params import PerceptionParams
from wallguard.runtime.perceivers import depth_obstacle_source
from wallguard.runtime.session import simulate_perceived
from wallguard.sim import simulate

#: Perception's compiled passes on one thread: on a shared 2-core machine parallel bands
#: make the tests' duration depend on the load (the results are the same).
ONE_THREAD = PerceptionParams(threads=1)


@pytest.fixture(scope="module")
def perceived_runs():
    """Both scenes once, at 160x120 and 15 fps, the RealSense D435 preset with its noise."""
    runs = {}
    for name in ("corridor_doorway", "cluttered_room"):
        scene = load_scene(name)
        params = resolve_params(scene.params)
        result = simulate_perceived(
            scene,
            params,
            perception="depth",
            width=160,
            height=120,
            perception_params=ONE_THREAD,
            profile="paper",
        )
        runs[name] = (scene, result)
    return runs


@pytest.mark.parametrize("name", ["corridor_doorway", "cluttered_room"])
def test_perception_in_the_loop_reaches_the_goal_without_contact(perceived_runs, name):
    _, result = perceived_runs[name]
    summary = result.summary
    assert summary["reached_goal"], summary
    assert not summary["collided"], summary
    assert summary["min_clearance_m"] > 0.02, summary
    # the robot really did perceive: obstacles were tracked on the way
    assert max(len(t.obstacles) for t in result.ticks) >= 2
    assert sum(1 for t in result.ticks if t.obstacles) > len(result.ticks) // 2


def test_in_the_cluttered_room_perceived_obstacles_correct_the_velocity(perceived_runs):
    _, result = perceived_runs["cluttered_room"]
    forces = np.array([float(np.hypot(*t.force)) for t in result.ticks])
    correction = np.array([float(np.hypot(*(t.velocity - t.nominal))) for t in result.ticks])
    assert forces.max() > 0.1
    assert correction.max() > 0.03  # m/s off the operator's nominal velocity
    # the correction comes with the force: none while nothing pushes
    assert correction[forces == 0.0].max(initial=0.0) < correction.max() / 2


def test_the_depth_source_reports_points_on_the_scene_obstacles():
    scene = load_scene("corridor_doorway")
    source = depth_obstacle_source(scene, "realsense-d435", ONE_THREAD, width=160, height=120)
    clearance = Clearance(scene)
    poses = [
        (0.2 * k, 0.0, 0.0) for k in range(12)
    ]  # driving down the corridor at 3 m/s... in steps
    for k, pose in enumerate(poses):
        positions, velocities = source(k / 15.0, pose)
        assert positions.shape == velocities.shape == (len(source.log.obstacles[-1]), 2)
        for p in positions:
            gap = min(float(np.hypot(*(nearest_point_xy(o, p) - p))) for o in scene.obstacles)
            assert gap <= 0.1
    # after the tracks confirm, the doorway ahead is seen
    assert len(source.log.obstacles[-1]) >= 1
    assert math.isfinite(clearance.minimum(*poses[-1][:2]))


def test_the_simulator_with_the_depth_source_stops_before_the_obstacle():
    """``wallguard.sim.simulate(..., obstacles=depth_obstacle_source(...))``: the paper's
    experiment 2 (straight at 0.2 m/s into an obstacle) with the camera instead of the
    exact obstacles."""
    scene = replace(load_scene("paper_exp2"), duration=12.0)
    params = resolve_params(scene.params)
    source = depth_obstacle_source(scene, "realsense-d435", ONE_THREAD, width=160, height=120)
    perceived = simulate(scene, params, obstacles=source, control_period=1 / 15)
    exact = simulate(scene, params)
    assert not perceived.summary["collided"]
    assert perceived.summary["min_clearance_m"] > 0.1
    # it stops about where the exact obstacles stop it
    assert abs(perceived.trajectory[-1, 1] - exact.trajectory[-1, 1]) < 0.1
    assert len(source.log.t) == pytest.approx(12.0 * 15, abs=2)
