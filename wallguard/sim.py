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
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from avoidance import ImpedanceParams
from interfaces.scene import Scene
from wallguard.files import write_atomic, write_json_atomic
from wallguard.runs import (
    REST_SPEED,
    TRAJECTORY_COLUMNS,
    RobotKind,
    goal_reached,
    guard_summary,
    read_trajectory,
    strict_json,
    summarise,
)

if TYPE_CHECKING:
    from avoidance.safety import RobotProfile
    from avoidance.safety.contract import VelocityGuard
    from wallguard.runtime.loop import Tick

FloatArray = npt.NDArray[np.float64]

#: The model's sub-step in simulation, seconds: far below the ~0.8 s period of the
#: paper's stiff inner wall (K = 1000 N/m, M = 16.8 kg).
INTEGRATION_STEP = 0.001
#: The control period of oracle runs, seconds (the loop perceives, guards and tracks
#: this often; the model's sub-steps and the point mass's path stay at
#: :data:`INTEGRATION_STEP`, trajectory rows at the scene's ``dt``).
ORACLE_CONTROL_PERIOD = 0.02
#: Obstacle source: (time s, robot pose (x, y, theta)) -> (positions (P,2), velocities (P,2)), world frame.
ObstacleSource = Callable[[float, tuple[float, float, float]], tuple[FloatArray, FloatArray]]

#: The Create 2's wheel speed limit, m/s (Open Interface: +-500 mm/s).
CREATE2_MAX_WHEEL_SPEED = 0.5


@dataclass(frozen=True, slots=True)
class SimulationResult:
    """A finished run.

    Attributes:
        trajectory: (T, 13) float64, columns :data:`wallguard.runs.TRAJECTORY_COLUMNS`
            (SI units): the executed motion, one row per ``scene.dt`` (the point mass) or
            per control period (the differential drive).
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


def diffdrive_speed_limit(scene: Scene, profile: RobotProfile | None = None) -> float:
    """The differential drive's speed limit: the scene's, capped at the Create 2's wheels
    unless the profile states its own top speed (a wheelchair's 1.5 m/s; the run's limit
    is then the smaller of the scene's and the profile's, :func:`guarding_for`)."""
    if profile is not None and math.isfinite(profile.limits.max_speed):
        return scene.robot.max_speed
    return min(CREATE2_MAX_WHEEL_SPEED, scene.robot.max_speed)


def speed_limit(scene: Scene, robot: RobotKind, profile: RobotProfile | None = None) -> float:
    """The run's speed limit, m/s: the scene's ``max_speed`` (the point mass), for the
    differential drive :func:`diffdrive_speed_limit`."""
    if robot == "pointmass":
        return scene.robot.max_speed
    return diffdrive_speed_limit(scene, profile)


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
            # the source's points that bound each obstacle (the depth camera's outlines)
            guard_points_world=getattr(self.source, "last_guard_points_world", None),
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
        robot: "pointmass" (the paper's model) or "diffdrive" (tracker, eqs. 11-13); both
            follow their commands within the profile's drive (``profile.drive``).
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
    from wallguard.runs import make_backend, run_loop, wheel_base
    from wallguard.runtime.guarding import guarding_for, resolve_profile
    from wallguard.runtime.operators import scene_operator
    from wallguard.runtime.perceivers import OraclePerceiver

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
        speed_limit=speed_limit(scene, robot, chosen),
        wheel_base=wheel_base(scene, chosen) if robot == "diffdrive" else None,
    )
    limit = guarding.speed_limit
    if guard is None:
        guard = guarding.guard
    start = (r.x, r.y, r.theta)
    operator: Any = scene_operator(scene)
    if not stop_at_goal:
        operator = _Endless(operator)
    requested = nominal_velocity(scene, np.array(start[:2]))
    # the paper's robot starts at the nominal velocity (within the limit); the
    # differential drive starts at rest and accelerates within its drive's limits
    v0 = requested * min(1.0, limit / max(float(np.hypot(*requested)), 1e-12))
    backend = make_backend(
        scene, chosen, robot, guarding=guarding, start_velocity=v0, log=robot == "pointmass"
    )
    perceiver: Any = (
        OraclePerceiver(scene, backend.robot.true_pose, footprint=chosen.footprint)
        if obstacles is None
        else SourcePerceiver(obstacles, backend.robot.true_pose)
    )
    ran = run_loop(
        backend,
        perceiver,
        params,
        operator,
        speed_limit=limit,
        period=period,
        duration=run_for,
        guard=guard,
        model_points=guarding.model_points,
        substep=step,
    )
    return finish(
        scene,
        chosen,
        ran,
        backend,
        params=params,
        stop_at_goal=stop_at_goal,
        details={
            "robot": robot,
            "perception": "oracle" if obstacles is None else "source",
            "control_period": period,
            "substep": ran.substep,
            "limit": limit,
            "requested": requested,
            "guard": guard,
        },
    )


def finish(
    scene: Scene,
    profile: RobotProfile,
    ran: Any,
    backend: Any,
    *,
    params: ImpedanceParams,
    stop_at_goal: bool,
    details: dict[str, Any],
) -> SimulationResult:
    """A finished loop as a :class:`SimulationResult`: the trajectory of the executed
    motion (the point mass's own path, else the true pose at each tick), cut at the goal,
    and the one summary (:func:`wallguard.runs.summarise` and
    :func:`wallguard.runs.run_details`)."""
    from wallguard.runs import (
        goal_reached,
        run_details,
        strict_json,
        summarise,
        trajectory_from_path,
        trajectory_from_ticks,
    )

    r = scene.robot
    if backend.kind == "pointmass":
        # rows at the scene's dt from the point mass's own path (sub-step exact)
        trajectory = trajectory_from_path(
            scene,
            profile,
            backend.robot.path(),
            (r.x, r.y, r.theta),
            backend.start_velocity,
            ran.ticks,
        )
    else:
        trajectory = trajectory_from_ticks(scene, profile, ran.ticks, ran.velocities)
    reached, time_to_goal = goal_reached(scene, trajectory)
    if time_to_goal is not None and stop_at_goal:
        trajectory = trajectory[trajectory[:, 0] <= time_to_goal + 1e-9]
        ticks = [t for t in ran.ticks if t.t <= time_to_goal + 1e-9]
    else:
        ticks = ran.ticks
    summary = summarise(trajectory, scene, reached, time_to_goal, ticks)
    summary.update(run_details(ran.ticks, end=ran.report.reason, profile=profile.name, **details))
    return SimulationResult(
        trajectory=trajectory, summary=strict_json(summary), params=params, ticks=ran.ticks
    )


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


__all__ = [
    "CREATE2_MAX_WHEEL_SPEED",
    "INTEGRATION_STEP",
    "ORACLE_CONTROL_PERIOD",
    "REST_SPEED",
    "TRAJECTORY_COLUMNS",
    "ObstacleSource",
    "RobotKind",
    "SimulationResult",
    "SourcePerceiver",
    "compare_runs",
    "diffdrive_speed_limit",
    "finish",
    "goal_reached",
    "guard_summary",
    "nominal_velocity",
    "read_trajectory",
    "simulate",
    "speed_limit",
    "strict_json",
    "summarise",
    "write_outputs",
]
