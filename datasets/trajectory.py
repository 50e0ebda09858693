"""Robot trajectories to render along: read from the simulator's CSV, or made up.

A trajectory is a tuple of :class:`interfaces.state.RobotState` (world frame) in
increasing time. The simulator's CSV has a header row naming its columns; ``t``, ``x``,
``y`` and ``theta`` are required (seconds, metres, radians), ``vx``, ``vy`` and
``omega`` are used when present, and any other column is ignored. Lines starting with
``#`` are comments.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import numpy.typing as npt

from datasets.errors import RenderError
from interfaces.scene import Scene
from interfaces.state import RobotState

_REQUIRED = ("t", "x", "y", "theta")
_OPTIONAL = ("vx", "vy", "omega")


def read_trajectory_csv(path: str | Path) -> tuple[RobotState, ...]:
    """Read a trajectory CSV (``t,x,y,theta[,vx,vy,omega,...]`` with a header row)."""
    p = Path(path)
    if not p.is_file():
        message = f"trajectory file not found: {str(p)!r}"
        raise FileNotFoundError(message)
    with p.open(encoding="utf-8", newline="") as handle:
        lines = [(n, line) for n, line in enumerate(handle, start=1) if not line.startswith("#")]
    lines = [(n, line) for n, line in lines if line.strip()]
    if not lines:
        message = f"{p}: no header row; expected columns {', '.join(_REQUIRED)}"
        raise RenderError(message)
    header_line, header_text = lines[0]
    header = [h.strip() for h in next(csv.reader([header_text]))]
    missing = [c for c in _REQUIRED if c not in header]
    if missing:
        message = (
            f"{p} line {header_line}: header {header!r} lacks column(s) {missing!r}; "
            f"expected at least {', '.join(_REQUIRED)}"
        )
        raise RenderError(message)
    columns = {name: header.index(name) for name in (*_REQUIRED, *_OPTIONAL) if name in header}
    states: list[RobotState] = []
    for number, text in lines[1:]:
        row = next(csv.reader([text]))
        if len(row) != len(header):
            message = (
                f"{p} line {number}: {len(row)} fields, expected {len(header)} as in the header"
            )
            raise RenderError(message)
        values: dict[str, float] = {}
        for name, index in columns.items():
            try:
                values[name] = float(row[index])
            except ValueError as exc:
                message = f"{p} line {number}: column {name!r} is {row[index]!r}, expected a number"
                raise RenderError(message) from exc
            if not math.isfinite(values[name]):
                message = f"{p} line {number}: column {name!r} is {row[index]!r}, expected a finite number"
                raise RenderError(message)
        if states and values["t"] <= states[-1].t:
            message = (
                f"{p} line {number}: time {values['t']!r} does not increase "
                f"(previous row has t = {states[-1].t!r})"
            )
            raise RenderError(message)
        states.append(
            RobotState(
                t=values["t"],
                x=values["x"],
                y=values["y"],
                theta=values["theta"],
                vx=values.get("vx", 0.0),
                vy=values.get("vy", 0.0),
                omega=values.get("omega", 0.0),
            )
        )
    if not states:
        message = f"{p}: the trajectory has no rows after the header"
        raise RenderError(message)
    return tuple(states)


def resample(states: tuple[RobotState, ...], times: npt.ArrayLike) -> tuple[RobotState, ...]:
    """The trajectory at ``times`` seconds (linear in x, y, velocities; shortest-way in
    heading); times outside the trajectory are clamped to its ends."""
    if not states:
        message = "cannot resample an empty trajectory"
        raise RenderError(message)
    t_src = np.array([s.t for s in states])
    t_new = np.asarray(times, dtype=np.float64)
    theta = np.unwrap(np.array([s.theta for s in states]))
    columns = {
        "x": np.array([s.x for s in states]),
        "y": np.array([s.y for s in states]),
        "vx": np.array([s.vx for s in states]),
        "vy": np.array([s.vy for s in states]),
        "omega": np.array([s.omega for s in states]),
        "theta": theta,
    }
    values = {k: np.interp(t_new, t_src, v) for k, v in columns.items()}
    out = []
    for i, t in enumerate(t_new):
        heading = math.remainder(float(values["theta"][i]), 2 * math.pi)
        out.append(
            RobotState(
                t=float(t),
                x=float(values["x"][i]),
                y=float(values["y"][i]),
                theta=heading,
                vx=float(values["vx"][i]),
                vy=float(values["vy"][i]),
                omega=float(values["omega"][i]),
            )
        )
    return tuple(out)


def frame_times(start: float, end: float, fps: float) -> npt.NDArray[np.float64]:
    """Frame times from ``start`` to ``end`` seconds (both included where they fall on
    the grid) at ``fps`` frames per second."""
    if not (math.isfinite(fps) and fps > 0):
        message = f"frame rate must be > 0 frames/s, got {fps!r}"
        raise RenderError(message)
    n = math.floor((end - start) * fps + 1e-9) + 1
    return start + np.arange(max(n, 1)) / fps


def straight_trajectory(
    scene: Scene,
    fps: float = 30.0,
    duration: float | None = None,
    stop_margin: float = 0.05,
) -> tuple[RobotState, ...]:
    """The robot driving straight from its start at its nominal speed: towards its goal
    (goal mode) or along its constant ``velocity``, sampled at ``fps``.

    It stops at the goal, at the end of ``duration`` (default: the scene's), or where its
    footprint would come within ``stop_margin`` metres of an obstacle (python-fcl
    clearance), whichever comes first, and then stands still until the end. Without a
    goal or speed it stands still at the start (a stationary camera).
    """
    from datasets.geometry import Clearance

    robot = scene.robot
    total = scene.duration if duration is None else duration
    if robot.mode == "goal" and robot.goal is not None:
        dx, dy = robot.goal[0] - robot.x, robot.goal[1] - robot.y
        length = math.hypot(dx, dy)
        speed = robot.speed
    else:
        vx, vy = robot.velocity or (0.0, 0.0)
        dx, dy = vx, vy
        speed = math.hypot(vx, vy)
        length = speed * total
    if length <= 0 or speed <= 0:
        return tuple(
            RobotState(t=float(t), x=robot.x, y=robot.y, theta=robot.theta)
            for t in frame_times(0.0, total, fps)
        )
    ux, uy = dx / math.hypot(dx, dy), dy / math.hypot(dx, dy)
    heading = math.atan2(uy, ux)
    clearance = Clearance(scene)
    states: list[RobotState] = []
    stopped_at: tuple[float, float] | None = None
    for t in frame_times(0.0, total, fps):
        if stopped_at is None:
            s = min(speed * float(t), length)
            x, y = robot.x + ux * s, robot.y + uy * s
            if scene.obstacles and clearance.minimum(x, y, float(t)) < stop_margin:
                stopped_at = (states[-1].x, states[-1].y) if states else (robot.x, robot.y)
            elif s >= length:
                stopped_at = (x, y)
            else:
                states.append(
                    RobotState(t=float(t), x=x, y=y, theta=heading, vx=ux * speed, vy=uy * speed)
                )
                continue
        states.append(RobotState(t=float(t), x=stopped_at[0], y=stopped_at[1], theta=heading))
    return tuple(states)


def stationary_trajectory(
    scene: Scene, fps: float = 30.0, duration: float = 1.0
) -> tuple[RobotState, ...]:
    """The robot standing at its start pose for ``duration`` seconds."""
    robot = scene.robot
    return tuple(
        RobotState(t=float(t), x=robot.x, y=robot.y, theta=robot.theta)
        for t in frame_times(0.0, duration, fps)
    )


__all__ = [
    "frame_times",
    "read_trajectory_csv",
    "resample",
    "stationary_trajectory",
    "straight_trajectory",
]
