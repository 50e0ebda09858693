"""Ray-cast depth images and scans: exact z-depth, pixel centres, labels."""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d
import pytest

from datasets.errors import RenderError
from datasets.render import (
    LABEL_FLOOR,
    LABEL_NONE,
    LABEL_OBSTACLE0,
    SceneRenderer,
    base2world,
    obstacle_ids,
)
from datasets.scene import SCENES_DIR
from interfaces.scene import BoxObstacle, CircleObstacle, MeshObstacle, RobotSpec, Scene
from interfaces.sensor import Intrinsics, Mount, ScanGeometry, SensorDescription
from interfaces.state import RobotState


def camera(width=640, height=480, f=525.0, mount=None, cx=None, cy=None) -> SensorDescription:
    return SensorDescription(
        kind="depth",
        intrinsics=Intrinsics(
            width,
            height,
            f,
            f,
            (width - 1) / 2 if cx is None else cx,
            (height - 1) / 2 if cy is None else cy,
        ),
        depth_scale=1000.0,
        mount=mount or Mount.from_rpy(0.1, 0.02, 0.3, 0.0, 0.3, 0.0),
    )


def deproject_world(depth, sensor, optical2world):
    """Our own deprojection (pixel centres at integers): (N, 3) world points and (v, u)."""
    intr = sensor.intrinsics
    v, u = np.nonzero(depth > 0)
    z = depth[v, u].astype(np.float64)
    points_cam = np.stack([(u - intr.cx) * z / intr.fx, (v - intr.cy) * z / intr.fy, z], axis=1)
    points_world = points_cam @ optical2world[:3, :3].T + optical2world[:3, 3]
    return points_world, v, u


def test_round_trip_depth_to_points_lands_on_the_mesh_within_a_millimetre():
    table = str(SCENES_DIR / "meshes" / "table.obj")
    scene = Scene(
        robot=RobotSpec(goal=(5.0, 0.0)),
        obstacles=(
            BoxObstacle(center=(2.2, 0.4), size=(0.5, 0.4), yaw=0.4, height=0.7),
            CircleObstacle(center=(1.5, -0.5), radius=0.25, height=0.5),
            MeshObstacle(path=table, position=(3.2, -0.3, 0.0), yaw=0.2, height=0.72),
        ),
    )
    renderer = SceneRenderer(scene)
    sensor = camera(mount=Mount.from_rpy(0.12, -0.03, 0.35, 0.02, 0.28, -0.05))
    state = RobotState(t=0.0, x=0.3, y=0.1, theta=0.12)
    render = renderer.depth(sensor, state)
    points, v, u = deproject_world(render.depth, sensor, render.optical2world)
    assert len(points) > 0.9 * render.depth.size
    check = o3d.t.geometry.RaycastingScene()
    for _, mesh in renderer.meshes():
        check.add_triangles(
            o3d.core.Tensor(mesh.vertices.astype(np.float32)),
            o3d.core.Tensor(mesh.triangles.astype(np.uint32)),
        )
    # the floor is far larger than the scene: measure it exactly as z = 0
    floor = render.labels[v, u] == LABEL_FLOOR
    assert np.abs(points[floor, 2]).max() < 1e-3
    distance = check.compute_distance(o3d.core.Tensor(points[~floor].astype(np.float32))).numpy()
    assert distance.max() < 1e-3, f"worst point {distance.max() * 1000:.2f} mm off the mesh"


def test_half_pixel_shift_would_leave_the_floor_by_more_than_a_millimetre():
    # the round trip above detects a pixel-centre mix-up: the same points deprojected
    # with Open3D's u + 0.5 convention miss the floor
    scene = Scene(robot=RobotSpec(goal=(5.0, 0.0)))
    sensor = camera()
    render = SceneRenderer(scene).depth(sensor, RobotState(0.0, 0.0, 0.0, 0.0))
    intr = sensor.intrinsics
    shifted = SensorDescription(
        kind="depth",
        intrinsics=Intrinsics(
            intr.width, intr.height, intr.fx, intr.fy, intr.cx - 0.5, intr.cy - 0.5
        ),
        mount=sensor.mount,
    )
    points, _v, _ = deproject_world(render.depth, shifted, render.optical2world)
    assert np.abs(points[:, 2]).max() > 1e-3


def test_depth_is_the_optical_z_not_the_ray_length():
    # a level camera facing a wall square to its axis sees the same depth in every pixel
    wall = BoxObstacle(center=(3.05, 0.0), size=(0.1, 8.0), height=3.0)
    scene = Scene(robot=RobotSpec(goal=(1.0, 0.0)), obstacles=(wall,), floor=False)
    sensor = camera(mount=Mount.from_rpy(0.2, 0.0, 1.5, 0.0, 0.0, 0.0))
    render = SceneRenderer(scene).depth(sensor, RobotState(0.0, 0.0, 0.0, 0.0))
    hit = render.labels == LABEL_OBSTACLE0
    assert hit.all()
    np.testing.assert_allclose(render.depth, 3.0 - 0.2, atol=2e-6)
    # the incidence cosine is the cosine of the ray's angle off the axis
    intr = sensor.intrinsics
    u = (np.arange(intr.width) - intr.cx) / intr.fx
    v = (np.arange(intr.height) - intr.cy) / intr.fy
    expected = 1.0 / np.sqrt(1.0 + u[None, :] ** 2 + v[:, None] ** 2)
    np.testing.assert_allclose(render.incidence_cos, expected, atol=1e-5)


def test_an_edge_between_pixel_centres_splits_labels_where_integer_centres_predict():
    # wall face at x = 2.5 m; a box's side edge projects to column u_edge = 400.3:
    # columns 0..400 (centres left of the edge, i.e. world y > y_edge) see the box
    sensor = camera(mount=Mount.from_rpy(0.0, 0.0, 0.5, 0.0, 0.0, 0.0))
    intr = sensor.intrinsics
    depth = 2.5
    u_edge = 400.3
    y_edge = -(u_edge - intr.cx) * depth / intr.fx  # optical x = -world y
    box = BoxObstacle(center=(2.75, (y_edge + 3.0) / 2), size=(0.5, 3.0 - y_edge), height=2.0)
    scene = Scene(robot=RobotSpec(goal=(1.0, 0.0)), obstacles=(box,), floor=False)
    labels = SceneRenderer(scene).depth(sensor, RobotState(0.0, 0.0, 0.0, 0.0)).labels
    row = labels[int(intr.cy)]
    columns = np.nonzero(row == LABEL_OBSTACLE0)[0]
    assert columns.min() == 0 and columns.max() == 400
    assert (row[401:] == LABEL_NONE).all()


def test_labels_name_the_floor_and_each_obstacle(small_scene):
    renderer = SceneRenderer(small_scene)
    render = renderer.depth(camera(), RobotState(0.0, 0.0, 0.0, 0.0))
    found = set(np.unique(render.labels).tolist())
    assert {LABEL_FLOOR, LABEL_OBSTACLE0, LABEL_OBSTACLE0 + 1, LABEL_OBSTACLE0 + 2} <= found
    ids = obstacle_ids(render.labels)
    assert ids.min() == -1 and ids.max() == 2
    assert (render.depth[render.labels == LABEL_NONE] == 0).all()
    assert (render.depth[render.labels != LABEL_NONE] > 0).all()
    # the bin lies to the right (y < 0): its pixels are right of the image centre
    _, cols = np.nonzero(render.labels == LABEL_OBSTACLE0 + 1)
    assert cols.mean() > 320


def test_moving_obstacles_are_rendered_where_they_are_at_the_frame_time():
    mover = BoxObstacle(center=(3.0, -1.0), size=(0.3, 0.3), height=1.0, velocity=(0.0, 0.5))
    scene = Scene(robot=RobotSpec(goal=(5.0, 0.0)), obstacles=(mover,), floor=False)
    renderer = SceneRenderer(scene)
    sensor = camera(mount=Mount.from_rpy(0.0, 0.0, 0.5, 0.0, 0.0, 0.0))
    early = renderer.depth(sensor, RobotState(0.0, 0.0, 0.0, 0.0)).labels
    late = renderer.depth(sensor, RobotState(2.0, 0.0, 0.0, 0.0)).labels
    assert not (early[:, 300:340] == LABEL_OBSTACLE0).any()  # off to the right at t = 0
    assert (late[240, 300:340] == LABEL_OBSTACLE0).all()  # in front at t = 2 s (y = 0)


def test_scan_ranges_are_euclidean_distances_to_a_square_room():
    # a scanner 0.1 m up at the centre of a 4 m x 4 m room of walls
    walls = (
        BoxObstacle(center=(2.05, 0.0), size=(0.1, 4.2), height=1.0),
        BoxObstacle(center=(-2.05, 0.0), size=(0.1, 4.2), height=1.0),
        BoxObstacle(center=(0.0, 2.05), size=(4.2, 0.1), height=1.0),
        BoxObstacle(center=(0.0, -2.05), size=(4.2, 0.1), height=1.0),
    )
    scene = Scene(robot=RobotSpec(goal=(1.0, 0.0)), obstacles=walls)
    n = 360
    scanner = SensorDescription(
        kind="scan",
        scan=ScanGeometry(-math.pi, 2 * math.pi / n, n),
        mount=Mount.from_rpy(0.0, 0.0, 0.1, 0.0, 0.0, 0.0),
        min_range=0.05,
        max_range=10.0,
    )
    render = SceneRenderer(scene).scan(scanner, RobotState(0.0, 0.0, 0.0, 0.7))
    world = render.angles + 0.7  # beam directions in the world
    expected = 2.0 / np.maximum(np.abs(np.cos(world)), np.abs(np.sin(world)))
    np.testing.assert_allclose(render.ranges, expected, rtol=1e-5)
    assert (render.labels >= LABEL_OBSTACLE0).all()


def test_base2world_places_the_base_at_the_pose():
    t = base2world(1.0, 2.0, math.pi / 2)
    np.testing.assert_allclose(t @ [1.0, 0.0, 0.0, 1.0], [1.0, 3.0, 0.0, 1.0], atol=1e-12)


def test_a_sensor_without_mount_cannot_be_rendered(small_scene):
    sensor = SensorDescription(
        kind="depth", intrinsics=Intrinsics(64, 48, 50, 50, 31.5, 23.5), ground="auto"
    )
    with pytest.raises(RenderError, match="no \\[mount\\]"):
        SceneRenderer(small_scene).depth(sensor, RobotState(0.0, 0.0, 0.0, 0.0))


def test_a_scan_sensor_is_not_a_depth_camera(small_scene):
    scanner = SensorDescription(kind="scan", scan=ScanGeometry(-1.0, 0.01, 200), mount=Mount())
    with pytest.raises(RenderError, match="not a depth camera"):
        SceneRenderer(small_scene).depth(scanner, RobotState(0.0, 0.0, 0.0, 0.0))
