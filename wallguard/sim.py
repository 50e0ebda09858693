"""Closed-loop simulation of a scene: the impedance model drives a simulated robot.

The robot is either the paper's point mass (it moves exactly at the corrected velocity
X'_v) or a kinematic differential drive whose wheel speeds come from the paper's tracker
(eqs. 11-13) following a target point ahead along X'_v. Obstacles are exact (the scene's
geometry: each obstacle's point nearest the robot centre is its X_o) unless a perception
source is plugged in by the caller.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from avoidance import ImpedanceController, ImpedanceParams
from datasets.geometry import Clearance, nearest_point_xy
from interfaces.scene import Scene
from wallguard.files import write_atomic, write_json_atomic

RobotKind = Literal["pointmass", "diffdrive"]
FloatArray = npt.NDArray[np.float64]

#: Internal integration step, seconds: far below the ~0.8 s period of the paper's
#: stiff inner wall (K = 1000 N/m, M = 16.8 kg).
INTEGRATION_STEP = 0.001
#: Speed below which the robot counts as at rest, m/s.
REST_SPEED = 0.01

TRAJECTORY_COLUMNS = ("t", "x", "y", "theta", "vx", "vy", "speed", "fx", "fy", "clearance")

#: Obstacle source: (time s, robot pose (x, y, theta)) -> (positions (P,2), velocities (P,2)), world frame.
ObstacleSource = Callable[[float, tuple[float, float, float]], tuple[FloatArray, FloatArray]]


@dataclass(frozen=True, slots=True)
class SimulationResult:
    """A finished run.

    Attributes:
        trajectory: (T, 10) float64, columns :data:`TRAJECTORY_COLUMNS` (SI units).
        summary: the metrics written to ``summary.json``.
        params: the resolved parameters.
    """

    trajectory: FloatArray
    summary: dict[str, Any]
    params: ImpedanceParams


def nominal_velocity(scene: Scene, position: FloatArray) -> FloatArray:
    """X'_e (2,) m/s: towards the goal at the nominal speed, or the constant velocity."""
    robot = scene.robot
    if robot.mode == "constant":
        assert robot.velocity is not None
        return np.asarray(robot.velocity, dtype=np.float64)
    assert robot.goal is not None
    to_goal = np.asarray(robot.goal, dtype=np.float64) - position
    distance = float(np.hypot(*to_goal))
    if distance < 1e-9:
        return np.zeros(2)
    return to_goal / distance * robot.speed


def exact_obstacles(scene: Scene) -> ObstacleSource:
    """The scene's own obstacles: nearest footprint point to the robot centre, and velocity."""
    velocities = np.array([o.velocity for o in scene.obstacles], dtype=np.float64).reshape(-1, 2)

    def source(t: float, pose: tuple[float, float, float]) -> tuple[FloatArray, FloatArray]:
        centre = np.array(pose[:2])
        positions = np.array(
            [nearest_point_xy(o, centre, t) for o in scene.obstacles], dtype=np.float64
        ).reshape(-1, 2)
        return positions, velocities

    return source


class _PointMass:
    """The paper's robot: a mass point moving at the commanded velocity.

    A mass point has no heading of its own; ``theta`` (where a mounted camera looks) is the
    direction of the nominal velocity, the operator's intent. Following the corrected velocity
    instead would swing the camera round whenever the walls push the robot back or aside,
    and a camera that looks away loses the obstacle that pushed.
    """

    def __init__(self, scene: Scene) -> None:
        self.position = np.array([scene.robot.x, scene.robot.y], dtype=np.float64)
        self.theta = scene.robot.theta
        self.velocity = np.zeros(2)

    def step(self, command: FloatArray, dt: float, nominal: FloatArray) -> None:
        self.velocity = command.copy()
        self.position = self.position + dt * command
        if float(np.hypot(*nominal)) > 1e-6:
            self.theta = math.atan2(nominal[1], nominal[0])


#: The Create 2's wheel speed limit, m/s (Open Interface: +-500 mm/s).
CREATE2_MAX_WHEEL_SPEED = 0.5


def diffdrive_speed_limit(scene: Scene) -> float:
    """The differential drive's speed limit: the scene's, capped at the Create 2's wheels."""
    return min(CREATE2_MAX_WHEEL_SPEED, scene.robot.max_speed)


class _DiffDrive:
    """A kinematic differential drive following X'_v through the paper's tracker."""

    def __init__(self, scene: Scene) -> None:
        from robot import DiffDriveRobot, Tracker, TrackerParams

        r = scene.robot
        params = TrackerParams(
            wheel_base=r.wheel_base, max_wheel_speed=diffdrive_speed_limit(scene)
        )
        self.tracker = Tracker(params)
        self.robot = DiffDriveRobot(params.drive_params(), pose=(r.x, r.y, r.theta))
        self.position = np.array([r.x, r.y], dtype=np.float64)
        self.theta = r.theta
        self.velocity = np.zeros(2)

    def step(self, command: FloatArray, dt: float, nominal: FloatArray) -> None:
        pose = (float(self.position[0]), float(self.position[1]), self.theta)
        left, right = self.tracker.wheel_speeds(pose, (float(command[0]), float(command[1])), dt)
        before = self.position.copy()
        self.robot.step(left, right, dt)
        state = self.robot.state
        self.position = np.array([state.x, state.y], dtype=np.float64)
        self.theta = state.theta
        self.velocity = (self.position - before) / dt


def simulate(
    scene: Scene,
    params: ImpedanceParams,
    *,
    robot: RobotKind = "pointmass",
    obstacles: ObstacleSource | None = None,
    integration_step: float = INTEGRATION_STEP,
    control_period: float | None = None,
    stop_at_goal: bool = True,
) -> SimulationResult:
    """Run the scene in closed loop and return its trajectory and metrics.

    Args:
        robot: "pointmass" (the paper's model) or "diffdrive" (tracker, eqs. 11-13).
        obstacles: where X_o comes from; default the scene's exact geometry.
        integration_step: the model's and the point mass's step, seconds.
        control_period: how often obstacles are re-read (default: every integration step;
            a perception source sets its frame period). Between reads the last obstacle
            positions move at their velocities.
        stop_at_goal: end the run when the goal is reached (goal mode).
    """
    source = obstacles or exact_obstacles(scene)
    body: _PointMass | _DiffDrive = _PointMass(scene) if robot == "pointmass" else _DiffDrive(scene)
    clearance = Clearance(scene)
    v0 = nominal_velocity(scene, body.position)
    if robot == "pointmass":
        speed_limit = scene.robot.max_speed
        body.velocity = v0.copy()
    else:
        # the differential drive starts at rest and accelerates within its wheel limits
        speed_limit = diffdrive_speed_limit(scene)
        v0 = np.zeros(2)
    controller = ImpedanceController(params, initial_velocity=v0, speed_limit=speed_limit)
    out_dt = scene.dt
    h = min(integration_step, out_dt)
    steps_per_output = max(1, round(out_dt / h))
    h = out_dt / steps_per_output
    n_outputs = math.floor(scene.duration / out_dt + 1e-9)
    period = control_period or h
    rows: list[list[float]] = []

    t = 0.0
    positions, velocities = source(t, (*body.position, body.theta))
    last_read = 0.0
    force = np.zeros(2)
    reached = False
    time_to_goal: float | None = None

    def record() -> None:
        c = clearance.minimum(float(body.position[0]), float(body.position[1]), t)
        speed = float(np.hypot(*body.velocity))
        rows.append(
            [
                t,
                body.position[0],
                body.position[1],
                body.theta,
                body.velocity[0],
                body.velocity[1],
                speed,
                force[0],
                force[1],
                c if math.isfinite(c) else float("nan"),
            ]
        )

    record()
    step_index = 0
    for _ in range(n_outputs):
        for _ in range(steps_per_output):
            if t - last_read >= period - 1e-12:
                positions, velocities = source(t, (*body.position, body.theta))
                last_read = t
            v_nom = nominal_velocity(scene, body.position)
            if period <= h:
                obstacle_now = positions
            else:
                obstacle_now = positions + (t - last_read) * velocities
            result = controller.step(
                body.position, obstacle_now, v_nom, h, obstacle_velocities=velocities
            )
            force = result.force
            body.step(result.velocity, h, v_nom)
            step_index += 1
            t = step_index * h
        record()
        if scene.robot.mode == "goal" and scene.robot.goal is not None:
            gap = float(np.hypot(*(np.asarray(scene.robot.goal) - body.position)))
            if gap <= scene.robot.goal_tolerance and not reached:
                reached = True
                time_to_goal = t
                if stop_at_goal:
                    break
    trajectory = np.asarray(rows, dtype=np.float64)
    summary = summarise(trajectory, scene, reached, time_to_goal)
    return SimulationResult(
        trajectory=trajectory,
        summary=summary,
        params=params,
    )


def summarise(
    trajectory: FloatArray, scene: Scene, reached: bool, time_to_goal: float | None
) -> dict[str, Any]:
    """The run's metrics (see ``summary.json`` in the README)."""
    t = trajectory[:, 0]
    xy = trajectory[:, 1:3]
    v = trajectory[:, 4:6]
    speed = trajectory[:, 6]
    clearance = trajectory[:, 9]
    finite = clearance[np.isfinite(clearance)]
    min_clearance = float(finite.min()) if finite.size else float("inf")
    moving = np.nonzero(speed >= REST_SPEED)[0]
    # at rest from some time on, until the end, and not because the goal was reached
    if moving.size == 0:
        stop_index: int | None = 0
    elif moving[-1] < len(t) - 1:
        stop_index = int(moving[-1]) + 1
    else:
        stop_index = None
    stopped = stop_index is not None and not reached and (t[-1] - t[stop_index] >= 1.0)
    dt = np.diff(t)
    accel = np.diff(v, axis=0) / dt[:, None] if len(t) > 1 else np.zeros((0, 2))
    jerk = np.diff(accel, axis=0) / dt[1:, None] if len(t) > 2 else np.zeros((0, 2))
    return {
        "scene": scene.name,
        "reached_goal": bool(reached),
        "collided": bool(min_clearance < 0.0),
        "min_clearance_m": min_clearance,
        "final_clearance_m": float(clearance[-1]) if np.isfinite(clearance[-1]) else None,
        "time_s": float(t[-1]),
        "time_to_goal_s": time_to_goal,
        "stopped": bool(stopped),
        "stop_time_s": float(t[stop_index]) if stopped and stop_index is not None else None,
        "path_length_m": float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(t) > 1 else 0.0,
        "max_speed_mps": float(speed.max()),
        "max_accel_mps2": float(np.hypot(*accel.T).max()) if len(accel) else 0.0,
        "max_jerk_mps3": float(np.hypot(*jerk.T).max()) if len(jerk) else 0.0,
    }


#: Figures set side by side when a perceived run is compared with the exact one.
COMPARED = (
    "reached_goal",
    "collided",
    "min_clearance_m",
    "time_to_goal_s",
    "stopped",
    "stop_time_s",
    "final_clearance_m",
    "path_length_m",
)


def compare_runs(
    perceived: SimulationResult, oracle: SimulationResult, **details: Any
) -> SimulationResult:
    """The perceived run, its summary extended with both runs' figures side by side."""
    summary = dict(perceived.summary)
    summary.update({"perception": details.pop("perception", "depth"), **details})
    summary["comparison"] = {
        key: {"perceived": perceived.summary.get(key), "oracle": oracle.summary.get(key)}
        for key in COMPARED
    }
    return SimulationResult(
        trajectory=perceived.trajectory, summary=summary, params=perceived.params
    )


def write_outputs(result: SimulationResult, out_dir: Path) -> dict[str, Path]:
    """Write ``trajectory.csv``, ``summary.json`` and ``params.json`` (each atomically)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {
        "trajectory": out_dir / "trajectory.csv",
        "summary": out_dir / "summary.json",
        "params": out_dir / "params.json",
    }
    text = io.StringIO(newline="")
    writer = csv.writer(text)
    writer.writerow(TRAJECTORY_COLUMNS)
    for row in result.trajectory:
        writer.writerow([f"{v:.6f}" if math.isfinite(v) else "nan" for v in row])
    write_atomic(paths["trajectory"], text.getvalue())
    write_json_atomic(paths["summary"], result.summary)
    write_json_atomic(paths["params"], result.params.to_dict())
    return paths


def read_trajectory(path: Path) -> FloatArray:
    """Read a ``trajectory.csv`` back as (T, 10) float64."""
    with path.open(encoding="utf-8") as handle:
        reader = csv.reader(handle)
        header = next(reader)
        if tuple(header) != TRAJECTORY_COLUMNS:
            message = (
                f"{path}: expected columns {','.join(TRAJECTORY_COLUMNS)}, got {','.join(header)}"
            )
            raise ValueError(message)
        return np.array([[float(v) for v in row] for row in reader], dtype=np.float64)
