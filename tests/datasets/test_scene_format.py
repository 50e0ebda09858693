"""The scene file format: TOML and JSON, round trip, and clear errors for bad files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from datasets.geometry import Clearance, nearest_point_xy
from datasets.paper_layouts import layout_toml
from datasets.scene import SCENES_DIR, SceneFileError, load_scene, scene_from_dict, scene_to_dict
from interfaces.scene import BoxObstacle, CircleObstacle, MeshObstacle, PointObstacle

SCENE = """
name = "demo"
duration = 5.0
dt = 0.02
params = "paper-exp2"
[robot]
x = 0.5
speed = 0.3
goal = [4.0, 1.0]
[[obstacles]]
kind = "point"
position = [1.0, 0.0]
[[obstacles]]
kind = "circle"
center = [2.0, 0.5]
radius = 0.2
velocity = [0.0, -0.1]
[[obstacles]]
kind = "box"
center = [3.0, -1.0]
size = [0.4, 1.0]
yaw = 0.5
height = 0.8
[[obstacles]]
kind = "mesh"
path = "tri.obj"
position = [1.0, 2.0, 0.0]
yaw = 1.0
"""

MESH = "v 0 0 0\nv 0.5 0 0\nv 0 0.5 0\nv 0 0 0.4\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"


@pytest.fixture
def scene_path(tmp_path):
    (tmp_path / "tri.obj").write_text(MESH)
    path = tmp_path / "demo.toml"
    path.write_text(SCENE)
    return path


def test_a_toml_scene_reads_with_every_obstacle_kind(scene_path):
    scene = load_scene(scene_path)
    assert scene.name == "demo" and scene.dt == 0.02 and scene.params == "paper-exp2"
    assert scene.robot.x == 0.5 and scene.robot.goal == (4.0, 1.0) and scene.robot.mode == "goal"
    kinds = [type(o) for o in scene.obstacles]
    assert kinds == [PointObstacle, CircleObstacle, BoxObstacle, MeshObstacle]
    mesh = scene.obstacles[3]
    assert isinstance(mesh, MeshObstacle) and abs(mesh.height - 0.4) < 1e-6


def test_the_same_structure_as_json_gives_the_same_scene(scene_path, tmp_path):
    scene = load_scene(scene_path)
    as_json = tmp_path / "demo.json"
    as_json.write_text(json.dumps(scene_to_dict(scene)))
    again = load_scene(as_json)
    assert again.obstacles == scene.obstacles and again.robot == scene.robot


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("duration = 3.0\n", "missing field(s) ['robot']"),
        ('[robot]\nmode = "goal"\n', "mode 'goal' needs field 'goal'"),
        ('[robot]\nmode = "constant"\n', "mode 'constant' needs field 'velocity'"),
        ('[robot]\nmode = "walk"\n', "field 'mode' must be 'goal' or 'constant'"),
        ("[robot]\ngoal = [1.0]\n", "field 'goal' must be a list of 2 numbers"),
        (
            "[robot]\ngoal = [1, 0]\nradius = -0.1\n",
            "field 'radius' must be a finite number > 0 and <= 5, got -0.1",
        ),
        (
            '[robot]\ngoal = [1, 0]\n[[obstacles]]\nkind = "cone"\n',
            "obstacles[0]: field 'kind' must be one of",
        ),
        (
            '[robot]\ngoal = [1, 0]\n[[obstacles]]\nkind = "circle"\ncenter = [1, 1]\n',
            "obstacles[0]: missing field(s) ['radius']",
        ),
        (
            '[robot]\ngoal = [1, 0]\n[[obstacles]]\nkind = "box"\ncenter = [1, 1]\nsize = [0, 1]\n',
            "field 'size' must be two lengths > 0",
        ),
        (
            '[robot]\ngoal = [1, 0]\n[[obstacles]]\nkind = "point"\nposition = [1, 1]\ncolour = 1\n',
            "unknown field(s) ['colour']",
        ),
        (
            '[robot]\ngoal = [1, 0]\n[[obstacles]]\nkind = "mesh"\npath = "chair.dae"\n',
            "must be a .ply, .obj or .stl file",
        ),
        ("robot = [\n", "not valid TOML"),
        (
            "dt = 2.0\nduration = 1.0\n[robot]\ngoal = [1, 0]\n",
            "field 'dt' must be a finite number >= 0.0001 and <= 1, got 2.0",
        ),
        (
            "dt = 0.5\nduration = 0.2\n[robot]\ngoal = [1, 0]\n",
            "'dt' (0.5) must not exceed 'duration'",
        ),
        (
            "duration = 1e12\n[robot]\ngoal = [1, 0]\n",
            "field 'duration' must be a finite number > 0 and <= 3600, got 1000000000000.0",
        ),
        ("dt = 1e-9\n[robot]\ngoal = [1, 0]\n", "field 'dt' must be a finite number >= 0.0001"),
        (
            "dt = 0.001\nduration = 3000.0\n[robot]\ngoal = [1, 0]\n",
            "'duration' / 'dt' = 3000 s / 0.001 s is 3e+06 steps; at most 1,000,000",
        ),
        (
            '[robot]\nmode = "constant"\nvelocity = [200.0, 0.0]\n',
            "[robot]: field 'velocity[0]' must be a finite number >= -10 and <= 10, got 200.0",
        ),
        ("[robot]\ngoal = [1e300, 0]\n", "field 'goal[0]' must be a finite number >= -1000"),
        (
            '[robot]\ngoal = [1, 0]\n[[obstacles]]\nkind = "circle"\ncenter = [1, 1]\nradius = 1e300\n',
            "obstacles[0]: field 'radius' must be a finite number > 0 and <= 100, got 1e+300",
        ),
        (
            '[robot]\ngoal = [1, 0]\n[[obstacles]]\nkind = "point"\nposition = [1, 1]\nvelocity = [0, -1e9]\n',
            "obstacles[0]: field 'velocity[1]' must be a finite number >= -10 and <= 10",
        ),
    ],
)
def test_bad_scene_files_get_errors_naming_the_file_and_field(tmp_path, text, expected):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SceneFileError) as info:
        load_scene(path)
    assert expected in str(info.value)
    assert str(path) in str(info.value)


def test_a_missing_mesh_file_is_named(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[robot]\ngoal = [1, 0]\n[[obstacles]]\nkind = "mesh"\npath = "gone.ply"\n')
    with pytest.raises(FileNotFoundError, match=r"gone\.ply"):
        load_scene(path)


def test_the_shipped_paper_layouts_are_what_their_generator_writes():
    for which in ("exp1", "exp2"):
        assert (SCENES_DIR / f"paper_{which}.toml").read_text() == layout_toml(which)


def test_nearest_points_are_on_the_obstacle_boundaries():
    scene = scene_from_dict(
        {
            "robot": {"goal": [5, 0]},
            "obstacles": [
                {"kind": "circle", "center": [1.0, 0.0], "radius": 0.2},
                {"kind": "box", "center": [0.0, 2.0], "size": [1.0, 0.5], "yaw": np.pi / 2},
                {"kind": "point", "position": [-1.0, 0.0], "velocity": [0.5, 0.0]},
            ],
        }
    )
    circle, box, point = scene.obstacles
    assert np.allclose(nearest_point_xy(circle, (0.0, 0.0)), (0.8, 0.0))
    # the box turned by 90 degrees is 0.5 wide along x and 1.0 along y: near side at y = 1.5
    assert np.allclose(nearest_point_xy(box, (0.0, 0.0)), (0.0, 1.5))
    assert np.allclose(nearest_point_xy(point, (0.0, 0.0), t=2.0), (0.0, 0.0))


def test_mesh_nearest_point_is_the_nearest_point_of_its_footprint(scene_path):
    mesh = load_scene(scene_path).obstacles[3]
    # the triangle's footprint turned by yaw 1.0 and placed at (1, 2)
    c, s = np.cos(1.0), np.sin(1.0)
    corners = np.array([[0, 0], [0.5, 0], [0, 0.5]]) @ np.array([[c, s], [-s, c]]) + (1.0, 2.0)
    probe = np.array([1.0, 0.0])
    nearest = nearest_point_xy(mesh, probe)
    # brute force over the footprint's edges
    best = min(
        (
            a + np.clip(np.dot(probe - a, b - a) / np.dot(b - a, b - a), 0, 1) * (b - a)
            for a, b in [
                (corners[0], corners[1]),
                (corners[1], corners[2]),
                (corners[2], corners[0]),
            ]
        ),
        key=lambda q: np.hypot(*(q - probe)),
    )
    assert np.hypot(*(nearest - best)) < 1e-4


def test_clearance_is_the_exact_signed_distance_from_the_footprint(scene_path):
    scene = scene_from_dict(
        {
            "robot": {"goal": [5, 0], "radius": 0.17},
            "obstacles": [
                {"kind": "circle", "center": [1.0, 0.0], "radius": 0.2},
                {"kind": "box", "center": [0.0, -2.0], "size": [2.0, 1.0]},
                {"kind": "point", "position": [-1.0, 0.0]},
            ],
        }
    )
    clearance = Clearance(scene)
    d = clearance.per_obstacle(0.0, 0.0)
    assert np.allclose(d, [1.0 - 0.2 - 0.17, 2.0 - 0.5 - 0.17, 1.0 - 0.17], atol=1e-5)
    # penetrating the circle by 5 cm reads negative
    assert abs(clearance.per_obstacle(1.0 - 0.37 + 0.05, 0.0)[0] + 0.05) < 1e-3
