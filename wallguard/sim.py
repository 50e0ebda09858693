"""Closed-loop simulation of a scene: the one loop (:class:`wallguard.runtime.loop.Loop`)
on a virtual clock.

The robot back-end is either the paper's point mass (:class:`~wallguard.runtime.
robot_backends.PointMassRobot`: it moves exactly at the corrected velocity X'_v, sub-step
by sub-step) or a kinematic differential drive (:class:`~wallguard.runtime.
robot_backends.SimRobot`) whose wheel speeds come from the paper's tracker (eqs. 11-13).
Obstacles are exact (:class:`~wallguard.runtime.perceivers.OraclePerceiver`: each
obstacle's point nearest the robot centre) unless the caller plugs in an obstacle source
(the rendered depth camera, perceived). The run's robot profile (``profile=``, else the
scene's ``[robot] profile``, else ``create2``) sets its avoidance exactly as it does live
and offline (:func:`wallguard.runtime.guarding.guarding_for`): the operator's command
clipped to the profile's speed, the model's walls measured from the footprint, the safety
layer after the model (none with the ``paper`` profile: the model alone), the tracker's
limits.

Per control period (the scene's ``dt`` by default) the loop perceives once and steps the
model in sub-steps of ``integration_step`` (1 ms: far below the ~0.8 s period of the
paper's stiff inner wall) in compiled code (:mod:`avoidance.kernels`).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt

from avoidance import ImpedanceParams
from interfaces.scene import Scene
from wallguard.files import write_atomic, write_json_atomic

if TYPE_CHECKING:
    from avoidance.safety import RobotProfile
    from avoidance.safety.contract import VelocityGuard
    from wallguard.runtime.loop import Tick

RobotKind = Literal["pointmass", "diffdrive"]
FloatArray = npt.NDArray[np.float64]

#: The model's sub-step in simulation, seconds: far below the ~0.8 s period of the
#: paper's stiff inner wall (K = 1000 N/m, M = 16.8 kg).
INTEGRATION_STEP = 0.001
#: The control period of oracle runs, seconds (the loop perceives, guards and tracks
#: this often; the model's sub-steps and the point mass's path stay at
#: :data:`INTEGRATION_STEP`, trajectory rows at the scene's ``dt``).
ORACLE_CONTROL_PERIOD = 0.02
#: Speed below which the robot counts as at rest, m/s.
REST_SPEED = 0.01

TRAJECTORY_COLUMNS = ("t", "x", "y", "theta", "vx", "vy", "speed", "fx", "fy", "clearance")

#: Obstacle source: (time s, robot pose (x, y, theta)) -> (positions (P,2), velocities (P,2)), world frame.
ObstacleSource = Callable[[float, tuple[float, float, float]], tuple[FloatArray, FloatArray]]

#: The Create 2's wheel speed limit, m/s (Open Interface: +-500 mm/s).
CREATE2_MAX_WHEEL_SPEED = 0.5


@dataclass(frozen=True, slots=True)
class SimulationResult:
    """A finished run.

    Attributes:
        trajectory: (T, 10) float64, columns :data:`TRAJECTORY_COLUMNS` (SI units), one
            row per control period.
        summary: the metrics written to ``summary.json`` (docs/simulation.md).
        params: the resolved parameters.
        ticks: the loop's ticks (what the robot was commanded, per control period).
    """

    trajectory: FloatArray
    summary: dict[str, Any]
    params: ImpedanceParams
    ticks: list[Tick] = field(default_factory=list)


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


def diffdrive_speed_limit(scene: Scene) -> float:
    """The differential drive's speed limit: the scene's, capped at the Create 2's wheels."""
    return min(CREATE2_MAX_WHEEL_SPEED, scene.robot.max_speed)


def speed_limit(scene: Scene, robot: RobotKind) -> float:
    """The run's speed limit, m/s: the scene's ``max_speed`` (the point mass), capped at
    the Create 2's wheels for the differential drive."""
    return scene.robot.max_speed if robot == "pointmass" else diffdrive_speed_limit(scene)


class SourcePerceiver:
    """An :data:`ObstacleSource` (world-frame nearest points, e.g. the rendered depth
    camera perceived: ``wallguard.runtime.perceivers.depth_obstacle_source``) as the
    loop's perceiver, read at the robot's true pose."""

    def __init__(
        self, source: ObstacleSource, true_pose: Callable[[], tuple[float, float, float]]
    ) -> None:
        self.source = source
        self.true_pose = true_pose

    def perceive(self, frame: Any, pose: tuple[float, float, float]) -> Any:
        from interfaces.obstacle import Obstacle
        from wallguard.runtime.loop import Perceived, rotate_to_world, world_to_base
        from wallguard.runtime.perceivers import OracleObstacles

        seen_from = self.true_pose()
        positions, velocities = self.source(frame.timestamp, seen_from)
        nearest_world = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        velocities = np.asarray(velocities, dtype=np.float64).reshape(-1, 2)
        nearest_base = world_to_base(seen_from, nearest_world)
        velocities_base = rotate_to_world(-seen_from[2], velocities)

        def build() -> tuple[Obstacle, ...]:
            return tuple(
                Obstacle(
                    id=k,
                    nearest=(float(b[0]), float(b[1])),
                    centroid=(float(b[0]), float(b[1]), 0.0),
                    velocity=(float(v[0]), float(v[1])),
                )
                for k, (b, v) in enumerate(zip(nearest_base, velocities_base))
            )

        return Perceived(
            obstacles=OracleObstacles(build, len(nearest_base)),
            velocities_world=velocities,
            nearest_base=nearest_base,
        )


class _Endless:
    """An operator that never says it is done (``stop_at_goal=False``)."""

    def __init__(self, operator: Any) -> None:
        self.operator = operator

    def nominal(self, t: float, pose: tuple[float, float, float]) -> FloatArray:
        return self.operator.nominal(t, pose)  # type: ignore[no-any-return]

    @property
    def finished(self) -> bool:
        return False

    def close(self) -> None:
        self.operator.close()


def simulate(
    scene: Scene,
    params: ImpedanceParams,
    *,
    robot: RobotKind = "pointmass",
    obstacles: ObstacleSource | None = None,
    integration_step: float = INTEGRATION_STEP,
    control_period: float | None = None,
    stop_at_goal: bool = True,
    guard: VelocityGuard | None = None,
    duration: float | None = None,
    profile: RobotProfile | str | None = None,
) -> SimulationResult:
    """Run the scene in closed loop through the one loop and return its trajectory and
    metrics.

    Args:
        robot: "pointmass" (the paper's model) or "diffdrive" (tracker, eqs. 11-13).
        obstacles: where X_o comes from; default the scene's exact geometry.
        integration_step: the model's longest sub-step, seconds.
        control_period: seconds between frames (perception, the guard, the tracker, a
            trajectory row); default the scene's ``dt``. Between frames the last
            obstacle positions move at their velocities.
        stop_at_goal: end the run when the goal is reached (goal mode).
        guard: a velocity guard to use instead of the profile's safety layer (None:
            the profile's, which is none with the layer off).
        duration: simulated seconds (default the scene's).
        profile: the robot profile (a profile, a shipped name or a TOML file); None: the
            scene's ``[robot] profile``, else ``create2``. ``"paper"`` is the model alone.
    """
    from interfaces.validation import check_number
    from wallguard.runtime.frame_sources import TickFrames
    from wallguard.runtime.guarding import (
        OutlinePerceiver,
        guarding_for,
        needs_outline,
        resolve_profile,
    )
    from wallguard.runtime.loop import Loop, LoopParams, run_virtual
    from wallguard.runtime.operators import scene_operator
    from wallguard.runtime.perceivers import OraclePerceiver
    from wallguard.runtime.robot_backends import PointMassRobot, SimRobot

    if control_period is None:
        control_period = max(scene.dt, ORACLE_CONTROL_PERIOD) if obstacles is None else scene.dt
    period = check_number("simulate: control_period (seconds)", control_period, low=1e-4, high=1.0)
    step = check_number(
        "simulate: integration_step (seconds)", integration_step, low=1e-5, high=1.0
    )
    if robot not in ("pointmass", "diffdrive"):
        message = f"simulate: robot must be 'pointmass' or 'diffdrive', got {robot!r}"
        raise ValueError(message)
    run_for = scene.duration if duration is None else duration
    r = scene.robot
    chosen = resolve_profile(profile, scene)
    guarding = guarding_for(
        chosen,
        speed_limit=speed_limit(scene, robot),
        wheel_base=r.wheel_base if robot == "diffdrive" else None,
    )
    limit = guarding.speed_limit
    if guard is None:
        guard = guarding.guard
    start = (r.x, r.y, r.theta)
    operator: Any = scene_operator(scene)
    if not stop_at_goal:
        operator = _Endless(operator)
    requested = nominal_velocity(scene, np.array(start[:2]))
    backend: Any
    if robot == "pointmass":
        # the paper's robot starts at the nominal velocity (within the limit)
        v0 = requested * min(1.0, limit / max(float(np.hypot(*requested)), 1e-12))
        backend = PointMassRobot(start, (float(v0[0]), float(v0[1])), log=True)
    else:
        # the differential drive starts at rest and accelerates within its wheel limits
        # (the tracker's: with the layer on, braking as hard as the profile's emergency)
        v0 = np.zeros(2)
        assert guarding.tracker is not None
        backend = SimRobot(start, guarding.tracker.drive_params())
    tracker = guarding.tracker
    perceiver: Any = (
        OraclePerceiver(scene, backend.true_pose)
        if obstacles is None
        else SourcePerceiver(obstacles, backend.true_pose)
    )
    if obstacles is None and guard is not None and needs_outline(chosen, scene):
        perceiver = OutlinePerceiver(perceiver, scene, backend.true_pose)
    settings = LoopParams(
        speed_limit=limit,
        frame_period=period,
        max_step=max(0.2, 2.0 * period),
        stall_timeout=max(0.15, 3.0 * period),
    )
    loop = Loop(
        perceiver,
        params,
        operator,
        backend,
        tracker=tracker,
        settings=settings,
        substep=min(step, period),
        guard=guard,
        virtual_time=True,
        model_points=guarding.model_points,
    )
    loop.controller.reset(v0)
    if guard is not None:
        guard.reset(v0)

    frames = TickFrames()

    def frame(t: float, index: int) -> Any:
        return frames.frame(backend.true_pose(), t, index)

    ticks: list[Tick] = []
    velocities: list[tuple[float, float]] = []

    def on_tick(tick: Tick) -> None:
        ticks.append(tick)
        vx, vy, _ = backend.velocity()  # the velocity it arrived with
        velocities.append((vx, vy))

    report = run_virtual(loop, frame, period, run_for, on_tick=on_tick)
    if robot == "pointmass":
        # rows at the scene's dt from the point mass's own path (sub-step exact)
        trajectory = trajectory_from_path(scene, backend.path(), start, v0, ticks)
    else:
        trajectory = trajectory_from_ticks(scene, ticks, np.asarray(velocities).reshape(-1, 2))
    reached, time_to_goal = goal_reached(scene, trajectory)
    if time_to_goal is not None and stop_at_goal:
        trajectory = trajectory[trajectory[:, 0] <= time_to_goal + 1e-9]
    if needs_outline(chosen, scene) and len(trajectory):
        # the footprint's own clearance (the rows' is the scene's circle otherwise)
        from wallguard.runtime.guarding import footprint_clearances

        trajectory[:, 9] = footprint_clearances(scene, chosen, trajectory[:, 1:4], trajectory[:, 0])
    summary = summarise(trajectory, scene, reached, time_to_goal)
    summary.update(
        run_details(
            scene,
            ticks,
            robot=robot,
            perception="oracle" if obstacles is None else "source",
            control_period=period,
            substep=loop.controller.substep,
            limit=limit,
            requested=requested,
            end=report.reason,
            guard=guard,
            profile=chosen.name,
        )
    )
    return SimulationResult(
        trajectory=trajectory, summary=strict_json(summary), params=params, ticks=ticks
    )


def trajectory_from_ticks(scene: Scene, ticks: list[Tick], velocities: FloatArray) -> FloatArray:
    """(T, 10) rows of :data:`TRAJECTORY_COLUMNS` from a run's ticks: the true pose at
    each tick, the robot's velocity then ((T, 2) m/s, ``velocities``), the tick's F_o,
    and the footprint's clearance (NaN without obstacles)."""
    from wallguard.runtime.perceivers import SceneGeometry

    n = len(ticks)
    rows = np.zeros((n, len(TRAJECTORY_COLUMNS)))
    if n == 0:
        return rows
    poses = np.array([t.true_pose if t.true_pose is not None else t.pose for t in ticks])
    rows[:, 0] = [round(t.t, 9) for t in ticks]
    rows[:, 1:4] = poses
    rows[:, 4:6] = velocities
    rows[:, 6] = np.hypot(velocities[:, 0], velocities[:, 1])
    rows[:, 7:9] = np.array([t.force for t in ticks]).reshape(n, 2)
    geometry = SceneGeometry(scene)
    if geometry.count:
        rows[:, 9] = geometry.clearances(poses[:, :2], rows[:, 0]).min(axis=1)
    else:
        rows[:, 9] = np.nan
    return rows


def trajectory_from_path(
    scene: Scene,
    path: FloatArray,
    start: tuple[float, float, float],
    v0: FloatArray,
    ticks: list[Tick],
) -> FloatArray:
    """(T, 10) rows of :data:`TRAJECTORY_COLUMNS` every ``scene.dt`` seconds from a
    point mass's path ((N, 6) rows t, x, y, theta, vx, vy at each sub-step's end, see
    ``PointMassRobot.path``): position interpolated (exact: it moves straight within a
    sub-step), the velocity of the sub-step that ends there, the F_o of the tick that
    commanded it, and the footprint's clearance."""
    from wallguard.runtime.perceivers import SceneGeometry

    first = np.array([[0.0, start[0], start[1], start[2], v0[0], v0[1]]])
    path = np.concatenate([first, path]) if len(path) else first
    end = float(path[-1, 0])
    times = np.round(np.arange(0.0, end + 1e-9, scene.dt), 9)
    times = times[times <= end + 1e-9]
    rows = np.zeros((len(times), len(TRAJECTORY_COLUMNS)))
    rows[:, 0] = times
    rows[:, 1] = np.interp(times, path[:, 0], path[:, 1])
    rows[:, 2] = np.interp(times, path[:, 0], path[:, 2])
    segment = np.minimum(np.searchsorted(path[:, 0], times - 1e-9), len(path) - 1)
    rows[:, 3] = path[segment, 3]
    rows[:, 4:6] = path[segment, 4:6]
    rows[:, 6] = np.hypot(rows[:, 4], rows[:, 5])
    if ticks:
        tick_times = np.array([t.t for t in ticks])
        forces = np.array([t.force for t in ticks]).reshape(-1, 2)
        which = np.clip(np.searchsorted(tick_times, times - 1e-9) - 1, 0, len(ticks) - 1)
        rows[:, 7:9] = forces[which]
        rows[0, 7:9] = 0.0
    geometry = SceneGeometry(scene)
    if geometry.count:
        rows[:, 9] = geometry.clearances(rows[:, 1:3], times).min(axis=1)
    else:
        rows[:, 9] = np.nan
    return rows


def goal_reached(scene: Scene, trajectory: FloatArray) -> tuple[bool, float | None]:
    """Whether the goal was reached (within ``goal_tolerance``) and when, seconds."""
    r = scene.robot
    if r.mode != "goal" or r.goal is None or len(trajectory) == 0:
        return False, None
    gap = np.hypot(trajectory[:, 1] - r.goal[0], trajectory[:, 2] - r.goal[1])
    hits = np.nonzero(gap <= r.goal_tolerance)[0]
    if hits.size == 0:
        return False, None
    return True, float(trajectory[hits[0], 0])


def run_details(
    scene: Scene,
    ticks: list[Tick],
    *,
    robot: str,
    perception: str,
    control_period: float,
    substep: float,
    limit: float,
    requested: FloatArray,
    end: str,
    guard: Any = None,
    profile: str | None = None,
) -> dict[str, Any]:
    """The run's own figures beside :func:`summarise`'s (docs/simulation.md): what ran,
    how it ended, whether the operator's speed was clipped, what the guard did, and the
    safety figures of issue 10 (:func:`avoidance.safety.safety_summary` of the operator's
    command and the commanded velocity per tick)."""
    asked = float(np.hypot(*requested))
    out: dict[str, Any] = {
        "robot": robot,
        "perception": perception,
        "frames": len(ticks),
        "end": end,
        "control_period_s": control_period,
        "model_substep_s": substep,
        "speed_limit_mps": limit,
        "nominal_speed_mps": asked,
        "nominal_clipped": bool(asked > limit or any(t.nominal_clipped for t in ticks)),
        "final_speed_mps": ticks[-1].speed if ticks else 0.0,
    }
    out["guard"] = guard_summary(ticks) if guard is not None else None
    out["profile"] = profile
    out.update(tick_safety_summary(ticks))
    return out


def tick_safety_summary(ticks: list[Tick]) -> dict[str, Any]:
    """comfort_max_accel_mps2, comfort_max_jerk_mps3 (peaks outside emergencies),
    rms_jerk_mps3, emergency_events, emergency_time_s, unintended_motion_m and
    intervention of a run, from each tick's command (``nominal``), commanded velocity
    and emergency flag (:func:`avoidance.safety.safety_summary`); ticks with a repeated
    time are left out."""
    from avoidance.safety import safety_summary

    rows = [t for k, t in enumerate(ticks) if k == 0 or t.t > ticks[k - 1].t]
    t = np.array([tick.t for tick in rows], dtype=np.float64)
    operator = np.array([tick.nominal for tick in rows], dtype=np.float64).reshape(-1, 2)
    output = np.array([tick.velocity for tick in rows], dtype=np.float64).reshape(-1, 2)
    emergency = np.array([tick.emergency for tick in rows], dtype=bool)
    return dict(safety_summary(t, operator, output, emergency))


def guard_summary(ticks: list[Tick]) -> dict[str, Any]:
    """What the velocity guard did over a run: how often it changed the model's velocity
    (intervention), how often it braked harder than comfort (emergency), by how much it
    slowed the robot, and the rules that bound."""
    n = max(len(ticks), 1)
    limited = [t for t in ticks if t.limited]
    reasons: dict[str, int] = {}
    for t in ticks:
        reasons[t.guard_reason] = reasons.get(t.guard_reason, 0) + 1
    cut = [
        float(np.hypot(*t.model_velocity)) - t.speed for t in ticks if t.model_velocity is not None
    ]
    return {
        "intervention_fraction": len(limited) / n,
        "emergency_frames": sum(1 for t in ticks if t.emergency),
        "max_speed_cut_mps": max(cut, default=0.0),
        "reasons": reasons,
    }


def strict_json(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None (strict JSON: no NaN or
    Infinity), recursively through dicts, lists and tuples."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    return value


def summarise(
    trajectory: FloatArray, scene: Scene, reached: bool, time_to_goal: float | None
) -> dict[str, Any]:
    """The run's motion metrics (docs/simulation.md); clearances are None (JSON null)
    without obstacles."""
    t = trajectory[:, 0]
    xy = trajectory[:, 1:3]
    v = trajectory[:, 4:6]
    speed = trajectory[:, 6]
    clearance = trajectory[:, 9]
    finite = clearance[np.isfinite(clearance)]
    min_clearance: float | None = float(finite.min()) if finite.size else None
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
        "collided": bool(min_clearance is not None and min_clearance < 0.0),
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
        trajectory=perceived.trajectory,
        summary=summary,
        params=perceived.params,
        ticks=perceived.ticks,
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
    write_json_atomic(paths["summary"], strict_json(result.summary), allow_nan=False)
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
