"""The scene file format: TOML, or the same structure as JSON.

A scene is a robot task and the obstacles around it, in the world frame (x, y on the
floor, z up; metres, radians, seconds)::

    name = "corridor"          # optional, defaults to the file stem
    duration = 30.0            # simulated seconds
    dt = 0.01                  # control / output step, seconds
    params = "paper-exp1"      # impedance parameter preset, or a TOML file (relative to this file)
    floor = true               # the renderer draws the floor plane z = 0

    [robot]
    x = 0.0                    # start pose
    y = 0.0
    theta = 0.0
    radius = 0.17              # footprint radius (Create 2: 0.17 m)
    height = 0.1
    speed = 0.6                # nominal speed, m/s
    mode = "goal"              # "goal": head for `goal` at `speed`; "constant": command `velocity`
    goal = [5.0, 0.0]
    # velocity = [0.2, 0.0]    # mode = "constant"
    goal_tolerance = 0.1
    max_speed = 1.0            # the robot's speed limit, m/s
    wheel_base = 0.235
    profile = "create2"        # robot profile: create2 (default), wheelchair, paper, or a TOML file

    [[obstacles]]
    kind = "point"             # a point; rendered as a thin pole
    position = [2.0, 0.3]
    height = 0.5               # every obstacle has a height (rendering, clearance)

    [[obstacles]]
    kind = "circle"            # a vertical cylinder
    center = [3.0, -0.4]
    radius = 0.15

    [[obstacles]]
    kind = "box"
    center = [4.0, 1.0]
    size = [0.4, 0.8]          # full side lengths along the box's own x, y
    yaw = 0.3

    [[obstacles]]
    kind = "mesh"
    path = "meshes/chair.obj"  # .ply, .obj or .stl, relative to the scene file
    position = [1.0, 1.0, 0.0] # where the mesh's origin goes
    yaw = 0.0
    scale = 1.0

Every obstacle may also carry ``velocity = [vx, vy]`` (constant, m/s) and ``name``.

Drop-offs (steps down, curbs, stair openings, holes) cut openings into the floor::

    [[dropoffs]]
    kind = "box"               # the only kind: a rectangle
    center = [3.0, 0.0]
    size = [1.0, 2.0]          # full side lengths along the opening's own x, y
    yaw = 0.0
    depth = 0.2                # m: the floor is this much lower inside (3.0: a stairwell)
    name = "step"              # optional
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from datasets.errors import DatasetError, SceneFileError
from interfaces.scene import (
    BoxObstacle,
    CircleObstacle,
    Dropoff,
    MeshObstacle,
    PointObstacle,
    RobotSpec,
    Scene,
    SceneObstacle,
)
from interfaces.validation import check_number

#: Folder of the scene files shipped with WallGuard.
SCENES_DIR = Path(__file__).resolve().parent / "scenes"


_TOP = {"name", "duration", "dt", "params", "floor", "robot", "obstacles", "dropoffs"}
_ROBOT = {
    "x",
    "y",
    "theta",
    "radius",
    "height",
    "speed",
    "mode",
    "goal",
    "velocity",
    "goal_tolerance",
    "max_speed",
    "wheel_base",
    "profile",
}
_KINDS: dict[str, tuple[set[str], set[str]]] = {
    # kind: (required fields, optional fields)
    "point": ({"position"}, {"height", "velocity", "render_radius", "name"}),
    "circle": ({"center", "radius"}, {"height", "velocity", "name"}),
    "box": ({"center", "size"}, {"yaw", "height", "velocity", "name"}),
    "mesh": ({"path"}, {"position", "yaw", "scale", "velocity", "name"}),
}


_DROPOFF_REQUIRED = {"kind", "center", "size", "depth"}
_DROPOFF_OPTIONAL = {"yaw", "name"}
#: Deepest drop-off a scene may describe, metres (deeper than any building's stairwell).
MAX_DROPOFF_DEPTH = 100.0


def _dropoff_from_dict(where: str, table: Any) -> Dropoff:
    """One ``[[dropoffs]]`` table; ``where`` names the file and the table's index."""
    if not isinstance(table, dict):
        message = f"{where}: must be a table, got {table!r}"
        raise SceneFileError(message)
    _check_fields(where, table, _DROPOFF_REQUIRED | _DROPOFF_OPTIONAL, _DROPOFF_REQUIRED)
    if table["kind"] != "box":
        message = f"{where}: field 'kind' must be 'box', got {table['kind']!r}"
        raise SceneFileError(message)
    cx, cy = _vec(where, "center", table["center"], 2)
    raw_size = table["size"]
    if not isinstance(raw_size, (list, tuple)) or len(raw_size) != 2:
        message = f"{where}: field 'size' must be a list of 2 lengths > 0, got {raw_size!r}"
        raise SceneFileError(message)
    sx, sy = (
        check_number(f"{where}: field 'size[{i}]'", v, low=0.0, low_open=True, error=SceneFileError)
        for i, v in enumerate(raw_size)
    )
    depth = check_number(
        f"{where}: field 'depth'",
        table["depth"],
        low=0.0,
        low_open=True,
        high=MAX_DROPOFF_DEPTH,
        error=SceneFileError,
    )
    yaw = check_number(f"{where}: field 'yaw'", table.get("yaw", 0.0), error=SceneFileError)
    name = table.get("name", "")
    if not isinstance(name, str):
        message = f"{where}: field 'name' must be a string, got {name!r}"
        raise SceneFileError(message)
    return Dropoff(center=(cx, cy), size=(sx, sy), depth=depth, yaw=yaw, name=name)


def shipped_scene(name: str) -> Path:
    """Path of a scene shipped in ``datasets/scenes`` (``"paper_exp1"`` or ``"paper_exp1.toml"``)."""
    stem = name.removesuffix(".toml").removesuffix(".json")
    for suffix in (".toml", ".json"):
        candidate = SCENES_DIR / f"{stem}{suffix}"
        if candidate.is_file():
            return candidate
    known = sorted(p.stem for p in SCENES_DIR.glob("*.toml"))
    message = f"no shipped scene named {name!r}; shipped scenes: {known}"
    raise FileNotFoundError(message)


def resolve_scene_path(spec: str | Path) -> Path:
    """A path as given if it exists, else a shipped scene of that name."""
    path = Path(spec)
    if path.is_file():
        return path
    if path.suffix in ("", ".toml", ".json") and path.parent == Path("."):
        return shipped_scene(str(spec))
    message = f"scene file not found: {str(path)!r}"
    raise FileNotFoundError(message)


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene file (``.toml`` or ``.json``), or a shipped scene's name."""
    p = resolve_scene_path(path)
    text = p.read_text(encoding="utf-8")
    try:
        data = json.loads(text) if p.suffix == ".json" else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        message = f"{p}: not valid {'JSON' if p.suffix == '.json' else 'TOML'}: {exc}"
        raise SceneFileError(message) from exc
    if not isinstance(data, dict):
        message = f"{p}: the top level must be a table/object, got {type(data).__name__}"
        raise SceneFileError(message)
    return scene_from_dict(data, where=str(p), base_dir=p.parent, default_name=p.stem)


#: Bounds of a scene's quantities (checked on load, before anything runs): coordinates
#: within a kilometre of the origin; speeds up to 10 m/s (indoors a person runs at 5);
#: sizes up to 100 m (the robot's up to 5 m); angles within 1000 rad.
MAX_COORD = 1000.0
MAX_SPEED = 10.0
MAX_SIZE = 100.0
MAX_ROBOT_SIZE = 5.0
MAX_ANGLE = 1000.0
#: Simulated time: at most an hour, steps from 0.1 ms to 1 s, at most a million steps.
MAX_DURATION = 3600.0
MIN_DT, MAX_DT = 1e-4, 1.0
MAX_STEPS = 1_000_000


def _num(
    where: str,
    key: str,
    value: Any,
    *,
    positive: bool = False,
    min_value: float | None = None,
    limit: float = MAX_COORD,
) -> float:
    """A finite number within +-``limit`` (> 0 if ``positive``, >= ``min_value`` if given)."""
    low = 0.0 if positive else (min_value if min_value is not None else -limit)
    return check_number(
        f"{where}: field {key!r}",
        value,
        low=low,
        low_open=positive,
        high=limit,
        error=SceneFileError,
    )


def _vec(where: str, key: str, value: Any, n: int, limit: float = MAX_COORD) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        message = f"{where}: field {key!r} must be a list of {n} numbers, got {value!r}"
        raise SceneFileError(message)
    return tuple(_num(where, f"{key}[{i}]", v, limit=limit) for i, v in enumerate(value))


def _check_fields(where: str, table: dict[str, Any], allowed: set[str], required: set[str]) -> None:
    unknown = set(table) - allowed
    if unknown:
        message = (
            f"{where}: unknown field(s) {sorted(unknown)!r}; expected some of {sorted(allowed)!r}"
        )
        raise SceneFileError(message)
    missing = required - set(table)
    if missing:
        message = f"{where}: missing field(s) {sorted(missing)!r}"
        raise SceneFileError(message)


def _robot_from_dict(where: str, table: Any) -> RobotSpec:
    if not isinstance(table, dict):
        message = f"{where}: [robot] must be a table, got {table!r}"
        raise SceneFileError(message)
    w = f"{where} [robot]"
    _check_fields(w, table, _ROBOT, set())
    mode = table.get("mode", "goal")
    if mode not in ("goal", "constant"):
        message = f"{w}: field 'mode' must be 'goal' or 'constant', got {mode!r}"
        raise SceneFileError(message)
    goal = None
    velocity = None
    if mode == "goal":
        if "goal" not in table:
            message = f"{w}: mode 'goal' needs field 'goal' = [x, y]"
            raise SceneFileError(message)
        gx, gy = _vec(w, "goal", table["goal"], 2)
        goal = (gx, gy)
    else:
        if "velocity" not in table:
            message = f"{w}: mode 'constant' needs field 'velocity' = [vx, vy]"
            raise SceneFileError(message)
        vx, vy = _vec(w, "velocity", table["velocity"], 2, limit=MAX_SPEED)
        velocity = (vx, vy)
    speed_default = math.hypot(*velocity) if velocity is not None else 0.2
    return RobotSpec(
        x=_num(w, "x", table.get("x", 0.0)),
        y=_num(w, "y", table.get("y", 0.0)),
        theta=_num(w, "theta", table.get("theta", 0.0), limit=MAX_ANGLE),
        radius=_num(w, "radius", table.get("radius", 0.17), positive=True, limit=MAX_ROBOT_SIZE),
        height=_num(w, "height", table.get("height", 0.1), positive=True, limit=MAX_ROBOT_SIZE),
        speed=_num(w, "speed", table.get("speed", speed_default), min_value=0.0, limit=MAX_SPEED),
        mode=mode,
        goal=goal,
        velocity=velocity,
        goal_tolerance=_num(
            w, "goal_tolerance", table.get("goal_tolerance", 0.1), positive=True, limit=MAX_SIZE
        ),
        max_speed=_num(w, "max_speed", table.get("max_speed", 1.0), positive=True, limit=MAX_SPEED),
        wheel_base=_num(
            w, "wheel_base", table.get("wheel_base", 0.235), positive=True, limit=MAX_ROBOT_SIZE
        ),
        profile=_profile(w, table.get("profile")),
    )


def _profile(where: str, value: Any) -> str | None:
    """The ``[robot] profile`` key: a profile name or a .toml file (None: absent)."""
    if value is None:
        return None
    if not isinstance(value, str) or not value.strip():
        message = (
            f"{where}: field 'profile' must be a robot profile name (create2, wheelchair, "
            f"paper) or a .toml file, got {value!r}"
        )
        raise SceneFileError(message)
    return value


def _obstacle_from_dict(where: str, table: Any, base_dir: Path | None) -> SceneObstacle:
    if not isinstance(table, dict):
        message = f"{where}: must be a table, got {table!r}"
        raise SceneFileError(message)
    kind = table.get("kind")
    if kind not in _KINDS:
        message = f"{where}: field 'kind' must be one of {sorted(_KINDS)!r}, got {kind!r}"
        raise SceneFileError(message)
    required, optional = _KINDS[kind]
    _check_fields(where, table, required | optional | {"kind"}, required)
    name = table.get("name", "")
    if not isinstance(name, str):
        message = f"{where}: field 'name' must be a string, got {name!r}"
        raise SceneFileError(message)
    vx, vy = _vec(where, "velocity", table.get("velocity", [0.0, 0.0]), 2, limit=MAX_SPEED)
    velocity = (vx, vy)
    height = _num(where, "height", table.get("height", 0.5), positive=True, limit=MAX_SIZE)
    if kind == "point":
        px, py = _vec(where, "position", table["position"], 2)
        return PointObstacle(
            position=(px, py),
            height=height,
            velocity=velocity,
            render_radius=_num(
                where, "render_radius", table.get("render_radius", 0.02), positive=True, limit=10.0
            ),
            name=name,
        )
    if kind == "circle":
        cx, cy = _vec(where, "center", table["center"], 2)
        return CircleObstacle(
            center=(cx, cy),
            radius=_num(where, "radius", table["radius"], positive=True, limit=MAX_SIZE),
            height=height,
            velocity=velocity,
            name=name,
        )
    if kind == "box":
        cx, cy = _vec(where, "center", table["center"], 2)
        sx, sy = _vec(where, "size", table["size"], 2, limit=MAX_SIZE)
        if sx <= 0 or sy <= 0:
            message = f"{where}: field 'size' must be two lengths > 0, got {table['size']!r}"
            raise SceneFileError(message)
        return BoxObstacle(
            center=(cx, cy),
            size=(sx, sy),
            yaw=_num(where, "yaw", table.get("yaw", 0.0), limit=MAX_ANGLE),
            height=height,
            velocity=velocity,
            name=name,
        )
    # mesh
    raw_path = table["path"]
    if not isinstance(raw_path, str) or not raw_path:
        message = f"{where}: field 'path' must be a file name, got {raw_path!r}"
        raise SceneFileError(message)
    mesh_path = Path(raw_path)
    if not mesh_path.is_absolute() and base_dir is not None:
        mesh_path = base_dir / mesh_path
    if mesh_path.suffix.lower() not in (".ply", ".obj", ".stl"):
        message = f"{where}: mesh {str(mesh_path)!r} must be a .ply, .obj or .stl file"
        raise SceneFileError(message)
    if not mesh_path.is_file():
        message = f"{where}: mesh file not found: {str(mesh_path)!r}"
        raise FileNotFoundError(message)
    px, py, pz = _vec(where, "position", table.get("position", [0.0, 0.0, 0.0]), 3)
    obstacle = MeshObstacle(
        path=str(mesh_path.resolve()),
        position=(px, py, pz),
        yaw=_num(where, "yaw", table.get("yaw", 0.0), limit=MAX_ANGLE),
        scale=_num(where, "scale", table.get("scale", 1.0), positive=True, limit=1000.0),
        velocity=velocity,
        name=name,
    )
    from datasets.geometry import placed_mesh  # deferred: loads Open3D

    vertices, _ = placed_mesh(obstacle)
    top = float(vertices[:, 2].max())
    if top <= 0:
        message = (
            f"{where}: mesh {str(mesh_path)!r} lies entirely below the floor (top z = {top:.3f} m)"
        )
        raise SceneFileError(message)
    return MeshObstacle(
        path=obstacle.path,
        position=obstacle.position,
        yaw=obstacle.yaw,
        scale=obstacle.scale,
        height=top,
        velocity=velocity,
        name=name,
    )


def scene_from_dict(
    data: dict[str, Any],
    where: str = "scene",
    base_dir: Path | None = None,
    default_name: str = "",
) -> Scene:
    """Validate the scene structure; ``where`` names the source in errors and
    ``base_dir`` resolves relative mesh and parameter paths."""
    _check_fields(where, data, _TOP, {"robot"})
    robot = _robot_from_dict(where, data["robot"])
    raw_obstacles = data.get("obstacles", [])
    if not isinstance(raw_obstacles, list):
        message = f"{where}: 'obstacles' must be an array of tables, got {raw_obstacles!r}"
        raise SceneFileError(message)
    obstacles = tuple(
        _obstacle_from_dict(f"{where} obstacles[{i}]", table, base_dir)
        for i, table in enumerate(raw_obstacles)
    )
    raw_dropoffs = data.get("dropoffs", [])
    if not isinstance(raw_dropoffs, list):
        message = f"{where}: 'dropoffs' must be an array of tables, got {raw_dropoffs!r}"
        raise SceneFileError(message)
    dropoffs = tuple(
        _dropoff_from_dict(f"{where} dropoffs[{i}]", table) for i, table in enumerate(raw_dropoffs)
    )
    params = data.get("params", "paper-exp1")
    if not isinstance(params, str) or not params:
        message = f"{where}: field 'params' must be a preset name or a file name, got {params!r}"
        raise SceneFileError(message)
    if params.endswith(".toml") and base_dir is not None and not Path(params).is_absolute():
        params = str((base_dir / params).resolve())
    if (
        robot.profile is not None
        and robot.profile.endswith(".toml")
        and base_dir is not None
        and not Path(robot.profile).is_absolute()
    ):
        robot = replace(robot, profile=str((base_dir / robot.profile).resolve()))
    floor = data.get("floor", True)
    if not isinstance(floor, bool):
        message = f"{where}: field 'floor' must be true or false, got {floor!r}"
        raise SceneFileError(message)
    name = data.get("name", default_name)
    if not isinstance(name, str):
        message = f"{where}: field 'name' must be a string, got {name!r}"
        raise SceneFileError(message)
    duration = _num(
        where, "duration", data.get("duration", 20.0), positive=True, limit=MAX_DURATION
    )
    dt = _num(where, "dt", data.get("dt", 0.01), min_value=MIN_DT, limit=MAX_DT)
    if duration / dt > MAX_STEPS:
        message = (
            f"{where}: 'duration' / 'dt' = {duration:g} s / {dt:g} s is {duration / dt:.3g} "
            f"steps; at most {MAX_STEPS:,} (lengthen 'dt' or shorten 'duration')"
        )
        raise SceneFileError(message)
    if dt > duration:
        message = f"{where}: 'dt' ({dt}) must not exceed 'duration' ({duration})"
        raise SceneFileError(message)
    return Scene(
        robot=robot,
        obstacles=obstacles,
        duration=duration,
        dt=dt,
        params=params,
        floor=floor,
        name=name,
        source=where,
        dropoffs=dropoffs,
    )


_KIND_OF = {
    PointObstacle: "point",
    CircleObstacle: "circle",
    BoxObstacle: "box",
    MeshObstacle: "mesh",
}


def scene_to_dict(scene: Scene) -> dict[str, Any]:
    """The file structure of a scene (round-trips through :func:`scene_from_dict`)."""
    robot = {k: v for k, v in asdict(scene.robot).items() if v is not None}
    for key in ("goal", "velocity"):
        if key in robot:
            robot[key] = list(robot[key])
    obstacles = []
    for obstacle in scene.obstacles:
        entry: dict[str, Any] = {"kind": _KIND_OF[type(obstacle)]}
        for key, value in asdict(obstacle).items():
            if isinstance(obstacle, MeshObstacle) and key == "height":
                continue
            entry[key] = list(value) if isinstance(value, tuple) else value
        obstacles.append(entry)
    out: dict[str, Any] = {
        "name": scene.name,
        "duration": scene.duration,
        "dt": scene.dt,
        "params": scene.params,
        "floor": scene.floor,
        "robot": robot,
        "obstacles": obstacles,
    }
    if scene.dropoffs:  # left out when there are none: older files stay byte-identical
        out["dropoffs"] = [
            {
                "kind": d.kind,
                "center": list(d.center),
                "size": list(d.size),
                "yaw": d.yaw,
                "depth": d.depth,
                "name": d.name,
            }
            for d in scene.dropoffs
        ]
    return out


__all__ = [
    "SCENES_DIR",
    "DatasetError",
    "SceneFileError",
    "load_scene",
    "resolve_scene_path",
    "scene_from_dict",
    "scene_to_dict",
    "shipped_scene",
]
