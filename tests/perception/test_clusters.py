"""Clustering on the ground-plane grid, with Open3D's DBSCAN as the oracle."""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception import PerceptionParams, detect
from perception.grid import GridSpec
from perception.pipeline import cluster_points

V = 0.05  # voxel size of these tests


def _bin(points: np.ndarray, params: PerceptionParams):  # type: ignore[no-untyped-def]
    spec = GridSpec.covering(-1.0, 4.0, -2.0, 2.0, params.voxel_size, 10**6)
    count, clusters = cluster_points(points, np.eye(4), spec, params)
    return spec, count, clusters


def _partition(keys: np.ndarray, labels: np.ndarray) -> set[frozenset[int]]:
    groups: dict[int, set[int]] = {}
    for k, lab in zip(keys.tolist(), labels.tolist()):
        if lab >= 0:
            groups.setdefault(lab, set()).add(k)
    return {frozenset(g) for g in groups.values()}


points_strategy = st.lists(
    st.tuples(st.floats(0.0, 1.5), st.floats(-0.7, 0.7), st.floats(0.06, 1.0)),
    min_size=1,
    max_size=120,
)


@given(points_strategy, st.sampled_from([4, 8]))
@settings(max_examples=60, deadline=None)
def test_clusters_are_dbscan_on_the_occupied_cell_centres(pts: list, connectivity: int) -> None:
    """8-connectivity = DBSCAN(eps just above sqrt(2) voxels, min_points 1) on cell centres;
    4-connectivity = the same with eps just above one voxel."""
    points = np.asarray(pts, dtype=np.float64)
    params = PerceptionParams(
        voxel_size=V, min_cell_points=1, min_cluster_points=1, connectivity=connectivity
    )
    spec, count, clusters = _bin(points, params)
    ours = _partition(clusters.keys, clusters.key_detection)
    keys = np.flatnonzero(count > 0)
    centres = spec.centres()[keys]
    cloud = o3d.geometry.PointCloud(
        o3d.utility.Vector3dVector(np.column_stack([centres, np.zeros(len(keys))]))
    )
    eps = V * (math.sqrt(2) if connectivity == 8 else 1.0) * 1.001
    oracle_labels = np.asarray(cloud.cluster_dbscan(eps=eps, min_points=1))
    assert ours == _partition(keys, oracle_labels)


def test_clusters_match_dbscan_on_the_points_of_a_rendered_scene() -> None:
    """On real obstacle points (rendered boxes and cylinders), the clusters are DBSCAN's
    with eps of two voxels: same count, same membership."""
    from perception_synthetic import Box, Cylinder, camera_sensor, render

    from interfaces.frames import DepthFrame
    from perception import Pipeline, TrackingParams

    shapes = [
        Box((1.6, 0.6), (0.3, 0.3), 0.5),
        Cylinder((2.2, -0.4), 0.15, 0.8),
        Box((3.0, 0.3), (0.4, 0.2), 0.3, 0.5),
    ]
    sensor = camera_sensor()
    r = render(shapes, sensor)
    result = Pipeline(sensor, PerceptionParams(tracking=TrackingParams(confirm_frames=1))).process(
        DepthFrame(0.0, r.depth, sensor)
    )
    pts = result.points_base
    band = (pts[:, 2] >= 0.05) & (pts[:, 2] <= 2.0)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts[band].astype(np.float64)))
    down = cloud.voxel_down_sample(0.02)
    oracle = np.asarray(down.cluster_dbscan(eps=2 * V, min_points=3))
    assert oracle.max() + 1 == len(result.detections) == 3
    # every oracle cluster falls in exactly one of ours
    ours = result.point_labels[band]
    down_pts = np.asarray(down.points)
    spec = result.clusters.spec
    per_cell = result.clusters.cell_detection()
    down_labels = per_cell[spec.keys(down_pts[:, :2])]
    for k in range(oracle.max() + 1):
        assert len(set(down_labels[oracle == k].tolist()) - {-1}) == 1
    # in-band points outside every cluster are only those of single-point (noise) cells
    assert set(ours.tolist()) <= {-1, 0, 1, 2}
    assert np.mean(ours == -1) < 0.005


def _slab(x0: float, x1: float, y0: float, y1: float, step: float = 0.01) -> np.ndarray:
    xs, ys, zs = np.meshgrid(np.arange(x0, x1, step), np.arange(y0, y1, step), [0.2, 0.4])
    return np.column_stack([xs.ravel(), ys.ravel(), zs.ravel()])


@pytest.mark.parametrize("gap_voxels", [2.05, 2.5, 4.0])
def test_two_obstacles_more_than_two_voxels_apart_are_two_clusters(gap_voxels: float) -> None:
    gap = gap_voxels * V
    rng = np.random.default_rng(1)
    for _ in range(20):  # wherever the gap falls on the grid
        y0 = rng.uniform(-0.2, 0.2)
        a = _slab(1.0, 1.3, y0 - 0.3, y0)
        b = _slab(1.0, 1.3, y0 + gap + 0.005, y0 + gap + 0.3)
        assert len(detect(np.vstack([a, b]), PerceptionParams())) == 2


def test_two_obstacles_more_than_two_diagonal_voxels_apart_are_two_clusters() -> None:
    """In any direction the guarantee is 2 sqrt(2) voxels (cells touch at corners)."""
    rng = np.random.default_rng(2)
    d = 2 * math.sqrt(2) * V * 1.01 / math.sqrt(2)  # per axis
    for _ in range(20):
        x, y = rng.uniform(1.0, 2.0), rng.uniform(-0.5, 0.5)
        a = _slab(x - 0.2, x, y - 0.2, y)
        b = _slab(x + d + 0.001, x + d + 0.2, y + d + 0.001, y + d + 0.2)
        assert len(detect(np.vstack([a, b]), PerceptionParams())) == 2


def test_touching_obstacles_are_one_cluster() -> None:
    a = _slab(1.0, 1.3, -0.3, 0.0)
    b = _slab(1.0, 1.3, 0.02, 0.3)  # 2 cm apart: neighbouring cells
    assert len(detect(np.vstack([a, b]), PerceptionParams())) == 1


def test_isolated_noise_points_are_dropped_by_the_support_filters() -> None:
    rng = np.random.default_rng(4)
    obstacle = _slab(2.0, 2.3, -0.1, 0.2)
    noise = np.column_stack(
        [rng.uniform(0.5, 4.0, 40), rng.uniform(-2, 2, 40), rng.uniform(0.1, 1.5, 40)]
    )
    found = detect(np.vstack([obstacle, noise]), PerceptionParams())
    assert len(found) == 1
    assert found[0].nearest[0] == pytest.approx(2.0, abs=1e-6)
    # without the filters every noise point is an obstacle
    loose = PerceptionParams(min_cell_points=1, min_cluster_points=1)
    assert len(detect(np.vstack([obstacle, noise]), loose)) > 30


def test_cluster_geometry_is_exact_over_its_points() -> None:
    pts = np.array([[1.0, 0.5, 0.3], [1.04, 0.52, 0.9], [1.02, 0.47, 0.1]] * 5)
    (o,) = detect(pts, PerceptionParams(min_cell_points=1, min_cluster_points=1))
    d = np.hypot(pts[:, 0], pts[:, 1])
    assert o.nearest == pytest.approx(tuple(pts[np.argmin(d), :2]), abs=1e-6)
    assert o.centroid == pytest.approx(tuple(pts.mean(axis=0)), abs=1e-6)
    assert o.extent == pytest.approx((0.04, 0.05, 0.8), abs=1e-6)
    assert o.height == pytest.approx(0.9, abs=1e-6)
    assert o.n_points == 15


def test_points_outside_the_height_band_are_not_obstacles() -> None:
    floor = _slab(1.0, 2.0, -0.5, 0.5)
    floor[:, 2] = 0.02  # below min_height
    overhead = _slab(1.0, 2.0, -0.5, 0.5)
    overhead[:, 2] = 2.5  # above max_height
    assert detect(np.vstack([floor, overhead]), PerceptionParams()) == ()


def test_detect_measures_heights_from_a_given_floor_plane() -> None:
    tilt = math.radians(5)
    pts = _slab(1.0, 1.3, -0.1, 0.2)
    # the floor rises along x; points 0.2 and 0.4 above it
    pts[:, 2] += math.tan(tilt) * pts[:, 0]
    plane = (-math.sin(tilt), 0.0, math.cos(tilt), 0.0)
    (o,) = detect(pts, PerceptionParams(), ground_plane=plane)
    assert o.height == pytest.approx(0.4 * math.cos(tilt) + 0.0, abs=0.02)
