"""Simulated operators and the grid planner behind the `path` operator."""

from __future__ import annotations

import math

import numpy as np

from wallguard.evaluation.families import RobotDefaults, generate
from wallguard.evaluation.operators import NoiseParams, make_operator, noise_schedule
from wallguard.evaluation.simulate import controller_spec, run_one, scene_path

ROBOT = RobotDefaults(radius=0.17, speed=0.5, max_speed=0.5)


def _cup(duration=20.0):
    return generate(
        "dead_end", np.random.default_rng(0), {"cup_x": 2.5, "duration": duration}, ROBOT, 0.1
    )


def test_the_path_operator_goes_round_the_dead_end_that_traps_the_straight_one():
    scene = _cup()
    path = scene_path(scene)
    straight = run_one(scene, controller_spec("paper-exp1"), "straight", 0, path=path).metrics
    around = run_one(scene, controller_spec("none"), "path", 0, path=path).metrics
    assert not straight["success"]  # the potential-field trap: straight into the cup
    assert around["success"] and around["min_clearance_m"] > 0.0
    assert around["path_length_m"] > math.dist((scene.robot.x, scene.robot.y), scene.robot.goal)


def test_the_noisy_operator_is_seeded_and_has_swerves_bursts_and_silences():
    scene = _cup(duration=120.0)
    path = scene_path(scene)
    pose = (0.0, 0.0, 0.0)
    times = np.arange(0.0, 120.0, 0.05)

    def commands(seed):
        op = make_operator("noisy", scene, seed, path=path)
        return np.array([op.nominal(float(t), pose) for t in times])

    a, b, c = commands(1), commands(1), commands(2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    plain = make_operator("path", scene, 1, path=path).nominal(0.0, pose)
    speeds = np.hypot(a[:, 0], a[:, 1])
    headings = np.arctan2(a[:, 1], a[:, 0])
    assert (speeds == 0.0).any()  # moments of no command
    assert speeds.max() > 1.2 * np.hypot(*plain)  # speed bursts
    assert np.abs(headings[speeds > 0] - math.atan2(plain[1], plain[0])).max() > math.radians(15)


def test_noise_events_follow_their_rates():
    params = NoiseParams(
        swerve_rate=0.5, burst_rate=0.0, dropout_rate=0.0, swerve_duration=(0.1, 0.1)
    )
    events = noise_schedule(params, 2000.0, seed=7)
    assert {e.kind for e in events} == {"swerve"}
    # a Poisson process of 0.5 /s (less the events' own length) over 2000 s
    assert 900 < len(events) < 1100
