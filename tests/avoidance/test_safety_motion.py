"""The admissibility check (docs/safety.md §1): the footprint swept along the motion the
drive will make, against every reported point."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from avoidance import Footprint, load_profile
from avoidance.safety.motion import CHECK_SPACING, MotionCheck
from interfaces.drive import DRIVE_STEP, DriveLimits, respond

CHAIR = load_profile("wheelchair")


def check(compiled: bool = True, holonomic: bool = False) -> MotionCheck:
    return MotionCheck(
        CHAIR.footprint, CHAIR.drive, CHAIR.safety.stop_margin, holonomic=holonomic, compiled=compiled
    )


def wall(x: float, n: int = 400) -> np.ndarray:
    return np.stack([np.full(n, x), np.linspace(-3.0, 3.0, n)], axis=1)


def test_a_stop_on_a_straight_line_covers_the_drives_own_distance():
    # from 1 m/s: the first-order lag adds v tau, the braking v^2 / (2 a) at most
    path = check().path((1.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
    assert path.stopped
    travelled = path.poses[-1, 0]
    # integrate the drive law by hand: the same distance
    x, s = (1.0, 0.0, 0.0), 0.0
    for _ in range(4000):
        new = respond(x, (0.0, 0.0, 0.0), DRIVE_STEP, CHAIR.drive)
        s += 0.5 * (x[0] + new[0]) * DRIVE_STEP
        x = new
    assert travelled == pytest.approx(s, abs=1e-3)
    assert travelled <= 1.0 * CHAIR.drive.response_time + 1.0 / (2 * CHAIR.drive.max_deceleration)
    assert np.all(path.gaps <= CHECK_SPACING)


def test_a_differential_drive_stops_on_the_arc_it_is_on():
    path = check().path((0.5, 0.0, 0.5), (0.5, 0.0, 0.5), 0.3)
    radius = 0.5 / 0.5
    centre = np.array([0.0, radius])
    distances = np.hypot(*(path.poses[:, :2] - centre).T)
    np.testing.assert_allclose(distances, radius, atol=1e-6)


@pytest.mark.parametrize("compiled", [True, False])
def test_a_wall_ahead_admits_what_can_stop_before_it_and_nothing_faster(compiled):
    c = check(compiled)
    front = 0.80  # the chair's front from its axle
    for gap in (0.4, 1.0, 2.0):
        slack = c.slack((0.0, 0.0, 0.0), [[v, 0.0, 0.0] for v in (0.2, 0.6, 1.0, 1.5)], 0.15, wall(front + gap))
        # admissible speeds form a prefix: slower is never worse on the same line
        ok = slack >= 0
        assert list(ok) == sorted(ok, reverse=True)
    # a stop from rest is admissible anywhere outside the margin
    assert c.slack((0.0, 0.0, 0.0), [[0.0, 0.0, 0.0]], 0.15, wall(front + 0.06))[0] >= 0


def test_turning_in_place_beside_a_post_sweeps_the_front_corner_into_it():
    # a post just outside the chair's front-left corner: a left turn swings the corner into
    # it, a right turn swings it away. The worst-corner bound forbade both.
    c = check()
    corner = np.array([0.80, 0.33])
    post = corner + np.array([0.02, 0.06])
    left = c.slack((0.0, 0.0, 0.0), [[0.0, 0.0, 0.5]], 0.15, post[None, :])[0]
    right = c.slack((0.0, 0.0, 0.0), [[0.0, 0.0, -0.5]], 0.15, post[None, :])[0]
    assert left < 0.0 <= right


def test_a_point_already_inside_the_margin_may_be_left_but_not_approached():
    c = check()
    point = np.array([[0.80 + 0.03, 0.0]])  # 3 cm ahead: inside the 5 cm margin
    back, ahead = c.slack((0.0, 0.0, 0.0), [[-0.2, 0.0, 0.0], [0.2, 0.0, 0.0]], 0.15, point)
    assert back >= 0.0 > ahead


circles = st.lists(
    st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)), min_size=1, max_size=40
)
twist = st.tuples(st.floats(-1.5, 1.5), st.just(0.0), st.floats(-1.5, 1.5))


@settings(max_examples=60, deadline=None)
@given(points=circles, state=twist, command=twist, hold=st.floats(0.0, 0.4))
def test_compiled_and_reference_take_the_same_decision(points, state, command, hold):
    pts = np.array(points, dtype=np.float64)
    fast = check(True).slack(state, [command], hold, pts)[0]
    slow = check(False).slack(state, [command], hold, pts)[0]
    # the compiled check skips points that cannot bind and stops at the first failing
    # segment: never more permissive, and tight where the reference has room
    assert fast < 0 or slow >= 0
    if slow >= 0:
        assert fast <= slow + 1e-9
    if slow >= 0.02:
        assert fast >= 0


@settings(max_examples=40, deadline=None)
@given(points=circles, state=twist, command=twist, hold=st.floats(0.05, 0.4))
def test_an_admissible_motion_never_comes_within_the_margin_at_any_5mm_of_it(
    points, state, command, hold
):
    # independent of the checked poses: the drive law integrated at 1 ms, the footprint's
    # distance to every point measured exactly at each step
    pts = np.array(points, dtype=np.float64)
    c = check(False)
    if c.slack(state, [command], hold, pts)[0] < 0:
        return
    start = CHAIR.footprint.signed_distance((0.0, 0.0, 0.0), pts)
    required = np.minimum(CHAIR.safety.stop_margin, start)
    x, pose, t, h = tuple(state), (0.0, 0.0, 0.0), 0.0, 0.001
    while t < 8.0:
        u = command if t < hold else (0.0, 0.0, 0.0)
        new = respond(x, u, h, CHAIR.drive)
        v, w = 0.5 * (x[0] + new[0]), 0.5 * (x[2] + new[2])
        th = pose[2] + 0.5 * w * h
        pose = (pose[0] + v * h * math.cos(th), pose[1] + v * h * math.sin(th), pose[2] + w * h)
        x, t = new, t + h
        d = CHAIR.footprint.signed_distance(pose, pts)
        assert np.all(d >= required - 2e-4)
        if t > hold and abs(x[0]) < 1e-4 and abs(x[2]) < 1e-4:
            break


def test_an_ideal_drive_cannot_be_checked_a_drive_that_never_brakes_is_refused():
    with pytest.raises(ValueError, match="finite deceleration"):
        MotionCheck(Footprint.circle(0.17), DriveLimits(), 0.05)
