"""Memory: tracks that leave the sensor's view are remembered for ``memory_s``; the
field-of-view geometry (:mod:`perception.visibility`) is exact."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from perception_synthetic import Box, Cylinder, camera_sensor, render
from scipy.optimize import linprog

from interfaces.frames import DepthFrame
from interfaces.sensor import Intrinsics, SensorDescription
from perception import ParameterError, PerceptionParams, Pipeline, Tracker, TrackingParams
from perception.mount import optical2base_from
from perception.visibility import CameraView, RangeView, ScanView

#: The RealSense D435 preset (datasets/sensors/realsense-d435.toml) at 160x120:
#: 78 deg wide, pitched down 0.3 rad, 0.2-6 m.
D435_160 = Intrinsics(
    width=160,
    height=120,
    fx=390.431 / 4,
    fy=390.431 / 4,
    cx=(331.388 + 0.5) / 4 - 0.5,
    cy=(242.187 + 0.5) / 4 - 0.5,
)
FPS = 10.0
SPEED = 0.5  # m/s, the robot drives along +x


def _sensor() -> SensorDescription:
    return camera_sensor(
        D435_160, x=0.12, z=0.30, pitch_deg=math.degrees(0.3), min_range=0.2, max_range=6.0
    )


def _view(sensor: SensorDescription) -> CameraView:
    assert sensor.mount is not None and sensor.intrinsics is not None
    optical2base = optical2base_from(sensor.mount.body2base())
    return CameraView.of(sensor.intrinsics, optical2base, sensor.min_range, sensor.max_range)


def _point_box(x: float, y: float, z: float) -> tuple[np.ndarray, np.ndarray]:
    p = np.array([[x, y, z]])
    return p, p.copy()


# -- geometry -----------------------------------------------------------------------------


def test_a_point_straight_ahead_in_range_is_visible() -> None:
    view = _view(_sensor())
    assert view.sees(*_point_box(2.0, 0.0, 0.3))[0]
    assert view.sees(*_point_box(1.0, 0.0, 0.05))[0]  # low, ahead: the camera looks down


def test_points_behind_beside_too_near_or_too_far_are_not_visible() -> None:
    sensor = _sensor()
    view = _view(sensor)
    assert not view.sees(*_point_box(-1.0, 0.0, 0.3))[0]  # behind
    assert not view.sees(*_point_box(0.3, 1.0, 0.3))[0]  # beside (78 deg field of view)
    assert not view.sees(*_point_box(0.3, -1.0, 0.3))[0]
    assert not view.sees(*_point_box(0.2, 0.0, 0.05))[0]  # in front, below the image
    # on the optical axis: depth 0.15 m is nearer than min_range, 6.5 m beyond max_range
    assert sensor.mount is not None
    o2b = optical2base_from(sensor.mount.body2base())
    on_axis = [o2b[:3, 3] + z * o2b[:3, 2] for z in (0.15, 0.25, 5.9, 6.5)]
    near, near_ok, far_ok, far = (view.sees(p[None, :], p[None, :])[0] for p in on_axis)
    assert (near, near_ok, far_ok, far) == (False, True, True, False)


def test_a_box_larger_than_the_view_with_every_corner_outside_is_visible() -> None:
    """A wall across the view: none of its corners projects into the image."""
    view = _view(_sensor())
    lo, hi = np.array([[2.0, -10.0, 0.0]]), np.array([[2.05, 10.0, 1.0]])
    corners = np.array([[x, y, z] for x in (2.0, 2.05) for y in (-10.0, 10.0) for z in (0.0, 1.0)])
    uvz = view.project(corners)
    assert not np.any((uvz[:, 0] >= -0.5) & (uvz[:, 0] <= 159.5) & (uvz[:, 2] > 0)
                      & (np.abs(uvz[:, 1] - 60) <= 60))  # fmt: skip
    assert view.sees(lo, hi)[0]


def _lp_margin(view: CameraView, lo: np.ndarray, hi: np.ndarray) -> float:
    """The largest slack s with a point of the box strictly inside every face of the view
    volume by s (linear programme on the optical frame's constraints): > 0 when they
    overlap, < 0 when they are apart."""
    i = view.intrinsics
    t = view.optical2base
    r, o = t[:3, :3], t[:3, 3]
    u0, u1 = (-0.5 - i.cx) / i.fx, (i.width - 0.5 - i.cx) / i.fx
    v0, v1 = (-0.5 - i.cy) / i.fy, (i.height - 0.5 - i.cy) / i.fy
    # p_opt = R^T (p - o); each row a . p_opt <= b
    rows = [
        ([-1.0, 0.0, u0], 0.0),  # x >= u0 z
        ([1.0, 0.0, -u1], 0.0),  # x <= u1 z
        ([0.0, -1.0, v0], 0.0),
        ([0.0, 1.0, -v1], 0.0),
        ([0.0, 0.0, -1.0], -view.min_range),
        ([0.0, 0.0, 1.0], view.max_range),
    ]
    a_ub, b_ub = [], []
    for a, b in rows:
        a_base = np.asarray(a) @ r.T  # a . R^T (p - o) <= b
        norm = float(np.linalg.norm(a_base))
        a_ub.append([*(a_base / norm), 1.0])
        b_ub.append((b + a_base @ o) / norm)
    bounds = [(lo[k], hi[k]) for k in range(3)] + [(None, None)]
    res = linprog([0, 0, 0, -1.0], A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
    assert res.status == 0
    return float(-res.fun)


@settings(max_examples=300, deadline=None)
@given(
    centre=st.tuples(st.floats(-2.0, 7.0), st.floats(-5.0, 5.0), st.floats(-0.5, 2.0)),
    size=st.tuples(st.floats(0.0, 1.5), st.floats(0.0, 1.5), st.floats(0.0, 1.0)),
)
def test_the_view_test_agrees_with_a_linear_programme(centre, size) -> None:
    view = _view(_sensor())
    c, h = np.array(centre), np.array(size) / 2
    lo, hi = c - h, c + h
    margin = _lp_margin(view, lo, hi)
    if abs(margin) < 1e-6:
        return  # touching: either answer is right
    assert view.sees(lo[None], hi[None])[0] == (margin > 0)


def test_a_scanner_sees_its_angular_span_within_range() -> None:
    view = ScanView.of(np.eye(4), -0.75 * math.pi, math.radians(0.5), 541, 0.1, 5.0)  # 270 deg
    assert view.span == pytest.approx(1.5 * math.pi)
    cases = {
        (2.0, 0.0): True,  # ahead
        (0.0, 2.0): True,  # beside, within 135 deg
        (-2.0, 0.0): False,  # behind, in the 90 deg gap
        (0.05, 0.0): False,  # nearer than range_min
        (6.0, 0.0): False,  # beyond range_max
    }
    for (x, y), seen in cases.items():
        assert view.sees(*_point_box(x, y, 0.0))[0] == seen, (x, y)
    # a box behind the scanner reaching into the span is seen; one wholly in the gap not
    assert view.sees(np.array([[-2.0, -2.1, 0.0]]), np.array([[-1.0, -1.9, 0.0]]))[0]
    assert not view.sees(np.array([[-2.0, -0.5, 0.0]]), np.array([[-1.0, 0.5, 0.0]]))[0]
    # a box around the scanner is in range (part of it lies between 0.1 and 5 m)
    assert view.sees(np.array([[-1.0, -1.0, 0.0]]), np.array([[1.0, 1.0, 0.0]]))[0]


def test_a_range_shell_sees_boxes_that_reach_between_its_radii() -> None:
    view = RangeView((0.0, 0.0, 0.5), 0.3, 4.0)
    lo = np.array([[1.0, -0.1, 0.0], [5.0, 0.0, 0.0], [-0.1, -0.1, 0.4], [-0.5, -0.5, 0.0]])
    hi = np.array([[1.2, 0.1, 1.0], [6.0, 1.0, 1.0], [0.1, 0.1, 0.6], [0.5, 0.5, 1.0]])
    assert view.sees(lo, hi).tolist() == [True, False, False, True]


# -- tracking with memory -----------------------------------------------------------------


def _drive_past(params: PerceptionParams, stop_x: float, n_frames: int, shelf: bool = False):
    """The robot drives along +x at SPEED from x = 0 to ``stop_x`` (then stands still)
    past a bin at (2.0, 0.5) world (or a shelf 0.8 m long whose side faces the robot's
    path 0.45 m away); frames rendered at the robot's pose, odometry as ``base_motion``.
    Yields (robot x, result)."""
    sensor = _sensor()
    pipeline = Pipeline(sensor, params)
    x_prev = 0.0
    for k in range(n_frames):
        x = min(SPEED * k / FPS, stop_x)
        shape: Box | Cylinder = Cylinder((2.0 - x, 0.5), 0.15, 0.5)
        if shelf:
            shape = Box((2.0 - x, 0.55), (0.8, 0.2), 1.0)
        depth = render([shape], sensor).depth
        motion = (x - x_prev, 0.0, 0.0) if k else None
        yield x, pipeline.process(DepthFrame(k / FPS, depth, sensor, index=k), motion)
        x_prev = x


def test_an_obstacle_passing_out_of_view_is_remembered_in_place_then_dropped() -> None:
    memory_s = 2.0
    bin_world = Cylinder((2.0, 0.5), 0.15, 0.5)
    ids: set[int] = set()
    last_seen = None
    seen_centroid = (0.0, 0.0)
    speeds: list[tuple[float, float]] = []
    remembered_frames = 0
    history = []
    for x, result in _drive_past(
        PerceptionParams(tracking=TrackingParams(memory_s=memory_s)), stop_x=2.0, n_frames=75
    ):
        t = result.timestamp
        history.append((t, len(result.obstacles), result.remembered))
        if result.clusters.geometry.shape[0]:
            last_seen = t
        for o in result.obstacles:
            ids.add(o.id)
            centroid_world = (o.centroid[0] + x, o.centroid[1])
            if o.id not in result.remembered:
                seen_centroid = centroid_world
            nearest_world = (o.nearest[0] + x, o.nearest[1])
            # a point of the bin, static in the world (within a voxel of its surface)
            assert bin_world.footprint_distance(nearest_world) <= 0.05, (t, o)
            if o.id in result.remembered:
                remembered_frames += 1
                assert o.n_points == 0
                # static in the world: where it was last seen, within a voxel
                assert math.dist(centroid_world, seen_centroid) <= 0.05, (t, o)
                speeds.append((t, math.hypot(*o.velocity)))
    assert len(ids) == 1
    assert last_seen is not None and last_seen < 3.5  # the bin left the view on the way
    # beside the robot (x = 2.0 from t = 4 s) and out of view, it is still reported...
    beside = [h for h in history if 4.0 <= h[0] <= last_seen + memory_s - 0.05]
    assert beside and all(n == 1 and r == (min(ids),) for _, n, r in beside)
    # ... until memory_s after it was last seen, then dropped
    after = [h for h in history if h[0] > last_seen + memory_s + 1e-9]
    assert after and all(n == 0 for _, n, _ in after)
    assert remembered_frames >= (4.0 - last_seen) * FPS
    # the velocity (here only the apparent motion of the visible part) fades to zero
    assert all(b[1] <= a[1] for a, b in itertools.pairwise(speeds))
    assert all(v < 0.02 for t, v in speeds if t >= last_seen + 1.5)


def test_passing_along_an_obstacle_the_nearest_point_follows_the_robot() -> None:
    """The shelf leaves the view a part at a time; its remembered parts keep the
    clearance beside it (0.45 m from the robot centre) instead of the last part seen."""
    beside = {}
    for memory_s in (0.0, 3.0):
        params = PerceptionParams(tracking=TrackingParams(memory_s=memory_s))
        beside[memory_s] = [
            min((math.hypot(*o.nearest) for o in r.obstacles), default=math.inf)
            for x, r in _drive_past(params, stop_x=2.6, n_frames=53, shelf=True)
            if 1.7 <= x <= 2.3
        ]
    assert len(beside[3.0]) >= 10
    assert all(0.40 <= d <= 0.50 for d in beside[3.0]), beside[3.0]
    assert min(beside[0.0]) > 0.6  # forgotten, or only its far end is left


def test_with_memory_off_an_obstacle_out_of_view_is_dropped_after_max_misses() -> None:
    params = PerceptionParams(tracking=TrackingParams(memory_s=0.0))
    history = [
        (r.clusters.geometry.shape[0], len(r.obstacles), r.remembered)
        for _, r in _drive_past(params, stop_x=2.0, n_frames=45)
    ]
    last_detection = max(k for k, h in enumerate(history) if h[0])
    max_misses = params.tracking.max_misses
    assert all(h[1] == 1 for h in history[last_detection + 1 : last_detection + 1 + max_misses])
    assert all(h[1] == 0 for h in history[last_detection + 1 + max_misses :])
    assert all(h[2] == () for h in history)


def test_memory_off_gives_the_tracker_without_a_view() -> None:
    """memory_s = 0 is the old tracker: the same obstacles frame by frame."""
    params = PerceptionParams(tracking=TrackingParams(memory_s=0.0))
    plain = Tracker(params.tracking)
    x_prev = 0.0
    for x, result in _drive_past(params, stop_x=2.0, n_frames=45):
        expected = plain.update_geometry(
            result.clusters.geometry, result.timestamp, (x - x_prev, 0.0, 0.0)
        )
        assert result.obstacles == expected
        x_prev = x


@pytest.mark.parametrize("memory_s", [0.0, 3.0])
def test_an_obstacle_removed_in_view_disappears_after_max_misses(memory_s: float) -> None:
    sensor = _sensor()
    params = PerceptionParams(tracking=TrackingParams(memory_s=memory_s))
    pipeline = Pipeline(sensor, params)
    with_bin = render([Cylinder((1.5, 0.1), 0.15, 0.5)], sensor).depth
    without = render([], sensor).depth
    counts = []
    for k in range(12):
        depth = with_bin if k < 6 else without
        result = pipeline.process(DepthFrame(k / FPS, depth, sensor, index=k), (0.0, 0.0, 0.0))
        counts.append(len(result.obstacles))
        assert result.remembered == ()
    m = params.tracking.max_misses
    assert counts == [0, 0, 1, 1, 1, 1] + [1] * m + [0] * (6 - m)


def test_memory_parameters_are_validated_and_read_from_toml() -> None:
    with pytest.raises(ParameterError, match="memory_s"):
        TrackingParams(memory_s=-1.0)
    with pytest.raises(ParameterError, match="memory_decay_s"):
        TrackingParams(memory_decay_s=0.0)
    params = PerceptionParams.from_dict({"tracking": {"memory_s": 0.5}})
    assert params.tracking.memory_s == 0.5
    assert PerceptionParams.from_dict(params.to_dict()) == params
