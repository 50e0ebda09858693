"""The pipeline on synthetic frames with ground truth: accuracy, inputs, bad inputs."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from perception_synthetic import (
    KINECT,
    Box,
    Cylinder,
    add_kinect_noise,
    camera_sensor,
    kinect_sigma,
    mesh_nearest,
    render,
    to_uint16,
)

from interfaces.frames import CloudFrame, DepthFrame, ScanFrame
from interfaces.sensor import OPTICAL2BODY, Intrinsics, Mount, ScanGeometry, SensorDescription
from perception import STAGES, PerceptionParams, Pipeline, TrackingParams
from perception.errors import FrameError

ONE_FRAME = PerceptionParams(tracking=TrackingParams(confirm_frames=1))


def _polar(r: float, deg: float) -> tuple[float, float]:
    a = math.radians(deg)
    return (0.1 + r * math.cos(a), r * math.sin(a))


def _detect(shapes, sensor, depth=None, params=ONE_FRAME):  # type: ignore[no-untyped-def]
    if depth is None:
        depth = render(shapes, sensor).depth
    return Pipeline(sensor, params).process(DepthFrame(0.0, depth, sensor))


def _match(result, shapes, tolerance=0.05):  # type: ignore[no-untyped-def]
    """Per shape: its detection (the nearest detection lying on it) and the distance of that
    detection's nearest point from the exact one. Every detection must lie on a shape:
    nothing is found where there is nothing. A surface seen at a grazing angle (a low
    obstacle's top, seen from just above) is sampled sparser than two voxels and may
    come out as extra clusters behind the obstacle's front; they lie on the obstacle."""
    obstacles = result.obstacles
    owner = []
    for o in obstacles:
        d = [shape.footprint_distance(o.nearest) for shape in shapes]
        assert min(d) <= tolerance, f"{o} lies on no obstacle"
        owner.append(int(np.argmin(d)))
    out = []
    for k, shape in enumerate(shapes):
        mine = [i for i, w in enumerate(owner) if w == k]
        assert mine, f"{shape} not found"
        i = min(mine, key=lambda i: math.hypot(*obstacles[i].nearest))
        out.append((i, float(np.linalg.norm(np.array(obstacles[i].nearest) - shape.nearest()))))
    return out


# Three obstacles in angular sectors 18 degrees apart, fully inside the 62 degree field of
# view and the 5 m range, not hiding each other and more than 3 voxels apart (so that they
# are three clusters, see test_clusters); heights from 10 cm.
obstacle = st.tuples(
    st.sampled_from(["box", "cylinder"]),
    st.floats(1.2, 4.2),  # range from the camera, m
    st.floats(0.10, 1.5),  # height, m
    st.floats(0.06, 0.2),  # box half-width / cylinder radius, m
    st.floats(-math.pi, math.pi),  # box yaw
)
SECTORS = (-18.0, 0.0, 18.0)


def _shape(kind: str, r: float, deg: float, h: float, size: float, yaw: float):  # type: ignore[no-untyped-def]
    c = _polar(r, deg)
    if kind == "box":
        return Box(c, (2 * size, 1.5 * size), h, yaw)
    return Cylinder(c, size, h)


def _bounding_radius(kind: str, size: float) -> float:
    return size * 1.25 if kind == "box" else size


def _separated(specs: list, gap: float) -> bool:
    centres = [np.array(_polar(r, deg)) for (_, r, *_), deg in zip(specs, SECTORS)]
    for i in range(len(specs)):
        kind, r, _, size, _ = specs[i]
        half = math.degrees(math.asin(min(1.0, _bounding_radius(kind, size) / r)))
        if abs(SECTORS[i]) + half > 28.0:  # inside the field of view
            return False
        for j in range(i + 1, len(specs)):
            kj, rj, _, sj, _ = specs[j]
            reach = _bounding_radius(kind, size) + _bounding_radius(kj, sj)
            if np.linalg.norm(centres[i] - centres[j]) < reach + gap:
                return False
            half_j = math.degrees(math.asin(min(1.0, _bounding_radius(kj, sj) / rj)))
            if abs(SECTORS[i] - SECTORS[j]) < half + half_j + 1.0:  # no occlusion
                return False
    return True


@given(st.lists(obstacle, min_size=3, max_size=3), st.sampled_from([0.05, 0.04]))
@settings(max_examples=40, deadline=None, derandomize=True)
def test_every_obstacle_at_least_10cm_tall_is_found_with_its_nearest_point_within_one_voxel(
    specs: list, voxel: float
) -> None:
    assume(_separated(specs, 3 * voxel))
    shapes = [_shape(k, r, deg, h, s, y) for (k, r, h, s, y), deg in zip(specs, SECTORS)]
    params = replace(ONE_FRAME, voxel_size=voxel)
    result = _detect(shapes, camera_sensor(), params=params)
    matches = _match(result, shapes, voxel)
    assert len({i for i, _ in matches}) == 3
    for _, error in matches:
        assert error <= voxel


def test_the_analytic_nearest_point_is_the_mesh_nearest_point() -> None:
    """The oracle of the accuracy tests agrees with Open3D's closest-point query."""
    for shape in (Box((2.0, 0.4), (0.3, 0.5), 0.6, 0.7), Cylinder((1.5, -0.6), 0.2, 0.4)):
        np.testing.assert_allclose(mesh_nearest(shape, 0.2)[:2], shape.nearest(), atol=3e-3)


def test_a_10cm_box_at_the_far_end_of_the_range_is_found() -> None:
    box = Box(_polar(4.4, 5.0), (0.3, 0.3), 0.10)
    result = _detect([box], camera_sensor())
    ((_, error),) = _match(result, [box])
    assert error <= 0.05


def test_with_kinect_noise_obstacles_are_found_at_their_distance() -> None:
    """Under z^2 noise the nearest point's distance stays within a voxel plus 3 sigma."""
    rng = np.random.default_rng(5)
    shapes = [
        Box(_polar(1.5, -15), (0.3, 0.3), 0.4),
        Cylinder(_polar(3.5, 2), 0.15, 0.8),
        Box(_polar(2.5, 18), (0.2, 0.4), 0.15, 0.3),
    ]
    sensor = camera_sensor()
    exact = render(shapes, sensor).depth
    for _ in range(3):
        result = _detect(shapes, sensor, depth=to_uint16(add_kinect_noise(exact, rng)))
        for (i, _), shape in zip(_match(result, shapes, 0.05 + 3 * kinect_sigma(4.0)), shapes):
            d = float(np.linalg.norm(shape.nearest()))
            got = math.hypot(*result.obstacles[i].nearest)
            assert abs(got - d) <= 0.05 + 3 * kinect_sigma(d)


def test_obstacle_geometry_describes_the_seen_part_of_the_obstacle() -> None:
    box = Box(_polar(2.0, 0.0), (0.4, 0.3), 0.6)
    (o,) = _detect([box], camera_sensor()).obstacles
    assert o.height == pytest.approx(0.6, abs=0.01)
    assert o.extent[2] == pytest.approx(0.6 - 0.05, abs=0.02)  # from the band's bottom up
    assert o.extent[1] == pytest.approx(0.3, abs=0.02)  # the visible face is 0.3 wide
    assert o.centroid[0] == pytest.approx(box.nearest()[0], abs=0.03)  # the front face
    assert o.n_points > 1000


def test_an_empty_floor_gives_no_obstacles() -> None:
    sensor = camera_sensor()
    result = _detect([], sensor)
    assert result.obstacles == () and result.n_valid > 0


@pytest.mark.parametrize("fill", [0, np.nan, np.inf])
def test_an_all_invalid_frame_gives_no_obstacles(fill: float) -> None:
    for ground in ("known", "auto"):
        sensor = camera_sensor(ground=ground)
        depth = np.full((480, 640), fill, dtype=np.float32)
        if fill == 0:
            depth = depth.astype(np.uint16)
        result = Pipeline(sensor, ONE_FRAME).process(DepthFrame(0.0, depth, sensor))
        assert result.obstacles == () and result.n_valid == 0
        assert result.points_base.shape == (0, 3)


def test_uint16_and_float_depth_give_the_same_obstacles() -> None:
    shapes = [Box(_polar(2.0, -10), (0.3, 0.3), 0.5), Cylinder(_polar(3.0, 12), 0.2, 1.0)]
    sensor = camera_sensor()
    metres = render(shapes, sensor).depth
    a = _detect(shapes, sensor, depth=metres)
    b = _detect(shapes, sensor, depth=to_uint16(metres))
    tum = replace(sensor, depth_scale=5000.0)
    c = _detect(shapes, tum, depth=to_uint16(metres, 5000.0))
    assert len(a.obstacles) == len(b.obstacles) == len(c.obstacles)
    for x, y, z in zip(a.obstacles, b.obstacles, c.obstacles):
        # 1 mm (0.2 mm) raw steps: the same distance; the point may slide along a face
        assert math.hypot(*x.nearest) == pytest.approx(math.hypot(*y.nearest), abs=1.5e-3)
        assert math.hypot(*x.nearest) == pytest.approx(math.hypot(*z.nearest), abs=1.5e-3)
        assert np.allclose(x.nearest, y.nearest, atol=0.01)


def test_image_space_stride_still_finds_the_obstacles() -> None:
    shapes = [Box(_polar(1.5, -10), (0.3, 0.3), 0.5), Cylinder(_polar(3.5, 12), 0.2, 0.3)]
    sensor = camera_sensor()
    result = _detect(shapes, sensor, params=replace(ONE_FRAME, stride=2))
    assert all(e <= 0.05 for _, e in _match(result, shapes))
    assert result.n_valid < 640 * 480 / 4 + 1


def test_threads_do_not_change_the_result() -> None:
    shapes = [Box(_polar(1.5, -10), (0.3, 0.3), 0.5), Cylinder(_polar(3.5, 12), 0.2, 0.3)]
    sensor = camera_sensor()
    depth = render(shapes, sensor).depth
    one = _detect(shapes, sensor, depth, replace(ONE_FRAME, threads=1))
    two = _detect(shapes, sensor, depth, replace(ONE_FRAME, threads=2))
    assert [o.nearest for o in one.obstacles] == [o.nearest for o in two.obstacles]
    assert [o.n_points for o in one.obstacles] == [o.n_points for o in two.obstacles]
    for a, b in zip(one.obstacles, two.obstacles):
        assert np.allclose(a.centroid, b.centroid, atol=1e-4)  # sums in another order


def test_every_frame_records_its_stage_timings() -> None:
    result = _detect([Box(_polar(2.0, 0), (0.3, 0.3), 0.5)], camera_sensor())
    assert set(result.timings) == {*STAGES, "total"}
    assert all(v >= 0 for v in result.timings.values())
    assert result.timings["total"] >= sum(result.timings[s] for s in STAGES) * 0.999


def test_points_and_labels_are_the_frame_and_its_clusters() -> None:
    shapes = [Box(_polar(2.0, -10), (0.3, 0.3), 0.5), Cylinder(_polar(3.0, 12), 0.2, 1.0)]
    result = _detect(shapes, camera_sensor())
    pts, labels = result.points_base, result.point_labels
    assert pts.shape == (result.n_valid, 3) and pts.dtype == np.float32
    for i, o in enumerate(result.detections):
        assert np.count_nonzero(labels == i) == o.n_points
        own = pts[labels == i]
        d = np.hypot(own[:, 0], own[:, 1])
        assert own[np.argmin(d), :2] == pytest.approx(o.nearest, abs=1e-6)
    floor = pts[labels == -1]
    assert np.percentile(np.abs(floor[:, 2]), 90) < 0.01  # the rest is the floor


# -- other inputs -------------------------------------------------------------------------


def test_a_point_cloud_of_the_frame_gives_the_same_obstacles() -> None:
    shapes = [Box(_polar(2.0, -10), (0.3, 0.3), 0.5), Cylinder(_polar(3.0, 12), 0.2, 1.0)]
    sensor = camera_sensor()
    depth = render(shapes, sensor).depth
    from_depth = _detect(shapes, sensor, depth)
    z = depth.astype(np.float64)
    u, v = np.meshgrid(np.arange(640), np.arange(480))
    optical = np.stack(
        [(u - KINECT.cx) / KINECT.fx * z, (v - KINECT.cy) / KINECT.fy * z, z], axis=-1
    )
    optical[z == 0] = np.nan
    cloud_sensor = replace(sensor, kind="cloud")
    # organized, optical frame
    a = Pipeline(cloud_sensor, ONE_FRAME).process(
        CloudFrame(0.0, optical, cloud_sensor, meta={"frame": "optical"})
    )
    # unorganized, body frame
    body = optical.reshape(-1, 3) @ OPTICAL2BODY.T
    b = Pipeline(cloud_sensor, ONE_FRAME).process(
        CloudFrame(0.0, body.astype(np.float32), cloud_sensor)
    )
    for result in (a, b):
        assert len(result.obstacles) == 2
        for x, y in zip(from_depth.obstacles, result.obstacles):
            assert np.allclose(x.nearest, y.nearest, atol=0.01)
            assert abs(x.n_points - y.n_points) <= 0.01 * x.n_points
    assert a.points_base.shape[0] == a.n_valid
    assert np.count_nonzero(a.point_labels == 0) == a.detections[0].n_points


def _scan_of_circles(circles, n=720, r_max=5.6):  # type: ignore[no-untyped-def]
    angles = -math.pi + np.arange(n) * (2 * math.pi / n)
    ranges = np.full(n, np.inf)
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    for (cx, cy), rad in circles:
        b = d @ np.array([cx, cy])
        disc = b * b - (cx * cx + cy * cy - rad * rad)
        t = b - np.sqrt(np.maximum(disc, 0))
        hit = (disc >= 0) & (t > 0)
        ranges = np.where(hit & (t < ranges), t, ranges)
    ranges[ranges > r_max] = np.inf
    return angles[0], 2 * math.pi / n, ranges


def test_a_range_scan_gives_one_obstacle_per_cylinder() -> None:
    circles = [((1.5, 0.5), 0.135), ((2.5, -1.0), 0.135), ((-1.0, 2.0), 0.3)]
    amin, inc, ranges = _scan_of_circles(circles)
    ranges[::50] = np.nan  # dropouts
    mount = Mount.from_rpy(0.2, 0.0, 0.07, 0.0, 0.0, 0.0)
    sensor = SensorDescription(
        kind="scan", min_range=0.05, max_range=5.6, mount=mount, scan=ScanGeometry(amin, inc, 720)
    )
    result = Pipeline(sensor, ONE_FRAME).process(
        ScanFrame(0.0, ranges, amin, inc, 0.02, 5.6, sensor)
    )
    assert len(result.obstacles) == 3
    for c, rad in circles:
        centre_base = np.array(c) + np.array([0.2, 0.0])
        exact = centre_base - rad * centre_base / np.linalg.norm(centre_base)
        assert min(np.linalg.norm(np.array(o.nearest) - exact) for o in result.obstacles) < 0.05
    assert all(o.height == pytest.approx(0.07) for o in result.obstacles)


def test_scan_returns_outside_the_range_limits_are_no_returns() -> None:
    amin, inc, ranges = _scan_of_circles([((1.5, 0.0), 0.135)])
    sensor = SensorDescription(kind="scan", min_range=0.0, max_range=1.0, ground="auto")
    result = Pipeline(sensor, ONE_FRAME).process(
        ScanFrame(0.0, ranges, amin, inc, 0.02, 5.6, sensor)
    )
    assert result.obstacles == ()  # the cylinder is beyond the sensor's 1 m


# -- bad input -------------------------------------------------------------------------------


def test_frames_that_do_not_fit_the_pipeline_are_refused() -> None:
    sensor = camera_sensor()
    pipeline = Pipeline(sensor)
    with pytest.raises(FrameError, match=r"depth image is 320x240 \(WxH\) but .* 640x480"):
        pipeline.process(DepthFrame(0.0, np.zeros((240, 320), np.uint16), sensor))
    with pytest.raises(FrameError, match="dtype must be uint16"):
        pipeline.process(DepthFrame(0.0, np.zeros((480, 640), np.int64), sensor))
    other = replace(sensor, intrinsics=Intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5))
    with pytest.raises(FrameError, match="differs from the pipeline's in: intrinsics"):
        pipeline.process(DepthFrame(0.0, np.zeros((480, 640), np.uint16), other))
    cloud_sensor = replace(sensor, kind="cloud")
    with pytest.raises(
        FrameError, match="a cloud frame was given to a pipeline for a 'depth' sensor"
    ):
        pipeline.process(CloudFrame(0.0, np.zeros((5, 3)), cloud_sensor))
    with pytest.raises(FrameError, match="expected a DepthFrame, CloudFrame or ScanFrame"):
        pipeline.process(np.zeros((480, 640)))  # type: ignore[arg-type]


def test_bad_clouds_and_scans_are_refused() -> None:
    cloud_sensor = SensorDescription(kind="cloud", ground="auto")
    pipeline = Pipeline(cloud_sensor)
    with pytest.raises(
        FrameError, match=r"points must be \(N, 3\) or organized \(H, W, 3\), got shape \(5, 4\)"
    ):
        pipeline.process(CloudFrame(0.0, np.zeros((5, 4)), cloud_sensor))
    with pytest.raises(FrameError, match="floating point metres, got dtype int64"):
        pipeline.process(CloudFrame(0.0, np.zeros((5, 3), dtype=np.int64), cloud_sensor))
    scan_sensor = SensorDescription(kind="scan", ground="auto", scan=ScanGeometry(-1.0, 0.01, 100))
    scan = Pipeline(scan_sensor)
    with pytest.raises(
        FrameError, match=r"99 ranges but the sensor description's \[scan\] has n_beams = 100"
    ):
        scan.process(ScanFrame(0.0, np.ones(99), -1.0, 0.01, 0.1, 5.0, scan_sensor))
    with pytest.raises(FrameError, match="angle_increment must be non-zero"):
        scan.process(ScanFrame(0.0, np.ones(100), -1.0, 0.0, 0.1, 5.0, scan_sensor))
    with pytest.raises(FrameError, match="need 0 <= range_min < range_max"):
        scan.process(ScanFrame(0.0, np.ones(100), -1.0, 0.01, 5.0, 1.0, scan_sensor))
    with pytest.raises(FrameError, match="ranges must be 1-D"):
        scan.process(ScanFrame(0.0, np.ones((10, 10)), -1.0, 0.01, 0.1, 5.0, scan_sensor))


def test_intrinsics_that_do_not_fit_the_image_are_refused_at_construction() -> None:
    bad = camera_sensor(Intrinsics(640, 480, 525.0, 525.0, 1319.5, 239.5))
    with pytest.raises(FrameError, match=r"cx = 1319.5 lies outside the 640x480 image"):
        Pipeline(bad)
