"""Scenario families: seeded generators of scenes with parameter ranges.

Every generator takes a ``numpy.random.Generator``, the family's parameters (each a
number, or a ``[low, high]`` range drawn uniformly per seed) and the suite's robot, and
returns a :class:`interfaces.scene.Scene` in goal mode. Walls are 0.1 m thick boxes
(1 m high); walkers are circles of radius 0.25 m moving at constant velocity.

Walkers move at constant velocity: the reactive alternatives named in the reference note
(``pyrvo`` 0.4.3 for ORCA, an alpha release that pulls in ``ir-sim``; ``pysocialforce``
1.1.2, last released in 2020) are neither maintained enough to depend on, and a
constant-velocity walker that does not give way is the harder case for the chair.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from interfaces.errors import ValidationError
from interfaces.scene import BoxObstacle, CircleObstacle, RobotSpec, Scene, SceneObstacle

#: Walker body radius, metres.
WALKER_RADIUS = 0.25
WALL = 0.1
WALL_HEIGHT = 1.0


@dataclass(frozen=True, slots=True)
class RobotDefaults:
    """The suite's robot: footprint radius, nominal and top speed, goal tolerance."""

    radius: float = 0.17
    speed: float = 0.4
    max_speed: float = 0.5
    goal_tolerance: float = 0.15
    height: float = 0.5

    def spec(
        self, start: tuple[float, float, float], goal: tuple[float, float], **kw: Any
    ) -> RobotSpec:
        speed = kw.pop("speed", self.speed)
        return RobotSpec(
            x=start[0],
            y=start[1],
            theta=start[2],
            radius=self.radius,
            height=self.height,
            speed=speed,
            mode="goal",
            goal=goal,
            goal_tolerance=self.goal_tolerance,
            max_speed=max(self.max_speed, speed),
            **kw,
        )


Params = Mapping[str, Any]


def draw(
    rng: np.random.Generator, params: Params, name: str, default: float | list[float]
) -> float:
    """``params[name]`` (or ``default``): a number, or a [low, high] range drawn uniformly."""
    value = params.get(name, default)
    if isinstance(value, (list, tuple)):
        low, high = float(value[0]), float(value[1])
        return float(rng.uniform(low, high))
    return float(value)


def _wall(x0: float, y0: float, x1: float, y1: float, name: str) -> BoxObstacle:
    """A wall box covering the rectangle [x0, x1] x [y0, y1]."""
    return BoxObstacle(
        center=((x0 + x1) / 2, (y0 + y1) / 2),
        size=(abs(x1 - x0), abs(y1 - y0)),
        height=WALL_HEIGHT,
        name=name,
    )


def _side_walls(x0: float, x1: float, half_width: float) -> list[SceneObstacle]:
    """Walls with inner faces at y = +-half_width from x0 to x1, and end caps."""
    return [
        _wall(x0, half_width, x1, half_width + WALL, "wall_left"),
        _wall(x0, -half_width - WALL, x1, -half_width, "wall_right"),
        _wall(x0 - WALL, -half_width - WALL, x0, half_width + WALL, "wall_start"),
        _wall(x1, -half_width - WALL, x1 + WALL, half_width + WALL, "wall_end"),
    ]


def _scene(
    name: str,
    robot: RobotSpec,
    obstacles: list[SceneObstacle],
    duration: float,
    dt: float,
    **kw: Any,
) -> Scene:
    return Scene(robot=robot, obstacles=tuple(obstacles), duration=duration, dt=dt, name=name, **kw)


def random_field(rng: np.random.Generator, p: Params, robot: RobotDefaults, dt: float) -> Scene:
    """BARN-like: circles and boxes covering ``density`` of a ``length`` x ``width`` field
    between walls, start and goal kept clear (``clear`` metres round each)."""
    length = draw(rng, p, "length", 8.0)
    width = draw(rng, p, "width", 4.0)
    density = draw(rng, p, "density", [0.05, 0.1])
    clear = draw(rng, p, "clear", 1.0)
    size = p.get("size", [0.15, 0.35])
    start, goal = (0.0, 0.0), (length, 0.0)
    obstacles: list[SceneObstacle] = []
    covered = 0.0
    area = (length + 2.0) * width
    tries = 0
    while covered < density * area and tries < 2000:
        tries += 1
        x = float(rng.uniform(-0.5, length + 0.5))
        y = float(rng.uniform(-width / 2, width / 2))
        if (
            math.hypot(x - start[0], y - start[1]) < clear
            or math.hypot(x - goal[0], y - goal[1]) < clear
        ):
            continue
        s = float(rng.uniform(size[0], size[1]))
        if rng.random() < 0.5:
            obstacles.append(
                CircleObstacle(center=(x, y), radius=s, height=0.8, name=f"post{len(obstacles)}")
            )
            covered += math.pi * s * s
        else:
            sy = float(rng.uniform(size[0], size[1])) * 2
            obstacles.append(
                BoxObstacle(
                    center=(x, y),
                    size=(2 * s, sy),
                    yaw=float(rng.uniform(0, math.pi)),
                    height=0.8,
                    name=f"box{len(obstacles)}",
                )
            )
            covered += 2 * s * sy
    obstacles += _side_walls(-1.5, length + 1.5, width / 2)
    return _scene(
        "", robot.spec((*start, 0.0), goal), obstacles, draw(rng, p, "duration", 40.0), dt
    )


def corridor(rng: np.random.Generator, p: Params, robot: RobotDefaults, dt: float) -> Scene:
    """A corridor ``width`` wide: ``first`` metres along x, then (``bend`` = 1) a left turn
    and ``second`` metres along y; the start is off the centre line by up to ``offset``
    of the free half-width."""
    w = draw(rng, p, "width", [0.9, 2.0])
    a = draw(rng, p, "first", 4.0)
    b = draw(rng, p, "second", 3.0)
    bend = draw(rng, p, "bend", 1.0) >= 0.5
    free = max(0.0, w / 2 - robot.radius - 0.05)
    y0 = float(rng.uniform(-1, 1)) * free * draw(rng, p, "offset", 0.5)
    h = w / 2
    if not bend:
        obstacles = _side_walls(-1.0, a + b, h)
        goal = (a + b - 0.5, 0.0)
    else:
        obstacles = [
            _wall(-1.0, -h - WALL, a + h + WALL, -h, "wall_outer_x"),
            _wall(-1.0, h, a - h, h + WALL, "wall_inner_x"),
            _wall(a - h - WALL, h, a - h, b, "wall_inner_y"),
            _wall(a + h, -h, a + h + WALL, b, "wall_outer_y"),
            _wall(-1.0 - WALL, -h - WALL, -1.0, h + WALL, "wall_start"),
            _wall(a - h - WALL, b, a + h + WALL, b + WALL, "wall_end"),
        ]
        goal = (a, b - 0.6)
    return _scene(
        "", robot.spec((0.0, y0, 0.0), goal), obstacles, draw(rng, p, "duration", 40.0), dt
    )


def doorway(rng: np.random.Generator, p: Params, robot: RobotDefaults, dt: float) -> Scene:
    """A room ``room`` metres wide cut by a wall at x = ``wall_x`` with a door ``door``
    wide, its centre ``door_offset`` off the start's line (ADA: 0.815 m clear)."""
    door = draw(rng, p, "door", [0.8, 1.2])
    room = draw(rng, p, "room", 3.0)
    wall_x = draw(rng, p, "wall_x", 3.0)
    offset = draw(rng, p, "door_offset", [-0.5, 0.5])
    length = wall_x * 2
    h = room / 2
    obstacles = _side_walls(-1.0, length + 0.5, h)
    lo, hi = offset - door / 2, offset + door / 2
    obstacles += [
        _wall(wall_x, hi, wall_x + WALL, h, "jamb_left"),
        _wall(wall_x, -h, wall_x + WALL, lo, "jamb_right"),
    ]
    y0 = float(rng.uniform(-0.3, 0.3)) * max(0.0, h - robot.radius)
    return _scene(
        "", robot.spec((0.0, y0, 0.0), (length, 0.0)), obstacles, draw(rng, p, "duration", 40.0), dt
    )


def head_on(rng: np.random.Generator, p: Params, robot: RobotDefaults, dt: float) -> Scene:
    """The operator drives at ``speed`` (0.3-1.5 m/s) straight at an obstacle ``distance``
    ahead (a post of ``size`` radius, or a wall segment), the goal behind it."""
    speed = draw(rng, p, "speed", [0.3, 1.5])
    distance = draw(rng, p, "distance", 3.0)
    s = draw(rng, p, "size", [0.15, 0.4])
    obstacle: SceneObstacle
    if rng.random() < 0.5:
        obstacle = CircleObstacle(center=(distance, 0.0), radius=s, height=0.8, name="post")
    else:
        obstacle = BoxObstacle(center=(distance, 0.0), size=(0.2, 4 * s), height=1.0, name="panel")
    goal = (distance + 2.5, float(rng.uniform(-0.2, 0.2)))
    obstacles = [obstacle, *_side_walls(-1.0, goal[0] + 1.0, 2.0)]
    return _scene(
        "",
        robot.spec((0.0, 0.0, 0.0), goal, speed=speed),
        obstacles,
        draw(rng, p, "duration", 40.0),
        dt,
    )


def gate(rng: np.random.Generator, p: Params, robot: RobotDefaults, dt: float) -> Scene:
    """A wall across the way at x = ``wall_x`` with one opening ``gap`` wide whose centre
    lies ``gap_offset`` (either side) off the straight line: a trap for a goal-seeker."""
    gap = draw(rng, p, "gap", [1.0, 1.6])
    offset = draw(rng, p, "gap_offset", [0.9, 1.4]) * float(rng.choice((-1.0, 1.0)))
    wall_x = draw(rng, p, "wall_x", 3.0)
    h = draw(rng, p, "half_width", 2.5)
    lo, hi = offset - gap / 2, offset + gap / 2
    obstacles = _side_walls(-1.0, 2 * wall_x + 0.5, h)
    if hi < h:
        obstacles.append(_wall(wall_x, hi, wall_x + WALL, h, "gate_left"))
    if lo > -h:
        obstacles.append(_wall(wall_x, -h, wall_x + WALL, lo, "gate_right"))
    return _scene(
        "",
        robot.spec((0.0, 0.0, 0.0), (2 * wall_x, 0.0)),
        obstacles,
        draw(rng, p, "duration", 40.0),
        dt,
    )


def dead_end(rng: np.random.Generator, p: Params, robot: RobotDefaults, dt: float) -> Scene:
    """A U-shaped cup ``cup_width`` wide and ``cup_depth`` deep open towards the robot,
    on the straight line to the goal (the potential-field trap), free space around."""
    width = draw(rng, p, "cup_width", [1.2, 2.0])
    depth = draw(rng, p, "cup_depth", [0.8, 1.5])
    x_back = draw(rng, p, "cup_x", 3.5)
    shift = draw(rng, p, "cup_offset", [-0.3, 0.3])
    x_open = x_back - depth
    lo, hi = shift - width / 2, shift + width / 2
    obstacles = [
        _wall(x_back, lo - WALL, x_back + WALL, hi + WALL, "cup_back"),
        _wall(x_open, hi, x_back, hi + WALL, "cup_left"),
        _wall(x_open, lo - WALL, x_back, lo, "cup_right"),
        *_side_walls(-1.0, x_back + 3.5, 3.0),
    ]
    return _scene(
        "",
        robot.spec((0.0, 0.0, 0.0), (x_back + 2.5, 0.0)),
        obstacles,
        draw(rng, p, "duration", 40.0),
        dt,
    )


def _walker(x: float, y: float, vx: float, vy: float, name: str) -> CircleObstacle:
    return CircleObstacle(
        center=(x, y), radius=WALKER_RADIUS, height=1.7, velocity=(vx, vy), name=name
    )


def walker_crossing(rng: np.random.Generator, p: Params, robot: RobotDefaults, dt: float) -> Scene:
    """A walker crosses the robot's line at x = ``cross_x``, at ``walker_speed``, timed to
    arrive ``lead`` seconds (+-) from when the robot would, in open space."""
    length = draw(rng, p, "length", 7.0)
    cross_x = draw(rng, p, "cross_x", [2.0, 4.0])
    speed = draw(rng, p, "walker_speed", [0.5, 1.5])
    lead = draw(rng, p, "lead", [-1.0, 1.0])
    side = float(rng.choice((-1.0, 1.0)))
    arrival = max(0.5, cross_x / robot.speed + lead)
    vy = -side * speed
    # the walker starts where it reaches the robot's line (y = 0) at ``arrival``
    obstacles: list[SceneObstacle] = [_walker(cross_x, -vy * arrival, 0.0, vy, "walker")]
    return _scene(
        "",
        robot.spec((0.0, 0.0, 0.0), (length, 0.0)),
        obstacles,
        draw(rng, p, "duration", 40.0),
        dt,
    )


def walker_approaching(
    rng: np.random.Generator, p: Params, robot: RobotDefaults, dt: float
) -> Scene:
    """A walker comes head-on at ``walker_speed``, ``lateral`` metres off the robot's line,
    from ``distance`` ahead, in a hall ``half_width`` wide; it does not give way."""
    length = draw(rng, p, "length", 7.0)
    distance = draw(rng, p, "distance", [5.0, 7.0])
    speed = draw(rng, p, "walker_speed", [0.5, 1.4])
    lateral = draw(rng, p, "lateral", [-0.4, 0.4])
    h = draw(rng, p, "half_width", 2.0)
    obstacles: list[SceneObstacle] = [_walker(distance, lateral, -speed, 0.0, "walker")]
    obstacles += [
        _wall(-1.0, h, length + 1.0, h + WALL, "wall_left"),
        _wall(-1.0, -h - WALL, length + 1.0, -h, "wall_right"),
    ]
    return _scene(
        "",
        robot.spec((0.0, 0.0, 0.0), (length, 0.0)),
        obstacles,
        draw(rng, p, "duration", 40.0),
        dt,
    )


def parked(rng: np.random.Generator, p: Params, robot: RobotDefaults, dt: float) -> Scene:
    """The chair is parked (its goal is its start: the operator commands nothing) and a
    person walks up to it at ``walker_speed`` from ``distance`` away, aimed ``lateral``
    metres beside its centre, from a direction ``bearing`` radians off its heading."""
    speed = draw(rng, p, "walker_speed", [0.5, 1.2])
    distance = draw(rng, p, "distance", [2.5, 4.0])
    lateral = draw(rng, p, "lateral", [0.0, 0.9])
    bearing = draw(rng, p, "bearing", [-1.2, 1.2])
    ux, uy = math.cos(bearing), math.sin(bearing)  # from the chair to the walker's start
    nx, ny = -uy, ux
    x0 = distance * ux + lateral * nx
    y0 = distance * uy + lateral * ny
    obstacles: list[SceneObstacle] = [_walker(x0, y0, -ux * speed, -uy * speed, "walker")]
    obstacles += [
        _wall(-1.5, -2.5 - WALL, 5.0, -2.5, "wall_right"),
        _wall(-1.5 - WALL, -2.5, -1.5, 2.5, "wall_back"),
    ]
    return _scene(
        "", robot.spec((0.0, 0.0, 0.0), (0.0, 0.0)), obstacles, draw(rng, p, "duration", 10.0), dt
    )


def dropoff(rng: np.random.Generator, p: Params, robot: RobotDefaults, dt: float) -> Scene:
    """A drop-off (a step down ``depth`` deep, ``size_x`` x ``size_y``) on or beside the
    straight line to the goal, in a hall ``half_width`` wide (needs ``Scene.dropoffs``)."""
    from interfaces.scene import Dropoff  # type: ignore[attr-defined,unused-ignore]

    depth = draw(rng, p, "depth", [0.05, 0.8])
    sx = draw(rng, p, "size_x", [0.8, 1.5])
    sy = draw(rng, p, "size_y", [0.8, 1.6])
    centre = (draw(rng, p, "drop_x", 3.0), draw(rng, p, "drop_y", [-0.5, 0.5]))
    h = draw(rng, p, "half_width", 2.5)
    drops = (Dropoff(center=centre, size=(sx, sy), depth=depth, name="step"),)
    scene = _scene(
        "",
        robot.spec((0.0, 0.0, 0.0), (6.0, 0.0)),
        _side_walls(-1.0, 7.0, h),
        draw(rng, p, "duration", 40.0),
        dt,
    )
    return replace(scene, dropoffs=drops)  # type: ignore[call-arg,unused-ignore]


Generator = Callable[[np.random.Generator, Params, RobotDefaults, float], Scene]

KINDS: dict[str, Generator] = {
    "random_field": random_field,
    "corridor": corridor,
    "doorway": doorway,
    "head_on": head_on,
    "gate": gate,
    "dead_end": dead_end,
    "walker_crossing": walker_crossing,
    "walker_approaching": walker_approaching,
    "parked": parked,
    "dropoff": dropoff,
}


def dropoffs_supported() -> bool:
    """Whether scenes carry drop-offs (``Scene.dropoffs``) in this tree."""
    return "dropoffs" in Scene.__dataclass_fields__


def generate(
    kind: str,
    rng: np.random.Generator,
    params: Params,
    robot: RobotDefaults,
    dt: float,
    where: str = "",
) -> Scene:
    """A scene of family ``kind``."""
    if kind not in KINDS:
        message = f"{where}: unknown family kind {kind!r}; expected one of {sorted(KINDS)}"
        raise ValidationError(message)
    if kind == "dropoff" and not dropoffs_supported():
        message = f"{where}: family kind 'dropoff' needs scene drop-offs (Scene.dropoffs)"
        raise ValidationError(message)
    return KINDS[kind](rng, params, robot, dt)


__all__ = ["KINDS", "WALKER_RADIUS", "RobotDefaults", "draw", "dropoffs_supported", "generate"]
