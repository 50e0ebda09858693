"""The independent clearance checker (tests/app/exact_clearance.py) on hand-computed cases:
a rectangle beside a box, turned; a circle against a rotated box; a rectangle's corner over
a drop-off edge at an angle; a mesh wall; motion between rows; moving obstacles; and
python-fcl's exact box distance as a second opinion."""

from __future__ import annotations

import math
from pathlib import Path

import fcl
import numpy as np
import pytest

from interfaces.scene import (
    BoxObstacle,
    CircleObstacle,
    Dropoff,
    MeshObstacle,
    RobotSpec,
    Scene,
)

from .exact_clearance import (
    CheckError,
    Outline,
    Trajectory,
    exact_clearance,
    polygon_polygon,
    profile_outline,
    read_trajectory,
)

WALL_OBJ = Path(__file__).parent / "data" / "guarantee" / "meshes" / "wall3m.obj"
CHAIR = Outline("rectangle", length=1.10, width=0.66, rotation_centre=(-0.25, 0.0))
CREATE2 = Outline("circle", radius=0.17)


def scene_of(*obstacles, dropoffs=(), height=0.1) -> Scene:
    return Scene(robot=RobotSpec(height=height), obstacles=obstacles, dropoffs=dropoffs)


def poses(*rows: tuple[float, float, float, float]) -> Trajectory:
    """Rows (t, x, y, theta)."""
    return Trajectory(("t", "x", "y", "theta"), np.array(rows, dtype=np.float64).reshape(-1, 4))


def clearance(scene: Scene, outline: Outline, *rows: tuple[float, float, float, float]) -> float:
    return exact_clearance(scene, poses(*rows), outline).clearance


def test_the_profiles_footprints_are_read_from_their_files() -> None:
    assert profile_outline("wheelchair") == CHAIR
    assert profile_outline("create2") == CREATE2


def test_a_bad_profile_is_refused_naming_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('[footprint]\nshape = "rectangle"\nlength = 1.0\nwidth = -2.0\n')
    with pytest.raises(CheckError, match=r"bad\.toml.*width.*-2\.0"):
        profile_outline(bad)


def test_a_rectangle_beside_a_box_and_turned() -> None:
    # the chair at the axle pose (0, 0, 0) spans x in [-0.30, 0.80], y in [-0.33, 0.33];
    # the box's lower face lies at y = 0.9
    wall = scene_of(BoxObstacle(center=(0.25, 1.0), size=(2.0, 0.2)))
    assert clearance(wall, CHAIR, (0, 0, 0, 0)) == pytest.approx(0.57, abs=1e-12)
    # turned a quarter: the chair now spans y in [-0.30, 0.80]
    assert clearance(wall, CHAIR, (0, 0, 0, math.pi / 2)) == pytest.approx(0.10, abs=1e-12)
    # turned by 0.3 rad: the front left corner (0.8, 0.33) from the axle is the highest
    top = 0.8 * math.sin(0.3) + 0.33 * math.cos(0.3)
    assert clearance(wall, CHAIR, (0, 0, 0, 0.3)) == pytest.approx(0.9 - top, abs=1e-12)
    # overlapping by 2 cm: the depth
    low = scene_of(BoxObstacle(center=(0.25, 0.36), size=(2.0, 0.1)))
    assert clearance(low, CHAIR, (0, 0, 0, 0)) == pytest.approx(-0.02, abs=1e-12)


def test_a_rectangle_corner_to_a_box_corner_is_euclidean() -> None:
    # the box's lower left corner (1.0, 0.63) against the chair's front left (0.8, 0.33)
    box = scene_of(BoxObstacle(center=(1.1, 0.73), size=(0.2, 0.2)))
    assert clearance(box, CHAIR, (0, 0, 0, 0)) == pytest.approx(math.hypot(0.2, 0.3), abs=1e-12)
    # a diamond (square turned by 45 deg) pointing at the chair's front face from 3 cm
    diamond = scene_of(
        BoxObstacle(center=(0.83 + 0.1 * math.sqrt(2), 0.0), size=(0.2, 0.2), yaw=math.pi / 4)
    )
    assert clearance(diamond, CHAIR, (0, 0, 0, 0)) == pytest.approx(0.03, abs=1e-12)


def test_a_circle_against_a_rotated_box() -> None:
    box = scene_of(BoxObstacle(center=(2.0, 0.0), size=(1.0, 0.4), yaw=0.5))
    # the robot's centre in the box's frame: (-2 cos 0.5, 2 sin 0.5), beyond its corner
    dx, dy = 2 * math.cos(0.5) - 0.5, 2 * math.sin(0.5) - 0.2
    assert clearance(box, CREATE2, (0, 0, 0, 0)) == pytest.approx(
        math.hypot(dx, dy) - 0.17, abs=1e-12
    )
    # inside the box's face by 5 cm: along the box's x axis from its centre, 0.62 m out
    inner = (2.0 - 0.62 * math.cos(0.5), -0.62 * math.sin(0.5), 0.0)
    assert clearance(box, CREATE2, (0, *inner)) == pytest.approx(-0.05, abs=1e-12)


def test_a_circle_against_a_circle_and_the_rectangle_against_a_pillar() -> None:
    pillar = scene_of(CircleObstacle(center=(1.5, 0.0), radius=0.6))
    assert clearance(pillar, CREATE2, (0, 0, 0, 0)) == pytest.approx(0.73, abs=1e-12)
    # the chair's front face at x = 0.80: 0.10 m before the pillar's surface
    assert clearance(pillar, CHAIR, (0, 0, 0, 0)) == pytest.approx(0.10, abs=1e-12)
    # the pillar off the front left corner (0.8, 0.33): along the corner's diagonal
    corner = scene_of(CircleObstacle(center=(0.8 + 0.3, 0.33 + 0.4), radius=0.2))
    assert clearance(corner, CHAIR, (0, 0, 0, 0)) == pytest.approx(0.5 - 0.2, abs=1e-12)


def test_a_rectangle_corner_over_a_dropoff_edge_at_an_angle() -> None:
    # the opening: 1 m deep across the way, its near edge turned by 0.6 rad; a corner
    # (x + 0.8, +-0.33) is past the edge when its coordinate along the opening's x axis
    # exceeds -0.5 (the edge) from the opening's centre (2, 0)
    step = scene_of(dropoffs=(Dropoff(center=(2.0, 0.0), size=(1.0, 8.0), depth=0.2, yaw=0.6),))
    c, s = math.cos(0.6), math.sin(0.6)

    def along(x: float) -> float:  # the front left corner's coordinate along the opening's x
        return (x + 0.8 - 2.0) * c + 0.33 * s

    x_apart = 0.0
    assert clearance(step, CHAIR, (0, x_apart, 0, 0)) == pytest.approx(
        -0.5 - along(x_apart), abs=1e-12
    )
    # the corner 5 cm over the edge: the shortest way out is back across the edge
    x_over = (-0.45 - 0.33 * s) / c + 1.2
    assert along(x_over) == pytest.approx(-0.45)
    assert clearance(step, CHAIR, (0, x_over, 0, 0)) == pytest.approx(-0.05, abs=1e-12)
    # the Create 2 at the same place: its centre against the edge line
    centre_along = (x_over - 2.0) * c
    assert clearance(step, CREATE2, (0, x_over, 0, 0)) == pytest.approx(
        -0.5 - centre_along - 0.17, abs=1e-12
    )


def test_a_mesh_wall_is_its_solid() -> None:
    # wall3m.obj at (4, 1, 0): x in [2.5, 5.5], y in [0.95, 1.05], z in [0, 1]
    wall = scene_of(MeshObstacle(path=str(WALL_OBJ), position=(4.0, 1.0, 0.0)))
    assert clearance(wall, CHAIR, (0, 4.0, 0.0, 0.0)) == pytest.approx(0.62, abs=1e-12)
    assert clearance(wall, CHAIR, (0, 4.0, 0.0, math.pi / 2)) == pytest.approx(0.15, abs=1e-12)
    # the chair's rear left corner (axle + (-0.3, 0.33)) at (5.8, 0.55), beyond the wall's
    # end: Euclidean from the wall's corner (5.5, 0.95)
    assert clearance(wall, CHAIR, (0, 5.8 + 0.3, 0.55 - 0.33, 0)) == (pytest.approx(0.5, abs=1e-12))
    # driven through it: contact, and the Create 2 on the wall's centre line too (the
    # solid's depth there is 0.22 m; a mesh reports its deepest convex piece's, a lower
    # bound: here a floor triangle whose diagonal runs through the wall's centre)
    assert clearance(wall, CHAIR, (0, 4.0, 0.5, math.pi / 2)) < -0.04
    inside = clearance(wall, CREATE2, (0, 4.0, 1.0, 0.0))
    assert -0.22 - 1e-12 <= inside <= -0.17 + 1e-12
    # turned by 0.2 rad, standing off: the wall's yaw turns its solid
    turned = scene_of(MeshObstacle(path=str(WALL_OBJ), position=(4.0, 1.0, 0.0), yaw=0.2))
    # the Create 2 1 m below the wall's centre: 1 m along the wall's normal is cos(0.2)
    assert clearance(turned, CREATE2, (0, 4.0, 0.0, 0.0)) == pytest.approx(
        math.cos(0.2) - 0.05 - 0.17, abs=1e-12
    )


def test_a_mesh_counts_only_between_the_floor_and_the_robots_height(tmp_path: Path) -> None:
    # the wall lifted by 0.5 m: a robot 0.1 m high passes under it, one 1 m high does not
    lifted = MeshObstacle(path=str(WALL_OBJ), position=(4.0, 1.0, 0.5))
    low = scene_of(lifted, height=0.1)
    assert math.isinf(clearance(low, CREATE2, (0, 4.0, 1.0, 0.0)))
    tall = scene_of(lifted, height=1.0)
    assert clearance(tall, CREATE2, (0, 4.0, 0.0, 0.0)) == pytest.approx(0.78, abs=1e-12)
    # a robot inside a block whose surface lies wholly outside its slab (from z = -1 to 2):
    # no triangle reaches the footprint; the inside test finds it
    block = tmp_path / "block.obj"
    block.write_text(WALL_OBJ.read_text())
    deep = MeshObstacle(path=str(block), position=(4.0, 1.0, -0.5), scale=20.0)
    assert clearance(scene_of(deep, height=0.1), CREATE2, (0, 4.0, 1.0, 0.0)) < 0.0


def test_contact_between_two_rows_is_found() -> None:
    # two rows 1 m apart on either side of a thin post: both rows are clear
    post = scene_of(CircleObstacle(center=(0.5, 0.0), radius=0.02))
    run = poses((0.0, -0.3, 0.0, 0.0), (1.0, 1.3, 0.0, 0.0))
    assert clearance(post, CREATE2, (0, -0.3, 0, 0)) > 0
    assert clearance(post, CREATE2, (0, 1.3, 0, 0)) > 0
    report = exact_clearance(post, run, CREATE2)
    assert report.clearance == pytest.approx(-0.19, abs=1e-3)
    assert report.obstacle == "obstacles[0] circle"
    # and a turn on the spot swings the chair's front corner (0.865 m out) into a post
    # 0.85 m out at 1 rad, clear of the chair before and after the turn
    side = scene_of(CircleObstacle(center=(0.85 * math.cos(1), 0.85 * math.sin(1)), radius=0.05))
    turn = poses((0.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0, math.pi / 2))
    assert clearance(side, CHAIR, (0, 0, 0, 0)) > 0
    assert clearance(side, CHAIR, (0, 0, 0, math.pi / 2)) > 0
    assert exact_clearance(side, turn, CHAIR).clearance < -0.05


def test_moving_obstacles_are_where_they_are_at_each_time() -> None:
    walker = scene_of(CircleObstacle(center=(-4.0, 0.75), radius=0.2, velocity=(2.0, 0.0)))
    still = poses(*[(t, 0.0, 0.0, 0.0) for t in np.arange(0.0, 6.01, 0.1)])
    report = exact_clearance(walker, still, CREATE2)
    # closest when the walker is abeam at t = 2 s: 0.75 - 0.2 - 0.17
    assert report.clearance == pytest.approx(0.38, abs=1e-9)
    assert report.time == pytest.approx(2.0, abs=0.003)
    # the chair's side (y = 0.33) from the walker passing abeam at y = 0.75
    assert exact_clearance(walker, still, CHAIR).clearance == pytest.approx(0.22, abs=1e-9)


def test_the_checker_agrees_with_fcl_on_random_boxes() -> None:
    rng = np.random.default_rng(14)
    agreed = 0
    for _ in range(200):
        x, y, theta = rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi)
        pose = (float(x), float(y), float(theta))
        center = tuple(rng.uniform(-2.5, 2.5, 2))
        size = tuple(rng.uniform(0.05, 1.5, 2))
        yaw = rng.uniform(-math.pi, math.pi)
        scene = scene_of(BoxObstacle(center=center, size=size, yaw=yaw))
        mine = clearance(scene, CHAIR, (0, *pose))
        chair = fcl.CollisionObject(fcl.Box(1.10, 0.66, 1.0), _transform(CHAIR, pose))
        box = fcl.CollisionObject(fcl.Box(size[0], size[1], 1.0), _placed(center, yaw))
        request = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=True)
        theirs = fcl.distance(chair, box, request, fcl.DistanceResult())
        if mine > 1e-6:
            assert theirs == pytest.approx(mine, abs=1e-6)
            agreed += 1
        else:
            assert theirs <= 1e-9
    assert agreed > 50


def _transform(outline: Outline, pose: tuple[float, float, float]) -> fcl.Transform:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    ox, oy = -outline.rotation_centre[0], -outline.rotation_centre[1]
    centre = (pose[0] + c * ox - s * oy, pose[1] + s * ox + c * oy)
    return _placed(centre, pose[2])


def _placed(centre: tuple[float, float], yaw: float) -> fcl.Transform:
    c, s = math.cos(yaw), math.sin(yaw)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return fcl.Transform(rotation, np.array([centre[0], centre[1], 0.5]))


def test_polygon_distance_is_symmetric_and_exact_for_segments() -> None:
    square = np.array([[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]])
    segment = np.array([[[2.0, 2.0], [3.0, 1.5], [3.0, 1.5]]])  # padded with its end
    expected = math.hypot(1.0, 1.0)
    assert polygon_polygon(square, segment)[0] == pytest.approx(expected, abs=1e-12)
    assert polygon_polygon(segment, square)[0] == pytest.approx(expected, abs=1e-12)
    # a segment through the square: overlapping
    through = np.array([[[-0.5, 0.5], [1.5, 0.6]]])
    assert polygon_polygon(square, through)[0] < 0


def test_trajectory_files_are_read_by_their_header(tmp_path: Path) -> None:
    path = tmp_path / "trajectory.csv"
    path.write_text("t,speed,x,y,theta\n0.0,0.0,1.0,2.0,0.5\n0.1,nan,1.1,2.0,0.5\n")
    run = read_trajectory(path)
    assert run.poses.tolist() == [[1.0, 2.0, 0.5], [1.1, 2.0, 0.5]]
    assert math.isnan(run.column("speed")[1])
    missing = tmp_path / "missing.csv"
    missing.write_text("t,x,y\n0,0,0\n")
    with pytest.raises(CheckError, match="no column 'theta'"):
        read_trajectory(missing)
    garbled = tmp_path / "garbled.csv"
    garbled.write_text("t,x,y,theta\n0,0,zero,0\n")
    with pytest.raises(CheckError, match="line 2"):
        read_trajectory(garbled)


def test_contacts_say_who_moved_in() -> None:
    from .exact_clearance import contacts, sample_clearances

    # a walker at 2 m/s into the Create 2 at rest: the walker's contact
    walker = scene_of(CircleObstacle(center=(-2.0, 0.0), radius=0.2, velocity=(2.0, 0.0)))
    still = poses(*[(t, 0.0, 0.0, 0.0) for t in np.arange(0.0, 2.01, 0.1)])
    (hit,) = contacts(sample_clearances(walker, still, CREATE2), CREATE2)
    assert not hit.robot_moved_in and hit.robot_speed == 0.0
    assert hit.start == pytest.approx((2.0 - 0.37) / 2.0, abs=0.003)
    assert hit.depth < -0.3
    # the robot driving into a post: the robot's
    post = scene_of(CircleObstacle(center=(1.0, 0.0), radius=0.1))
    drive = poses((0.0, 0.0, 0.0, 0.0), (1.0, 1.0, 0.0, 0.0))
    (own,) = contacts(sample_clearances(post, drive, CREATE2), CREATE2)
    assert own.robot_moved_in and own.robot_speed == pytest.approx(1.0)
    assert own.start == pytest.approx(0.73, abs=0.006)


def test_the_run_figures_from_poses() -> None:
    from .trajectory_checks import max_deceleration, max_displacement, seen_space

    # braking at 2.0 m/s^2 from 1 m/s along a line, rows every 10 ms: 2.0 to rounding
    t = np.arange(0.0, 0.5 + 1e-9, 0.01)
    x = t - t**2  # v = 1 - 2t
    run = Trajectory(("t", "x", "y", "theta"), np.column_stack([t, x, 0 * t, 0 * t]))
    assert max_deceleration(run).value == pytest.approx(2.0, abs=1e-9)
    assert max_displacement(run) == pytest.approx(0.25)
    # a cut from 1 m/s to 0 within one 20 ms row: 20 m/s^2 over the 50 ms window
    cut = np.where(t < 0.2, t, 0.2)
    run = Trajectory(("t", "x", "y", "theta"), np.column_stack([t, cut, 0 * t, 0 * t]))
    assert max_deceleration(run).value == pytest.approx(1.0 / 0.05, rel=1e-6)
    # outputs: ahead (seen), 60 deg to the left (outside the +-43.5 deg camera, not the
    # command), then braking along that same direction (allowed)
    scene = Scene(robot=RobotSpec(speed=1.0, goal=(10.0, 0.0)))
    side = (0.5 * math.cos(1.047), 0.5 * math.sin(1.047))
    rows = np.array(
        [
            [0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            [0.1, 0.0, 0.0, 0.0, *side],
            [0.2, 0.0, 0.0, 0.0, side[0] / 2, side[1] / 2],
        ]
    )
    seen = seen_space(Trajectory(("t", "x", "y", "theta", "cmd_vx", "cmd_vy"), rows), scene, 87.0)
    assert seen.checked == 3
    assert [v[0] for v in seen.violations] == [0.1]
    assert seen.violations[0][1] == pytest.approx(1.047)
