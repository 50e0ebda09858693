"""The one assembler of a simulated run, and the one record of any run.

``wallguard sim`` (:func:`wallguard.sim.simulate`), the evaluation
(:func:`wallguard.evaluation.simulate.run_one`) and a simulated live session
(:class:`wallguard.runtime.session.Session` with ``--robot sim``,
:func:`~wallguard.runtime.session.simulate_perceived`) build their robot here, from the
run's robot profile, and describe what it did here:

* **the robot** (:func:`make_backend`): the profile's drive (``profile.drive``, an
  :class:`interfaces.drive.DriveLimits`: response time, acceleration, braking and
  yaw-acceleration limits) on the paper's point mass
  (:class:`~wallguard.runtime.robot_backends.PointMassRobot`) or on a differential drive
  (:class:`~wallguard.runtime.robot_backends.SimRobot`) whose wheel base is the scene's,
  or for a rectangular footprint on a scene that keeps the Create 2's default, the
  rectangle's width less :data:`WHEEL_INSET` a side (:func:`wheel_base`);
* **the trajectory** (:data:`TRAJECTORY_COLUMNS`): the executed poses (the point mass's
  own path, sub-step exact, or the true pose at each frame), the back-end's velocity,
  F_o, the clearance of the profile's own footprint
  (:func:`wallguard.runtime.guarding.footprint_clearances`: a rectangle's exactly, every
  obstacle kind and drop-off opening), the operator's command and the guard's emergency
  flag in force;
* **the summary** (:func:`summarise`): one schema for every run (docs/outputs.md):
  goal, contact, clearance, stop, path, peaks, and the safety figures computed from the
  executed motion (:func:`avoidance.safety.metrics.motion_summary`), not from the
  guard's decisions; strict JSON (None, never NaN or Infinity).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from avoidance.safety import RobotProfile
    from interfaces.scene import Scene
    from wallguard.runtime.guarding import Guarding
    from wallguard.runtime.loop import Tick

RobotKind = Literal["pointmass", "diffdrive"]
FloatArray = npt.NDArray[np.float64]
Pose = tuple[float, float, float]

#: The one trajectory format (``trajectory.csv``, the evaluation's ``runs/*.npz``), SI
#: units, world frame: t, pose, the back-end's velocity and speed, F_o, the footprint's
#: signed clearance (NaN without obstacles), the operator's command and the guard's
#: emergency flag (1.0 / 0.0) of the frame in force.
TRAJECTORY_COLUMNS = (
    "t",
    "x",
    "y",
    "theta",
    "vx",
    "vy",
    "speed",
    "fx",
    "fy",
    "clearance",
    "cmd_vx",
    "cmd_vy",
    "emergency",
)
COLUMN = {name: k for k, name in enumerate(TRAJECTORY_COLUMNS)}
#: Speed below which the robot counts as at rest, m/s.
REST_SPEED = 0.01
#: The wheel base every scene has unless it sets one (the Create 2's), metres.
DEFAULT_WHEEL_BASE = 0.235
#: How far a chair's drive wheels sit inside each side of its rectangle, metres (a 0.66 m
#: wide chair: 0.56 m between the wheels' contact lines).
WHEEL_INSET = 0.05


def wheel_base(scene: Scene, profile: RobotProfile) -> float:
    """The differential drive's wheel base, metres: the scene's, except that a rectangular
    footprint on a scene that keeps the Create 2's default gets its own (its width less
    :data:`WHEEL_INSET` each side: 0.56 m for the 0.66 m wide wheelchair)."""
    given = float(scene.robot.wheel_base)
    fp = profile.footprint
    if fp.shape == "rectangle" and math.isclose(given, DEFAULT_WHEEL_BASE):
        return float(fp.width) - 2.0 * WHEEL_INSET
    return given


def holonomic_footprint(profile: RobotProfile) -> bool:
    """Whether the footprint can ride a heading-less point mass: a circle about the
    rotation centre (a rectangle needs the differential drive that turns it)."""
    fp = profile.footprint
    return fp.shape == "circle" and tuple(fp.rotation_centre) == (0.0, 0.0)


@dataclass(frozen=True, slots=True, eq=False)
class Backend:
    """A simulated robot built from a profile.

    Attributes:
        robot: the back-end (``PointMassRobot`` or ``SimRobot``).
        kind: "pointmass" or "diffdrive".
        tracker: the differential drive's tracker parameters (None: the point mass).
        start_velocity: (2,) m/s, world frame, what it moves at when the run begins.
    """

    robot: Any
    kind: RobotKind
    tracker: Any
    start_velocity: FloatArray


def make_backend(
    scene: Scene | None,
    profile: RobotProfile,
    kind: RobotKind,
    *,
    guarding: Guarding | None = None,
    speed_limit: float | None = None,
    start_velocity: npt.ArrayLike = (0.0, 0.0),
    log: bool = False,
    start_time: float = 0.0,
) -> Backend:
    """The run's robot: the profile's drive on a point mass or a differential drive.

    Args:
        guarding: the run's avoidance (its tracker brakes as the profile allows); None:
            a tracker with the drive's wheel limit only (a controller without the layer).
        speed_limit: m/s, the wheels' limit without ``guarding`` (default the scene's
            ``max_speed``).
        start_velocity: (2,) m/s of the point mass when the run begins (the paper's
            robot starts at speed); a differential drive starts at rest.
        log: keep the point mass's path sub-step by sub-step.

    Without a scene (a simulated robot under a real sensor) it starts at the origin with
    the default wheel base.
    """
    from wallguard.runtime.robot_backends import PointMassRobot, SimRobot

    start = (0.0, 0.0, 0.0) if scene is None else (scene.robot.x, scene.robot.y, scene.robot.theta)
    drive = profile.drive
    if kind == "pointmass":
        v0 = np.asarray(start_velocity, dtype=np.float64).reshape(2)
        robot = PointMassRobot(
            start, (float(v0[0]), float(v0[1])), log=log, start_time=start_time, drive=drive
        )
        return Backend(robot, "pointmass", None, v0)
    if kind != "diffdrive":
        message = f"make_backend: robot must be 'pointmass' or 'diffdrive', got {kind!r}"
        raise ValueError(message)
    tracker = guarding.tracker if guarding is not None else None
    if tracker is None:
        from robot.tracker import TrackerParams

        if speed_limit is None:
            if scene is None:
                message = "make_backend: a differential drive without a scene needs speed_limit"
                raise ValueError(message)
            speed_limit = scene.robot.max_speed
        base = DEFAULT_WHEEL_BASE if scene is None else wheel_base(scene, profile)
        tracker = TrackerParams(wheel_base=base, max_wheel_speed=speed_limit)
    sim = SimRobot(start, tracker.drive_params(), start_time=start_time, drive=drive)
    return Backend(sim, "diffdrive", tracker, np.zeros(2))


@dataclass(slots=True)
class LoopRun:
    """A finished simulated loop.

    Attributes:
        ticks: every tick, in order.
        velocities: (T, 2) m/s, the back-end's velocity as each tick began.
        report: how it ended.
        substep: the model's sub-step, seconds.
    """

    ticks: list[Tick]
    velocities: FloatArray
    report: Any
    substep: float


def run_loop(
    backend: Backend,
    perceiver: Any,
    params: Any,
    operator: Any,
    *,
    speed_limit: float,
    period: float,
    duration: float,
    guard: Any = None,
    model_points: Any = None,
    substep: float | None = None,
    on_tick: Any = None,
    on_frame: Any = None,
) -> LoopRun:
    """Drive the one loop (:class:`wallguard.runtime.loop.Loop`) in simulated time
    (:func:`wallguard.runtime.loop.run_virtual`): a frame every ``period`` seconds for
    ``duration``, the model and the guard reset to the back-end's start velocity.

    Args:
        substep: the model's longest sub-step, seconds (None: the loop's own).
        on_tick: called with every tick (after it is recorded).
        on_frame: called with each frame's time before it is made.
    """
    from wallguard.runtime.frame_sources import TickFrames
    from wallguard.runtime.loop import Loop, LoopParams, run_virtual

    settings = LoopParams(
        speed_limit=speed_limit,
        frame_period=period,
        max_step=max(0.2, 2.0 * period),
        stall_timeout=max(0.15, 3.0 * period),
    )
    extra: dict[str, Any] = {} if substep is None else {"substep": min(substep, period)}
    loop = Loop(
        perceiver,
        params,
        operator,
        backend.robot,
        tracker=backend.tracker,
        settings=settings,
        guard=guard,
        virtual_time=True,
        model_points=model_points,
        **extra,
    )
    loop.controller.reset(backend.start_velocity)
    if guard is not None:
        guard.reset(backend.start_velocity)
    frames = TickFrames()
    robot = backend.robot

    def frame(t: float, index: int) -> Any:
        if on_frame is not None:
            on_frame(t)
        return frames.frame(robot.true_pose(), t, index)

    ticks: list[Tick] = []
    velocities: list[tuple[float, float]] = []

    def record(tick: Tick) -> None:
        ticks.append(tick)
        vx, vy, _ = robot.velocity()  # the velocity it arrived with
        velocities.append((float(vx), float(vy)))
        if on_tick is not None:
            on_tick(tick)

    report = run_virtual(loop, frame, period, duration, on_tick=record)
    return LoopRun(
        ticks,
        np.asarray(velocities, dtype=np.float64).reshape(-1, 2),
        report,
        float(loop.controller.substep),
    )


# -- the trajectory ---------------------------------------------------------------------


def clearances(
    scene: Scene, profile: RobotProfile, poses: FloatArray, times: FloatArray
) -> FloatArray:
    """(T,) metres: the profile's footprint's signed clearance at each of ``poses`` ((T, 3)
    x, y, theta) at ``times`` ((T,) s), NaN without obstacles
    (:func:`wallguard.runtime.guarding.footprint_clearances`)."""
    from wallguard.runtime.guarding import footprint_clearances

    return footprint_clearances(scene, profile, poses, times)


def _in_force(tick_times: FloatArray, times: FloatArray) -> npt.NDArray[np.intp]:
    """(T,) index of the last tick at or before each of ``times`` (0 before the first)."""
    return np.clip(np.searchsorted(tick_times, times + 1e-9) - 1, 0, max(len(tick_times) - 1, 0))


def trajectory_from_ticks(
    scene: Scene,
    profile: RobotProfile,
    ticks: list[Tick],
    velocities: FloatArray,
    *,
    clearance: FloatArray | None = None,
) -> FloatArray:
    """(T, 13) rows of :data:`TRAJECTORY_COLUMNS` from a run's ticks: the true pose at each
    tick (the odometry pose where the truth is unknown), the robot's velocity then ((T, 2)
    m/s, ``velocities``), the tick's F_o, command and emergency flag, and the footprint's
    clearance (``clearance``, (T,) m, when the caller computed it already)."""
    n = len(ticks)
    rows = np.zeros((n, len(TRAJECTORY_COLUMNS)))
    if n == 0:
        return rows
    poses = np.array([t.true_pose if t.true_pose is not None else t.pose for t in ticks])
    velocities = np.asarray(velocities, dtype=np.float64).reshape(n, 2)
    rows[:, 0] = [round(t.t, 9) for t in ticks]
    rows[:, 1:4] = poses
    rows[:, 4:6] = velocities
    rows[:, 6] = np.hypot(velocities[:, 0], velocities[:, 1])
    rows[:, 7:9] = np.array([t.force for t in ticks]).reshape(n, 2)
    if clearance is None:
        rows[:, 9] = clearances(scene, profile, poses, rows[:, 0])
    else:
        rows[:, 9] = np.asarray(clearance, dtype=np.float64).reshape(n)
    rows[:, 10:12] = np.array([t.nominal for t in ticks]).reshape(n, 2)
    rows[:, 12] = [float(t.emergency) for t in ticks]
    return rows


def trajectory_from_path(
    scene: Scene,
    profile: RobotProfile,
    path: FloatArray,
    start: Pose,
    v0: FloatArray,
    ticks: list[Tick],
) -> FloatArray:
    """(T, 13) rows of :data:`TRAJECTORY_COLUMNS` every ``scene.dt`` seconds from a point
    mass's path ((N, 6) rows t, x, y, theta, vx, vy at each sub-step's end, see
    ``PointMassRobot.path``): position interpolated (exact: it moves straight within a
    sub-step), the velocity of the sub-step that ends there, the F_o of the tick that
    commanded it, the command and emergency flag of the tick in force from that time on,
    and the footprint's clearance."""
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
        now = _in_force(tick_times, times)
        rows[:, 10:12] = np.array([t.nominal for t in ticks]).reshape(-1, 2)[now]
        rows[:, 12] = np.array([float(t.emergency) for t in ticks])[now]
    rows[:, 9] = clearances(scene, profile, rows[:, 1:4], times)
    return rows


def read_trajectory(path: Path) -> FloatArray:
    """Read a ``trajectory.csv`` back as (T, 13) float64."""
    with path.open(encoding="utf-8") as handle:
        reader = csv.reader(handle)
        header = next(reader)
        if tuple(header) != TRAJECTORY_COLUMNS:
            message = (
                f"{path}: expected columns {','.join(TRAJECTORY_COLUMNS)}, got {','.join(header)}"
            )
            raise ValueError(message)
        return np.array([[float(v) for v in row] for row in reader], dtype=np.float64)


# -- the summary ------------------------------------------------------------------------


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


def strict_json(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None (strict JSON: no NaN or
    Infinity), recursively through dicts, lists and tuples."""
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    return value


def motion_figures(trajectory: FloatArray, ticks: list[Tick] | None = None) -> dict[str, Any]:
    """The safety figures of :func:`avoidance.safety.metrics.motion_summary` from the
    executed motion. With the ticks: the robot's true poses at the command periods (each
    tick's ``true_pose``, else its odometry pose), their commands, outputs and emergency
    flags: the motion differenced at the period the commands change, so a drive's
    response to a new command is measured as a person feels it over a period, not as the
    kink a 10 ms sample of a first-order lag shows at the command's edge. Without them:
    the trajectory's rows (a repeated time left out)."""
    from avoidance.safety.metrics import motion_summary

    if ticks:
        kept = [k for k, tick in enumerate(ticks) if k == 0 or tick.t > ticks[k - 1].t]
        times = np.array([ticks[k].t for k in kept], dtype=np.float64)
        where = [ticks[k].true_pose or ticks[k].pose for k in kept]
        poses = np.array([(p[0], p[1]) for p in where], dtype=np.float64).reshape(-1, 2)
        op = np.array([ticks[k].nominal for k in kept], dtype=np.float64).reshape(-1, 2)
        out = np.array([ticks[k].velocity for k in kept], dtype=np.float64).reshape(-1, 2)
        flags = np.array([ticks[k].emergency for k in kept], dtype=bool)
        return dict(motion_summary(times, poses, op, out, flags))
    t = trajectory[:, 0]
    keep = np.concatenate([[True], np.diff(t) > 0]) if len(t) else np.zeros(0, dtype=bool)
    rows = trajectory[keep]
    return dict(
        motion_summary(rows[:, 0], rows[:, 1:3], rows[:, 10:12], rows[:, 4:6], rows[:, 12] > 0.5)
    )


def summarise(
    trajectory: FloatArray,
    scene: Scene,
    reached: bool,
    time_to_goal: float | None,
    ticks: list[Tick] | None = None,
) -> dict[str, Any]:
    """The run's figures in the one schema (docs/outputs.md): motion metrics from the rows
    and the safety figures from the executed motion (:func:`motion_figures`); clearances
    None (JSON null) without obstacles."""
    if len(trajectory) == 0:
        return {
            "scene": scene.name,
            "reached_goal": False,
            "collided": False,
            "min_clearance_m": None,
            "final_clearance_m": None,
            "time_s": 0.0,
            "time_to_goal_s": None,
            "stopped": False,
            "stop_time_s": None,
            "path_length_m": 0.0,
            "max_speed_mps": 0.0,
            "max_accel_mps2": 0.0,
            "max_jerk_mps3": 0.0,
            **motion_figures(trajectory, ticks),
        }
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
        **motion_figures(trajectory, ticks),
    }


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


def run_details(
    ticks: list[Tick],
    *,
    robot: str,
    perception: str,
    control_period: float,
    substep: float | None,
    limit: float,
    requested: FloatArray,
    end: str,
    guard: Any = None,
    profile: str | None = None,
) -> dict[str, Any]:
    """The run's own figures beside :func:`summarise`'s (docs/outputs.md): what ran, how it
    ended, whether the operator's speed was clipped, what the guard did."""
    asked = float(np.hypot(*requested))
    out: dict[str, Any] = {
        "robot": robot,
        "perception": perception,
        "frames": len(ticks),
        "end": end,
        "control_period_s": control_period,
    }
    if substep is not None:
        out["model_substep_s"] = substep
    out.update(
        {
            "speed_limit_mps": limit,
            "nominal_speed_mps": asked,
            "nominal_clipped": bool(asked > limit or any(t.nominal_clipped for t in ticks)),
            "final_speed_mps": ticks[-1].speed if ticks else 0.0,
            "guard": guard_summary(ticks) if guard is not None else None,
            "profile": profile,
        }
    )
    return out


__all__ = [
    "COLUMN",
    "DEFAULT_WHEEL_BASE",
    "REST_SPEED",
    "TRAJECTORY_COLUMNS",
    "WHEEL_INSET",
    "Backend",
    "LoopRun",
    "clearances",
    "goal_reached",
    "guard_summary",
    "holonomic_footprint",
    "make_backend",
    "motion_figures",
    "read_trajectory",
    "run_details",
    "run_loop",
    "strict_json",
    "summarise",
    "trajectory_from_path",
    "trajectory_from_ticks",
    "wheel_base",
]
