"""Encoder odometry: the spec's constants and the 16-bit wrap in both directions."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot.create2.odometry import (
    METRES_PER_COUNT,
    CommandedDirection,
    Odometry,
    OdometryParams,
    unwrap_counts,
)
from robot.errors import ParameterError


def _s16(value: int) -> int:
    return ((value + 32768) & 0xFFFF) - 32768


def _libcreate_delta(previous: int, current: int) -> int:
    """libcreate's handler (issue #71) on counts read as uint16, for contrast."""
    d = current - previous
    if abs(d) > 0.9 * 65535:
        d = d % 65535 + 1
    return d


def test_metres_per_count_follows_the_spec_formula():
    # [SPEC] p. 31: N counts * (pi * 72.0 / 508.8) = mm
    assert METRES_PER_COUNT == pytest.approx(0.44457e-3, rel=1e-4)


def test_unwrap_forward_and_backward_across_the_wrap():
    assert unwrap_counts(32760, -32760) == 16
    assert unwrap_counts(-32760, 32760) == -16
    assert unwrap_counts(100, 90) == -10


def test_libcreates_backward_wrap_bug_is_not_ours():
    # libcreate#71: reading the counts as uint16, 11 counts backward from 5 to 65530
    # (signed: 5 to -6) come out as +65526 there
    assert _libcreate_delta(5, 65530) == 65526
    assert unwrap_counts(5, _s16(65530)) == -11
    assert unwrap_counts(-6, 5) == 11


@settings(max_examples=200, derandomize=True)
@given(st.integers(-32768, 32767), st.integers(-32767, 32767))
def test_unwrap_recovers_any_step_below_half_the_range(start, step):
    assert unwrap_counts(start, _s16(start + step)) == step


def _feed_drive(
    odo: Odometry, left: int, right: int, steps: int, dl: int, dr: int, t: float
) -> tuple[int, int, float]:
    for _ in range(steps):
        left += dl
        right += dr
        t += 0.015
        odo.update(_s16(left), _s16(right), t)
    return left, right, t


def test_a_long_drive_forward_then_back_across_several_wraps_returns_to_zero():
    odo = Odometry()
    left = right = 32700  # start near the wrap
    odo.update(left, right, 0.0)
    # 40 m forward at 17 counts per 15 ms (about 0.5 m/s), crossing the wrap 3 times
    steps = round(40.0 / METRES_PER_COUNT / 17)
    left, right, t = _feed_drive(odo, left, right, steps, 17, 17, 0.0)
    forward = odo.estimate
    assert forward.x == pytest.approx(steps * 17 * METRES_PER_COUNT, abs=1e-9)
    assert forward.v == pytest.approx(17 * METRES_PER_COUNT / 0.015, rel=1e-9)
    _feed_drive(odo, left, right, steps, -17, -17, t)
    back = odo.estimate
    assert back.x == pytest.approx(0.0, abs=1e-9)
    assert back.y == pytest.approx(0.0, abs=1e-9)
    assert back.theta == pytest.approx(0.0, abs=1e-12)
    assert back.v < 0


def test_turning_in_place_by_one_revolution_of_the_body():
    odo = Odometry()
    odo.update(0, 0, 0.0)
    # each wheel travels pi * wheel_base for a full turn
    counts = round(math.pi * 0.235 / METRES_PER_COUNT)
    per_step = 5
    n = counts // per_step
    _feed_drive(odo, 0, 0, n, -per_step, per_step, 0.0)
    turned = n * per_step * METRES_PER_COUNT * 2 / 0.235
    assert abs(odo.estimate.x) < 1e-9 and abs(odo.estimate.y) < 1e-9
    assert (odo.estimate.theta - turned + math.pi) % (2 * math.pi) - math.pi == pytest.approx(
        0.0, abs=1e-9
    )


def test_an_arc_ends_where_geometry_says():
    odo = Odometry()
    odo.update(0, 0, 0.0)
    # right wheel faster: a left turn of radius R = b/2 * (r + l) / (r - l)
    dl, dr = 10, 14
    n = 600
    _feed_drive(odo, 0, 0, n, dl, dr, 0.0)
    b = 0.235
    radius = b / 2 * (dr + dl) / (dr - dl)
    angle = n * (dr - dl) * METRES_PER_COUNT / b
    assert odo.estimate.theta == pytest.approx(
        (angle + math.pi) % (2 * math.pi) - math.pi, abs=1e-9
    )
    assert odo.estimate.x == pytest.approx(radius * math.sin(angle), abs=1e-9)
    assert odo.estimate.y == pytest.approx(radius * (1 - math.cos(angle)), abs=1e-9)


def test_velocity_is_averaged_over_bursty_arrival():
    # libcreate#36: frames arriving in bursts inflated the velocity estimate
    odo = Odometry(window=9)
    odo.update(0, 0, 0.0)
    counts, t = 0, 0.0
    for k in range(40):
        counts += 17
        dt = 0.003 if k % 2 else 0.027  # bursty, mean 15 ms
        t += dt
        odo.update(counts, counts, t)
    true_speed = 17 * METRES_PER_COUNT / 0.015
    naive = 17 * METRES_PER_COUNT / dt  # the last sample's delta over its own dt
    assert abs(naive - true_speed) > 2 * true_speed
    assert odo.estimate.v == pytest.approx(true_speed, rel=1e-9)


def test_odometry_params_are_validated():
    with pytest.raises(ParameterError, match="wheel_base"):
        OdometryParams(wheel_base=0.0)
    with pytest.raises(ParameterError, match="window"):
        Odometry(window=1)


def test_a_calibrated_wheel_base_changes_the_heading():
    # create_robot#84: a 360 deg turn read as 420 deg; a settable wheel base fixes it
    wide = Odometry(OdometryParams(wheel_base=0.235 * 420 / 360))
    wide.update(0, 0, 0.0)
    narrow = Odometry()
    narrow.update(0, 0, 0.0)
    for odo in (wide, narrow):
        _feed_drive(odo, 0, 0, 100, -3, 3, 0.0)
    assert wide.estimate.theta == pytest.approx(narrow.estimate.theta * 360 / 420, rel=1e-9)


def test_a_run_down_after_a_stop_from_reverse_is_counted_backwards():
    # [SPEC] p. 30: with a zero command the firmware counts *up* whatever the wheel does
    direction = CommandedDirection(still_frames=3)
    raw = [-32760, 100]
    direction.update(*raw, -300, 300)
    for _ in range(10):  # turning in place: left backwards, right forwards
        raw = [_s16(raw[0] - 17), raw[1] + 17]
        left, right = direction.update(*raw, -300, 300)
    assert (left, right) == (-170, 170)
    for step in (9, 5, 2, 1, 0, 0, 0):  # stop: both wheels run down, both count up
        raw = [_s16(raw[0] + step), raw[1] + step]
        left, right = direction.update(*raw, 0, 0)
    assert (left, right) == (-170 - 17, 170 + 17)
    assert direction.corrected == 4
    raw = [_s16(raw[0] + 3), raw[1]]  # pushed by hand once still: counts up, taken as forward
    assert direction.update(*raw, 0, 0)[0] == -170 - 17 + 3
