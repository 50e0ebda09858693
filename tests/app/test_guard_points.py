"""The points the velocity guard brakes for (wallguard.runtime.guard_points): from the scene's
exact outlines (the oracle, meshes by their cross-section) and from the depth pipeline's
measured points, against the footprint, decimated, bounded in number."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from avoidance.safety import load_profile
from datasets.meshes import cuboid_mesh, obj_text
from interfaces.frames import DepthFrame
from interfaces.scene import BoxObstacle, Dropoff, MeshObstacle, RobotSpec, Scene
from wallguard.runtime.guard_points import (
    GuardPointParams,
    SceneOutlines,
    nearest_first,
)
from wallguard.runtime.guarding import OutlinePerceiver, footprint_clearances
from wallguard.runtime.perceivers import OraclePerceiver

CHAIR = load_profile("wheelchair")
#: the wheelchair's front edge ahead of its axle pose (0.25 m centre offset + half its length)
FRONT = 0.25 + 0.55


def wall_scene(folder: Path) -> Scene:
    """A 3.0 x 0.1 x 1.0 m wall as an 8-vertex mesh, its footprint y 0.95..1.05, x 2.5..5.5."""
    path = folder / "wall3m.obj"
    path.write_text(obj_text(cuboid_mesh((0.0, 0.0, 0.5), (3.0, 0.1, 1.0))), encoding="utf-8")
    wall = MeshObstacle(path=str(path), position=(4.0, 1.0, 0.0), height=1.0)
    return Scene(robot=RobotSpec(goal=(7.0, 1.25)), obstacles=(wall,), name="mesh wall")


def test_the_mesh_walls_clearance_is_the_real_walls(tmp_path):
    scene = wall_scene(tmp_path)
    # the chair faces the wall (heading +y) with its front edge 0.3 m short of the face
    pose = np.array([[4.0, 0.95 - 0.3 - FRONT, math.pi / 2]])
    got = footprint_clearances(scene, CHAIR, pose, np.zeros(1))
    assert got[0] == pytest.approx(0.3, abs=0.01)
    # in front of the wall's middle, far from its vertices: the vertices alone gave 1.5 m
    inside = np.array([[4.0, 0.95 + 0.02 - FRONT, math.pi / 2]])
    assert footprint_clearances(scene, CHAIR, inside, np.zeros(1))[0] == pytest.approx(
        -0.02, abs=0.01
    )


def test_the_oracle_gives_the_guard_the_mesh_walls_face_nearest_first(tmp_path):
    scene = wall_scene(tmp_path)
    pose = (4.0, 0.95 - 0.3 - FRONT, math.pi / 2)
    oracle = OraclePerceiver(scene, footprint=CHAIR.footprint)
    frame = DepthFrame(timestamp=0.0, depth=np.zeros((1, 1), dtype=np.uint16), sensor=None)  # type: ignore[arg-type]
    points = oracle.perceive(frame, pose).guard_points_world
    assert points is not None and len(points) > 100
    gaps = CHAIR.footprint.signed_distance(pose, points)
    assert np.all(np.diff(gaps) >= -1e-12)  # nearest first
    assert gaps[0] == pytest.approx(0.3, abs=1e-9)  # the face straight ahead, exact
    face = np.sort(points[np.abs(points[:, 1] - 0.95) < 1e-9, 0])
    assert face[0] == pytest.approx(2.5) and face[-1] == pytest.approx(5.5)
    assert np.diff(face).max() <= 0.02 + 1e-9
    # wrapped, the same points are passed on as they are (not copied into the hazards)
    wrapped = OutlinePerceiver(oracle, scene, None).perceive(frame, pose)
    assert np.array_equal(wrapped.guard_points_world, points)
    assert len(wrapped.hazards_world) == 0


def test_the_scene_outlines_hold_drop_off_edges_and_moving_obstacles_where_they_are():
    scene = Scene(
        robot=RobotSpec(),
        obstacles=(BoxObstacle(center=(2.0, 0.0), size=(0.2, 0.2), velocity=(-1.0, 0.0)),),
        dropoffs=(Dropoff(center=(0.0, 2.0), size=(1.0, 1.0), depth=0.2),),
    )
    outlines = SceneOutlines(scene)
    chosen = outlines.guard_points(1.0, (0.0, 0.0, 0.0))
    box = chosen.points[np.abs(chosen.velocities[:, 0] + 1.0) < 1e-12]
    assert box[:, 0].min() == pytest.approx(0.9) and box[:, 0].max() == pytest.approx(1.1)
    edge = chosen.points[np.all(chosen.velocities == 0.0, axis=1)]
    assert edge[:, 1].min() == pytest.approx(1.5)  # the opening's near edge
    assert len(edge) >= 4 * 50  # its four sides every 2 cm


def test_nearest_first_keeps_the_nearest_within_reach_and_at_most_the_bound():
    rng = np.random.default_rng(3)
    points = rng.uniform(-6.0, 6.0, (20_000, 2))
    pose = (0.0, 0.0, 0.4)
    params = GuardPointParams(reach=3.0, max_points=500)
    chosen = nearest_first(points, pose, CHAIR.footprint, params)
    gaps = CHAIR.footprint.signed_distance(pose, points)
    assert len(chosen.points) == 500
    # exactly the 500 nearest to the footprint's boundary, in order
    assert np.allclose(chosen.distances, np.sort(gaps)[:500])
    assert np.allclose(CHAIR.footprint.signed_distance(pose, chosen.points), chosen.distances)
    few = nearest_first(points, pose, CHAIR.footprint, GuardPointParams(reach=0.5))
    assert few.distances.max() <= 0.5 and len(few.points) == int((gaps <= 0.5).sum())
    bad = np.array([[np.nan, 0.0], [1.0, 0.0]])
    assert len(nearest_first(bad, pose, CHAIR.footprint).points) == 1


# -- the depth pipeline ------------------------------------------------------------------


def perceive_still(scene: Scene, frames: int = 3, **options):
    """The depth source at the origin for a few frames (the track confirmed)."""
    from wallguard.runtime.perceivers import depth_obstacle_source

    source = depth_obstacle_source(scene, "realsense-d435", noise=False, **options)
    for k in range(frames):
        nearest, _ = source((k / 30.0), (0.0, 0.0, 0.0))
    return source, nearest


def test_a_wall_seen_at_an_angle_gives_its_point_nearest_the_chairs_front_corner():
    wall = BoxObstacle(center=(1.5, -0.9), size=(5.0, 0.1), yaw=0.9, height=1.0)
    scene = Scene(robot=RobotSpec(), obstacles=(wall,))
    source, nearest = perceive_still(scene, footprint=CHAIR.footprint)
    points = source.last_guard_points_world
    assert points is not None
    pose = (0.0, 0.0, 0.0)
    # the wall's face in the camera's view (within 43 degrees of the heading), every mm
    from wallguard.runtime.guard_points import box_outline

    exact = box_outline(wall.center, wall.size, wall.yaw, 0.001)
    exact = exact[np.abs(np.arctan2(exact[:, 1], exact[:, 0])) < math.radians(43.0)]
    gaps = CHAIR.footprint.signed_distance(pose, exact)
    corner_nearest = exact[np.argmin(gaps)]  # beside the front right corner
    # X_o (nearest the axle) is elsewhere on the wall; the guard's points hold both
    assert float(np.hypot(*(nearest[0] - corner_nearest))) > 0.1
    assert np.hypot(*(points - corner_nearest).T).min() < 0.01
    assert np.hypot(*(points - nearest[0]).T).min() < 1e-9
    got = CHAIR.footprint.signed_distance(pose, points)
    assert got[0] == pytest.approx(gaps.min(), abs=0.01)
    assert np.all(np.diff(got) >= -1e-12)  # nearest to the footprint first
    assert len(source.log.obstacles[-1]) == 1  # one track: the wall


def test_every_measured_point_is_within_the_decimation_bound_and_the_count_holds():
    from scipy.spatial import cKDTree

    from perception.outline import OUTLINE_REFINE
    from wallguard.runtime.frame_sources import SceneCamera
    from wallguard.runtime.perceivers import PipelinePerceiver

    wall = BoxObstacle(center=(1.5, -0.9), size=(5.0, 0.1), yaw=0.9, height=1.0)
    scene = Scene(robot=RobotSpec(), obstacles=(wall,))
    camera = SceneCamera(scene, "realsense-d435", noise=False)
    perceiver = PipelinePerceiver.for_sensor(camera.sensor, footprint=CHAIR.footprint)
    pose = (0.0, 0.0, 0.0)
    for k in range(3):
        perceived = perceiver.perceive(camera.frame(pose, k / 30.0, index=k), pose)
    result = perceived.raw
    measured = result.points_base[result.point_labels >= 0][:, :2].astype(np.float64)
    assert len(measured) > 10_000
    points = perceived.guard_points_world
    bound = math.sqrt(2.0) * perceiver.pipeline.params.voxel_size / OUTLINE_REFINE
    assert cKDTree(points).query(measured)[0].max() <= bound + 1e-3  # float32 pixels
    assert len(points) < len(measured) / 10
    # the bound on the count keeps the nearest
    few = PipelinePerceiver(
        perceiver.pipeline, footprint=CHAIR.footprint, guard_params=GuardPointParams(max_points=40)
    )
    limited = few.perceive(camera.frame(pose, 0.1, index=3), pose).guard_points_world
    assert len(limited) == 40
    all_gaps = np.sort(CHAIR.footprint.signed_distance(pose, points))
    assert CHAIR.footprint.signed_distance(pose, limited).max() <= all_gaps[39] + 0.01


def test_the_wall_beside_the_chair_is_remembered_out_of_view_as_it_drives_along():
    from wallguard.runtime.perceivers import depth_obstacle_source

    wall = BoxObstacle(center=(3.0, 0.9), size=(8.0, 0.1), height=1.0)
    scene = Scene(robot=RobotSpec(), obstacles=(wall,))
    source = depth_obstacle_source(
        scene, "realsense-d435", noise=False, width=320, height=240, footprint=CHAIR.footprint
    )
    for k in range(31):  # 1.5 m along the wall at 1.5 m/s
        x = 0.05 * k
        source(k / 30.0, (x, 0.0, 0.0))
    points = source.last_guard_points_world
    assert len(source.perceiver.pipeline.outline_memory) > 0
    # beside the chair (x + 0.25, out of the camera's view) the wall's face is a guard point
    beside = np.array([x + 0.25, 0.85])
    assert np.hypot(*(points - beside).T).min() < 0.03
    gaps = CHAIR.footprint.signed_distance((x, 0.0, 0.0), points)
    assert gaps.min() == pytest.approx(0.85 - 0.33, abs=0.03)


def test_a_drop_offs_edge_is_among_the_guard_points_every_two_centimetres():
    from scipy.spatial import cKDTree

    from perception.outline import EDGE_JOIN
    from perception.pipeline import DROPOFF_ID_OFFSET

    step = Dropoff(center=(2.5, 0.0), size=(1.0, 6.0), depth=0.3, yaw=0.4)
    scene = Scene(robot=RobotSpec(), dropoffs=(step,))
    source, _ = perceive_still(scene, frames=4, footprint=CHAIR.footprint)
    points = source.last_guard_points_world
    assert any(o.id >= DROPOFF_ID_OFFSET for o in source.log.obstacles[-1])
    bounds = source.perceiver.pipeline._dropoffs.last_edges[:, 1:3]  # base = world here
    # the measured edge bounds (one per image block; blocks past the edge bound it from
    # beyond, inside the opening): the nearest on the robot's side of the true edge
    # (x = -0.5 in the opening's frame), none earlier than 25 cm, over a metre and more
    c, s = math.cos(0.4), math.sin(0.4)
    local_x = c * (bounds[:, 0] - 2.5) + s * bounds[:, 1]
    along = -s * (bounds[:, 0] - 2.5) + c * bounds[:, 1]
    nearest = int(np.argmin(np.hypot(bounds[:, 0], bounds[:, 1])))
    assert local_x[nearest] <= -0.5 + 1e-6 and local_x.min() > -0.5 - 0.25
    assert along.max() - along.min() > 1.0
    # joined in order of bearing, every 2 cm: each point of the chain is within 1 cm of one
    chain = bounds[np.argsort(np.arctan2(bounds[:, 1], bounds[:, 0]))]
    tree = cKDTree(points)
    for a, b in itertools.pairwise(chain):
        if np.hypot(*(b - a)) > EDGE_JOIN:
            continue
        t = np.linspace(0.0, 1.0, 50)[:, None]
        assert tree.query(a + t * (b - a))[0].max() <= 0.01 + 1e-9


def test_the_scene_outlines_skip_far_chunks_and_give_what_every_point_measured_gives():
    """The compiled per-period pass (chunks out of reach skipped, moving points moved in
    place) gives the distances of nearest_first on every outline point at t, and the same
    points (equal distances in any order), from poses inside and outside the clutter."""
    from interfaces.scene import CircleObstacle

    rng = np.random.default_rng(5)
    boxes = tuple(
        BoxObstacle(center=tuple(rng.uniform(-8, 8, 2)), size=tuple(rng.uniform(0.1, 3, 2)),
                    yaw=float(rng.uniform(0, 3)))
        for _ in range(25)
    )  # fmt: skip
    walker = CircleObstacle(center=(-3.0, 0.5), radius=0.3, velocity=(1.2, 0.1))
    scene = Scene(robot=RobotSpec(), obstacles=(*boxes, walker))
    outlines = SceneOutlines(scene, GuardPointParams(max_points=300))
    partial = 0
    for k in range(12):
        pose = (float(rng.uniform(-6, 6)), float(rng.uniform(-6, 6)), float(rng.uniform(-3, 3)))
        t = 0.4 * k
        got = outlines.guard_points(t, pose, footprint=CHAIR.footprint)
        want = nearest_first(outlines.at(t), pose, CHAIR.footprint, outlines.params,
                             outlines.velocities)  # fmt: skip
        assert np.array_equal(got.distances, want.distances)
        if len(got.points) < 300:  # not cut at the bound: the same set of points
            key = np.lexsort(got.points.T)
            assert np.array_equal(got.points[key], want.points[np.lexsort(want.points.T)])
        assert np.allclose(CHAIR.footprint.signed_distance(pose, got.points), got.distances)
        moving = np.abs(got.velocities[:, 0] - 1.2) < 1e-12
        assert np.allclose(np.hypot(*(got.points[moving] - (-3.0 + 1.2 * t, 0.5 + 0.1 * t)).T), 0.3)
        partial += int(len(got.points) < len(outlines.points))
    assert partial > 0  # some poses had outline points out of reach


def test_the_bucket_selection_is_a_stable_sort_cut_at_the_bound():
    """nearest_of against numpy's stable argsort: spread gaps, ties, every gap but one in
    a nanometre (one bucket: the merge-sort path), a single entry, bounds 1 to all."""
    from wallguard.runtime.geometry_kernels import nearest_of

    rng = np.random.default_rng(1)
    cases = [
        rng.uniform(-0.3, 3.0, 3000),
        np.round(rng.uniform(0.0, 3.0, 3000), 2),
        np.r_[rng.uniform(0.0, 1e-9, 2999), 5.0],
        np.zeros(500),
        rng.exponential(0.1, 9000),
        np.array([1.0]),
    ]
    for gaps in cases:
        for bound in (1, 40, 2000, 10**9):
            index = np.arange(len(gaps), dtype=np.int64) * 3
            got_index, got_gaps = nearest_of(index.copy(), gaps.copy(), len(gaps), bound)
            order = np.argsort(gaps, kind="stable")[:bound]
            assert np.array_equal(got_index, index[order])
            assert np.array_equal(got_gaps, gaps[order])


def test_the_compiled_footprint_clearance_equals_the_numpy_distance():
    # footprint_clearances' loop is compiled; guarding._signed_distance is its reference
    from wallguard.runtime.geometry_kernels import footprint_min_distances
    from wallguard.runtime.guarding import _signed_distance

    rng = np.random.default_rng(5)
    poses = np.column_stack([rng.uniform(-1, 1, (40, 2)), rng.uniform(-3, 3, 40)])
    times = rng.uniform(0, 2, 40)
    points = rng.uniform(-3, 3, (300, 2))
    velocity = rng.uniform(-0.5, 0.5, (300, 2))
    grow = rng.uniform(0, 0.3, 300)
    for fp in (CHAIR.footprint, load_profile("create2").footprint):
        out = np.empty(40)
        c = fp.centre_base
        footprint_min_distances(
            poses, times, points, velocity, grow, fp.shape != "circle", float(fp.radius),
            fp.length / 2, fp.width / 2, float(c[0]), float(c[1]), out,
        )
        at = points[None] + times[:, None, None] * velocity[None]
        expected = (_signed_distance(fp, poses, at) - grow[None]).min(axis=1)
        np.testing.assert_allclose(out, expected, atol=1e-12)
