"""The one adapter between the evaluation and the closed loop: one scenario x controller
x operator x seed -> a trajectory and a row of metrics.

Every run goes through the one loop (:class:`wallguard.runtime.loop.Loop`, driven in
simulated time by :func:`wallguard.runtime.loop.run_virtual`), as ``wallguard sim`` and a
live run do. Each control period (the scene's ``dt``):

1. the perceiver reports the obstacles (the scene's exact geometry,
   :class:`~wallguard.runtime.perceivers.OraclePerceiver`, or the depth camera rendered
   at the robot's pose and perceived, ``perception="depth"``);
2. the operator gives its command X'_e (:mod:`wallguard.evaluation.operators`);
3. the impedance model (eqs. 7-10) corrects it, and the loop's velocity guard has the
   last word. The controllers differ in that guard: ``none`` passes the operator's
   command through (the model's output is discarded), ``zones`` is the Nav2 baseline
   (:mod:`wallguard.evaluation.zones`), the impedance controllers have no guard (the
   paper's model alone), and ``wallguard`` has the safety layer
   (``avoidance.safety.SafetyLayer``, the suite's profile);
4. the back-end executes it (the paper's point mass, or a differential drive tracked
   with eqs. 11-13).

The evaluation's robot is a disc of the scene's radius: the safety layer's profile keeps
its limits and settings with that disc as its footprint, so that its clearances are the
simulator's. A run ends at the goal, at the first contact (signed clearance < 0) or at
the scene's duration. A scene whose goal is its start is a parked chair: it runs for the
whole duration and succeeds if nothing touched it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from avoidance import params_from_dict, resolve_params
from avoidance.footprint import Footprint
from avoidance.safety import SafetyDecision, SafetyRequest
from interfaces.errors import ValidationError
from interfaces.scene import Scene
from wallguard.evaluation.metrics import REST_SPEED, Outcome, run_metrics
from wallguard.evaluation.operators import make_operator
from wallguard.evaluation.planner import PlannedPath, plan_path
from wallguard.evaluation.world import World
from wallguard.evaluation.zones import CollisionMonitor, ZonesParams
from wallguard.runtime.guarding import Guarding, guarding_for, resolve_profile

FloatArray = npt.NDArray[np.float64]
Pose = tuple[float, float, float]
Perception = Literal["oracle", "depth"]
RobotModel = Literal["pointmass", "diffdrive"]

#: Controllers every suite knows by name (a parameter file adds its own).
BUILTIN_CONTROLLERS = ("none", "zones", "paper-exp1", "paper-exp2", "wallguard")


@dataclass(frozen=True, slots=True)
class ControllerSpec:
    """A controller as sent to a worker: plain data only.

    Attributes:
        name: the label in the table (``none``, ``zones``, ``paper-exp1``, ``wallguard``,
            ``tuned``, a parameter file's stem).
        kind: ``none``, ``zones`` or ``impedance``.
        params: the impedance parameter set (``ImpedanceParams.to_dict()``), impedance only.
        guard: put the safety layer after the model.
    """

    name: str
    kind: Literal["none", "zones", "impedance"]
    params: dict[str, Any] | None = None
    guard: bool = False


def controller_spec(name: str, wallguard_params: str = "paper-exp2") -> ControllerSpec:
    """The spec of a controller named on the command line: a built-in name, or
    ``LABEL=FILE`` / a parameter file (the label is then the file's stem)."""
    if name == "none":
        return ControllerSpec("none", "none")
    if name == "zones":
        return ControllerSpec("zones", "zones")
    if name in ("paper-exp1", "paper-exp2"):
        return ControllerSpec(name, "impedance", resolve_params(name).to_dict())
    if name == "wallguard":
        return ControllerSpec(
            "wallguard", "impedance", resolve_params(wallguard_params).to_dict(), guard=True
        )
    label, sep, path = name.partition("=")
    if not sep:
        path, label = name, ""
    if not path.endswith(".toml"):
        message = (
            f"unknown controller {name!r}; expected one of {list(BUILTIN_CONTROLLERS)}, "
            "a parameter file (FILE.toml) or LABEL=FILE.toml"
        )
        raise ValidationError(message)
    params = resolve_params(path)
    return ControllerSpec(label or params.name or "tuned", "impedance", params.to_dict())


class PassThrough:
    """The ``none`` controller as a velocity guard: the operator's command goes to the base."""

    def step(self, request: SafetyRequest) -> SafetyDecision:
        command = np.asarray(request.operator_velocity, dtype=np.float64).copy()
        return SafetyDecision(velocity=command, reason="off")

    def reset(self, velocity: npt.ArrayLike = (0.0, 0.0)) -> None:
        return None


class ZonesGuard:
    """The ``zones`` baseline as a velocity guard: the operator's command through the
    velocity smoother and the collision monitor, which sees the obstacles' outlines
    (a scan) at the frame's time (``clock[0]``, seconds)."""

    def __init__(self, world: World, radius: float, clock: list[float]) -> None:
        self.monitor = CollisionMonitor(ZonesParams.for_footprint(radius))
        self.world = world
        self.clock = clock
        self._static = None if world.moving.any() else world.surface_samples(0.0)[0]

    def scan(self, request: SafetyRequest) -> FloatArray:
        if self._static is not None:
            return self._static
        return self.world.surface_samples(self.clock[0])[0]

    def step(self, request: SafetyRequest) -> SafetyDecision:
        x, y, theta = request.pose
        velocity, stopped = self.monitor.step(
            (x, y), theta, request.operator_velocity, self.scan(request), request.dt
        )
        return SafetyDecision(
            velocity=velocity, emergency=stopped, limited=True, reason=self.monitor.action
        )

    def reset(self, velocity: npt.ArrayLike = (0.0, 0.0)) -> None:
        self.monitor.reset(velocity)


class PerceivedZonesGuard(ZonesGuard):
    """``zones`` with a perceived scene: each reported obstacle point counts as
    ``min_points`` scan points (a cluster)."""

    def scan(self, request: SafetyRequest) -> FloatArray:
        points = np.asarray(request.obstacles_world, dtype=np.float64).reshape(-1, 2)
        return np.repeat(points, self.monitor.params.min_points, axis=0)


def make_guard(
    spec: ControllerSpec,
    scene: Scene,
    profile: str,
    world: World,
    clock: list[float],
    perception: str = "oracle",
) -> Any:
    """The loop's velocity guard for ``spec`` (None: the model's velocity goes through)."""
    if spec.kind == "none":
        return PassThrough()
    if spec.kind == "zones":
        cls = ZonesGuard if perception == "oracle" else PerceivedZonesGuard
        return cls(world, scene.robot.radius, clock)
    if spec.guard:
        return run_guarding(scene, profile).guard
    return None


def run_guarding(scene: Scene, profile: str, wheel_base: float | None = None) -> Guarding:
    """The ``wallguard`` controller's avoidance: the suite's profile (resolved as every
    run resolves one, :func:`wallguard.runtime.guarding.resolve_profile`) with the scene's
    disc as its footprint, built by :func:`wallguard.runtime.guarding.guarding_for` (the
    command clipped to the profile's speed, the safety layer, the tracker's braking)."""
    loaded = resolve_profile(profile)
    disc = replace(loaded, footprint=Footprint.circle(scene.robot.radius))
    return guarding_for(disc, speed_limit=scene.robot.max_speed, wheel_base=wheel_base)


class _Run:
    """The operator as the loop sees it, finished when the run ends (goal or contact)."""

    def __init__(self, operator: Any) -> None:
        self.operator = operator
        self.over = False

    def nominal(self, t: float, pose: Pose) -> FloatArray:
        return np.asarray(self.operator.nominal(t, pose), dtype=np.float64)

    @property
    def finished(self) -> bool:
        return self.over

    def close(self) -> None:
        return None


@dataclass(frozen=True, slots=True, eq=False)
class RunOutput:
    """One run.

    Attributes:
        trajectory: (T, 10) float64, :data:`wallguard.evaluation.metrics.TRAJECTORY_COLUMNS`.
        metrics: the row's metric fields.
    """

    trajectory: FloatArray
    metrics: dict[str, Any] = field(default_factory=dict)


def scene_path(scene: Scene) -> PlannedPath | None:
    """The shortest free path from the scene's start to its goal (None: none exists)."""
    r = scene.robot
    if r.goal is None:
        return None
    return plan_path(scene, (r.x, r.y), r.goal, r.radius)


def run_one(
    scene: Scene,
    controller: ControllerSpec,
    operator: str,
    seed: int,
    *,
    profile: str = "create2",
    perception: Perception = "oracle",
    robot: RobotModel = "pointmass",
    path: PlannedPath | None = None,
) -> RunOutput:
    """Run ``scene`` with ``controller`` and the ``operator`` seeded by ``seed``.

    Args:
        profile: the robot profile the safety layer uses (``wallguard`` controller).
        path: the scene's planned path when the caller already has it (:func:`scene_path`).
    """
    from wallguard.runtime.frame_sources import TickFrames
    from wallguard.runtime.loop import Loop, LoopParams, run_virtual
    from wallguard.runtime.perceivers import OraclePerceiver
    from wallguard.runtime.robot_backends import PointMassRobot, SimRobot

    r = scene.robot
    if r.goal is None:
        message = f"scene {scene.name!r} ({scene.source}): the evaluation needs a goal"
        raise ValidationError(message)
    path = path if path is not None else scene_path(scene)
    world = World(scene)
    run = _Run(make_operator(operator, scene, seed, path=path))
    start = (r.x, r.y, r.theta)
    # the wallguard controller is guarded the one way every run is: the command clipped to
    # the profile's speed, the safety layer, the tracker braking at its emergency limit
    guarding = (
        run_guarding(scene, profile, r.wheel_base if robot == "diffdrive" else None)
        if controller.guard
        else None
    )
    speed_limit = guarding.speed_limit if guarding is not None else r.max_speed
    backend: Any
    tracker = None
    if robot == "pointmass":
        backend = PointMassRobot(start, (0.0, 0.0))
    elif guarding is not None and guarding.tracker is not None:
        tracker = guarding.tracker
        backend = SimRobot(start, tracker.drive_params())
    else:
        from robot.diffdrive import DiffDriveParams
        from robot.tracker import TrackerParams

        drive = DiffDriveParams(wheel_base=r.wheel_base, max_wheel_speed=r.max_speed)
        backend = SimRobot(start, drive)
        tracker = TrackerParams(wheel_base=r.wheel_base, max_wheel_speed=r.max_speed)
    if perception == "oracle":
        perceiver: Any = OraclePerceiver(scene, backend.true_pose)
    else:
        from wallguard.runtime.perceivers import depth_obstacle_source
        from wallguard.sim import SourcePerceiver

        source = depth_obstacle_source(scene, width=160, height=120, seed=seed)
        perceiver = SourcePerceiver(source, backend.true_pose)
    clock = [0.0]
    guard = (
        guarding.guard
        if guarding is not None
        else make_guard(controller, scene, profile, world, clock, perception)
    )
    # none and zones discard the model's output; it still runs (the loop's one path)
    table = controller.params or resolve_params("paper-exp1").to_dict()
    params = params_from_dict(table, where=f"controller {controller.name!r} params")
    dt = scene.dt
    loop = Loop(
        perceiver,
        params,
        run,
        backend,
        tracker=tracker,
        settings=LoopParams(
            speed_limit=speed_limit,
            frame_period=dt,
            max_step=max(0.2, 2.0 * dt),
            stall_timeout=max(0.15, 3.0 * dt),
        ),
        guard=guard,
        virtual_time=True,
        model_points=guarding.model_points if guarding is not None else None,
    )
    frames = TickFrames()
    goal = np.asarray(r.goal, dtype=np.float64)
    # a goal at the start is a parked chair: the operator commands nothing, the run lasts
    parked = float(np.hypot(goal[0] - r.x, goal[1] - r.y)) <= r.goal_tolerance
    rows: list[tuple[float, ...]] = []
    ended: list[Outcome] = []

    def frame(t: float, index: int) -> Any:
        clock[0] = t
        return frames.frame(backend.true_pose(), t, index)

    def on_tick(tick: Any) -> None:
        x, y, theta = tick.true_pose if tick.true_pose is not None else tick.pose
        t = float(tick.t)
        _, distances = world.nearest((x, y), t)
        gaps = distances - r.radius
        clearance = float(gaps.min()) if len(gaps) else math.inf
        if robot == "diffdrive":
            vx, vy, _ = backend.velocity()
            moving_at = (float(vx), float(vy))
        else:
            moving_at = (float(tick.velocity[0]), float(tick.velocity[1]))
        before = rows[-1][4:6] if rows else (0.0, 0.0)
        command = (float(tick.nominal[0]), float(tick.nominal[1]))
        rows.append((t, x, y, theta, *moving_at, *command, clearance, float(tick.emergency)))
        if clearance < 0.0:
            hit = int(np.argmin(gaps))
            at_rest = math.hypot(*before) < REST_SPEED and bool(world.moving[hit])
            ended.append(Outcome(False, None, True, at_rest, world.names[hit]))
            run.over = True
        elif not parked and math.hypot(goal[0] - x, goal[1] - y) <= r.goal_tolerance:
            ended.append(Outcome(True, t))
            run.over = True

    run_virtual(loop, frame, dt, scene.duration, on_tick=on_tick)
    # the parked chair succeeds by staying untouched
    outcome = ended[0] if ended else Outcome(parked, None)
    trajectory = np.asarray(rows, dtype=np.float64).reshape(-1, 10)
    optimal = path.length if path is not None else None
    metrics = run_metrics(trajectory, outcome, optimal, r.max_speed)
    metrics["guard"] = profile if controller.guard else ""
    return RunOutput(trajectory=trajectory, metrics=metrics)


__all__ = [
    "BUILTIN_CONTROLLERS",
    "ControllerSpec",
    "PassThrough",
    "RunOutput",
    "ZonesGuard",
    "controller_spec",
    "make_guard",
    "run_one",
    "scene_path",
]
