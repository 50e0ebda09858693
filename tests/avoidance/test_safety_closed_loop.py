"""The safety layer in a small closed loop of the real parts (issue 10 §1-§3).

ImpedanceController (the paper's model) -> SafetyLayer -> a point mass that moves at the
commanded velocity (the paper's robot), with exact nearest points of circular obstacles
computed from the footprint. The point mass carries the profile's footprint, its heading
following the operator's command at most at the layer's yaw-rate limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from impedance_strategies import any_valid_params

from avoidance import (
    ImpedanceController,
    ImpedanceParams,
    RobotProfile,
    SafetyLayer,
    SafetyRequest,
    load_profile,
    model_points,
    preset,
    safety_summary,
)
from avoidance.safety import stopping_distance

DT = 0.05  # a 20 Hz camera


@dataclass
class Run:
    """A closed-loop run: per period t, command, output, emergency, clearance, position."""

    t: np.ndarray
    command: np.ndarray
    output: np.ndarray
    emergency: np.ndarray
    clearance: np.ndarray
    position: np.ndarray

    def summary(self) -> dict[str, float | int]:
        return safety_summary(self.t, self.command, self.output, self.emergency)


def nearest_points(profile: RobotProfile, pose, circles: np.ndarray):
    """Exact nearest points of circles (cx, cy, r) to the footprint, and the clearances."""
    centres, radii = circles[:, :2], circles[:, 2]
    distance, boundary, _ = profile.footprint.nearest(pose, centres)
    towards = boundary - centres
    length = np.hypot(*towards.T)
    length = np.where(length > 0, length, 1.0)
    return centres + radii[:, None] * towards / length[:, None], distance - radii


def front_distance(profile: RobotProfile) -> float:
    """Metres from the rotation centre to the footprint's front."""
    return 5.0 - float(profile.footprint.signed_distance((0.0, 0.0, 0.0), [[5.0, 0.0]])[0])


def drive(
    profile: RobotProfile,
    params: ImpedanceParams,
    circles,
    commands,
    *,
    duration: float = 4.0,
    start=(0.0, 0.0),
    moving: bool = False,
    obstacle_velocity=(0.0, 0.0),
    seen_sectors=None,
) -> Run:
    """Drive ``commands`` (a list of (t_from, (vx, vy))) through model, layer, point mass."""
    circles = np.array(circles, dtype=np.float64).reshape(-1, 3)
    v_obs = np.asarray(obstacle_velocity, dtype=np.float64)
    schedule = [(t0, np.asarray(c, dtype=np.float64)) for t0, c in commands]
    first = profile.clip_command(schedule[0][1])
    v0 = first if moving else np.zeros(2)
    speed_limit = profile.limits.max_speed
    controller = ImpedanceController(params, initial_velocity=v0, speed_limit=speed_limit)
    layer = SafetyLayer(profile)
    layer.reset(v0)
    xy = np.array(start, dtype=np.float64)
    theta = math.atan2(first[1], first[0]) if np.hypot(*first) > 0 else 0.0
    rows = []
    omega_max = math.inf
    for k in range(round(duration / DT)):
        t = k * DT
        command = profile.clip_command([c for t0, c in schedule if t0 <= t + 1e-9][-1])
        if np.hypot(*command) > 0:
            # the heading follows the command, as fast as the layer lets it turn
            turn = math.remainder(math.atan2(command[1], command[0]) - theta, math.tau)
            limit = min(omega_max, profile.limits.max_angular_speed) * DT
            theta += max(-limit, min(limit, turn))
        pose = (float(xy[0]), float(xy[1]), theta)
        points, clearance = nearest_points(profile, pose, circles)
        virtual = model_points(profile.footprint, pose, points, profile.reference_radius)
        result = controller.step(
            xy, virtual, command, DT, obstacle_velocities=np.tile(v_obs, (len(points), 1))
        )
        decision = layer.step(
            SafetyRequest(
                dt=DT,
                pose=pose,
                operator_velocity=command,
                model_velocity=result.velocity,
                obstacles_world=points,
                latency=DT,
                seen_sectors=seen_sectors,
            )
        )
        omega_max = decision.max_angular_speed
        rows.append((t, *command, *decision.velocity, decision.emergency, clearance.min(), *xy))
        xy = xy + DT * decision.velocity
        circles[:, :2] += DT * v_obs
    a = np.array(rows)
    return Run(a[:, 0], a[:, 1:3], a[:, 3:5], a[:, 5].astype(bool), a[:, 6], a[:, 7:9])


# -- §1: no contact whatever the impedance parameters -----------------------------------


circle = st.tuples(st.floats(-1.5, 3.5), st.floats(-2.0, 2.0), st.floats(0.05, 0.5))
command = st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))


@pytest.mark.parametrize("profile_name", ["create2", "wheelchair"])
@settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)
@given(
    params=any_valid_params(),
    circles=st.lists(circle, min_size=1, max_size=5),
    first=command,
    second=command,
)
def test_any_parameters_any_obstacles_any_command_never_make_contact(
    profile_name, params, circles, first, second
):
    profile = load_profile(profile_name)
    circles = np.array(circles)
    _, clearance = nearest_points(profile, (0.0, 0.0, math.atan2(first[1], first[0])), circles)
    assume(clearance.min() >= profile.safety.stop_margin + 0.01)  # a start outside the margin
    # the command changes half-way: the chair turns towards the new one
    run = drive(profile, params, circles, [(0.0, first), (2.0, second)], duration=4.0)
    assert run.clearance.min() > 0.0
    # with exact obstacles and a valid start, the stop margin itself holds (less the
    # most a turn may eat of it)
    assert run.clearance.min() >= profile.safety.stop_margin * 0.75 - 1e-9


HEAD_ON_SPEEDS = [0.3, 0.6, 0.8, 1.0, 1.5]


@pytest.mark.parametrize("profile_name", ["create2", "wheelchair"])
@pytest.mark.parametrize("preset_name", ["paper-exp1", "paper-exp2"])
@pytest.mark.parametrize("speed", HEAD_ON_SPEEDS)
def test_both_paper_presets_head_on_stop_before_the_pillar_comfortably(
    profile_name, preset_name, speed
):
    # the measurement: exp-1 alone hit the pillar at 0.6 m/s (clearance -0.026 m)
    profile = load_profile(profile_name)
    front = front_distance(profile)
    pillar = [(front + 2.5 + 0.15, 0.0, 0.15)]  # 2.5 m ahead: room for a comfortable stop
    duration = 2.5 / min(speed, profile.limits.max_speed) + 2.0
    run = drive(
        profile, preset(preset_name), pillar, [(0.0, (speed, 0.0))], duration=duration, moving=True
    )
    figures = run.summary()
    assert run.clearance.min() >= profile.safety.stop_margin - 1e-9
    assert figures["emergency_time_s"] == 0.0  # there was room: comfortable braking did it
    assert figures["comfort_max_accel_mps2"] <= profile.limits.comfort_acceleration + 1e-9
    # a stop behind a cap that moves until the last period can exceed the jerk limit in that
    # one period (the discrete landing); nowhere else
    assert figures["comfort_max_jerk_mps3"] <= 1.25 * profile.limits.comfort_jerk
    assert figures["unintended_motion_m"] == 0.0
    assert np.all(run.output[:, 0] >= 0.0)  # never backwards


def test_the_stop_margin_is_where_the_robot_comes_to_rest_head_on():
    profile = load_profile("wheelchair")
    pillar = [(0.80 + 2.5 + 0.15, 0.0, 0.15)]
    run = drive(profile, preset("paper-exp1"), pillar, [(0.0, (1.5, 0.0))], duration=6.0)
    assert np.hypot(*run.output[-1]) < 1e-3
    assert run.clearance[-1] == pytest.approx(profile.safety.stop_margin, abs=0.02)


def test_an_obstacle_inside_the_comfortable_distance_brakes_as_an_emergency_without_contact():
    # a pillar 0.45 m ahead of the chair at 1.5 m/s: a comfortable stop needs 1.8 m
    profile = load_profile("wheelchair")
    pillar = [(0.80 + 0.45 + 0.15, 0.0, 0.15)]
    run = drive(profile, preset("paper-exp1"), pillar, [(0.0, (1.5, 0.0))], moving=True)
    figures = run.summary()
    assert run.emergency.any() and figures["emergency_events"] >= 1
    assert run.clearance.min() > 0.0
    # braking harder than comfort, never harder than the profile's emergency deceleration
    # except where the obstacle was already too close for it (a sudden appearance)
    decel = -np.diff(np.hypot(*run.output.T)) / DT
    too_close = stopping_distance(1.5, 0.15, 2.0) > 0.45
    assert too_close or decel.max() <= profile.limits.emergency_deceleration + 1e-6


# -- §2: no motion the operator did not ask for -----------------------------------------


@pytest.mark.parametrize("preset_name", ["paper-exp1", "paper-exp2"])
def test_a_parked_robot_stays_put_when_a_person_walks_up_to_it(preset_name):
    # the paper's model pushes it backwards at the person's 0.2 m/s, where the camera is blind
    profile = load_profile("create2")
    person = [(1.5, 0.0, 0.2)]
    run = drive(
        profile,
        preset(preset_name),
        person,
        [(0.0, (0.0, 0.0))],
        duration=5.0,
        obstacle_velocity=(-0.2, 0.0),
    )
    np.testing.assert_array_equal(run.output, 0.0)
    assert run.summary()["unintended_motion_m"] == 0.0


def test_yield_moves_away_only_into_space_the_sensors_see():
    person = [(1.2, 0.0, 0.2)]
    walking = {"duration": 4.0, "obstacle_velocity": (-0.2, 0.0)}
    profile = load_profile("create2")
    yielding = replace(profile, safety=replace(profile.safety, yield_=True))
    # one forward camera: backwards is unseen, so the robot does not yield
    front_only = drive(yielding, preset("paper-exp1"), person, [(0.0, (0.0, 0.0))], **walking)
    np.testing.assert_array_equal(front_only.output, 0.0)
    # a rear scanner too (the union of both views): now it steps back from the person
    all_round = np.array([[-math.pi, math.pi]])
    both = drive(
        yielding,
        preset("paper-exp1"),
        person,
        [(0.0, (0.0, 0.0))],
        seen_sectors=all_round,
        **walking,
    )
    assert both.output[:, 0].min() < -0.05
    assert np.all(both.output[:, 0] <= 1e-12)


@pytest.mark.parametrize("profile_name", ["create2", "wheelchair"])
def test_releasing_the_command_stops_within_the_comfortable_distance_plus_latency(profile_name):
    # issue 10: with the exp-1 wall 0.59 m ahead the paper's inertia carried it 0.37 m on
    profile = load_profile(profile_name)
    speed = min(0.6, profile.limits.max_speed)
    # 0.59 m ahead of the front when the command is released at t = 0.5 s
    obstacle = [(front_distance(profile) + 0.5 * speed + 0.59 + 0.15, 0.0, 0.15)]
    run = drive(
        profile,
        preset("paper-exp1"),
        obstacle,
        [(0.0, (speed, 0.0)), (0.5, (0.0, 0.0))],
        duration=3.0,
        moving=True,
    )
    released = np.flatnonzero(run.t >= 0.5)[0]
    v = float(np.hypot(*run.output[released - 1]))
    travelled = float(np.hypot(*(run.position[-1] - run.position[released])))
    lim = profile.limits
    latency = profile.safety.latency_budget
    # v T + v^2 / (2 a) + v a / (2 j): the jerk ramp adds the last term (S-curve in and out)
    bound = float(stopping_distance(v, latency, lim.comfort_acceleration, lim.comfort_jerk))
    assert v == pytest.approx(speed, abs=1e-6)
    assert np.hypot(*run.output[-1]) == 0.0
    assert travelled <= bound
    # and no sooner than a comfortable stop allows: it is a ramp, not a wall
    assert travelled >= v * v / (2 * lim.comfort_acceleration)
    figures = run.summary()
    assert figures["unintended_motion_m"] == 0.0
    assert figures["comfort_max_accel_mps2"] <= lim.comfort_acceleration + 1e-9


# -- §3: comfort -------------------------------------------------------------------------


def test_the_jump_when_an_obstacle_leaves_the_outer_wall_does_not_reach_the_output():
    # passing a post beside the path with exp-1 (M_e = 0): the model's velocity jumps back
    # to the command when the post leaves the 0.6 m wall (39 m/s^2 in the paper's demo)
    profile = load_profile("create2")
    post = [(1.5, 0.45, 0.05)]
    params = preset("paper-exp1")
    run = drive(profile, params, post, [(0.0, (0.4, 0.0))], duration=7.0, moving=True)
    figures = run.summary()
    assert run.clearance.min() > 0.0
    assert run.position[-1, 0] > 2.2  # it got past the post
    assert figures["emergency_time_s"] == 0.0
    assert figures["comfort_max_accel_mps2"] <= profile.limits.comfort_acceleration + 1e-9
    assert figures["comfort_max_jerk_mps3"] <= 1.25 * profile.limits.comfort_jerk
