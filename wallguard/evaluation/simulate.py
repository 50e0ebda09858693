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

The evaluation's robot is the suite's profile, built by the one assembler
(:func:`wallguard.runs.make_backend`) for every controller alike: its own footprint (the
wheelchair's 1.10 x 0.66 m rectangle), its drive (``profile.drive``: response time,
acceleration and braking limits) and, for a footprint that is not a circle about the
rotation centre, the differential drive that turns it (:func:`robot_model`; wheel base
:func:`wallguard.runs.wheel_base`, 0.56 m for the chair). Clearances and contacts are the
footprint's exact ones (:func:`wallguard.runs.clearances`). A run ends at the goal, at the
first contact (signed clearance < 0, found within :data:`CONTACT_CHECK` seconds and cut
there) or at the scene's duration. A scene whose goal is its start is a parked chair: it
runs for the whole duration and succeeds if nothing touched it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from avoidance import params_from_dict, resolve_params
from avoidance.safety import RobotProfile, SafetyDecision, SafetyRequest
from avoidance.safety.contract import MotionDecision, MotionRequest
from interfaces.errors import ValidationError
from interfaces.scene import Scene
from wallguard.evaluation.metrics import Outcome, run_metrics
from wallguard.evaluation.operators import make_operator
from wallguard.evaluation.planner import PlannedPath, plan_path
from wallguard.evaluation.world import World
from wallguard.evaluation.zones import CollisionMonitor, ZonesParams
from wallguard.runs import RobotKind, holonomic_footprint, wheel_base
from wallguard.runtime.guarding import Guarding, guarding_for, resolve_profile

FloatArray = npt.NDArray[np.float64]
Pose = tuple[float, float, float]
Perception = Literal["oracle", "depth"]
RobotModel = RobotKind
#: Seconds of run between two checks of the footprint's exact clearance (a contact ends
#: the run at most this much later; its trajectory is cut at the contact).
CONTACT_CHECK = 0.25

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

    def admit(self, request: MotionRequest) -> MotionDecision:
        """A baseline has no motion check: the drive's command passes."""
        return MotionDecision(command=np.asarray(request.command, dtype=np.float64).copy())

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

    def admit(self, request: MotionRequest) -> MotionDecision:
        """The collision monitor acts on the velocity (``step``): the drive's command passes."""
        return MotionDecision(command=np.asarray(request.command, dtype=np.float64).copy())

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


def run_guarding(
    scene: Scene, profile: str | RobotProfile, wheel_base: float | None = None
) -> Guarding:
    """The ``wallguard`` controller's avoidance: the suite's profile (resolved as every
    run resolves one, :func:`wallguard.runtime.guarding.resolve_profile`) with its own
    footprint, built by :func:`wallguard.runtime.guarding.guarding_for` (the command
    clipped to the profile's speed, the safety layer, the tracker's braking)."""
    loaded = resolve_profile(profile)
    return guarding_for(loaded, speed_limit=scene.robot.max_speed, wheel_base=wheel_base)


def robot_model(profile: RobotProfile, requested: RobotModel = "pointmass") -> RobotModel:
    """The base a profile's robot runs on: ``requested``, except that a footprint that is
    not a circle about its rotation centre (the wheelchair's rectangle) needs the
    differential drive that turns it (a heading-less point mass would carry it sideways)."""
    return requested if holonomic_footprint(profile) else "diffdrive"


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
        trajectory: (T, 13) float64, :data:`wallguard.runs.TRAJECTORY_COLUMNS`.
        metrics: the row's metric fields.
        robot: the base it ran on ("pointmass" or "diffdrive", :func:`robot_model`).
    """

    trajectory: FloatArray
    metrics: dict[str, Any] = field(default_factory=dict)
    robot: str = "pointmass"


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
    profile: str | RobotProfile = "create2",
    perception: Perception = "oracle",
    robot: RobotModel = "pointmass",
    path: PlannedPath | None = None,
) -> RunOutput:
    """Run ``scene`` with ``controller`` and the ``operator`` seeded by ``seed``.

    Args:
        profile: the robot: its footprint, drive and (``wallguard`` controller) safety
            layer.
        robot: the base asked for (a rectangular footprint always runs the differential
            drive, :func:`robot_model`).
        path: the scene's planned path when the caller already has it (:func:`scene_path`).
    """
    from wallguard.runs import (
        REST_SPEED,
        clearances,
        make_backend,
        run_loop,
        trajectory_from_ticks,
    )
    from wallguard.runtime.perceivers import OraclePerceiver

    r = scene.robot
    if r.goal is None:
        message = f"scene {scene.name!r} ({scene.source}): the evaluation needs a goal"
        raise ValidationError(message)
    chosen = resolve_profile(profile)
    kind = robot_model(chosen, robot)
    path = path if path is not None else scene_path(scene)
    world = World(scene)
    run = _Run(make_operator(operator, scene, seed, path=path))
    base = wheel_base(scene, chosen) if kind == "diffdrive" else None
    # the wallguard controller is guarded the one way every run is: the command clipped to
    # the profile's speed, the safety layer, the tracker braking at its emergency limit
    guarding = run_guarding(scene, chosen, base) if controller.guard else None
    speed_limit = guarding.speed_limit if guarding is not None else r.max_speed
    backend = make_backend(scene, chosen, kind, guarding=guarding, speed_limit=speed_limit)
    true_pose = backend.robot.true_pose
    if perception == "oracle":
        perceiver: Any = OraclePerceiver(scene, true_pose, footprint=chosen.footprint)
    else:
        from wallguard.runtime.perceivers import depth_obstacle_source
        from wallguard.sim import SourcePerceiver

        source = depth_obstacle_source(
            scene, width=160, height=120, seed=seed, footprint=chosen.footprint
        )
        perceiver = SourcePerceiver(source, true_pose)
    clock = [0.0]
    guard = (
        guarding.guard
        if guarding is not None
        else make_guard(controller, scene, chosen.name, world, clock, perception)
    )
    # none and zones discard the model's output; it still runs (the loop's one path)
    table = controller.params or resolve_params("paper-exp1").to_dict()
    params = params_from_dict(table, where=f"controller {controller.name!r} params")
    dt = scene.dt
    goal = np.asarray(r.goal, dtype=np.float64)
    # a goal at the start is a parked chair: the operator commands nothing, the run lasts
    parked = float(np.hypot(goal[0] - r.x, goal[1] - r.y)) <= r.goal_tolerance
    poses: list[tuple[float, float, float, float]] = []  # t, x, y, theta per tick
    gaps: list[float] = []  # the footprint's clearance per tick, checked in batches
    batch = max(1, round(CONTACT_CHECK / dt))
    reached_at: list[int] = []

    def check() -> None:
        if len(gaps) < len(poses):
            rows = np.array(poses[len(gaps) :], dtype=np.float64)
            gaps.extend(clearances(scene, chosen, rows[:, 1:4], rows[:, 0]).tolist())
            if any(g < 0.0 for g in gaps[-len(rows) :]):
                run.over = True

    def on_frame(t: float) -> None:
        clock[0] = t

    def on_tick(tick: Any) -> None:
        x, y, theta = tick.true_pose if tick.true_pose is not None else tick.pose
        poses.append((round(float(tick.t), 9), float(x), float(y), float(theta)))
        if (
            not parked
            and not reached_at
            and math.hypot(goal[0] - x, goal[1] - y) <= r.goal_tolerance
        ):
            reached_at.append(len(poses) - 1)
            run.over = True
        if len(poses) - len(gaps) >= batch:
            check()

    ran = run_loop(
        backend,
        perceiver,
        params,
        run,
        speed_limit=speed_limit,
        period=dt,
        duration=scene.duration,
        guard=guard,
        model_points=guarding.model_points if guarding is not None else None,
        on_tick=on_tick,
        on_frame=on_frame,
    )
    check()
    clearance = np.asarray(gaps, dtype=np.float64)
    trajectory = trajectory_from_ticks(
        scene, chosen, ran.ticks, ran.velocities, clearance=clearance
    )
    touching = np.nonzero(clearance < 0.0)[0]
    contact = int(touching[0]) if touching.size else None
    goal_row = reached_at[0] if reached_at else None
    if contact is not None and (goal_row is None or contact <= goal_row):
        trajectory = trajectory[: contact + 1]
        hit = _touched(scene, chosen, trajectory[-1])
        before = trajectory[-2, 6] if len(trajectory) > 1 else 0.0
        at_rest = bool(before < REST_SPEED and hit >= 0 and world.moving[hit])
        outcome = Outcome(False, None, True, at_rest, world.names[hit] if hit >= 0 else "")
    elif goal_row is not None:
        trajectory = trajectory[: goal_row + 1]
        outcome = Outcome(True, float(trajectory[-1, 0]))
    else:
        # the parked chair succeeds by staying untouched
        outcome = Outcome(parked, None)
    optimal = path.length if path is not None else None
    metrics = run_metrics(trajectory, outcome, optimal, r.max_speed)
    metrics["guard"] = chosen.name if controller.guard else ""
    return RunOutput(trajectory=trajectory, metrics=metrics, robot=kind)


def _touched(scene: Scene, profile: RobotProfile, row: FloatArray) -> int:
    """The index (in :class:`World` order: obstacles, then drop-offs) of the obstacle the
    footprint at ``row``'s pose overlaps most, -1 when none does."""
    from dataclasses import replace as replaced

    from wallguard.runs import clearances

    pose = np.asarray(row[1:4], dtype=np.float64).reshape(1, 3)
    when = np.asarray(row[:1], dtype=np.float64)
    parts = [replaced(scene, obstacles=(o,), dropoffs=()) for o in scene.obstacles]
    parts += [replaced(scene, obstacles=(), dropoffs=(d,)) for d in scene.dropoffs]
    gaps = [float(clearances(part, profile, pose, when)[0]) for part in parts]
    if not gaps or not min(gaps) < 0.0:
        return -1
    return int(np.argmin(gaps))


__all__ = [
    "BUILTIN_CONTROLLERS",
    "ControllerSpec",
    "PassThrough",
    "RunOutput",
    "ZonesGuard",
    "controller_spec",
    "make_guard",
    "robot_model",
    "run_one",
    "scene_path",
]
