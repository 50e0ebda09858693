"""Ground removal: the known mount's height band, and the estimated floor (ground = "auto")."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from perception_synthetic import (
    Box,
    Cylinder,
    add_kinect_noise,
    camera_sensor,
    render,
    to_uint16,
)

from interfaces.frames import DepthFrame
from interfaces.sensor import Mount
from perception import PerceptionParams, Pipeline, TrackingParams
from perception.mount import angle_between

ONE_FRAME = PerceptionParams(tracking=TrackingParams(confirm_frames=1))
TILT_ERRORS = [(3.0, 0.0), (-3.0, 0.0), (0.0, 3.0), (0.0, -3.0), (2.1, 2.1), (-2.1, 2.1)]


def _true_mount(d_pitch: float, d_roll: float, pitch: float = 15.0) -> Mount:
    return Mount.from_rpy(0.1, 0.0, 0.5, math.radians(d_roll), math.radians(pitch + d_pitch), 0.0)


def _frames(shapes, sensor, true_mount, n, seed=0):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    exact = render(shapes, sensor, true_mount=true_mount).depth
    return [to_uint16(add_kinect_noise(exact, rng)) for _ in range(n)]


@pytest.mark.parametrize(("d_pitch", "d_roll"), TILT_ERRORS)
def test_no_obstacle_on_an_empty_noisy_floor_with_the_mount_tilted_up_to_3_degrees(
    d_pitch: float, d_roll: float
) -> None:
    sensor = camera_sensor(ground="auto")
    true = _true_mount(d_pitch, d_roll)
    pipeline = Pipeline(sensor, ONE_FRAME)
    for i, depth in enumerate(_frames([], sensor, true, 4, seed=i_seed(d_pitch, d_roll))):
        result = pipeline.process(DepthFrame(i / 30, depth, sensor, index=i))
        assert result.obstacles == ()
        assert result.ground_status in ("estimated", "kept")
    # the estimate is the true floor: the corrected mount is the true one
    true_up = true.body2base()[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    est_up = result.body2base[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    assert angle_between(true_up, est_up) < math.radians(0.3)
    assert result.body2base[2, 3] == pytest.approx(0.5, abs=0.01)


def i_seed(d_pitch: float, d_roll: float) -> int:
    return int(100 * d_pitch + 10 * d_roll) % 1000


@pytest.mark.parametrize(("d_pitch", "d_roll"), [(3.0, 0.0), (0.0, -3.0)])
def test_with_the_mount_trusted_a_3_degree_error_puts_the_floor_in_the_band(
    d_pitch: float, d_roll: float
) -> None:
    """The negative control of the test above: without floor estimation the same frames
    show the far floor as obstacles."""
    sensor = camera_sensor(ground="known")
    (depth,) = _frames([], sensor, _true_mount(d_pitch, d_roll), 1)
    result = Pipeline(sensor, ONE_FRAME).process(DepthFrame(0.0, depth, sensor))
    assert len(result.obstacles) >= 1


def test_obstacles_are_found_where_they_are_despite_a_tilted_mount() -> None:
    shapes = [
        Box((1.6, 0.5), (0.3, 0.3), 0.4),
        Cylinder((2.8, -0.5), 0.15, 0.12),
        Box((3.6, 0.6), (0.3, 0.3), 0.8, 0.4),
    ]
    sensor = camera_sensor(ground="auto")
    true = _true_mount(3.0, -2.0)
    depth = render(shapes, sensor, true_mount=true).depth
    result = Pipeline(sensor, ONE_FRAME).process(DepthFrame(0.0, depth, sensor))
    assert result.ground_status == "estimated"
    for shape in shapes:
        errors = [np.linalg.norm(np.array(o.nearest) - shape.nearest()) for o in result.obstacles]
        assert min(errors) <= 0.05
    for o in result.obstacles:
        assert min(s.footprint_distance(o.nearest) for s in shapes) <= 0.05


def test_the_floor_plane_is_kept_across_frames_and_re_estimated_when_it_drifts() -> None:
    sensor = camera_sensor(ground="auto")
    pipeline = Pipeline(sensor, ONE_FRAME)
    statuses = []
    planes = []
    for i, tilt in enumerate([0.0, 0.0, 0.0, 2.0, 2.0, 2.0]):
        (depth,) = _frames(
            [Box((2.0, 0.0), (0.4, 0.4), 0.5)], sensor, _true_mount(tilt, 0.0), 1, seed=i
        )
        result = pipeline.process(DepthFrame(i / 30, depth, sensor, index=i))
        statuses.append(result.ground_status)
        planes.append(result.ground_plane)
        assert len(result.obstacles) == 1
    assert statuses == ["estimated", "kept", "kept", "estimated", "kept", "kept"]
    assert planes[1] == planes[0] and planes[2] == planes[0]  # kept unchanged: stable heights
    assert angle_between(planes[3][:3], planes[0][:3]) == pytest.approx(
        math.radians(2.0), abs=math.radians(0.3)
    )


def test_a_large_table_top_is_not_taken_for_the_floor() -> None:
    """Without a mount, the floor is the lowest plane with (almost) nothing under it."""
    table = Box((1.6, 0.0), (1.2, 2.0), 0.75)
    sensor = camera_sensor(ground="auto", z=1.2, pitch_deg=35.0)
    unmounted = replace(sensor, mount=None)
    depth = render([table], sensor).depth
    on_table = np.count_nonzero(render([table], sensor).labels == 0)
    assert on_table > 0.3 * depth.size  # the table fills a good part of the view
    result = Pipeline(unmounted, ONE_FRAME).process(DepthFrame(0.0, depth, unmounted))
    assert result.ground_status == "estimated"
    assert result.body2base[2, 3] == pytest.approx(1.2, abs=0.02)  # camera height above the floor
    (o,) = result.obstacles
    assert o.height == pytest.approx(0.75, abs=0.02)


def test_without_a_mount_the_base_frame_is_under_the_camera_on_the_floor() -> None:
    box = Box((2.1, 0.3), (0.3, 0.3), 0.5)
    sensor = camera_sensor(ground="auto", x=0.1, z=0.8, pitch_deg=25.0)
    unmounted = replace(sensor, mount=None)
    depth = render([box], sensor).depth
    result = Pipeline(unmounted, ONE_FRAME).process(DepthFrame(0.0, depth, unmounted))
    (o,) = result.obstacles
    # the base origin is the camera's foot point: 0.1 m behind the robot centre here
    assert np.allclose(o.nearest, box.nearest((0.1, 0.0)) - [0.1, 0.0], atol=0.03)
    assert o.height == pytest.approx(0.5, abs=0.01)
    _, _, c, d = result.ground_plane  # in the camera's body frame
    assert d == pytest.approx(0.8, abs=0.01)
    assert math.degrees(math.acos(c)) == pytest.approx(25.0, abs=0.3)


def test_without_floor_or_mount_every_point_counts_as_an_obstacle() -> None:
    """A camera facing a wall close up, no mount: no floor to find, so nothing is
    discarded as floor (the cautious choice) and the wall is an obstacle."""
    wall = Box((0.9, 0.0), (0.2, 6.0), 3.0)
    sensor = camera_sensor(ground="auto", pitch_deg=0.0, z=1.5)
    unmounted = replace(sensor, mount=None)
    depth = render([wall], sensor).depth
    result = Pipeline(unmounted, ONE_FRAME).process(DepthFrame(0.0, depth, unmounted))
    assert result.ground_status == "none"
    assert result.ground_plane is None
    assert len(result.obstacles) >= 1
    assert min(math.hypot(*o.nearest) for o in result.obstacles) == pytest.approx(0.7, abs=0.02)


def test_with_a_mount_and_no_floor_in_view_the_stated_mount_is_used() -> None:
    wall = Box((1.0, 0.0), (0.2, 6.0), 3.0)
    sensor = camera_sensor(ground="auto", pitch_deg=-20.0, z=0.5)  # looking up at a wall
    depth = render([wall], sensor, floor=False).depth
    result = Pipeline(sensor, ONE_FRAME).process(DepthFrame(0.0, depth, sensor))
    assert result.ground_status == "stated"
    (o,) = result.obstacles
    assert o.nearest[0] == pytest.approx(0.9, abs=0.01)


def test_the_floor_of_a_point_cloud_is_estimated_too() -> None:
    """ground = "auto" on a cloud (body frame) from a camera tilted 3 degrees off its stated mount."""
    from interfaces.frames import CloudFrame
    from interfaces.sensor import OPTICAL2BODY

    box = Box((2.0, 0.3), (0.3, 0.3), 0.4)
    sensor = camera_sensor(ground="auto")
    depth = render([box], sensor, true_mount=_true_mount(3.0, 0.0)).depth.astype(np.float64)
    intr = sensor.intrinsics
    assert intr is not None
    u, v = np.meshgrid(np.arange(intr.width), np.arange(intr.height))
    optical = np.stack(
        [(u - intr.cx) / intr.fx * depth, (v - intr.cy) / intr.fy * depth, depth], -1
    )
    body = optical[depth > 0] @ OPTICAL2BODY.T
    cloud_sensor = replace(sensor, kind="cloud")
    result = Pipeline(cloud_sensor, ONE_FRAME).process(CloudFrame(0.0, body, cloud_sensor))
    assert result.ground_status == "estimated"
    assert min(np.linalg.norm(np.array(o.nearest) - box.nearest()) for o in result.obstacles) < 0.05
    assert all(box.footprint_distance(o.nearest) < 0.05 for o in result.obstacles)
    known = Pipeline(replace(cloud_sensor, ground="known"), ONE_FRAME)
    assert (
        len(known.process(CloudFrame(0.0, body, replace(cloud_sensor, ground="known"))).obstacles)
        > 1
    )
