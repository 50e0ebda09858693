"""The one adapter between the evaluation and the closed loop: one scenario x controller
x operator x seed -> a trajectory and a row of metrics.

Everything the evaluation knows about how a run is stepped lives here, so that a new
loop or safety layer changes this module only. The loop is the one every controller
shares, at the scene's control period ``scene.dt``:

1. the obstacles are read (the scene's exact geometry, or the depth camera rendered at
   the robot's pose and perceived, ``perception="depth"``);
2. the operator gives its command X'_e (:mod:`wallguard.evaluation.operators`);
3. the controller turns it into the velocity sent to the base: ``none`` passes it
   through, ``zones`` is the Nav2 baseline (:mod:`wallguard.evaluation.zones`), the
   impedance controllers run :class:`avoidance.ImpedanceController` (eqs. 7-10) with
   their parameter set (the paper's point of view: obstacle distances from the centre),
   and ``wallguard`` feeds the model the profile's footprint points
   (``avoidance.footprint.model_points``) and puts the safety layer
   (``avoidance.safety.SafetyLayer``, the suite's profile) after it;
4. the robot executes it for the period (the paper's point mass, or a differential
   drive tracked with eqs. 11-13); every base clips to the robot's speed limit.

A run ends at the goal, at the first contact (signed clearance < 0) or at the scene's
duration. A scene whose goal is its start is a parked chair: it runs for the whole
duration and succeeds if nothing touched it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Literal, Protocol

import numpy as np
import numpy.typing as npt

from avoidance import ImpedanceController, params_from_dict, resolve_params
from avoidance.footprint import Footprint, model_points
from avoidance.safety import RobotProfile, SafetyLayer, SafetyRequest, load_profile
from interfaces.errors import ValidationError
from interfaces.scene import Scene
from wallguard.evaluation.metrics import REST_SPEED, Outcome, run_metrics
from wallguard.evaluation.operators import make_operator
from wallguard.evaluation.planner import PlannedPath, plan_path
from wallguard.evaluation.world import World
from wallguard.evaluation.zones import CollisionMonitor, ZonesParams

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


class _Controller(Protocol):
    def step(
        self,
        t: float,
        pose: Pose,
        command: FloatArray,
        points: FloatArray,
        velocities: FloatArray,
        scan: FloatArray,
        dt: float,
    ) -> tuple[FloatArray, bool]: ...


class _Passthrough:
    def step(
        self,
        t: float,
        pose: Pose,
        command: FloatArray,
        points: FloatArray,
        velocities: FloatArray,
        scan: FloatArray,
        dt: float,
    ) -> tuple[FloatArray, bool]:
        return command.copy(), False


class _Zones:
    def __init__(self, radius: float) -> None:
        self.monitor = CollisionMonitor(ZonesParams.for_footprint(radius))

    def step(
        self,
        t: float,
        pose: Pose,
        command: FloatArray,
        points: FloatArray,
        velocities: FloatArray,
        scan: FloatArray,
        dt: float,
    ) -> tuple[FloatArray, bool]:
        return self.monitor.step(pose[:2], pose[2], command, scan, dt)


class _Impedance:
    """The paper's model; with ``guard`` the model sees the profile's footprint
    (``avoidance.footprint.model_points``) and the safety layer follows it."""

    def __init__(self, spec: ControllerSpec, scene: Scene, profile: str) -> None:
        assert spec.params is not None
        self.params = params_from_dict(spec.params, where=f"controller {spec.name!r} params")
        self.model = ImpedanceController(self.params, speed_limit=scene.robot.max_speed)
        self.guard: SafetyLayer | None = None
        self.profile: RobotProfile | None = None
        if spec.guard:
            # the evaluation's robot is a disc of the scene's radius: the profile keeps its
            # limits and settings, its footprint becomes that disc (clearances agree)
            loaded = load_profile(profile)
            self.profile = replace(loaded, footprint=Footprint.circle(scene.robot.radius))
            self.guard = SafetyLayer(self.profile)

    def step(
        self,
        t: float,
        pose: Pose,
        command: FloatArray,
        points: FloatArray,
        velocities: FloatArray,
        scan: FloatArray,
        dt: float,
    ) -> tuple[FloatArray, bool]:
        if self.guard is None or self.profile is None:
            result = self.model.step(pose[:2], points, command, dt, obstacle_velocities=velocities)
            return result.velocity, False
        command = self.profile.clip_command(command)
        virtual = model_points(self.profile.footprint, pose, points, self.profile.reference_radius)
        result = self.model.step(pose[:2], virtual, command, dt, obstacle_velocities=velocities)
        decision = self.guard.step(
            SafetyRequest(
                dt=dt,
                pose=pose,
                operator_velocity=command,
                model_velocity=result.velocity,
                obstacles_world=points,
                latency=dt,
            )
        )
        return np.asarray(decision.velocity, dtype=np.float64), bool(decision.emergency)


def make_controller(spec: ControllerSpec, scene: Scene, profile: str) -> _Controller:
    if spec.kind == "none":
        return _Passthrough()
    if spec.kind == "zones":
        return _Zones(scene.robot.radius)
    return _Impedance(spec, scene, profile)


class _Body:
    """The base: the paper's point mass, or a differential drive (tracker eqs. 11-13)."""

    def __init__(self, scene: Scene, model: RobotModel) -> None:
        r = scene.robot
        self.model = model
        self.position = np.array([r.x, r.y], dtype=np.float64)
        self.theta = r.theta
        self.velocity = np.zeros(2)
        self.limit = r.max_speed
        self._drive: Any = None
        self._tracker: Any = None
        if model == "diffdrive":
            from robot import DiffDriveRobot, Tracker, TrackerParams

            params = TrackerParams(wheel_base=r.wheel_base, max_wheel_speed=r.max_speed)
            self._tracker = Tracker(params)
            self._drive = DiffDriveRobot(params.drive_params(), pose=(r.x, r.y, r.theta))

    def step(self, command: FloatArray, dt: float, intent: FloatArray) -> None:
        speed = float(np.hypot(*command))
        if speed > self.limit:
            command = command * (self.limit / speed)
        if self._drive is None:
            self.velocity = command.copy()
            self.position = self.position + dt * command
            # a point mass has no heading: it faces the operator's intent (wallguard.sim)
            if float(np.hypot(*intent)) > 1e-6:
                self.theta = math.atan2(intent[1], intent[0])
            return
        before = self.position.copy()
        target = (float(command[0]), float(command[1]))
        n = max(1, math.ceil(dt / 0.01 - 1e-9))  # the tracker at 100 Hz within the period
        for _ in range(n):
            pose = (float(self.position[0]), float(self.position[1]), self.theta)
            left, right = self._tracker.wheel_speeds(pose, target, dt / n)
            self._drive.step(left, right, dt / n)
            state = self._drive.state
            self.position = np.array([state.x, state.y], dtype=np.float64)
            self.theta = float(state.theta)
        self.velocity = (self.position - before) / dt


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


def _obstacle_reader(scene: Scene, world: World, perception: Perception, seed: int) -> Any:
    if perception == "oracle":

        def read(t: float, pose: Pose) -> tuple[FloatArray, FloatArray, FloatArray]:
            points, _ = world.nearest(pose[:2], t)
            scan, _ = world.surface_samples(t)
            return points, world.velocities, scan

        return read
    from wallguard.runtime.perceivers import depth_obstacle_source

    source = depth_obstacle_source(scene, width=160, height=120, seed=seed)

    def read_depth(t: float, pose: Pose) -> tuple[FloatArray, FloatArray, FloatArray]:
        points, velocities = source(t, pose)
        # one perceived point stands for a cluster: repeat it so a zone's min_points counts it
        scan = np.repeat(np.asarray(points).reshape(-1, 2), ZonesParams().min_points, axis=0)
        return np.asarray(points).reshape(-1, 2), np.asarray(velocities).reshape(-1, 2), scan

    return read_depth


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
    if scene.robot.goal is None:
        message = f"scene {scene.name!r} ({scene.source}): the evaluation needs a goal"
        raise ValidationError(message)
    path = path if path is not None else scene_path(scene)
    world = World(scene)
    intent = make_operator(operator, scene, seed, path=path)
    control = make_controller(controller, scene, profile)
    body = _Body(scene, robot)
    read = _obstacle_reader(scene, world, perception, seed)
    goal = np.asarray(scene.robot.goal, dtype=np.float64)
    radius = scene.robot.radius
    dt = scene.dt
    steps = math.floor(scene.duration / dt + 1e-9)
    rows: list[tuple[float, ...]] = []
    outcome = Outcome(reached=False)
    scan_cache: FloatArray | None = None
    static_scan = not bool(world.moving.any())
    # a goal at the start is a parked chair: the operator commands nothing, the run lasts
    parked = (
        float(np.hypot(goal[0] - scene.robot.x, goal[1] - scene.robot.y))
        <= scene.robot.goal_tolerance
    )
    for k in range(steps + 1):
        t = k * dt
        pose: Pose = (float(body.position[0]), float(body.position[1]), float(body.theta))
        nearest, distances = world.nearest(body.position, t)
        gaps = distances - radius
        clearance = float(gaps.min()) if len(gaps) else math.inf
        if clearance < 0.0:
            hit = int(np.argmin(gaps))
            at_rest = float(np.hypot(*body.velocity)) < REST_SPEED and bool(world.moving[hit])
            rows.append((t, *pose, *body.velocity, 0.0, 0.0, clearance, 0.0))
            outcome = Outcome(False, None, True, at_rest, world.names[hit])
            break
        if not parked and float(np.hypot(*(goal - body.position))) <= scene.robot.goal_tolerance:
            rows.append((t, *pose, 0.0, 0.0, 0.0, 0.0, clearance, 0.0))
            outcome = Outcome(True, t)
            break
        if k == steps:
            rows.append((t, *pose, *body.velocity, 0.0, 0.0, clearance, 0.0))
            outcome = Outcome(parked, None)  # a parked chair succeeds by staying untouched
            break
        command = intent.nominal(t, pose)
        if perception == "oracle" and static_scan and scan_cache is not None:
            points, velocities, scan = nearest, world.velocities, scan_cache
        elif perception == "oracle":
            points, velocities = nearest, world.velocities
            scan = world.surface_samples(t)[0]
            scan_cache = scan
        else:
            points, velocities, scan = read(t, pose)
            scan_cache = scan
        velocity, emergency = control.step(t, pose, command, points, velocities, scan, dt)
        body.step(np.asarray(velocity, dtype=np.float64), dt, command)
        rows.append(
            (
                t,
                *pose,
                *body.velocity,
                float(command[0]),
                float(command[1]),
                clearance,
                float(emergency),
            )
        )
    trajectory = np.asarray(rows, dtype=np.float64).reshape(-1, 10)
    metrics = run_metrics(
        trajectory, outcome, path.length if path is not None else None, scene.robot.max_speed
    )
    metrics["guard"] = profile if controller.guard else ""
    return RunOutput(trajectory=trajectory, metrics=metrics)


__all__ = [
    "BUILTIN_CONTROLLERS",
    "ControllerSpec",
    "RunOutput",
    "controller_spec",
    "make_controller",
    "run_one",
    "scene_path",
]
