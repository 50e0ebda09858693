"""Simulated operators: the intent X'_e a person in the chair would give.

Three kinds, each with the runtime operators' interface (``nominal(t, pose)``,
``finished``, ``close()``), world frame, m/s:

* ``straight``: heads for the goal in a straight line (the paper's operator);
* ``path``: follows a shortest path around the known static obstacles
  (:func:`wallguard.evaluation.planner.plan_path`), looking ``lookahead`` metres ahead,
  as a sensible user steers round a table rather than into it;
* ``noisy``: ``path`` with biosignal-like fluctuations (the paper's motivation): seeded
  random swerves, speed bursts and moments of no command, each a Poisson process with
  the rate, amplitude and duration of :class:`NoiseParams`.

Walkers are not in the plan: a person sees them, but the plan is made at the start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from interfaces.errors import ValidationError
from interfaces.scene import Scene
from interfaces.validation import check_number
from wallguard.evaluation.planner import PlannedPath, plan_path
from wallguard.runtime.operators import GoalOperator

FloatArray = npt.NDArray[np.float64]
Pose = tuple[float, float, float]
OperatorName = Literal["straight", "path", "noisy"]
OPERATORS: tuple[OperatorName, ...] = ("straight", "path", "noisy")


class PathOperator:
    """Pure pursuit along a planned path at the scene's nominal speed.

    The pursued point is ``lookahead`` metres further along the path than the path point
    nearest the robot (progress never goes back); within ``tolerance`` of the goal the
    command is zero and the operator is finished.
    """

    def __init__(
        self,
        path: PlannedPath,
        speed: float,
        tolerance: float,
        lookahead: float = 0.5,
    ) -> None:
        self.waypoints = path.waypoints
        self.speed = check_number("PathOperator.speed", speed, low=0.0)
        self.tolerance = check_number("PathOperator.tolerance", tolerance, low=0.0, low_open=True)
        self.lookahead = check_number("PathOperator.lookahead", lookahead, low=0.0, low_open=True)
        seg = np.diff(self.waypoints, axis=0)
        self._seg = seg
        self._seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self._cum = np.concatenate([[0.0], np.cumsum(self._seg_len)])
        self._progress = 0.0
        self.reached = False

    def _project(self, p: FloatArray) -> float:
        """Arc length of the path point nearest ``p`` at or after the current progress."""
        if len(self._seg) == 0:
            return 0.0
        rel = p[None, :] - self.waypoints[:-1]
        safe = np.where(self._seg_len > 0, self._seg_len, 1.0)
        u = np.clip(np.einsum("ij,ij->i", rel, self._seg) / safe**2, 0.0, 1.0)
        foot = self.waypoints[:-1] + u[:, None] * self._seg
        gap = np.hypot(*(foot - p[None, :]).T)
        s = self._cum[:-1] + u * self._seg_len
        # only look a little ahead of the progress so a path that doubles back is not skipped
        window = (s >= self._progress - 1e-9) & (s <= self._progress + 2.0)
        if not window.any():
            return self._progress
        k = int(np.argmin(np.where(window, gap, np.inf)))
        return float(s[k])

    def _point_at(self, s: float) -> FloatArray:
        s = min(max(s, 0.0), float(self._cum[-1]))
        k = int(np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, len(self._seg) - 1))
        u = (s - self._cum[k]) / self._seg_len[k] if self._seg_len[k] > 0 else 0.0
        return self.waypoints[k] + u * self._seg[k]

    def nominal(self, t: float, pose: Pose) -> FloatArray:
        p = np.array(pose[:2], dtype=np.float64)
        goal = self.waypoints[-1]
        if self.reached or float(np.hypot(*(goal - p))) <= self.tolerance:
            self.reached = True
            return np.zeros(2)
        if len(self._seg) == 0:
            return np.zeros(2)
        self._progress = max(self._progress, self._project(p))
        target = self._point_at(self._progress + self.lookahead)
        to = target - p
        d = float(np.hypot(*to))
        if d < 1e-9:
            return np.zeros(2)
        return to / d * self.speed

    @property
    def finished(self) -> bool:
        return self.reached

    def close(self) -> None:
        return None


@dataclass(frozen=True, slots=True)
class NoiseParams:
    """Biosignal-like fluctuations of the ``noisy`` operator.

    Each kind of event starts as a Poisson process of its ``*_rate`` (per second) and
    lasts a uniform time in its ``*_duration`` range (seconds).

    Attributes:
        swerve_rate, swerve_amplitude, swerve_duration: a turn of the intended heading by
            up to ``swerve_amplitude`` radians (uniform sign and size in [0.5, 1] of it),
            rising and falling as a half sine.
        burst_rate, burst_gain, burst_duration: the speed multiplied by ``burst_gain``.
        dropout_rate, dropout_duration: no command at all (a lost signal).
    """

    swerve_rate: float = 0.25
    swerve_amplitude: float = math.radians(40.0)
    swerve_duration: tuple[float, float] = (0.6, 1.5)
    burst_rate: float = 0.1
    burst_gain: float = 1.6
    burst_duration: tuple[float, float] = (0.5, 1.2)
    dropout_rate: float = 0.1
    dropout_duration: tuple[float, float] = (0.3, 1.0)

    def __post_init__(self) -> None:
        for name in ("swerve_rate", "burst_rate", "dropout_rate"):
            check_number(f"NoiseParams.{name}", getattr(self, name), low=0.0, high=10.0)
        check_number("NoiseParams.swerve_amplitude", self.swerve_amplitude, low=0.0, high=math.pi)
        check_number("NoiseParams.burst_gain", self.burst_gain, low=0.0, high=5.0)
        for name in ("swerve_duration", "burst_duration", "dropout_duration"):
            lo, hi = getattr(self, name)
            check_number(f"NoiseParams.{name}[0]", lo, low=0.0, low_open=True, high=30.0)
            check_number(f"NoiseParams.{name}[1]", hi, low=lo, high=30.0)


@dataclass(frozen=True, slots=True)
class _Event:
    start: float
    end: float
    kind: Literal["swerve", "burst", "dropout"]
    size: float


def noise_schedule(params: NoiseParams, duration: float, seed: int) -> tuple[_Event, ...]:
    """The seeded events over ``duration`` seconds, in start order."""
    rng = np.random.default_rng(seed)
    events: list[_Event] = []
    kinds = (
        ("swerve", params.swerve_rate, params.swerve_duration),
        ("burst", params.burst_rate, params.burst_duration),
        ("dropout", params.dropout_rate, params.dropout_duration),
    )
    for kind, rate, (lo, hi) in kinds:
        if rate <= 0:
            continue
        t = float(rng.exponential(1.0 / rate))
        while t < duration:
            length = float(rng.uniform(lo, hi))
            if kind == "swerve":
                size = (
                    float(rng.choice((-1.0, 1.0)) * rng.uniform(0.5, 1.0)) * params.swerve_amplitude
                )
            elif kind == "burst":
                size = params.burst_gain
            else:
                size = 0.0
            events.append(_Event(t, t + length, kind, size))  # type: ignore[arg-type]
            t += length + float(rng.exponential(1.0 / rate))
    return tuple(sorted(events, key=lambda e: e.start))


@dataclass(slots=True)
class NoisyOperator:
    """A base operator's command with :class:`NoiseParams` fluctuations laid over it."""

    base: PathOperator | GoalOperator
    events: tuple[_Event, ...]
    noise: NoiseParams = field(default_factory=NoiseParams)

    def nominal(self, t: float, pose: Pose) -> FloatArray:
        v = self.base.nominal(t, pose)
        if self.base.finished:
            return v
        angle = 0.0
        gain = 1.0
        for e in self.events:
            if e.start > t:
                break
            if t >= e.end:
                continue
            if e.kind == "dropout":
                return np.zeros(2)
            if e.kind == "burst":
                gain *= e.size
            else:
                angle += e.size * math.sin(math.pi * (t - e.start) / (e.end - e.start))
        c, s = math.cos(angle), math.sin(angle)
        return gain * np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])

    @property
    def finished(self) -> bool:
        return self.base.finished

    def close(self) -> None:
        return None


def make_operator(
    name: str,
    scene: Scene,
    seed: int,
    path: PlannedPath | None = None,
    noise: NoiseParams | None = None,
) -> PathOperator | GoalOperator | NoisyOperator:
    """The operator ``name`` for ``scene``; ``path`` (planned once per scene) is re-used
    when given. A scene without a free path gets the straight operator under ``path``."""
    robot = scene.robot
    if robot.goal is None:
        message = f"scene {scene.name!r}: the evaluation's operators need a goal ([robot] goal)"
        raise ValidationError(message)
    if name == "straight":
        return GoalOperator(robot.goal, robot.speed, robot.goal_tolerance)
    if name not in OPERATORS:
        message = f"unknown operator {name!r}; expected one of {list(OPERATORS)}"
        raise ValidationError(message)
    if path is None:
        path = plan_path(scene, (robot.x, robot.y), robot.goal, robot.radius)
    base: PathOperator | GoalOperator
    if path is None:
        base = GoalOperator(robot.goal, robot.speed, robot.goal_tolerance)
    else:
        base = PathOperator(path, robot.speed, robot.goal_tolerance)
    if name == "path":
        return base
    noise = noise if noise is not None else NoiseParams()
    return NoisyOperator(base, noise_schedule(noise, scene.duration, seed), noise)


__all__ = [
    "OPERATORS",
    "NoiseParams",
    "NoisyOperator",
    "OperatorName",
    "PathOperator",
    "make_operator",
    "noise_schedule",
]
