"""The shipped scenes: they load, their tasks are passable for a Create 2, they render."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from datasets.geometry import Clearance, nearest_point_xy
from datasets.render import LABEL_OBSTACLE0, SceneRenderer
from datasets.scene import load_scene
from datasets.sensor_models import load_preset
from interfaces.scene import MeshObstacle
from interfaces.state import RobotState

SCENES = ["office", "corridor_doorway", "cluttered_room"]


def passable(scene, margin: float = 0.05, cell: float = 0.1) -> bool:
    """Whether a path of cells with footprint clearance >= margin joins start and goal."""
    clearance = Clearance(scene)
    robot = scene.robot
    xs = np.arange(min(robot.x, robot.goal[0]) - 1.5, max(robot.x, robot.goal[0]) + 1.5, cell)
    ys = np.arange(-2.6, 2.6, cell)
    free = np.array([[clearance.minimum(x, y) >= margin for x in xs] for y in ys])
    start = (int(np.argmin(abs(ys - robot.y))), int(np.argmin(abs(xs - robot.x))))
    goal = (int(np.argmin(abs(ys - robot.goal[1]))), int(np.argmin(abs(xs - robot.goal[0]))))
    seen = {start}
    queue = deque([start])
    while queue:
        a, b = queue.popleft()
        for na, nb in ((a + 1, b), (a - 1, b), (a, b + 1), (a, b - 1)):
            if 0 <= na < len(ys) and 0 <= nb < len(xs) and free[na, nb] and (na, nb) not in seen:
                seen.add((na, nb))
                queue.append((na, nb))
    return goal in seen


@pytest.mark.parametrize("name", SCENES)
def test_each_shipped_scene_is_a_passable_goal_task_for_a_create2(name):
    scene = load_scene(name)
    assert scene.robot.mode == "goal" and scene.robot.radius == 0.17
    clearance = Clearance(scene)
    assert clearance.minimum(scene.robot.x, scene.robot.y) > 0.2
    assert clearance.minimum(*scene.robot.goal) > 0.2
    assert passable(scene)


def test_the_corridor_doorway_is_nine_tenths_of_a_metre_wide():
    scene = load_scene("corridor_doorway")
    jambs = {o.name: o for o in scene.obstacles}
    left = nearest_point_xy(jambs["door_jamb_left"], (4.0, 0.0))
    right = nearest_point_xy(jambs["door_jamb_right"], (4.0, 0.0))
    assert left[1] - right[1] == pytest.approx(0.9)
    # the robot passes through the middle with 0.28 m to spare on each side
    assert Clearance(scene).minimum(4.0, 0.0) == pytest.approx(0.45 - 0.17)


def test_the_cluttered_room_blocks_the_straight_line():
    scene = load_scene("cluttered_room")
    clearance = Clearance(scene)
    line = np.linspace((scene.robot.x, scene.robot.y), scene.robot.goal, 80)
    assert min(clearance.minimum(x, y) for x, y in line) < 0.1  # steering is needed


def test_the_office_furniture_is_meshes_the_camera_sees():
    scene = load_scene("office")
    meshes = [k for k, o in enumerate(scene.obstacles) if isinstance(o, MeshObstacle)]
    assert len(meshes) == 5
    assert all(0.7 < scene.obstacles[k].height < 0.9 for k in meshes)
    render = SceneRenderer(scene).depth(
        load_preset("kinect").sensor, RobotState(0.0, 1.2, 0.2, 0.15)
    )
    seen = {int(v) - LABEL_OBSTACLE0 for v in np.unique(render.labels) if v >= LABEL_OBSTACLE0}
    assert set(meshes) & seen
