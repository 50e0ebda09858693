"""The safety layer one period at a time: intent (§2), the stopping rule (§1), comfort (§3)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from avoidance import SafetyLayer, SafetyRequest, load_profile
from avoidance.safety import (
    VelocityGuard,
    admissible_speed,
    in_sectors,
    speed_cap,
    stopping_distance,
)
from avoidance.safety.motion import CHECK_SPACING

CREATE2 = load_profile("create2")
CHAIR = load_profile("wheelchair")
DT = 0.05


def request(operator, model, obstacles=(), pose=(0.0, 0.0, 0.0), **kwargs) -> SafetyRequest:
    return SafetyRequest(
        dt=kwargs.pop("dt", DT),
        pose=pose,
        operator_velocity=np.asarray(operator, dtype=np.float64),
        model_velocity=np.asarray(model, dtype=np.float64),
        obstacles_world=np.asarray(obstacles, dtype=np.float64).reshape(-1, 2),
        **kwargs,
    )


def steady(profile, velocity) -> SafetyLayer:
    layer = SafetyLayer(profile)
    layer.reset(velocity)
    return layer


def test_the_layer_is_a_velocity_guard():
    guard: VelocityGuard = SafetyLayer(CREATE2)
    assert guard.step(request((0.2, 0.0), (0.2, 0.0))).reason in ("free", "comfort")


# -- §2 -----------------------------------------------------------------------------------


def test_zero_command_gives_zero_output_whatever_the_model_says():
    layer = SafetyLayer(CREATE2)
    for model in [(-0.2, 0.0), (0.0, 0.3), (0.4, 0.1)]:
        decision = layer.step(request((0.0, 0.0), model))
        np.testing.assert_array_equal(decision.velocity, [0.0, 0.0])
        assert decision.reason == "intent"


@settings(max_examples=150, deadline=None)
@given(
    st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)),
    st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)),
)
def test_the_output_is_never_faster_than_the_command_nor_against_it(command, model):
    # steady at the command (comfort does not lag), nothing in sight, all-round view
    command = CREATE2.clip_command(command)
    layer = steady(CREATE2, command)
    sectors = np.array([[-math.pi, math.pi]])
    out = layer.step(request(command, model, seen_sectors=sectors)).velocity
    speed = float(np.hypot(*command))
    assert np.hypot(*out) <= speed + 1e-9
    if speed > 0:
        assert out @ command >= -1e-12


def test_the_model_may_steer_sideways_only_as_far_as_the_camera_sees():
    # command straight ahead, model wants 80 deg to the left: the D435 sees +-43.5 deg
    layer = steady(CREATE2, (0.3, 0.0))
    model = 0.3 * np.array([math.cos(math.radians(80)), math.sin(math.radians(80))])
    for _ in range(40):  # long enough for the comfort limiter to settle
        out = layer.step(request((0.3, 0.0), model)).velocity
    bearing = math.degrees(math.atan2(out[1], out[0]))
    assert 0.0 < bearing <= 43.5 + 1e-9
    # the along-command part is the model's, only the sideways part was shortened
    assert out[0] == pytest.approx(model[0], abs=0.02)


def test_the_operators_own_direction_needs_no_sensor():
    # reversing is the operator's request: allowed although the forward camera cannot see it
    layer = steady(CREATE2, (-0.2, 0.0))
    out = layer.step(request((-0.2, 0.0), (-0.2, 0.0))).velocity
    np.testing.assert_allclose(out, [-0.2, 0.0])


def test_yield_never_moves_backwards_with_one_forward_camera():
    yielding = replace(CREATE2, safety=replace(CREATE2.safety, yield_=True))
    layer = SafetyLayer(yielding)
    out = layer.step(request((0.0, 0.0), (-0.2, 0.05))).velocity
    np.testing.assert_array_equal(out, [0.0, 0.0])
    # into seen space (ahead and to the side, inside the view) it may move
    layer = SafetyLayer(yielding)
    for _ in range(20):
        out = layer.step(request((0.0, 0.0), (0.1, 0.05))).velocity
    assert out[0] > 0.0 and out[1] > 0.0


def test_seen_sectors_wrap_around_and_can_cover_everything():
    sectors = np.array([[3.0, -3.0]])  # behind, across +-pi
    assert in_sectors([math.pi, -math.pi, 3.1], sectors).all()
    assert not in_sectors([0.0, 1.0], sectors).any()
    assert in_sectors([0.0, 2.0, -2.5], np.array([[-math.pi, math.pi]])).all()
    assert not in_sectors([0.0], np.zeros((0, 2))).any()


# -- §1 -----------------------------------------------------------------------------------


def test_stopping_distance_and_admissible_speed_are_inverse():
    speeds = np.linspace(0.0, 2.0, 21)
    for jerk in (math.inf, 2.0):
        d = stopping_distance(speeds, 0.15, 1.0, jerk)
        np.testing.assert_allclose(admissible_speed(d, 0.15, 1.0, jerk), speeds, atol=1e-12)
    # the jerk ramp adds v a / (2 j): 0.6 m/s at 1 m/s^2 and 2 m/s^3 -> 0.15 m
    assert stopping_distance(0.6, 0.0, 1.0, 2.0) == pytest.approx(0.18 + 0.15)
    assert admissible_speed(-0.1, 0.1, 1.0) == 0.0


def test_only_points_the_motion_closes_on_limit_its_speed():
    normals = np.array([[1.0, 0.0], [-1.0, 0.0]])  # one ahead, one behind
    free = np.array([0.5, 0.01])
    cap_ahead = speed_cap(np.array([1.0, 0.0]), free, normals, 0.1, 1.0)
    assert cap_ahead == pytest.approx(float(admissible_speed(0.5, 0.1, 1.0)))
    # moving at 60 deg to the normal, only half the path closes the gap: a longer path
    oblique = np.array([0.5, math.sqrt(3) / 2])
    assert speed_cap(oblique, free, normals, 0.1, 1.0) == pytest.approx(
        float(admissible_speed(1.0, 0.1, 1.0))
    )
    assert speed_cap(np.array([0.0, 1.0]), free, normals, 0.1, 1.0) == math.inf


def test_a_robot_touching_its_stop_margin_may_still_back_away_or_slide_along():
    wall = [[0.17 + 0.04, 0.0]]  # 4 cm ahead: inside the 5 cm margin
    sectors = np.array([[-math.pi, math.pi]])
    for command, free in [((0.2, 0.0), False), ((-0.2, 0.0), True), ((0.0, 0.2), True)]:
        layer = steady(CREATE2, command)
        out = layer.step(request(command, command, wall, seen_sectors=sectors)).velocity
        assert bool(np.hypot(*out) > 0.1) is free


def chair_free(distance: float) -> float:
    """The chair's free distance to a point ``distance`` ahead of its front: less the stop
    margin and the motion check's spacing (the shaping aims that far beyond the margin;
    turning is checked along the drive's motion by ``admit``, not here)."""
    return distance - CHAIR.safety.stop_margin - CHECK_SPACING


#: The chair's reaction time in the stopping rule: its latency budget plus its drive's
#: response time.
CHAIR_REACTION = CHAIR.safety.latency_budget + CHAIR.drive.response_time


def test_an_obstacle_inside_the_emergency_distance_is_an_emergency():
    # 1.1 m ahead of the front at 1.5 m/s: a comfortable stop needs 2.08 m, an emergency
    # stop 1.09 m (0.15 s latency and 0.2 s response, 2 m/s^2) plus the 6 cm the shaping
    # keeps (margin and the check's spacing)
    layer = steady(CHAIR, (1.5, 0.0))
    pillar = [[0.80 + 1.1, 0.0]]
    decision = layer.step(request((1.5, 0.0), (1.5, 0.0), pillar))
    assert decision.emergency and decision.reason == "stop-distance"
    speed = float(np.hypot(*decision.velocity))
    # the speed an emergency stop allows, and no slower than the drive can brake
    free = chair_free(1.1)
    assert speed == pytest.approx(float(admissible_speed(free, CHAIR_REACTION, 2.0)))
    assert speed >= 1.5 - 2.0 * DT - 1e-9
    assert decision.clearance == pytest.approx(1.1)


def test_an_obstacle_too_close_for_the_drive_gets_the_slowest_safe_command():
    # 0.3 m ahead at 1.5 m/s (it appeared there): no braking the drive can do is enough;
    # the layer commands what would still stop in time, zero inside the margin
    layer = steady(CHAIR, (1.5, 0.0))
    decision = layer.step(request((1.5, 0.0), (1.5, 0.0), [[0.80 + 0.3, 0.0]]))
    assert decision.emergency
    allowed = float(admissible_speed(chair_free(0.30), CHAIR_REACTION, 2.0))
    assert np.hypot(*decision.velocity) == pytest.approx(allowed)
    layer = steady(CHAIR, (1.5, 0.0))
    decision = layer.step(request((1.5, 0.0), (1.5, 0.0), [[0.80 + 0.02, 0.0]]))
    np.testing.assert_array_equal(decision.velocity, [0.0, 0.0])


def test_hazards_brake_like_obstacles():
    layer = steady(CHAIR, (1.0, 0.0))
    calm = layer.step(request((1.0, 0.0), (1.0, 0.0)))
    layer = steady(CHAIR, (1.0, 0.0))
    hazard = np.array([[0.80 + 0.5, 0.0]])
    braked = layer.step(request((1.0, 0.0), (1.0, 0.0), hazards_world=hazard))
    assert np.hypot(*braked.velocity) < np.hypot(*calm.velocity)
    assert braked.reason == "stop-distance"


def test_the_yaw_rate_is_the_drives_own_turning_is_checked_along_its_motion():
    # the worst-corner sweep bound is gone: the shaping step leaves the yaw rate to the
    # drive's limit, and ``admit`` checks the footprint swept along the arc
    layer = SafetyLayer(CHAIR)
    near = layer.step(request((0.2, 0.0), (0.2, 0.0), [[0.9, 0.6]]))
    assert near.max_angular_speed == CHAIR.limits.max_angular_speed


def test_non_finite_inputs_stop_the_robot():
    layer = steady(CREATE2, (0.3, 0.0))
    decision = layer.step(request((0.3, 0.0), (math.nan, 0.0)))
    np.testing.assert_array_equal(decision.velocity, [0.0, 0.0])
    assert decision.emergency and decision.reason == "fault"
    decision = layer.step(request((0.3, 0.0), (0.3, 0.0), [[math.inf, 0.0]]))
    assert decision.reason == "fault"


def test_bad_shapes_and_periods_are_programming_errors():
    layer = SafetyLayer(CREATE2)
    with pytest.raises(ValueError, match="dt"):
        layer.step(request((0.1, 0.0), (0.1, 0.0), dt=0.0))
    with pytest.raises(ValueError, match=r"obstacles_world must have shape \(P, 2\)"):
        layer.step(
            SafetyRequest(DT, (0, 0, 0), np.zeros(2), np.zeros(2), obstacles_world=np.zeros((2, 3)))
        )


def test_the_paper_profile_passes_the_model_through():
    layer = SafetyLayer(load_profile("paper"))
    decision = layer.step(request((0.0, 0.0), (-7.0, 3.0), [[0.1, 0.0]]))
    np.testing.assert_array_equal(decision.velocity, [-7.0, 3.0])
    assert decision.reason == "off" and not decision.limited and not decision.emergency


# -- §3 -----------------------------------------------------------------------------------


def test_a_step_in_the_command_is_followed_within_the_comfort_limits():
    layer = SafetyLayer(CHAIR)
    outputs = [layer.step(request((1.5, 0.0), (1.5, 0.0))).velocity for _ in range(80)]
    v = np.array([o[0] for o in outputs])
    a = np.diff(np.concatenate([[0.0], v])) / DT
    j = np.diff(np.concatenate([[0.0], a])) / DT
    assert v[-1] == pytest.approx(1.5)
    assert np.abs(a).max() <= CHAIR.limits.comfort_acceleration + 1e-9
    assert np.abs(j).max() <= CHAIR.limits.comfort_jerk + 1e-9
    # about 1.5 s at 1 m/s^2 plus the 0.5 s jerk ramp
    assert np.flatnonzero(v >= 1.5 - 1e-9)[0] * DT == pytest.approx(2.0, abs=0.15)


def test_a_jump_of_the_models_velocity_is_smoothed():
    # an obstacle leaves the outer wall (M_e = 0): the model jumps from 0.1 back to 0.5 m/s
    layer = steady(CREATE2, (0.1, 0.0))
    first = layer.step(request((0.5, 0.0), (0.5, 0.0))).velocity
    assert first[0] - 0.1 <= CREATE2.limits.comfort_jerk * DT * DT + 1e-12


@pytest.mark.parametrize("compiled", [True, False])
def test_the_output_itself_stays_in_seen_space_or_brakes_along_its_own_direction(compiled):
    # issue 14, item 5: the command straight ahead, the model's velocity swinging round to
    # the side and back while the chair moves sideways from before (a comfort-limited turn
    # of the output): whatever it does, the output lies in the camera's +-43.5 deg, along
    # the command, or it brakes along the direction it already had
    half_view = CHAIR.safety.field_of_view / 2
    layer = SafetyLayer(CHAIR, compiled=compiled)
    layer.reset((0.3, 0.6))  # moving ahead-left from before, outside the view
    previous = np.array([0.3, 0.6])
    for k in range(60):
        swing = 1.4 * math.sin(0.2 * k)  # the model's velocity up to 80 deg off the heading
        model = 1.0 * np.array([math.cos(swing), math.sin(swing)])
        out = layer.step(request((1.0, 0.0), model)).velocity
        speed = float(np.hypot(*out))
        if speed > 1e-9:
            bearing = abs(math.atan2(out[1], out[0]))
            braking_along = (
                float(np.hypot(*previous)) >= speed - 1e-12
                and float(out @ previous) >= speed * float(np.hypot(*previous)) * math.cos(1e-3)
            )
            assert bearing <= half_view + 1e-9 or bearing <= 1e-3 or braking_along, (k, out)
        previous = out
