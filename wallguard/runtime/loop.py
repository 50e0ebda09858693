"""The one loop: frame source -> perception -> tracks -> model -> tracker -> robot.

One :class:`Loop` serves the three uses of WallGuard; only the source and the robot
differ:

* offline (``wallguard process``): a recording, the robot absent (its pose from the
  recording's ground truth, or fixed), the commands logged;
* live (``wallguard live``): a camera or a bag in real time, the Create 2 or its emulator
  (or a simulated robot), with a stalled-sensor and a lost-port stop;
* simulated: the renderer at the simulated robot's pose, on a virtual clock.

:meth:`Loop.tick` handles one frame: it reads the robot's pose, perceives the frame's
obstacles (robot base frame), moves them into the non-rotating odometry frame the model
works in, asks the operator for the nominal velocity (clipped to the speed limit), steps
the impedance model by the time since the previous frame (in sub-steps), lets the
optional velocity guard (the safety layer, :mod:`avoidance.safety.contract`) bound the
result, turns it into wheel speeds with the paper's tracker (eqs. 11-13) - or hands a
holonomic back-end (the paper's point mass) the model's sub-step velocities - writes
them to the robot, and stamps every stage (:class:`~wallguard.runtime.stamps.FrameTimes`).
Sinks (file writers, the rerun logger) receive each :class:`Tick`.

:func:`run_live` drives the loop in (real or virtual) time with the safety stops,
:func:`run_virtual` in simulated time at a fixed frame period (the simulator); every run
(``wallguard sim``, ``paper``, ``live``, ``process``) goes through :meth:`Loop.tick`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import numpy.typing as npt

from avoidance import ImpedanceController, ImpedanceParams
from avoidance.safety.contract import MotionRequest, SafetyRequest
from interfaces.errors import WallGuardError
from interfaces.frames import Frame
from interfaces.obstacle import Obstacle
from robot.tracker import Tracker, TrackerParams
from wallguard.runtime.operators import Operator
from wallguard.runtime.stamps import FrameTimes

if TYPE_CHECKING:
    from avoidance.safety.contract import VelocityGuard

FloatArray = npt.NDArray[np.float64]
Pose = tuple[float, float, float]


class LoopError(WallGuardError):
    """The loop cannot go on (a robot link that cannot be restored, a bad setting)."""


# -- what the loop talks to --------------------------------------------------------------


class Perceiver(Protocol):
    """Frame -> obstacles in the robot base frame (``perception.Pipeline`` and the oracle).

    ``pose`` is the robot's odometry pose (x, y, theta) when the frame arrived, for
    trackers that work in a non-rotating frame.
    """

    def perceive(self, frame: Frame, pose: Pose) -> Perceived: ...


@dataclass(frozen=True, slots=True)
class Perceived:
    """Obstacles of one frame, as the loop uses them.

    Attributes:
        obstacles: tracked obstacles, robot base frame (``Obstacle.nearest`` is X_o).
        velocities_world: (P, 2) m/s, the obstacles' velocities in the odometry frame.
        timings: seconds per perception stage (keys of :data:`wallguard.runtime.stamps.STAGES`).
        raw: the perceiver's own result (``perception.PerceptionResult``), or None.
        remembered: ids of the obstacles reported from perception's memory (out of the
            sensor's view now, seen within ``memory_s``).
        hazards_world: (H, 2) metres, odometry frame: detections that are not confirmed
            tracks yet (for the velocity guard's braking only; empty by default).
        nearest_base: (P, 2) metres, base frame: each obstacle's X_o as one array, when
            the perceiver has it so (the oracle); None: read from ``obstacles``.
        guard_points_world: (N, 2) metres, odometry frame: every point the velocity
            guard brakes for (the points that bound each obstacle as seen from the
            footprint, the parts remembered out of view, drop-off edges within range);
            None: each obstacle's X_o.
    """

    obstacles: Sequence[Obstacle]
    velocities_world: FloatArray
    timings: Mapping[str, float] = field(default_factory=dict)
    raw: Any = None
    remembered: frozenset[int] = frozenset()
    hazards_world: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    nearest_base: FloatArray | None = None
    guard_points_world: FloatArray | None = None

    @property
    def points_base(self) -> FloatArray | None:
        """(N, 3) float metres, robot base frame: the frame's valid points (computed on
        first access by perception), or None when the perceiver has none (the oracle)."""
        return getattr(self.raw, "points_base", None) if self.raw is not None else None


class RobotBackend(Protocol):
    """A robot the loop drives: the Create 2, its emulator, a simulated or an absent one."""

    def pose(self) -> Pose:
        """(x, y, theta) metres, metres, radians: odometry (what the model uses)."""
        ...

    def velocity(self) -> tuple[float, float, float]:
        """(vx, vy, omega): m/s in the odometry frame, rad/s."""
        ...

    def drive(self, left: float, right: float) -> None:
        """Command wheel speeds, m/s (raises :class:`RobotLinkError` if the link is lost)."""
        ...

    def stop(self) -> None:
        """Zero both wheels now (best effort: never raises)."""
        ...

    def advance(self, now: float) -> None:
        """Let a simulated robot move up to clock time ``now`` (no-op for real ones)."""
        ...

    def close(self) -> None:
        """Stop and release the robot (the Create 2 is left in Passive)."""
        ...


class RobotLinkError(WallGuardError):
    """The connection to the robot is gone (serial port lost, stale stream)."""


class RobotSafetyStop(WallGuardError):
    """The robot stopped itself on a hazard (bump, cliff, wheel drop) and refuses motion."""


class HolonomicBackend(Protocol):
    """A back-end that moves at a commanded velocity with no wheels (the paper's point
    mass): it has ``holonomic = True`` and, instead of wheel speeds, takes the model's
    sub-step velocities."""

    holonomic: bool

    def drive_velocity(self, profile: FloatArray, step: float, intent: FloatArray) -> None:
        """Move at ``profile[k]`` ((n, 2) m/s, odometry frame) for ``step`` seconds each,
        from the current clock time on, then hold the last; ``intent`` (2,) m/s is the
        operator's velocity (a base without a heading of its own faces it)."""
        ...


class Sink(Protocol):
    """Receives every tick (file writers, the rerun logger)."""

    def write(self, tick: Tick) -> None: ...


# -- parameters --------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class LoopParams:
    """Settings of the loop.

    Attributes:
        speed_limit: m/s, the largest corrected speed (Create 2: 0.5).
        frame_period: seconds, the model's step for the first frame (later: the time since
            the previous frame).
        max_step: seconds; a longer gap between frames (a late or resumed sensor) is
            stepped as this long, so the model never integrates across a stall.
        stall_timeout: seconds without a frame before the robot is stopped (live).
        resume_frames: after a stall, frames needed before the robot moves again.
        link_timeout: seconds a lost robot link may take to come back before the run ends.
    """

    speed_limit: float = 0.5
    frame_period: float = 1.0 / 30.0
    max_step: float = 0.2
    stall_timeout: float = 0.15
    resume_frames: int = 2
    link_timeout: float = 5.0

    def __post_init__(self) -> None:
        from interfaces.validation import check_number

        # bounds a robot, a sensor and a person can live with (seconds, m/s)
        highs = {
            "speed_limit": 10.0,
            "frame_period": 10.0,
            "max_step": 10.0,
            "stall_timeout": 60.0,
            "link_timeout": 3600.0,
        }
        for name, high in highs.items():
            check_number(
                f"LoopParams.{name}", getattr(self, name), low=0.0, low_open=True, high=high
            )
        check_number("LoopParams.resume_frames", self.resume_frames, low=1, high=1000, integer=True)


# -- one tick ----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True, eq=False)
class Tick:
    """Everything the loop did with one frame.

    Attributes:
        index: the frame's index in its sequence.
        timestamp: the frame's own time, seconds.
        t: seconds since the run's first frame (frame time).
        dt: seconds the model was stepped by.
        pose: (x, y, theta) odometry pose the model used.
        obstacles: perceived obstacles, robot base frame.
        obstacles_world: (P, 2) metres, X_o in the odometry frame.
        velocities_world: (P, 2) m/s, obstacle velocities in the odometry frame.
        layers: (P,) the layer acting on each obstacle (0 = outermost), -1 outside all.
        nominal: (2,) X'_e, m/s, odometry frame: the operator's command, clipped to the
            loop's speed limit.
        velocity: (2,) m/s, odometry frame: what the robot was commanded (the guard's
            decision, or X'_v without a guard).
        force: (2,) F_o, newtons, odometry frame.
        layer_forces: (I, 2) newtons per layer.
        wheels: (left, right) m/s as written to the robot ((0, 0) for a holonomic
            back-end, which takes velocities).
        saturated: whether the speed limit cut the corrected speed.
        times: the frame's monotonic timestamps.
        frame: the frame itself (for loggers), or None.
        perceived: the perception result.
        state: "run", or "resume" while the loop waits for the sensor to settle after a stall.
        true_pose: where the robot really was (simulation, the emulator's ground truth),
            or None when only odometry is known.
        model_velocity: (2,) X'_v, the impedance model's corrected velocity, m/s (None:
            the same as ``velocity``).
        nominal_clipped: the operator asked for more than the speed limit.
        emergency: the guard braked harder than its comfort limits this period.
        limited: the guard changed the model's velocity.
        guard_reason: the guard's binding rule ("free", "stop-distance", ...), or "off".
    """

    index: int
    timestamp: float
    t: float
    dt: float
    pose: Pose
    obstacles: Sequence[Obstacle]
    obstacles_world: FloatArray
    velocities_world: FloatArray
    layers: npt.NDArray[np.int64]
    nominal: FloatArray
    velocity: FloatArray
    force: FloatArray
    layer_forces: FloatArray
    wheels: tuple[float, float]
    saturated: bool
    times: FrameTimes
    frame: Frame | None
    perceived: Perceived
    state: str = "run"
    true_pose: Pose | None = None
    model_velocity: FloatArray | None = None
    nominal_clipped: bool = False
    emergency: bool = False
    limited: bool = False
    guard_reason: str = "off"

    @property
    def speed(self) -> float:
        """|commanded velocity|, m/s."""
        return float(np.hypot(*self.velocity))


def _points_array(points: npt.ArrayLike) -> FloatArray:
    """(P, 2) float64 points as they are when they already are, else converted."""
    if (
        isinstance(points, np.ndarray)
        and points.dtype == np.float64
        and points.ndim == 2
        and points.shape[1] == 2
    ):
        return points
    return np.asarray(points, dtype=np.float64).reshape(-1, 2)


def base_to_world(pose: Pose, points_base: npt.ArrayLike) -> FloatArray:
    """(P, 2) points, metres, robot base frame -> odometry frame at ``pose`` (x, y, theta)."""
    p = _points_array(points_base)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    out = p @ np.array(((c, s), (-s, c)))  # p R^T, R the base-to-world rotation
    out += (pose[0], pose[1])
    return out


def rotate_to_world(theta: float, vectors_base: npt.ArrayLike) -> FloatArray:
    """(P, 2) vectors (velocities, forces) in the base frame -> the odometry frame."""
    v = np.asarray(vectors_base, dtype=np.float64).reshape(-1, 2)
    c, s = math.cos(theta), math.sin(theta)
    return v @ np.array([[c, -s], [s, c]]).T


def world_to_base(pose: Pose, points_world: npt.ArrayLike) -> FloatArray:
    """(P, 2) points in the odometry frame -> the robot base frame at ``pose``."""
    p = np.asarray(points_world, dtype=np.float64).reshape(-1, 2) - np.array(pose[:2])
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return p @ np.array([[c, s], [-s, c]]).T


class Loop:
    """The loop's state (the model, the tracker, the previous frame) and its one step.

    Args:
        perceiver: frame -> base-frame obstacles.
        params: the impedance model's parameters.
        operator: where the nominal velocity comes from.
        robot: what the wheel speeds are written to.
        tracker: the eqs. 11-13 tracker's parameters (its speed limit bounds the wheels).
        settings: the loop's own settings.
        sinks: each receives every tick.
        clock: monotonic seconds for the latency stamps.
        substep: the model's longest sub-step, seconds (default: the walls' own,
            ``avoidance.stable_substep``); the paper's runs use 1 ms.
        guard: the velocity guard between the model and the robot (the safety layer),
            called once per frame; None: the model's velocity goes to the robot.
        virtual_time: the run is simulated (a virtual clock): the guard's latency is
            the frame period alone (no real processing time passes in simulated time).
        model_points: (pose, obstacles_world (P, 2)) -> the (P, 2) points the model
            measures its walls to (a footprint that is not the reference circle:
            :class:`wallguard.runtime.guarding.FootprintPoints`); None: the obstacle
            points themselves. The guard always gets the obstacle points.
        seen_sectors: (S, 2) radians, base frame: what the sensors see (the guard's
            ``SafetyRequest.seen_sectors``); None: unknown (the profile's forward view).

    The guard's ``max_angular_speed`` bounds the turn rate: the tracker's (eqs. 11-13)
    and a holonomic base's heading (it faces the operator's command, turning at most
    that fast).
    """

    def __init__(
        self,
        perceiver: Perceiver,
        params: ImpedanceParams,
        operator: Operator,
        robot: RobotBackend,
        *,
        tracker: TrackerParams | None = None,
        settings: LoopParams | None = None,
        sinks: Iterable[Sink] = (),
        clock: Callable[[], float] = time.monotonic,
        substep: float | None = None,
        guard: VelocityGuard | None = None,
        virtual_time: bool = False,
        model_points: Callable[[Pose, FloatArray], FloatArray] | None = None,
        seen_sectors: FloatArray | None = None,
    ) -> None:
        self.perceiver = perceiver
        self.params = params
        self.operator = operator
        self.robot = robot
        self.settings = settings if settings is not None else LoopParams()
        tracker_params = (
            tracker
            if tracker is not None
            else TrackerParams(max_wheel_speed=max(self.settings.speed_limit, 0.05))
        )
        self.tracker = Tracker(tracker_params)
        self.controller = ImpedanceController(
            params, speed_limit=self.settings.speed_limit, substep=substep
        )
        self.guard = guard
        self.virtual_time = virtual_time
        self.model_points = model_points
        self.seen_sectors = seen_sectors
        self.holonomic = bool(getattr(robot, "holonomic", False))
        self.sinks = list(sinks)
        self.clock = clock
        self.previous_timestamp: float | None = None
        self.first_timestamp: float | None = None
        self.ticks = 0
        self._settling = 0

    def checkpoint(self) -> dict[str, Any]:
        """Everything that carries over from one frame to the next (the perceiver's
        tracks, the robot back-end, the model's and the tracker's state, the operator),
        for ``--resume`` of offline runs (a recorded robot: real ones cannot be pickled).
        The objects are the live ones: pickle the result to keep it."""
        return {
            "perceiver": self.perceiver,
            "robot": self.robot,
            "controller": self.controller,
            "tracker": self.tracker,
            "guard": self.guard,
            "operator": self.operator,
            "previous_timestamp": self.previous_timestamp,
            "first_timestamp": self.first_timestamp,
            "ticks": self.ticks,
            "settling": self._settling,
        }

    def restore(self, checkpoint: Mapping[str, Any]) -> None:
        """Continue from a :meth:`checkpoint` (typically unpickled)."""
        self.perceiver = checkpoint["perceiver"]
        self.robot = checkpoint["robot"]
        self.holonomic = bool(getattr(self.robot, "holonomic", False))
        self.controller = checkpoint["controller"]
        self.tracker = checkpoint["tracker"]
        self.guard = checkpoint.get("guard", self.guard)
        self.operator = checkpoint["operator"]
        self.previous_timestamp = checkpoint["previous_timestamp"]
        self.first_timestamp = checkpoint["first_timestamp"]
        self.ticks = checkpoint["ticks"]
        self._settling = checkpoint["settling"]

    def stalled(self) -> None:
        """The sensor stalled: stop the robot, and let the next frames settle first."""
        self.robot.stop()
        self.tracker.reset()
        self.controller.reset((0.0, 0.0))
        if self.guard is not None:
            self.guard.reset((0.0, 0.0))
        self._settling = self.settings.resume_frames
        self.previous_timestamp = None

    def tick(self, frame: Frame, arrival: float | None = None) -> Tick:
        """Handle one frame (see the module docstring); ``arrival`` defaults to now."""
        arrival = self.clock() if arrival is None else arrival
        pose = self.robot.pose()
        true_pose_fn = getattr(self.robot, "true_pose", None)
        true_pose = tuple(true_pose_fn()) if true_pose_fn is not None else None
        start = self.clock()
        perceived = self.perceiver.perceive(frame, pose)
        perception_end = self.clock()

        if self.first_timestamp is None:
            self.first_timestamp = frame.timestamp
        if self.previous_timestamp is None:
            dt = self.settings.frame_period
        else:
            dt = frame.timestamp - self.previous_timestamp
            if not dt > 0.0:
                dt = self.settings.frame_period  # repeated or out-of-order stamp
            dt = min(dt, self.settings.max_step)
        self.previous_timestamp = frame.timestamp

        nearest_base = (
            perceived.nearest_base
            if perceived.nearest_base is not None
            else np.array([o.nearest for o in perceived.obstacles], dtype=np.float64)
        ).reshape(-1, 2)
        obstacles_world = base_to_world(pose, nearest_base)
        velocities_world = np.asarray(perceived.velocities_world, dtype=np.float64).reshape(-1, 2)
        position = np.array(pose[:2], dtype=np.float64)
        nominal = np.asarray(
            self.operator.nominal(frame.timestamp, pose), dtype=np.float64
        ).reshape(2)
        # the operator never asks the model for more than the robot may do
        limit = self.settings.speed_limit
        asked = math.hypot(float(nominal[0]), float(nominal[1]))
        if not math.isfinite(asked):
            message = f"the operator's nominal velocity is not finite: {nominal.tolist()}"
            raise LoopError(message)
        nominal_clipped = asked > limit
        if nominal_clipped:
            nominal = nominal * (limit / asked)
        # the model measures its walls from the footprint's boundary (model_points)
        model_obstacles = (
            obstacles_world
            if self.model_points is None or len(obstacles_world) == 0
            else self.model_points(pose, obstacles_world)
        )
        result = self.controller.step(
            position, model_obstacles, nominal, dt, obstacle_velocities=velocities_world
        )
        model_velocity = result.velocity
        velocity = model_velocity
        profile = result.profile
        emergency = False
        limited = False
        reason = "off"
        turn_limit = math.inf
        guarded_points = obstacles_world
        latency = self.settings.frame_period
        guard_operator = nominal
        if self.guard is not None:
            age = 0.0 if self.virtual_time else max(0.0, self.clock() - arrival)
            latency = age + self.settings.frame_period
            reported = (
                obstacles_world
                if perceived.guard_points_world is None
                else _points_array(perceived.guard_points_world)
            )
            hazards = _points_array(perceived.hazards_world)
            if perceived.guard_points_world is None and len(hazards):
                # (guard points already hold the hazards)
                reported = np.concatenate([reported, hazards], axis=0)
            guarded_points = reported
            guard_operator = nominal.copy()
            guard_profile = getattr(self.guard, "profile", None)
            # (a scene whose obstacles all stand still has nothing to predict: skipped)
            if (
                guard_profile is not None
                and len(obstacles_world)
                and np.count_nonzero(velocities_world)
            ):
                # moving obstacles also where they will be when the robot is at rest
                from avoidance.safety.prediction import (
                    stop_horizon,
                    walks_into_footprint,
                    with_predicted_positions,
                )

                horizon = stop_horizon(guard_profile, min(asked, limit), latency)
                ahead = with_predicted_positions(obstacles_world, velocities_world, horizon)
                guarded_points = np.concatenate([reported, ahead[len(obstacles_world) :]], axis=0)
                if walks_into_footprint(
                    guard_profile, pose, obstacles_world, velocities_world, horizon
                ):
                    # someone walks into the robot whatever it does: hold it still
                    guard_operator = np.zeros(2)
            decision = self.guard.step(
                SafetyRequest(
                    dt=dt,
                    pose=pose,
                    operator_velocity=guard_operator,
                    model_velocity=model_velocity.copy(),
                    obstacles_world=guarded_points,
                    latency=latency,
                    seen_sectors=self.seen_sectors,
                )
            )
            turn_limit = float(getattr(decision, "max_angular_speed", math.inf))
            velocity = np.asarray(decision.velocity, dtype=np.float64).reshape(2).copy()
            emergency = bool(decision.emergency)
            limited = bool(
                decision.limited
                or velocity[0] != model_velocity[0]
                or velocity[1] != model_velocity[1]
            )
            reason = str(decision.reason)
            profile = None  # a guarded robot holds the guard's velocity, never the model's path
        force_done = self.clock()

        state = "run"
        if self._settling > 0:
            # after a stall: perceive and model, but keep the wheels still until the
            # sensor has delivered resume_frames frames in a row
            self._settling -= 1
            state = "resume"
            wheels = (0.0, 0.0)
            velocity = np.zeros(2)
            self.controller.reset((0.0, 0.0))
            if self.guard is not None:
                self.guard.reset((0.0, 0.0))
            if self.holonomic:
                self.robot.stop()
            else:
                self.robot.drive(*wheels)
        elif self.holonomic:
            wheels = (0.0, 0.0)
            intent = _turned_towards(nominal, pose[2], turn_limit * dt)
            if self.guard is not None:
                velocity, intent, cut, urgent = self._admit_velocity(
                    pose, velocity, intent, guarded_points, latency, dt, guard_operator
                )
                limited = limited or cut
                emergency = emergency or urgent
            path = profile if profile is not None else velocity.reshape(1, 2)
            self.robot.drive_velocity(path, dt / len(path), intent)  # type: ignore[attr-defined]
        else:
            wheels = self.tracker.wheel_speeds(
                pose,
                (float(velocity[0]), float(velocity[1])),
                dt,
                max_angular_speed=turn_limit,
            )
            if self.guard is not None:
                wheels, cut, urgent = self._admit_wheels(
                    pose, wheels, guarded_points, latency, dt, guard_operator
                )
                if cut:
                    forward = 0.5 * (wheels[0] + wheels[1])
                    velocity = forward * np.array((math.cos(pose[2]), math.sin(pose[2])))
                    limited = True
                emergency = emergency or urgent
            self.robot.drive(*wheels)
        command_done = self.clock()

        times = FrameTimes.from_timings(
            frame=frame.index,
            timestamp=frame.timestamp,
            arrival=min(arrival, start),
            perception_start=start,
            timings=perceived.timings,
            perception_end=perception_end,
            force=force_done,
            command=command_done,
        )
        tick = Tick(
            index=frame.index,
            timestamp=frame.timestamp,
            t=frame.timestamp - self.first_timestamp,
            dt=dt,
            pose=pose,
            obstacles=perceived.obstacles,
            obstacles_world=obstacles_world,
            velocities_world=velocities_world,
            layers=result.forces.layer,
            nominal=nominal,
            velocity=velocity,
            force=result.force,
            layer_forces=result.forces.per_layer,
            wheels=(float(wheels[0]), float(wheels[1])),
            saturated=bool(result.saturated),
            times=times,
            frame=frame,
            perceived=perceived,
            state=state,
            true_pose=true_pose,  # type: ignore[arg-type]
            model_velocity=model_velocity,
            nominal_clipped=nominal_clipped,
            emergency=emergency,
            limited=limited,
            guard_reason=reason,
        )
        self.ticks += 1
        for sink in self.sinks:
            sink.write(tick)
        return tick


    def _state_twist(self, pose: Pose) -> FloatArray:
        """(3,) the robot's velocity now as a base-frame twist (vx, vy, omega)."""
        vx, vy, omega = self.robot.velocity()
        c, s = math.cos(pose[2]), math.sin(pose[2])
        return np.array((c * vx + s * vy, -s * vx + c * vy, omega), dtype=np.float64)

    def _admit(
        self,
        pose: Pose,
        command: FloatArray,
        points: FloatArray,
        latency: float,
        dt: float,
        operator: FloatArray,
        holonomic: bool,
    ) -> tuple[Any, FloatArray]:
        """The guard's :meth:`admit` of a base-frame ``command`` twist (3,); (its decision,
        the kept twist as a (3,) array)."""
        assert self.guard is not None
        decision = self.guard.admit(
            MotionRequest(
                dt=dt,
                pose=pose,
                state=self._state_twist(pose),
                command=command,
                points_world=points,
                latency=latency,
                holonomic=holonomic,
                operator_velocity=operator,
                seen_sectors=self.seen_sectors,
            )
        )
        return decision, np.asarray(decision.command, dtype=np.float64).reshape(3)

    def _admit_wheels(
        self,
        pose: Pose,
        wheels: tuple[float, float],
        points: FloatArray,
        latency: float,
        dt: float,
        operator: FloatArray,
    ) -> tuple[tuple[float, float], bool, bool]:
        """The guard's last word on a differential drive's wheel speeds: the command's
        (v, omega) checked along the drive's motion; when it is not admissible, the
        guard's choice (another admissible motion, or a stop); (wheels, whether they
        changed, whether that was an emergency)."""
        assert self.guard is not None
        base = self.tracker.params.wheel_base
        left, right = float(wheels[0]), float(wheels[1])
        command = np.array((0.5 * (left + right), 0.0, (right - left) / base))
        decision, kept = self._admit(pose, command, points, latency, dt, operator, False)
        if kept[0] == command[0] and kept[2] == command[2]:
            return (left, right), False, bool(decision.emergency)
        half = 0.5 * float(kept[2]) * base
        out = (float(kept[0]) - half, float(kept[0]) + half)
        self.tracker.commanded(*out)
        return out, True, bool(decision.emergency)

    def _admit_velocity(
        self,
        pose: Pose,
        velocity: FloatArray,
        intent: FloatArray,
        points: FloatArray,
        latency: float,
        dt: float,
        operator: FloatArray,
    ) -> tuple[FloatArray, FloatArray, bool, bool]:
        """The guard's last word on a holonomic base's velocity (odometry frame, (2,) m/s)
        and the heading turn towards ``intent`` (2,) this period, checked together as a
        holonomic twist; (velocity, intent, whether they changed, whether that was an
        emergency)."""
        assert self.guard is not None
        c, s = math.cos(pose[2]), math.sin(pose[2])
        vx, vy = float(velocity[0]), float(velocity[1])
        ix, iy = float(intent[0]), float(intent[1])
        turn = 0.0 if math.hypot(ix, iy) <= 1e-9 else math.remainder(math.atan2(iy, ix) - pose[2], math.tau)
        command = np.array((c * vx + s * vy, -s * vx + c * vy, turn / dt))
        decision, kept = self._admit(pose, command, points, latency, dt, operator, True)
        if kept[0] == command[0] and kept[1] == command[1] and kept[2] == command[2]:
            return velocity, intent, False, bool(decision.emergency)
        heading = pose[2] + float(kept[2]) * dt
        turned = (
            np.array((math.cos(heading), math.sin(heading))) if kept[2] != 0.0 else np.zeros(2)
        )
        world = np.array((c * kept[0] - s * kept[1], s * kept[0] + c * kept[1]))
        return world, turned, True, bool(decision.emergency)


def _turned_towards(intent: FloatArray, heading: float, max_turn: float) -> FloatArray:
    """(2,) m/s: ``intent`` turned so that its direction is at most ``max_turn`` radians
    from ``heading`` (a holonomic base faces its intent: this bounds its turn rate)."""
    speed = math.hypot(float(intent[0]), float(intent[1]))
    if not math.isfinite(max_turn) or speed <= 1e-9:
        return intent
    turn = math.remainder(math.atan2(float(intent[1]), float(intent[0])) - heading, math.tau)
    if abs(turn) <= max_turn:
        return intent
    h = heading + math.copysign(max_turn, turn)
    return np.array([speed * math.cos(h), speed * math.sin(h)])


# -- driving the loop --------------------------------------------------------------------


def run_virtual(
    loop: Loop,
    frame: Callable[[float, int], Frame],
    period: float,
    duration: float,
    *,
    on_tick: Callable[[Tick], None] | None = None,
) -> RunReport:
    """Drive the loop in simulated time: a frame every ``period`` seconds from t = 0 to
    ``duration`` inclusive (``frame(t, index)`` renders or stamps it at the robot's pose
    then), the robot advanced to each frame's time first; ends early when the operator
    is done. The simulator's driver (``wallguard sim``, ``paper``): a virtual sensor
    never stalls, so the stall and link stops of :func:`run_live` have nothing to do;
    the tick itself is the one every run goes through."""
    report = RunReport(reason="duration")
    frames = math.floor(duration / period + 1e-9) + 1
    try:
        for index in range(frames):
            if loop.operator.finished:
                report.reason = "operator"
                break
            t = index * period
            loop.robot.advance(t)
            tick = loop.tick(frame(t, index), arrival=t)
            report.ticks += 1
            if on_tick is not None:
                on_tick(tick)
    except BaseException:
        loop.robot.stop()
        raise
    report.duration = (report.ticks - 1) * period if report.ticks else 0.0
    loop.robot.stop()
    return report


class LiveSource(Protocol):
    """A source of frames in time: ``next_frame`` waits at most ``timeout`` seconds."""

    def next_frame(self, timeout: float) -> tuple[Frame, float] | None:
        """(frame, arrival time on the run's clock), or None when none came in time."""
        ...

    def close(self) -> None: ...


class Clock(Protocol):
    """The run's time: real (monotonic) or virtual (simulation)."""

    def now(self) -> float: ...

    def sleep(self, seconds: float) -> None: ...


class RealClock:
    """Monotonic wall-clock time, seconds (``time.monotonic``, the loop's latency clock)."""

    is_monotonic = True

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)


class VirtualClock:
    """Simulated time: :meth:`sleep` advances it at once."""

    is_monotonic = False

    def __init__(self, start: float = 0.0) -> None:
        self.t = start

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self.t += seconds


@dataclass(slots=True)
class RunReport:
    """How a live or simulated run ended.

    Attributes:
        reason: "duration", "operator" (goal reached or quit), "frames" (the source ran
            out), "robot-lost" (the link did not come back), "safety-stop" (a hazard).
        ticks: frames handled.
        stalls: times the sensor stalled (robot stopped).
        stall_times: clock times at which each stall's stop command had been written.
        link_losses: times the robot link failed.
        link_loss_times: clock times at which each link loss was handled.
        duration: seconds of clock time the run took.
        detail: what stopped it, in words (the hazard of a safety stop).
    """

    reason: str = ""
    detail: str = ""
    ticks: int = 0
    stalls: int = 0
    stall_times: list[float] = field(default_factory=list)
    link_losses: int = 0
    link_loss_times: list[float] = field(default_factory=list)
    duration: float = 0.0


def run_live(
    loop: Loop,
    source: LiveSource,
    clock: Clock,
    *,
    duration: float = math.inf,
    on_tick: Callable[[Tick], None] | None = None,
    on_event: Callable[[str, float], None] | None = None,
    reconnect: Callable[[], bool] | None = None,
) -> RunReport:
    """Drive the loop from a live source until ``duration`` or the operator is done.

    Safety:
      * no frame within ``loop.settings.stall_timeout`` of the previous one: the robot is
        stopped at once, and moves again only after ``resume_frames`` fresh frames;
      * the robot link fails (:class:`RobotLinkError`: the port is gone, the stream is
        stale): the robot is stopped as far as the link allows, frames are skipped until
        ``reconnect()`` (default: the back-end's ``link_ok``) says the link is back, and
        the run ends with ``reason = "robot-lost"`` after ``link_timeout`` seconds without
        it (at once when there is no way to tell);
      * the robot stops itself on a hazard (:class:`RobotSafetyStop`): the run ends with
        ``reason = "safety-stop"``;
      * Ctrl-C (KeyboardInterrupt) or any error: the robot is stopped before the exception
        propagates; the caller's ``finally`` closes it (the Create 2 left in Passive).
    """
    report = RunReport()
    start = clock.now()
    timeout = loop.settings.stall_timeout
    last_frame = start
    stalled = False
    lost_since: float | None = None
    if reconnect is None:
        reconnect = getattr(loop.robot, "link_ok", None)

    def event(name: str) -> None:
        if on_event is not None:
            on_event(name, clock.now())

    try:
        while True:
            now = clock.now()
            if now - start >= duration:
                report.reason = "duration"
                break
            if loop.operator.finished:
                report.reason = "operator"
                break
            # the stall clock runs from the last frame, not from this call
            wait = timeout if stalled else max(0.0, last_frame + timeout - now)
            got = source.next_frame(wait)
            now = clock.now()
            loop.robot.advance(now)
            if got is None:
                if not stalled:
                    stalled = True
                    loop.stalled()  # the stop is written before anything else happens
                    report.stalls += 1
                    report.stall_times.append(clock.now())
                    event("stall")
                if getattr(source, "exhausted", False):
                    report.reason = "frames"
                    break
                continue
            frame, arrival = got
            if not getattr(clock, "is_monotonic", False):
                arrival = loop.clock()  # latency is measured in real time, whatever the run's clock
            last_frame = now
            if stalled:
                stalled = False
                event("sensor-back")
            if lost_since is not None:
                if reconnect is None or not reconnect():
                    if now - lost_since > loop.settings.link_timeout:
                        report.reason = "robot-lost"
                        break
                    continue
                lost_since = None
                loop.stalled()  # let the link and the sensor settle before moving again
                event("robot-back")
            try:
                tick = loop.tick(frame, arrival)
            except RobotLinkError:
                loop.robot.stop()
                loop.stalled()
                report.link_losses += 1
                report.link_loss_times.append(clock.now())
                event("robot-lost")
                lost_since = clock.now()
                if reconnect is None:
                    report.reason = "robot-lost"
                    break
                continue
            except RobotSafetyStop as exc:
                loop.robot.stop()
                report.reason = "safety-stop"
                report.detail = str(exc)
                event("safety-stop")
                break
            report.ticks += 1
            if on_tick is not None:
                on_tick(tick)
    except BaseException:
        loop.robot.stop()
        raise
    finally:
        report.duration = clock.now() - start
    loop.robot.stop()
    return report


__all__ = [
    "Clock",
    "HolonomicBackend",
    "LiveSource",
    "Loop",
    "LoopError",
    "LoopParams",
    "Perceived",
    "Perceiver",
    "RealClock",
    "RobotBackend",
    "RobotLinkError",
    "RobotSafetyStop",
    "RunReport",
    "Sink",
    "Tick",
    "VirtualClock",
    "base_to_world",
    "rotate_to_world",
    "run_live",
    "run_virtual",
    "world_to_base",
]
