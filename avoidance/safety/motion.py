"""The admissibility check: the footprint swept along the motion the drive will make,
measured against every reported point.

A command (a twist u = (vx, vy, omega) in the robot's base frame now) is **admissible**
when the robot, moving from its present velocity x0 as its drive does
(:func:`interfaces.drive.respond`), told u for ``hold`` seconds (the reaction time: the
frame's age and the command period) and then told to stop, never comes closer to any
reported point j than

    r_j = min(stop_margin, d_j(0))

with d_j(0) its boundary distance now (a point already inside the margin may not come
closer; one outside it must stay outside). The drive brakes as hard as it can
(``max_deceleration``, the profile's emergency deceleration) with the whole change
scaled together, so a differential drive stops on the arc it is on.

**The path.** The drive's response is integrated every ``step`` seconds (the simulated
drives' own :data:`~interfaces.drive.DRIVE_STEP`), each step along the exact SE(2) arc of
its mean twist (a differential drive: its velocity turns with it), or for a holonomic
base (the point mass) with the velocity fixed in the start's frame and the heading
turning on its own. A pose is checked whenever the motion since the last checked one could
have moved some footprint point by ``spacing`` metres: the bound is
|translation| + sweep_radius * |rotation| (no boundary point moves farther), and the
motion ends when the drive has stopped (or after ``horizon`` seconds: then inadmissible).

**Why the check is exact to a stated bound.** The distance from a point to the footprint
is 1-Lipschitz in the footprint's motion measured as the largest displacement of any of
its points. Between checked poses k-1 and k every footprint point moves along a path at
most g_k long (the bound above, summed over the steps between them), so at a time in
between, s along that path, d_j >= max(d_j,k-1 - s, d_jk - (g_k - s)) >= (d_j,k-1 + d_jk
- g_k) / 2. The check requires, for every segment and every point,

    (d_j,k-1 + d_jk - g_k) / 2 >= r_j

which keeps d_j(t) >= r_j at every time of the predicted motion; poses are taken about
every ``spacing / 2`` of motion, so the price of the bound is a few millimetres.

This module is the reference (numpy, one pose at a time for the path, vectorised over the
points); :mod:`avoidance.safety.motion_kernels` runs the same arithmetic compiled, with an
early exit, and is what :class:`MotionCheck` uses by default (tests check both agree).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from avoidance.footprint import Footprint
from interfaces.drive import DRIVE_STEP, DriveLimits, respond
from interfaces.validation import check_number

FloatArray = npt.NDArray[np.float64]

#: Metres: the most any footprint point may move between two checked poses.
CHECK_SPACING = 0.01
#: Seconds: a predicted stop that takes longer is not admissible (a drive that never
#: stops is no drive).
HORIZON = 8.0
#: m/s and rad/s: below both, the drive has stopped.
AT_REST = 1e-4
#: Metres: slack values are capped here (a point that far beyond its requirement along
#: the whole path cannot bind; the compiled kernel skips such points).
SLACK_CAP = 0.3


@dataclass(frozen=True, slots=True)
class PredictedPath:
    """The motion a command makes, in the robot's base frame at the start.

    Attributes:
        poses: (K, 3) (x m, y m, theta rad) of the rotation centre at the checked poses;
            row 0 is the start (0, 0, 0).
        times: (K,) seconds from now.
        gaps: (K,) metres: g_k, the most a footprint point moved from pose k-1 to k
            (gaps[0] = 0).
        stopped: whether the drive came to rest within the horizon.
    """

    poses: FloatArray
    times: FloatArray
    gaps: FloatArray
    stopped: bool


def exp_twist(
    pose: tuple[float, float, float], vx: float, vy: float, omega: float, h: float
) -> tuple[float, float, float]:
    """The pose after moving ``h`` seconds at the constant body twist (vx, vy, omega)."""
    x, y, theta = pose
    dtheta = omega * h
    if abs(dtheta) < 1e-9:
        # straight: sin(a)/a and (1 - cos a)/a to second order
        a, b = 1.0 - dtheta * dtheta / 6.0, dtheta / 2.0
    else:
        a, b = math.sin(dtheta) / dtheta, (1.0 - math.cos(dtheta)) / dtheta
    dx = (a * vx - b * vy) * h
    dy = (b * vx + a * vy) * h
    c, s = math.cos(theta), math.sin(theta)
    return (x + c * dx - s * dy, y + s * dx + c * dy, theta + dtheta)


def predict_path(
    state: tuple[float, float, float],
    command: tuple[float, float, float],
    hold: float,
    drive: DriveLimits,
    sweep_radius: float,
    *,
    holonomic: bool = False,
    step: float = DRIVE_STEP,
    spacing: float = CHECK_SPACING,
    horizon: float = HORIZON,
) -> PredictedPath:
    """The checked poses of the motion (see the module docstring): the drive told
    ``command`` for ``hold`` seconds, then to stop, from the velocity ``state`` (both
    body twists (vx m/s, vy m/s, omega rad/s))."""
    pose = (0.0, 0.0, 0.0)
    poses = [pose]
    times = [0.0]
    gaps = [0.0]
    x = tuple(float(v) for v in state)
    t = 0.0
    moved = 0.0
    stopped = False
    while t < horizon:
        u = command if t < hold - 1e-12 else (0.0, 0.0, 0.0)
        h = min(step, hold - t) if t < hold - 1e-12 else step
        new = respond(x, u, h, drive)  # type: ignore[arg-type]
        mean = (0.5 * (x[0] + new[0]), 0.5 * (x[1] + new[1]), 0.5 * (x[2] + new[2]))
        moved += (math.hypot(mean[0], mean[1]) + sweep_radius * abs(mean[2])) * h
        if holonomic:
            pose = (pose[0] + mean[0] * h, pose[1] + mean[1] * h, pose[2] + mean[2] * h)
        else:
            pose = exp_twist(pose, mean[0], mean[1], mean[2], h)
        x = new
        t += h
        at_rest = t >= hold - 1e-12 and math.hypot(x[0], x[1]) < AT_REST and abs(x[2]) < AT_REST
        if moved >= 0.5 * spacing or at_rest:
            poses.append(pose)
            times.append(t)
            gaps.append(moved)
            moved = 0.0
        if at_rest:
            stopped = True
            break
    return PredictedPath(
        np.array(poses, dtype=np.float64), np.array(times), np.array(gaps), stopped
    )


@dataclass(frozen=True, slots=True)
class MotionCheck:
    """The admissibility check of one robot (footprint, drive, margin).

    Attributes:
        footprint: the robot's outline about its rotation centre.
        drive: how it follows a command and how hard it brakes.
        stop_margin: metres, the gap it keeps (see the module docstring for r_j).
        spacing: metres, the most a footprint point moves between checked poses.
        holonomic: the base moves in any direction, its velocity fixed in the world
            while its heading turns (the point mass); False: a differential drive.
        compiled: use the compiled kernel (the default) or this module's numpy code.
    """

    footprint: Footprint
    drive: DriveLimits
    stop_margin: float
    spacing: float = CHECK_SPACING
    holonomic: bool = False
    compiled: bool = True

    def __post_init__(self) -> None:
        check_number("MotionCheck.stop_margin (m)", self.stop_margin, low=0.0, high=1.0)
        check_number(
            "MotionCheck.spacing (m)", self.spacing, low=0.0, low_open=True, high=0.1
        )
        if math.isinf(self.drive.max_deceleration):
            message = "MotionCheck needs a drive that brakes at a finite deceleration"
            raise ValueError(message)

    def path(
        self, state: tuple[float, float, float], command: tuple[float, float, float], hold: float
    ) -> PredictedPath:
        """The checked poses of ``command`` from ``state`` (body twists) held ``hold`` s."""
        return predict_path(
            state,
            command,
            hold,
            self.drive,
            self.footprint.sweep_radius,
            holonomic=self.holonomic,
            spacing=self.spacing,
        )

    def slack(
        self,
        state: npt.ArrayLike,
        commands: npt.ArrayLike,
        hold: float,
        points: npt.ArrayLike,
    ) -> FloatArray:
        """(C,) metres: for each command (rows of (C, 3) body twists), the least
        (d_j,k-1 + d_jk - g_k) / 2 - r_j over the reported points (P, 2, base frame) and
        the path's segments, capped at :data:`SLACK_CAP`; >= 0: admissible. -inf when
        the drive does not stop within the horizon. (The compiled kernel stops early at
        the first pose that fails: its value is then negative but not the least.)"""
        cmds = np.asarray(commands, dtype=np.float64).reshape(-1, 3)
        pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
        hold = check_number("MotionCheck hold (s)", hold, low=0.0, high=10.0)
        state3 = tuple(float(v) for v in np.asarray(state, dtype=np.float64).reshape(3))
        if self.compiled:
            from avoidance.safety import motion_kernels as mk

            out = np.empty(len(cmds))
            mk.slack_many(self._packed(), np.array(state3), cmds, hold, pts, out)
            return out
        return np.array([self._slack_reference(state3, tuple(c), hold, pts) for c in cmds])  # type: ignore[arg-type]

    def first_admissible(
        self,
        state: npt.ArrayLike,
        commands: npt.ArrayLike,
        hold: float,
        points: npt.ArrayLike,
    ) -> tuple[int, float]:
        """(index, slack) of the first admissible of ``commands`` ((C, 3) body twists in
        the order of preference), (-1, -inf) when none is; the compiled check stops at
        the first one (the reference checks them one by one in order)."""
        cmds = np.ascontiguousarray(np.asarray(commands, dtype=np.float64).reshape(-1, 3))
        pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
        hold = check_number("MotionCheck hold (s)", hold, low=0.0, high=10.0)
        state3 = np.asarray(state, dtype=np.float64).reshape(3)
        if self.compiled:
            from avoidance.safety import motion_kernels as mk

            index, value = mk.first_admissible(self._packed(), state3, cmds, hold, pts)
            return int(index), float(value)
        for i, command in enumerate(cmds):
            value = self._slack_reference(tuple(state3), tuple(command), hold, pts)  # type: ignore[arg-type]
            if value >= 0.0:
                return i, value
        return -1, -math.inf

    def _packed(self) -> FloatArray:
        from avoidance.safety import motion_kernels as mk

        return mk.pack(
            self.footprint, self.drive, self.stop_margin, self.spacing, self.holonomic
        )

    def _slack_reference(
        self,
        state: tuple[float, float, float],
        command: tuple[float, float, float],
        hold: float,
        points: FloatArray,
    ) -> float:
        path = self.path(state, command, hold)
        if not path.stopped:
            return -math.inf
        if len(points) == 0:
            return SLACK_CAP
        previous = self.footprint.signed_distance((0.0, 0.0, 0.0), points)
        required = np.minimum(self.stop_margin, previous)
        least = math.inf
        for pose, gap in zip(path.poses[1:], path.gaps[1:]):
            d = self.footprint.signed_distance(tuple(pose), points)  # type: ignore[arg-type]
            least = min(least, float((0.5 * (previous + d - gap) - required).min()))
            previous = d
        return min(least, SLACK_CAP)


__all__ = [
    "AT_REST",
    "CHECK_SPACING",
    "HORIZON",
    "SLACK_CAP",
    "MotionCheck",
    "PredictedPath",
    "exp_twist",
    "predict_path",
]
