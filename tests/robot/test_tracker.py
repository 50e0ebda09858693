"""Eqs. 11-13 tracker, the differential drive and the wheel limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot import (
    DiffDriveParams,
    DiffDriveRobot,
    ParameterError,
    Tracker,
    TrackerParams,
    limit_wheel_accel,
    saturate_wheels,
    wrap_angle,
)

NO_RAMP = TrackerParams(max_wheel_accel=math.inf, k_td=0.0)


def _simulate(
    tracker: Tracker,
    robot: DiffDriveRobot,
    velocity,  # (t, pose) -> (vx, vy)
    duration: float,
    dt: float = 0.01,
) -> list[tuple[float, float, float]]:
    poses = []
    t = 0.0
    while t < duration:
        pose = robot.state.pose
        v_left, v_right = tracker.wheel_speeds(pose, velocity(t, pose), dt)
        robot.step(v_left, v_right, dt)
        t += dt
        poses.append(robot.state.pose)
    return poses


# ---------------------------------------------------------------- limits


@settings(max_examples=200, derandomize=True)
@given(
    st.floats(-5, 5, allow_nan=False),
    st.floats(-5, 5, allow_nan=False),
    st.floats(0.01, 1.0),
)
def test_saturation_keeps_the_curvature_and_the_bound(v_left, v_right, limit):
    left, right = saturate_wheels(v_left, v_right, limit)
    assert max(abs(left), abs(right)) <= limit * (1 + 1e-12)
    # the same ratio: left * v_right == right * v_left
    assert left * v_right == pytest.approx(right * v_left, abs=1e-12)
    if max(abs(v_left), abs(v_right)) <= limit:
        assert (left, right) == (v_left, v_right)


def test_clipping_each_wheel_would_change_the_curvature_but_scaling_does_not():
    left, right = saturate_wheels(0.8, 0.4, 0.5)
    assert (left, right) == pytest.approx((0.5, 0.25))
    clipped = (min(0.8, 0.5), min(0.4, 0.5))
    assert clipped[1] / clipped[0] != pytest.approx(0.4 / 0.8)


@settings(max_examples=200, derandomize=True)
@given(
    st.tuples(st.floats(-1, 1), st.floats(-1, 1)),
    st.tuples(st.floats(-1, 1), st.floats(-1, 1)),
    st.floats(0.1, 5.0),
    st.floats(0.001, 0.1),
)
def test_accel_limit_bounds_each_change_and_moves_both_wheels_proportionally(prev, cmd, accel, dt):
    left, right = limit_wheel_accel(prev, cmd, accel, dt)
    assert abs(left - prev[0]) <= accel * dt + 1e-12
    assert abs(right - prev[1]) <= accel * dt + 1e-12
    # the same fraction of the requested change on both wheels
    d_cmd = (cmd[0] - prev[0], cmd[1] - prev[1])
    d_out = (left - prev[0], right - prev[1])
    assert d_out[0] * d_cmd[1] == pytest.approx(d_out[1] * d_cmd[0], abs=1e-12)


# ---------------------------------------------------------------- differential drive


def test_diffdrive_drives_straight_and_turns_in_place():
    robot = DiffDriveRobot(DiffDriveParams(max_wheel_accel=math.inf))
    for _ in range(100):
        robot.step(0.3, 0.3, 0.01)
    assert robot.state.pose == pytest.approx((0.3, 0.0, 0.0), abs=1e-12)
    robot.reset()
    for _ in range(100):
        robot.step(-0.1, 0.1, 0.01)
    assert robot.state.x == pytest.approx(0.0, abs=1e-12)
    assert robot.state.theta == pytest.approx(2 * 0.1 / 0.235, abs=1e-12)


def test_diffdrive_follows_the_exact_arc():
    robot = DiffDriveRobot(DiffDriveParams(max_wheel_accel=math.inf))
    v_left, v_right = 0.2, 0.3
    for _ in range(50):
        robot.step(v_left, v_right, 0.02)
    omega = (v_right - v_left) / 0.235
    radius = 0.5 * (v_left + v_right) / omega
    angle = omega * 1.0
    assert robot.state.x == pytest.approx(radius * math.sin(angle), abs=1e-12)
    assert robot.state.y == pytest.approx(radius * (1 - math.cos(angle)), abs=1e-12)
    assert robot.state.theta == pytest.approx(angle, abs=1e-12)


def test_diffdrive_saturates_both_wheels_together_and_ramps():
    robot = DiffDriveRobot(DiffDriveParams(max_wheel_speed=0.5, max_wheel_accel=1.0))
    state = robot.step(1.0, 0.5, 0.1)
    # saturated to (0.5, 0.25), then 0.1 s at 1 m/s^2: a change of at most 0.1
    assert (state.v_left, state.v_right) == pytest.approx((0.1, 0.05))
    for _ in range(20):
        state = robot.step(1.0, 0.5, 0.1)
    assert (state.v_left, state.v_right) == pytest.approx((0.5, 0.25))


def test_diffdrive_refuses_nan_commands_and_bad_steps():
    robot = DiffDriveRobot()
    with pytest.raises(ParameterError, match="finite"):
        robot.step(float("nan"), 0.0, 0.01)
    with pytest.raises(ParameterError, match="dt"):
        robot.step(0.0, 0.0, 0.0)
    with pytest.raises(ParameterError, match="max_wheel_speed"):
        DiffDriveParams(max_wheel_speed=-1.0)


def test_diffdrive_state_converts_to_the_shared_robot_state():
    robot = DiffDriveRobot(DiffDriveParams(max_wheel_accel=math.inf), pose=(1.0, 2.0, math.pi / 2))
    robot.step(0.2, 0.2, 0.01)
    state = robot.state.to_robot_state(0.235)
    assert (state.vx, state.vy, state.omega) == pytest.approx((0.0, 0.2, 0.0), abs=1e-12)


# ---------------------------------------------------------------- tracker: eqs. 11-13


def test_target_to_the_left_turns_the_robot_left():
    tracker = Tracker(NO_RAMP)
    v_left, v_right = tracker.wheel_speeds((0.0, 0.0, 0.0), (0.2, 0.2), 0.01)
    assert v_right > v_left  # counter-clockwise yaw
    robot = DiffDriveRobot(NO_RAMP.drive_params())
    tracker.reset()
    _simulate(tracker, robot, lambda t, p: (0.0, 0.2), 1.0)
    assert robot.state.theta > 0.5
    assert robot.state.y > 0.0


def test_target_to_the_right_turns_the_robot_right():
    tracker = Tracker(NO_RAMP)
    v_left, v_right = tracker.wheel_speeds((0.0, 0.0, 0.0), (0.2, -0.2), 0.01)
    assert v_left > v_right


def test_wheel_speeds_equal_the_papers_eqs_11_to_13_with_theta_measured_clockwise():
    p = TrackerParams(k_v=1.7, k_t=0.4, k_td=0.05, max_wheel_accel=math.inf, steer_speed=0.0)
    tracker = Tracker(p)
    pose = (1.0, -0.5, 0.3)
    velocities = [(0.2, 0.05), (0.2, 0.052)]
    dt = 0.02
    previous_cw = None
    for velocity in velocities:
        v_left, v_right = tracker.wheel_speeds(pose, velocity, dt)
        # the paper's quantities, with theta_T clockwise-positive
        l_t = math.hypot(*velocity) * p.lookahead_time
        theta_cw = -wrap_angle(math.atan2(velocity[1], velocity[0]) - pose[2])
        rate_cw = 0.0 if previous_cw is None else (theta_cw - previous_cw) / dt
        previous_cw = theta_cw
        dv = p.k_t * theta_cw + p.k_td * rate_cw  # eq. 13
        assert v_left == pytest.approx(p.k_v * l_t + dv)  # eq. 11
        assert v_right == pytest.approx(p.k_v * l_t - dv)  # eq. 12


def test_facing_the_target_the_robot_drives_at_the_commanded_speed():
    tracker = Tracker(NO_RAMP)  # k_v = 1 / lookahead_time
    assert tracker.wheel_speeds(
        (0.0, 0.0, 0.7), (0.3 * math.cos(0.7), 0.3 * math.sin(0.7)), 0.01
    ) == (
        pytest.approx(0.3),
        pytest.approx(0.3),
    )


def test_tracker_saturation_keeps_the_turn_and_the_speed_limit():
    p = TrackerParams(max_wheel_accel=math.inf, k_td=0.0, steer_speed=0.0)
    tracker = Tracker(p)
    v_left, v_right = tracker.wheel_speeds((0.0, 0.0, 0.0), (2.0, 0.6), 0.01)
    theta = math.atan2(0.6, 2.0)
    forward = p.k_v * math.hypot(2.0, 0.6) * p.lookahead_time
    raw = (forward - p.k_t * theta, forward + p.k_t * theta)
    assert max(abs(v_left), abs(v_right)) == pytest.approx(0.5)
    assert v_right / v_left == pytest.approx(raw[1] / raw[0])


def test_tracker_output_respects_the_acceleration_limit():
    p = TrackerParams(max_wheel_accel=0.8)
    tracker = Tracker(p)
    previous = (0.0, 0.0)
    for k in range(50):
        velocity = (0.4, 0.4 * math.sin(k))  # a jumpy command
        out = tracker.wheel_speeds((0.0, 0.0, 0.0), velocity, 0.02)
        assert abs(out[0] - previous[0]) <= 0.8 * 0.02 + 1e-12
        assert abs(out[1] - previous[1]) <= 0.8 * 0.02 + 1e-12
        assert max(abs(out[0]), abs(out[1])) <= 0.5 + 1e-12
        previous = out


def test_zero_velocity_stops_the_robot_without_turning():
    p = TrackerParams(max_wheel_accel=math.inf, steer_speed=0.0)
    tracker = Tracker(p)
    tracker.wheel_speeds((0.0, 0.0, 0.0), (0.0, 0.3), 0.01)
    assert tracker.wheel_speeds((0.0, 0.0, 0.0), (0.0, 0.0), 0.01) == (0.0, 0.0)


def test_steering_fades_out_as_the_commanded_speed_vanishes():
    tracker = Tracker(TrackerParams(max_wheel_accel=math.inf, steer_speed=0.05))
    v_left, v_right = tracker.wheel_speeds((0.0, 0.0, 0.0), (0.0, 0.001), 0.01)
    # a 1 mm/s sideways command must not spin the robot at k_t * 90 deg
    assert abs(v_right - v_left) < 0.05 * 2 * 0.5 * math.pi / 2


def test_a_velocity_behind_the_robot_backs_it_off_instead_of_turning_around():
    tracker = Tracker(NO_RAMP)
    v_left, v_right = tracker.wheel_speeds((0.0, 0.0, 0.0), (-0.1, 0.0), 0.01)
    assert v_left == pytest.approx(-0.1) and v_right == pytest.approx(-0.1)
    assert tracker.last_target is not None and tracker.last_target.reversing


def test_without_reverse_the_paper_form_drives_forward_and_turns_toward_the_target():
    p = TrackerParams(max_wheel_accel=math.inf, k_td=0.0, reverse=False)
    tracker = Tracker(p)
    v_left, v_right = tracker.wheel_speeds((0.0, 0.0, 0.0), (-0.1, 0.01), 0.01)
    assert v_left + v_right > 0  # K_v L_T > 0 always
    assert v_right > v_left  # the target is behind and slightly left: turn left


def test_driving_direction_has_hysteresis_around_ninety_degrees():
    tracker = Tracker(NO_RAMP)  # hysteresis 0.35 rad
    pose = (0.0, 0.0, 0.0)
    at = lambda deg: (0.2 * math.cos(math.radians(deg)), 0.2 * math.sin(math.radians(deg)))  # noqa: E731
    tracker.wheel_speeds(pose, at(100), 0.01)
    assert not tracker.last_target.reversing
    tracker.wheel_speeds(pose, at(120), 0.01)
    assert tracker.last_target.reversing
    tracker.wheel_speeds(pose, at(80), 0.01)  # within the band: keeps reversing
    assert tracker.last_target.reversing
    tracker.wheel_speeds(pose, at(60), 0.01)
    assert not tracker.last_target.reversing


def test_tracking_a_straight_line_converges_to_its_heading_and_speed():
    p = TrackerParams()
    tracker = Tracker(p)
    robot = DiffDriveRobot(p.drive_params(), pose=(0.0, 0.0, 0.6))
    _simulate(tracker, robot, lambda t, pose: (0.3, 0.0), 4.0)
    assert abs(robot.state.theta) < math.radians(1.0)
    assert robot.state.speed == pytest.approx(0.3, abs=0.005)


def test_tracking_a_circle_keeps_its_radius():
    p = TrackerParams()
    tracker = Tracker(p)
    speed, radius = 0.25, 0.8
    omega = speed / radius
    robot = DiffDriveRobot(p.drive_params(), pose=(0.0, 0.0, 0.0))
    poses = _simulate(
        tracker,
        robot,
        lambda t, pose: (speed * math.cos(omega * t), speed * math.sin(omega * t)),
        12.0,
    )
    xy = np.array([(x, y) for x, y, _ in poses[len(poses) // 2 :]])  # after the transient
    # algebraic circle fit: x^2 + y^2 = 2 cx x + 2 cy y + c
    a = np.column_stack([2 * xy[:, 0], 2 * xy[:, 1], np.ones(len(xy))])
    (cx, cy, c), *_ = np.linalg.lstsq(a, (xy**2).sum(axis=1), rcond=None)
    fitted = math.sqrt(c + cx**2 + cy**2)
    assert fitted == pytest.approx(radius, rel=0.01)
    residual = np.hypot(xy[:, 0] - cx, xy[:, 1] - cy) - fitted
    assert np.abs(residual).max() < 0.005


def test_a_goal_seeking_velocity_field_brings_the_robot_to_the_goal():
    p = TrackerParams()
    tracker = Tracker(p)
    robot = DiffDriveRobot(p.drive_params(), pose=(0.0, 0.0, math.pi / 2))
    goal = (2.0, -1.0)

    def toward(t, pose):
        dx, dy = goal[0] - pose[0], goal[1] - pose[1]
        d = math.hypot(dx, dy)
        v = min(0.4, d)  # slow down in the last 0.4 m
        return (v * dx / d, v * dy / d) if d > 1e-9 else (0.0, 0.0)

    _simulate(tracker, robot, toward, 15.0)
    assert math.hypot(robot.state.x - goal[0], robot.state.y - goal[1]) < 0.02


def test_reset_forgets_the_previous_output_and_direction():
    tracker = Tracker(TrackerParams(max_wheel_accel=1.0))
    for _ in range(20):
        tracker.wheel_speeds((0.0, 0.0, 0.0), (-0.3, 0.0), 0.05)
    tracker.reset()
    out = tracker.wheel_speeds((0.0, 0.0, 0.0), (0.3, 0.0), 0.05)
    assert out == pytest.approx((0.05, 0.05))  # ramping up from rest, forward


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"k_v": 0.0}, "k_v must be a finite number > 0"),
        ({"k_t": float("nan")}, "k_t"),
        ({"k_td": -1.0}, "k_td must be a finite number >= 0"),
        ({"lookahead_time": 0.0}, "lookahead_time"),
        ({"max_wheel_accel": 0.0}, "max_wheel_accel"),
        ({"reverse_hysteresis": 2.0}, "reverse_hysteresis"),
    ],
)
def test_tracker_params_name_the_bad_field(kwargs, fragment):
    with pytest.raises(ParameterError, match=fragment):
        TrackerParams(**kwargs)


def test_tracker_refuses_non_finite_inputs():
    tracker = Tracker()
    with pytest.raises(ParameterError, match="target_velocity"):
        tracker.wheel_speeds((0.0, 0.0, 0.0), (float("nan"), 0.0), 0.01)
    with pytest.raises(ParameterError, match="dt"):
        tracker.wheel_speeds((0.0, 0.0, 0.0), (0.1, 0.0), -0.01)
