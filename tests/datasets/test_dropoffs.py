"""Drop-offs in scenes: the file format, the floor with openings, rendering, ground truth,
the clearance and the oracle."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from datasets.errors import SceneFileError
from datasets.geometry import Clearance, dropoff_nearest_point, dropoff_signed_distance
from datasets.meshes import dropoff_corners, dropoff_mesh, floor_with_openings
from datasets.render import LABEL_DROPOFF0, LABEL_FLOOR, SceneRenderer, dropoff_ids, obstacle_ids
from datasets.scene import load_scene, scene_from_dict, scene_to_dict, shipped_scene
from datasets.sensor_models import load_preset
from datasets.truth import FrameTruth, GroundTruth
from interfaces.scene import Dropoff
from interfaces.state import RobotState

STEP_SCENE = """
name = "step"
duration = 5.0

[robot]
goal = [4.0, 0.0]

[[obstacles]]
kind = "circle"
center = [2.0, 1.5]
radius = 0.2

[[dropoffs]]
kind = "box"
center = [2.5, 0.0]
size = [2.0, 3.0]
yaw = 0.0
depth = 0.2
name = "step down"

[[dropoffs]]
kind = "box"
center = [1.0, -2.0]
size = [0.6, 0.4]
yaw = 0.4
depth = 3.0
"""


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "scene.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_dropoff_tables_load_with_every_field(tmp_path: Path) -> None:
    scene = load_scene(_write(tmp_path, STEP_SCENE))
    assert scene.dropoffs == (
        Dropoff(center=(2.5, 0.0), size=(2.0, 3.0), depth=0.2, yaw=0.0, name="step down"),
        Dropoff(center=(1.0, -2.0), size=(0.6, 0.4), depth=3.0, yaw=0.4),
    )


def test_scene_with_dropoffs_round_trips_through_toml(tmp_path: Path) -> None:
    scene = load_scene(_write(tmp_path, STEP_SCENE))
    again = tmp_path / "again.toml"
    again.write_text(tomli_w.dumps(scene_to_dict(scene)), encoding="utf-8")
    assert load_scene(again).dropoffs == scene.dropoffs


def test_a_scene_without_dropoffs_writes_no_dropoff_key() -> None:
    scene = load_scene(shipped_scene("paper_exp2"))
    assert scene.dropoffs == ()
    assert "dropoffs" not in scene_to_dict(scene)


@pytest.mark.parametrize(
    ("table", "words"),
    [
        ('kind = "box"\ncenter = [1.0, 0.0]\nsize = [1.0, 1.0]', ["dropoffs[1]", "'depth'"]),
        (
            'kind = "box"\ncenter = [1.0, 0.0]\nsize = [1.0, 1.0]\ndepth = -0.2',
            ["dropoffs[1]", "'depth'", "> 0", "-0.2"],
        ),
        (
            'kind = "box"\ncenter = [1.0, 0.0]\nsize = [1.0, 1.0]\ndepth = 1e9',
            ["dropoffs[1]", "'depth'", "<= 100"],
        ),
        (
            'kind = "box"\ncenter = [1.0, 0.0]\nsize = [0.0, 1.0]\ndepth = 0.2',
            ["dropoffs[1]", "'size[0]'", "> 0"],
        ),
        (
            'kind = "box"\ncenter = [1.0, 0.0]\nsize = [1.0]\ndepth = 0.2',
            ["dropoffs[1]", "'size'", "2 lengths"],
        ),
        (
            'kind = "circle"\ncenter = [1.0, 0.0]\nsize = [1.0, 1.0]\ndepth = 0.2',
            ["dropoffs[1]", "'kind'", "'box'"],
        ),
        (
            'kind = "box"\ncenter = [1.0, 0.0]\nsize = [1.0, 1.0]\ndepth = 0.2\nheight = 1.0',
            ["dropoffs[1]", "unknown field", "height"],
        ),
        (
            'kind = "box"\ncenter = [1.0, "a"]\nsize = [1.0, 1.0]\ndepth = 0.2',
            ["dropoffs[1]", "center[1]"],
        ),
        (
            'kind = "box"\ncenter = [1.0, 0.0]\nsize = [1.0, 1.0]\ndepth = 0.2\nyaw = nan',
            ["dropoffs[1]", "'yaw'", "finite"],
        ),
    ],
)
def test_bad_dropoff_tables_are_refused_naming_file_table_and_field(
    tmp_path: Path, table: str, words: list[str]
) -> None:
    text = '[robot]\ngoal = [4.0, 0.0]\n\n[[dropoffs]]\nkind = "box"\ncenter = [0.0, 3.0]\n'
    text += "size = [1.0, 1.0]\ndepth = 0.1\n\n[[dropoffs]]\n" + table + "\n"
    # the bad table is the second one: its index is 1
    path = _write(tmp_path, text)
    with pytest.raises(SceneFileError) as caught:
        load_scene(path)
    message = str(caught.value)
    assert str(path) in message
    for word in words:
        assert word in message


def test_dropoffs_must_be_an_array_of_tables() -> None:
    with pytest.raises(SceneFileError, match="'dropoffs' must be an array of tables"):
        scene_from_dict({"robot": {"goal": [1.0, 0.0]}, "dropoffs": {"kind": "box"}})


def _triangle_areas(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    return 0.5 * np.cross(b - a, c - a)[:, 2]


def test_the_floor_has_exactly_the_openings_cut_out_and_faces_up() -> None:
    openings = (
        Dropoff(center=(2.0, 0.0), size=(1.0, 2.0), depth=0.2),
        Dropoff(center=(-3.0, 1.0), size=(0.8, 0.5), depth=3.0, yaw=0.7),
    )
    floor = floor_with_openings(-5.0, -4.0, 6.0, 4.0, openings)
    areas = _triangle_areas(floor.vertices, floor.triangles)
    assert (areas > 0).all()  # counter-clockwise from above: normals up
    assert np.isclose(areas.sum(), 11.0 * 8.0 - 2.0 - 0.4, atol=1e-9)
    # no triangle's centre lies in an opening
    centres = floor.vertices[floor.triangles].mean(axis=1)
    for d in openings:
        assert all(dropoff_signed_distance(d, c[:2]) >= -1e-9 for c in centres)


def test_overlapping_openings_cut_their_union() -> None:
    a = Dropoff(center=(0.0, 0.0), size=(2.0, 2.0), depth=0.2)
    b = Dropoff(center=(1.0, 1.0), size=(2.0, 2.0), depth=0.2, yaw=math.pi / 4)
    floor = floor_with_openings(-5.0, -5.0, 5.0, 5.0, (a, b))
    # |a| + |b| - |a & b| by sampling the complement densely
    xs, ys = np.meshgrid(np.linspace(-4.99, 4.99, 200), np.linspace(-4.99, 4.99, 200))
    pts = np.column_stack([xs.ravel(), ys.ravel()])
    inside = np.array(
        [min(dropoff_signed_distance(a, p), dropoff_signed_distance(b, p)) < 0 for p in pts]
    )
    expected = 100.0 * (1.0 - inside.mean())
    assert abs(_triangle_areas(floor.vertices, floor.triangles).sum() - expected) < 0.3


def test_the_lower_level_is_a_closed_pit_below_the_opening() -> None:
    d = Dropoff(center=(1.0, 2.0), size=(0.5, 1.5), depth=0.7, yaw=0.3)
    pit = dropoff_mesh(d)
    lo, hi = pit.bounds
    assert np.isclose(lo[2], -0.7) and np.isclose(hi[2], 0.0)
    corners = dropoff_corners(d)
    assert np.allclose(np.sort(pit.vertices[:4, :2], axis=0), np.sort(corners, axis=0))


SENSOR = load_preset("realsense-d435").sensor


def _step_scene(edge: float = 1.5, depth: float = 0.2) -> object:
    return scene_from_dict(
        {
            "robot": {"goal": [5.0, 0.0]},
            "dropoffs": [
                {"kind": "box", "center": [edge + 1.5, 0.0], "size": [3.0, 4.0], "depth": depth}
            ],
        }
    )


def _world_points(render: object, sensor: object) -> np.ndarray:
    intr = sensor.intrinsics  # type: ignore[attr-defined]
    z = render.depth.astype(np.float64)  # type: ignore[attr-defined]
    u, v = np.meshgrid(np.arange(intr.width), np.arange(intr.height))
    optical = np.stack(
        [(u - intr.cx) * z / intr.fx, (v - intr.cy) * z / intr.fy, z, np.ones_like(z)]
    )
    return np.einsum("ij,jhw->hwi", render.optical2world, optical)[..., :3]  # type: ignore[attr-defined]


def test_the_lower_level_of_a_step_appears_in_the_depth_image_at_its_depth() -> None:
    renderer = SceneRenderer(_step_scene(edge=1.5, depth=0.2))  # type: ignore[arg-type]
    render = renderer.depth(SENSOR, RobotState(t=0.0, x=0.0, y=0.0, theta=0.0))
    lower = dropoff_ids(render.labels) == 0
    assert lower.sum() > 1000
    world = _world_points(render, SENSOR)
    bottom = lower & (np.abs(world[..., 2] + 0.2) < 1e-3)
    assert bottom.sum() > 5000  # the rest: the pit's far and side walls
    z = world[lower, 2]
    assert z.min() > -0.2 - 1e-3 and z.max() < 1e-3
    assert (world[lower, 0] > 1.5 - 1e-3).all()  # seen past the edge only
    floor = render.labels == LABEL_FLOOR
    assert np.abs(world[floor, 2]).max() < 1e-3
    over_opening = (
        (world[..., 0] > 1.5 + 1e-3)
        & (world[..., 0] < 4.5 - 1e-3)
        & (np.abs(world[..., 1]) < 2.0 - 1e-3)
    )
    assert not (floor & over_opening).any()
    assert (obstacle_ids(render.labels) == -1).all()  # a drop-off is no scene obstacle
    assert render.labels[lower].min() == LABEL_DROPOFF0


def test_without_a_floor_no_lower_level_is_drawn() -> None:
    scene = _step_scene()
    from dataclasses import replace

    renderer = SceneRenderer(replace(scene, floor=False))  # type: ignore[type-var]
    assert renderer.meshes() == []


def test_ground_truth_lists_each_dropoff_at_its_edge() -> None:
    scene = _step_scene(edge=1.5)
    truth = GroundTruth(scene).frame(RobotState(t=0.0, x=0.2, y=0.1, theta=0.0))  # type: ignore[arg-type]
    (step,) = truth.dropoffs
    assert step.kind == "dropoff"
    assert np.allclose(step.nearest_world, (1.5, 0.1, 0.0))
    assert np.allclose(step.obstacle.nearest, (1.3, 0.0))
    assert math.isclose(step.distance, 1.3 - 0.17)
    assert math.isclose(truth.min_distance, 1.3 - 0.17)
    assert math.isclose(step.obstacle.extent[2], 0.2)
    again = FrameTruth.from_json(truth.to_json(), "line 1")
    assert again.dropoffs == truth.dropoffs


def test_truth_lines_written_before_dropoffs_still_read() -> None:
    line = {
        "index": 0,
        "timestamp": 0.0,
        "robot": {"t": 0.0, "x": 0.0, "y": 0.0, "theta": 0.0},
        "obstacles": [],
    }
    assert FrameTruth.from_json(line, "old.jsonl:1").dropoffs == ()


def test_the_clearance_goes_negative_once_the_footprint_reaches_over_the_edge() -> None:
    scene = _step_scene(edge=1.5)
    clearance = Clearance(scene)  # type: ignore[arg-type]
    assert math.isclose(clearance.minimum(1.0, 0.0), 0.5 - 0.17)
    assert math.isclose(clearance.minimum(1.4, 0.0), 0.1 - 0.17)
    assert clearance.minimum(2.0, 0.0) < -0.17  # the centre is over the opening


@pytest.mark.parametrize("yaw", [0.0, 0.5, -1.2])
def test_the_nearest_edge_point_is_on_the_boundary_and_nearest(yaw: float) -> None:
    d = Dropoff(center=(2.0, 1.0), size=(1.0, 0.6), depth=0.2, yaw=yaw)
    rng = np.random.default_rng(0)
    boundary = np.concatenate(
        [
            np.linspace(dropoff_corners(d)[k], dropoff_corners(d)[(k + 1) % 4], 2000)
            for k in range(4)
        ]
    )
    for p in rng.uniform(-1.0, 4.0, (20, 2)):
        q = dropoff_nearest_point(d, p)
        best = boundary[np.argmin(np.hypot(*(boundary - p).T))]
        assert np.hypot(*(q - best)) < 2e-3
        distance = float(np.hypot(*(q - p)))
        assert math.isclose(abs(dropoff_signed_distance(d, p)), distance, abs_tol=1e-9)


def test_the_oracle_reports_each_dropoff_edge_as_an_obstacle() -> None:
    from wallguard.runtime.perceivers import OraclePerceiver

    scene = load_scene_text(STEP_SCENE)
    obstacles, velocities = OraclePerceiver(scene).obstacles_at(0.0, (0.5, 0.0, 0.0))
    edges = [o for o in obstacles if o.id >= len(scene.obstacles)]
    assert len(edges) == 2
    step = next(o for o in edges if o.id == len(scene.obstacles))
    assert np.allclose(step.nearest, (1.5 - 0.5, 0.0))
    assert np.allclose(velocities, 0.0)


def load_scene_text(text: str) -> object:
    return scene_from_dict(tomllib.loads(text))


def test_the_shipped_dropoff_scenes_load_and_render_their_lower_levels() -> None:
    for name in ("step_down", "stair_opening"):
        scene = load_scene(shipped_scene(name))
        assert scene.dropoffs
        renderer = SceneRenderer(scene)
        start = RobotState(t=0.0, x=scene.robot.x, y=scene.robot.y, theta=scene.robot.theta)
        render = renderer.depth(SENSOR, start)
        assert (dropoff_ids(render.labels) == 0).sum() > 100, name


def test_the_step_down_scene_puts_its_edge_on_the_straight_way() -> None:
    scene = load_scene(shipped_scene("step_down"))
    clearance = Clearance(scene)
    assert np.allclose(clearance.per_dropoff(0.0, 0.0), [2.5 - 0.17])
    goal = scene.robot.goal
    assert goal is not None and clearance.per_dropoff(*goal)[0] < 0  # beyond the edge
