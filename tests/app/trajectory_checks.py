"""Figures of a run from its executed trajectory, independent of the code that ran it:
displacement, braking deceleration and comfort peaks from pose differences, and whether
the commanded output stayed in seen space. The limits come from the profile TOML, read
here with ``tomllib``; nothing is imported from ``avoidance`` or ``wallguard``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .exact_clearance import PROFILES, CheckError, Trajectory

FloatArray = npt.NDArray[np.float64]

#: Commanded speeds below this are no motion for the seen-space check, m/s.
STILL = 1e-6
#: The span over which a deceleration is measured, s (shorter than any drive's response).
DECELERATION_WINDOW = 0.05
#: Angular tolerance of the seen-space check, rad (rows are sampled between ticks: the
#: goal's direction seen from a row's pose differs from the tick's by ~1e-3 rad).
ANGLE_TOLERANCE = 0.01


@dataclass(frozen=True, slots=True)
class Limits:
    """A profile's limits: m/s^2, m/s^3, degrees."""

    emergency_deceleration: float
    comfort_acceleration: float
    comfort_jerk: float
    field_of_view_deg: float


def profile_limits(profile: str | Path) -> Limits:
    """``[limits]`` and ``[safety]`` of a profile (a shipped name or a TOML path)."""
    path = Path(profile)
    if path.suffix != ".toml":
        path = PROFILES / f"{profile}.toml"
    with path.open("rb") as handle:
        data = tomllib.load(handle)
    try:
        limits, safety = data["limits"], data["safety"]
        return Limits(
            emergency_deceleration=float(limits["emergency_deceleration"]),
            comfort_acceleration=float(limits["comfort_acceleration"]),
            comfort_jerk=float(limits["comfort_jerk"]),
            field_of_view_deg=float(safety["field_of_view_deg"]),
        )
    except KeyError as exc:
        message = f"{path}: missing field {exc.args[0]!r}"
        raise CheckError(message) from exc


def distinct_times(run: Trajectory) -> Trajectory:
    """The rows whose time is later than the previous row's (a repeated time is dropped)."""
    t = run.t
    keep = np.concatenate([[True], np.diff(t) > 0]) if len(t) else np.zeros(0, dtype=bool)
    return Trajectory(run.columns, run.rows[keep])


def max_displacement(run: Trajectory) -> float:
    """The farthest the rotation centre got from its first position, m."""
    xy = run.poses[:, :2]
    if len(xy) == 0:
        return 0.0
    return float(np.hypot(*(xy - xy[0]).T).max())


@dataclass(frozen=True, slots=True)
class Peak:
    """The largest value of a figure over a run and when (s)."""

    value: float
    time: float


def _velocities(run: Trajectory) -> tuple[FloatArray, FloatArray]:
    """(K,) mid-times and (K, 2) velocities of the rotation centre from pose differences."""
    t, xy = run.t, run.poses[:, :2]
    dt = np.diff(t)
    return (t[:-1] + t[1:]) / 2.0, np.diff(xy, axis=0) / dt[:, None]


def max_deceleration(run: Trajectory, window: float = DECELERATION_WINDOW) -> Peak:
    """The fastest drop of the speed over ``window`` seconds, m/s^2: -(s(t + w) - s(t)) / w
    with s the speed of the chord between consecutive rows (pose differences) and w the
    shortest span of rows >= ``window``. Along a line this is a weighted mean of the true
    deceleration, never above its peak; the window smooths the sub-step staircase of a
    simulated velocity (two-row estimates scatter by +-3 % around a constant 2.0 m/s^2)."""
    run = distinct_times(run)
    if len(run.t) < 3:
        return Peak(0.0, math.nan)
    mid, v = _velocities(run)
    speed = np.hypot(v[:, 0], v[:, 1])
    later = np.maximum(np.searchsorted(mid, mid + window - 1e-9), np.arange(len(mid)) + 1)
    valid = later < len(mid)
    if not valid.any():
        later = np.full(len(mid), len(mid) - 1)
        valid = later > np.arange(len(mid))
    k = np.nonzero(valid)[0]
    decel = (speed[k] - speed[later[k]]) / (mid[later[k]] - mid[k])
    best = int(np.argmax(decel))
    return Peak(float(decel[best]), float(mid[k[best]]))


def comfort_peaks(run: Trajectory) -> tuple[Peak, Peak]:
    """Peak |acceleration| (m/s^2) and |jerk| (m/s^3) of the executed motion from pose
    differences, leaving out every difference that uses a row flagged ``emergency`` (when
    the trajectory has that column)."""
    run = distinct_times(run)
    if len(run.t) < 4:
        return Peak(0.0, math.nan), Peak(0.0, math.nan)
    mid, v = _velocities(run)
    mid2 = (mid[:-1] + mid[1:]) / 2.0
    accel = np.diff(v, axis=0) / np.diff(mid)[:, None]
    jerk = np.diff(accel, axis=0) / np.diff(mid2)[:, None]
    n = len(run.t)
    flagged = run.column("emergency") > 0.5 if run.has("emergency") else np.zeros(n, dtype=bool)
    # acceleration k uses rows k..k+2, jerk k rows k..k+3
    accel_bad = np.array([flagged[k : k + 3].any() for k in range(len(accel))], dtype=bool)
    jerk_bad = np.array([flagged[k : k + 4].any() for k in range(len(jerk))], dtype=bool)
    a = np.where(accel_bad, 0.0, np.hypot(accel[:, 0], accel[:, 1]))
    j = np.where(jerk_bad, 0.0, np.hypot(jerk[:, 0], jerk[:, 1]))
    ka, kj = int(np.argmax(a)), int(np.argmax(j))
    return Peak(float(a[ka]), float(run.t[ka + 1])), Peak(float(j[kj]), float(run.t[kj + 2]))


def operator_direction(scene: Any, poses: FloatArray) -> FloatArray:
    """(N, 2) the operator's command (the scene's nominal velocity) at each pose, m/s:
    towards the goal at ``speed``, or the constant ``velocity``."""
    robot = scene.robot
    if robot.mode == "constant":
        return np.tile(np.asarray(robot.velocity, dtype=np.float64), (len(poses), 1))
    to_goal = np.asarray(robot.goal, dtype=np.float64) - poses[:, :2]
    distance = np.hypot(to_goal[:, 0], to_goal[:, 1])
    return to_goal / np.maximum(distance, 1e-12)[:, None] * robot.speed


@dataclass(frozen=True, slots=True)
class SeenSpace:
    """Outputs that left seen space.

    Attributes:
        violations: (t s, angle off the heading rad, commanded speed m/s) of each row whose
            commanded output is outside the camera's sector, not along the operator's
            command and not a braking along the previous output's direction.
        checked: how many rows had a commanded output to check.
        column: the columns read ("cmd_vx/cmd_vy").
    """

    violations: list[tuple[float, float, float]]
    checked: int
    column: str

    def worst(self) -> tuple[float, float, float] | None:
        return max(self.violations, key=lambda v: abs(v[1]), default=None)


def seen_space(run: Trajectory, scene: Any, field_of_view_deg: float) -> SeenSpace:
    """Check the commanded output (``cmd_vx``, ``cmd_vy``) row by row: it must lie within
    half the field of view of the heading (``theta``, where the camera looks), or along
    the operator's command, or brake down along the previous row's output (parallel, not
    faster), all within :data:`ANGLE_TOLERANCE`."""
    if not run.has("cmd_vx", "cmd_vy"):
        message = f"trajectory: no commanded output columns cmd_vx, cmd_vy ({run.columns})"
        raise CheckError(message)
    cmd = np.column_stack([run.column("cmd_vx"), run.column("cmd_vy")])
    poses = run.poses
    heading = poses[:, 2]
    command = operator_direction(scene, poses)
    half = math.radians(field_of_view_deg) / 2.0
    violations: list[tuple[float, float, float]] = []
    checked = 0
    for k in range(len(cmd)):
        speed = float(np.hypot(*cmd[k]))
        if speed < STILL:
            continue
        checked += 1
        angle = _wrap(math.atan2(cmd[k, 1], cmd[k, 0]) - heading[k])
        if abs(angle) <= half + ANGLE_TOLERANCE:
            continue
        if np.hypot(*command[k]) > STILL and _angle_between(cmd[k], command[k]) <= ANGLE_TOLERANCE:
            continue
        if k > 0 and np.hypot(*cmd[k - 1]) >= speed - 1e-12:
            if _angle_between(cmd[k], cmd[k - 1]) <= ANGLE_TOLERANCE:
                continue
        violations.append((float(run.t[k]), angle, speed))
    return SeenSpace(violations, checked, "cmd_vx/cmd_vy")


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _angle_between(a: FloatArray, b: FloatArray) -> float:
    return abs(_wrap(math.atan2(a[1], a[0]) - math.atan2(b[1], b[0])))
