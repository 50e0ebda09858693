"""The points the velocity guard brakes for (wallguard.runtime.guard_points): from the scene's
exact outlines (the oracle, meshes by their cross-section) and from the depth pipeline's
measured points, against the footprint, decimated, bounded in number."""

from __future__ import annotations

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
    # wrapped for a loop that reads the hazards, the same points are hazards too
    wrapped = OutlinePerceiver(oracle, scene, None).perceive(frame, pose)
    assert np.array_equal(wrapped.guard_points_world, points)
    assert len(wrapped.hazards_world) == len(points)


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
