"""What the safety layer receives and returns each command period (the loop's contract).

The loop calls ``SafetyLayer.step(SafetyRequest) -> SafetyDecision`` once per frame, after
the impedance model (eqs. 7-10) and before the tracker (eqs. 11-13). Every vector is in
the odometry (world) frame the model works in, SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
Pose = tuple[float, float, float]


def _empty_points() -> FloatArray:
    return np.zeros((0, 2), dtype=np.float64)


@dataclass(frozen=True, slots=True, eq=False)
class SafetyRequest:
    """One command period's inputs.

    Attributes:
        dt: seconds since the previous command.
        pose: (x, y, theta) odometry pose, metres and radians.
        operator_velocity: (2,) m/s, the operator's command X'_e, already clipped to the
            profile's speed limit.
        model_velocity: (2,) m/s, the impedance-corrected velocity X'_v.
        obstacles_world: (P, 2) metres, nearest points of the obstacles perception reports
            (confirmed tracks, remembered obstacles and drop-off edges).
        hazards_world: (H, 2) metres, detections of this frame that are not confirmed
            tracks yet but passed perception's noise gate: they act on braking only.
        latency: seconds the reaction takes: the frame's age when the command is written
            plus one command period.
        seen_sectors: (S, 2) radians, robot base frame: angular intervals [start, end]
            (counter-clockwise) that the sensors see now; None = unknown (treated as the
            forward camera's field of view given by the profile).
    """

    dt: float
    pose: Pose
    operator_velocity: FloatArray
    model_velocity: FloatArray
    obstacles_world: FloatArray = field(default_factory=_empty_points)
    hazards_world: FloatArray = field(default_factory=_empty_points)
    latency: float = 0.0
    seen_sectors: FloatArray | None = None


@dataclass(frozen=True, slots=True, eq=False)
class SafetyDecision:
    """What the robot is commanded.

    Attributes:
        velocity: (2,) m/s, odometry frame.
        emergency: braking harder than the comfort limits was needed this period.
        limited: the layer changed the model's velocity.
        reason: the rule that bound, in words ("free", "stop-distance", "intent",
            "comfort", "yield", "off", "fault": a non-finite input, the robot stops).
        max_angular_speed: rad/s, the yaw rate the tracker may use this period (the
            profile's; turning near obstacles is checked by ``admit``); inf: no limit.
        clearance: metres, the smallest boundary distance to a reported point (inf: none).
    """

    velocity: FloatArray
    emergency: bool = False
    limited: bool = False
    reason: str = "free"
    max_angular_speed: float = math.inf
    clearance: float = math.inf


@dataclass(frozen=True, slots=True, eq=False)
class MotionRequest:
    """The drive's command of one period, for the last check before it is written.

    Twists are (vx m/s, vy m/s, omega rad/s) in the robot base frame now: a differential
    drive has vy = 0 and its velocity turns with it; a holonomic base (the point mass)
    keeps its velocity fixed in the world while its heading turns at omega.

    Attributes:
        dt: seconds since the previous command.
        pose: (x, y, theta) odometry pose of the rotation centre.
        state: (3,) the twist the drive moves at now (odometry, the simulated drive).
        command: (3,) the twist the drive is about to be told.
        points_world: (P, 2) metres, odometry frame: every point the robot must not
            reach (the same as the period's ``SafetyRequest`` obstacles and hazards).
        latency: seconds: the frame's age plus one command period.
        holonomic: the base is holonomic (see above); False: a differential drive.
        operator_velocity: (2,) m/s, odometry frame: the operator's command (the intent
            the layer's choice keeps to); None: no choice, the command is only cut along
            its own path.
        seen_sectors: (S, 2) radians, base frame, as in ``SafetyRequest``; None: the
            profile's forward camera.
    """

    dt: float
    pose: Pose
    state: FloatArray
    command: FloatArray
    points_world: FloatArray = field(default_factory=_empty_points)
    latency: float = 0.0
    holonomic: bool = False
    operator_velocity: FloatArray | None = None
    seen_sectors: FloatArray | None = None


@dataclass(frozen=True, slots=True, eq=False)
class MotionDecision:
    """What the drive is told.

    Attributes:
        command: (3,) body twist: the request's command, the admissible motion closest to
            it (:mod:`avoidance.safety.choose`), or a stop.
        scale: the kept command's speed over the requested one (1: the whole command;
            inf when the request was a turn in place or a stop).
        admissible: whether ``command`` passed the check (False: nothing did, not even a
            stop: the drive brakes as hard as it can).
        emergency: the check cut the command (the comfortable shaping did not foresee it).
        slack: metres: the check's slack of ``command`` (>= 0 when admissible).
    """

    command: FloatArray
    scale: float = 1.0
    admissible: bool = True
    emergency: bool = False
    slack: float = math.inf


class VelocityGuard(Protocol):
    """Anything the loop can put between the model and the robot: ``step`` shapes the
    model's velocity before the tracker, ``admit`` has the last word on the drive's
    command (the motion the drive will make, checked against every reported point)."""

    def step(self, request: SafetyRequest) -> SafetyDecision: ...

    def admit(self, request: MotionRequest) -> MotionDecision: ...

    def reset(self, velocity: npt.ArrayLike = (0.0, 0.0)) -> None: ...


__all__ = [
    "MotionDecision",
    "MotionRequest",
    "Pose",
    "SafetyDecision",
    "SafetyRequest",
    "VelocityGuard",
]
