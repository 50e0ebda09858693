"""Tracking: stable ids, velocities, confirmation and dropping, ego-motion."""

from __future__ import annotations

import math

import numpy as np
import pytest
from perception_synthetic import Box, Cylinder, camera_sensor, render

from interfaces.frames import DepthFrame
from interfaces.obstacle import Obstacle
from perception import PerceptionParams, Pipeline, Tracker, TrackingParams
from perception.errors import FrameError


def _obstacle(x: float, y: float, i: int = 0) -> Obstacle:
    return Obstacle(
        id=i,
        nearest=(x - 0.1, y),
        centroid=(x, y, 0.3),
        extent=(0.2, 0.2, 0.5),
        height=0.6,
        n_points=500,
    )


def test_static_obstacles_keep_their_ids_and_have_no_velocity() -> None:
    sensor = camera_sensor()
    shapes = [
        Box((1.5, 0.4), (0.3, 0.3), 0.5),
        Cylinder((2.5, -0.5), 0.2, 0.8),
        Box((3.5, 0.5), (0.4, 0.3), 0.3, 0.4),
    ]
    depth = render(shapes, sensor).depth
    pipeline = Pipeline(sensor, PerceptionParams())
    ids = []
    for i in range(12):
        result = pipeline.process(DepthFrame(i / 30, depth, sensor, index=i))
        ids.append(sorted(o.id for o in result.obstacles))
    assert ids[:2] == [[], []]  # confirmed after 3 frames
    assert all(x == ids[2] for x in ids[2:]) and len(ids[2]) >= 3
    assert all(math.hypot(*o.velocity) < 1e-6 for o in result.obstacles)


def test_a_moving_obstacle_keeps_its_id_and_its_velocity_is_estimated() -> None:
    sensor = camera_sensor()
    still = Box((1.6, 0.6), (0.3, 0.3), 0.5)
    velocity = np.array([-0.3, -0.5])  # m/s, crossing in front of the robot
    pipeline = Pipeline(sensor, PerceptionParams())
    dt = 0.1
    seen = []
    for i in range(15):
        centre = np.array([3.0, 0.8]) + velocity * i * dt
        mover = Cylinder((float(centre[0]), float(centre[1])), 0.2, 1.0)
        result = pipeline.process(
            DepthFrame(i * dt, render([still, mover], sensor).depth, sensor, index=i)
        )
        moving = [
            o for o in result.obstacles if np.linalg.norm(np.array(o.centroid[:2]) - centre) < 0.3
        ]
        if i >= 2:
            assert len(moving) == 1
            seen.append(moving[0])
    assert len({o.id for o in seen}) == 1
    estimate = np.array(seen[-1].velocity)
    assert np.linalg.norm(estimate - velocity) < 0.1
    still_track = [o for o in result.obstacles if o.id != seen[-1].id]
    assert all(math.hypot(*o.velocity) < 0.05 for o in still_track)


def test_a_track_is_reported_after_k_frames_and_dropped_after_m_misses() -> None:
    tracker = Tracker(TrackingParams(confirm_frames=3, max_misses=2))
    out = [tracker.update([_obstacle(2.0, 0.0)], t=0.1 * i) for i in range(4)]
    assert [len(o) for o in out] == [0, 0, 1, 1]
    track_id = out[-1][0].id
    # the obstacle disappears: it coasts for 2 frames, then it is gone
    gone = [tracker.update([], t=0.1 * (4 + i)) for i in range(3)]
    assert [len(o) for o in gone] == [1, 1, 0]
    assert gone[0][0].id == track_id
    # when it comes back it is a new track with a new id
    back = [tracker.update([_obstacle(2.0, 0.0)], t=0.1 * (7 + i)) for i in range(3)]
    assert back[-1][0].id != track_id


def test_a_coasting_track_moves_with_its_prediction() -> None:
    tracker = Tracker(TrackingParams(confirm_frames=1, max_misses=3))
    for i in range(20):
        out = tracker.update([_obstacle(2.0 - 0.05 * i, 0.0)], t=0.1 * i)  # -0.5 m/s
    (before,) = out
    (after,) = tracker.update([], t=2.0)
    assert after.velocity[0] == pytest.approx(-0.5, abs=0.05)
    assert after.centroid[0] == pytest.approx(before.centroid[0] - 0.05, abs=0.01)
    assert after.nearest[0] == pytest.approx(before.nearest[0] - 0.05, abs=0.01)


def test_a_single_frame_blip_is_never_reported() -> None:
    tracker = Tracker(TrackingParams(confirm_frames=2))
    assert tracker.update([_obstacle(1.0, 1.0)], t=0.0) == ()
    assert tracker.update([], t=0.1) == ()
    assert tracker.n_tracks == 0  # the tentative track died at its first miss


def test_ids_follow_the_obstacles_not_the_order_of_detection() -> None:
    tracker = Tracker(TrackingParams(confirm_frames=1))
    a, b = tracker.update([_obstacle(1.0, 0.5), _obstacle(1.0, -0.5)], t=0.0)
    by_side = {o.centroid[1] > 0: o.id for o in (a, b)}
    for i in range(1, 5):
        out = tracker.update(
            [_obstacle(1.0, -0.5 + 0.01 * i), _obstacle(1.0, 0.5 - 0.01 * i)], t=0.1 * i
        )
        assert {o.centroid[1] > 0: o.id for o in out} == by_side


def test_with_odometry_a_static_obstacle_has_no_velocity_while_the_robot_drives() -> None:
    speed, dt = 0.4, 0.1
    with_motion = Tracker(TrackingParams(confirm_frames=1))
    without = Tracker(TrackingParams(confirm_frames=1))
    for i in range(15):
        # the obstacle stands at x = 3 in the world; the robot has driven speed * t forward
        seen = [_obstacle(3.0 - speed * dt * i, 0.2)]
        (a,) = with_motion.update(seen, t=dt * i, base_motion=(speed * dt, 0.0, 0.0) if i else None)
        (b,) = without.update(seen, t=dt * i)
    assert math.hypot(*a.velocity) < 0.02  # over the ground: standing still
    assert b.velocity[0] == pytest.approx(-speed, abs=0.02)  # relative to the robot


def test_with_odometry_a_turning_robot_keeps_the_track() -> None:
    tracker = Tracker(TrackingParams(confirm_frames=1, gate=0.3))
    omega, dt = 1.0, 0.1  # rad/s: the obstacle sweeps 0.3 m per frame at 3 m
    world = np.array([3.0, 0.0])
    ids = set()
    for i in range(10):
        th = omega * dt * i
        rot_t = np.array([[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]])
        x, y = rot_t @ world
        (o,) = tracker.update(
            [_obstacle(x, y)], t=dt * i, base_motion=(0.0, 0.0, omega * dt) if i else None
        )
        ids.add(o.id)
    assert len(ids) == 1
    assert math.hypot(*o.velocity) < 0.05


def test_timestamps_that_go_backwards_are_refused_and_long_gaps_restart_tracking() -> None:
    tracker = Tracker(TrackingParams(confirm_frames=1, max_dt=0.5))
    (a,) = tracker.update([_obstacle(2.0, 0.0)], t=1.0)
    with pytest.raises(FrameError, match=r"went backwards: 0\.5 s after 1\.0 s"):
        tracker.update([_obstacle(2.0, 0.0)], t=0.5)
    with pytest.raises(FrameError, match="must be finite"):
        tracker.update([], t=float("nan"))
    (b,) = tracker.update([_obstacle(2.0, 0.0)], t=3.0)  # 2 s later: tracks restart
    assert b.id != a.id and b.velocity == (0.0, 0.0)


def test_the_pipeline_and_the_tracker_report_the_same_tracks() -> None:
    sensor = camera_sensor()
    depth = render([Box((2.0, 0.2), (0.3, 0.3), 0.5)], sensor).depth
    pipeline = Pipeline(sensor, PerceptionParams(tracking=TrackingParams(confirm_frames=2)))
    tracker = Tracker(TrackingParams(confirm_frames=2))
    for i in range(3):
        result = pipeline.process(DepthFrame(i * 0.1, depth, sensor, index=i))
        mine = tracker.update(result.detections, t=i * 0.1)
        assert [(o.id, o.nearest, o.velocity) for o in mine] == [
            (o.id, o.nearest, o.velocity) for o in result.obstacles
        ]
