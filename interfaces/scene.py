"""Scenes: a robot task and the obstacles around it (the simulator's and renderer's input).

The file format (TOML, or the same structure as JSON) is read and validated by
``datasets.scene``; these are the validated, immutable results.  All positions are in
the world frame (x, y on the floor, z up), metres; angles in radians.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

RobotMode = Literal["goal", "constant"]


@dataclass(frozen=True, slots=True)
class RobotSpec:
    """The robot's start, size and nominal motion.

    Attributes:
        x, y, theta: start pose (m, m, rad).
        radius: footprint radius, metres (iRobot Create 2: 0.17).
        height: body height for rendering and clearance, metres.
        speed: nominal speed, m/s (goal mode: towards the goal; constant mode: |velocity|).
        mode: "goal" (head for ``goal`` at ``speed``) or "constant" (command ``velocity``).
        goal: (x, y) target, metres (goal mode).
        velocity: (vx, vy) constant nominal velocity, m/s (constant mode).
        goal_tolerance: the goal counts as reached within this distance, metres.
        max_speed: the robot's speed limit, m/s (Create 2: 0.5; the paper's exp. 1 runs at 0.6).
        wheel_base: distance between the wheels, metres (differential drive).
        profile: the robot profile (``avoidance.safety``: a shipped name or an absolute
            path to a profile TOML file); None: ``create2``.
    """

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    radius: float = 0.17
    height: float = 0.1
    speed: float = 0.2
    mode: RobotMode = "goal"
    goal: tuple[float, float] | None = None
    velocity: tuple[float, float] | None = None
    goal_tolerance: float = 0.1
    max_speed: float = 1.0
    wheel_base: float = 0.235
    profile: str | None = None


@dataclass(frozen=True, slots=True)
class PointObstacle:
    """A point (rendered as a thin pole of ``render_radius``)."""

    position: tuple[float, float]
    height: float = 0.5
    velocity: tuple[float, float] = (0.0, 0.0)
    render_radius: float = 0.02
    name: str = ""


@dataclass(frozen=True, slots=True)
class CircleObstacle:
    """A vertical cylinder of ``radius`` standing on the floor."""

    center: tuple[float, float]
    radius: float
    height: float = 0.5
    velocity: tuple[float, float] = (0.0, 0.0)
    name: str = ""


@dataclass(frozen=True, slots=True)
class BoxObstacle:
    """A box standing on the floor: ``size`` (sx, sy) full sides, turned by ``yaw``."""

    center: tuple[float, float]
    size: tuple[float, float]
    yaw: float = 0.0
    height: float = 0.5
    velocity: tuple[float, float] = (0.0, 0.0)
    name: str = ""


@dataclass(frozen=True, slots=True)
class MeshObstacle:
    """A triangle mesh (.ply/.obj/.stl), placed by ``position`` (x, y, z) and ``yaw``.

    ``path`` is absolute (the loader resolves it against the scene file's folder);
    ``scale`` multiplies the mesh's vertex coordinates before placement.
    ``height`` is the mesh's placed height above the floor (filled in by the loader).
    """

    path: str
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    scale: float = 1.0
    height: float = 0.0
    velocity: tuple[float, float] = (0.0, 0.0)
    name: str = ""


SceneObstacle = PointObstacle | CircleObstacle | BoxObstacle | MeshObstacle

DropoffKind = Literal["box"]


@dataclass(frozen=True, slots=True)
class Dropoff:
    """A region where the floor is lower: a step down, a curb, a stair opening, a hole.

    The floor plane z = 0 has an opening over the rectangle ``size`` (sx, sy) full
    sides about ``center`` (x, y), turned by ``yaw``; inside it the floor lies ``depth``
    metres lower (a large depth is a stairwell). The opening's boundary is the edge a
    wheel must not cross: the oracle and the clearance treat the region as an obstacle
    whose footprint is the rectangle.
    """

    center: tuple[float, float]
    size: tuple[float, float]
    depth: float
    yaw: float = 0.0
    kind: DropoffKind = "box"
    name: str = ""


@dataclass(frozen=True, slots=True)
class Scene:
    """A task for the simulator and a world for the renderer.

    Attributes:
        robot: start, size and nominal motion.
        obstacles: the scene's obstacles, in file order (their index is their id).
        duration: simulated time, seconds.
        dt: control/output time step, seconds.
        params: an impedance parameter preset name (``paper-exp1``) or an absolute path
            to a parameter TOML file.
        floor: whether the renderer draws a floor plane at z = 0.
        dropoffs: regions where the floor is lower (steps, curbs, stair openings), in
            file order; the floor has openings there (drawn only with ``floor``).
        name: the scene's name (defaults to the file stem).
        source: the file the scene came from ("" when built in code).
    """

    robot: RobotSpec
    obstacles: tuple[SceneObstacle, ...] = ()
    duration: float = 20.0
    dt: float = 0.01
    params: str = "paper-exp1"
    floor: bool = True
    name: str = ""
    source: str = ""
    dropoffs: tuple[Dropoff, ...] = ()
