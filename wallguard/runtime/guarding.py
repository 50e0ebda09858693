"""A run's avoidance built from its robot profile: the one way every run is guarded.

``wallguard sim``, ``process``, ``live`` and the evaluation all build the loop's avoidance
here, from a :class:`~avoidance.safety.RobotProfile` (``--profile NAME|FILE``, else the
scene's ``[robot] profile``, else ``create2``):

1. **the operator's command** is clipped to the profile's speed (and the robot's own
   limit) before anything else: the loop's ``LoopParams.speed_limit``, which also bounds
   the model's corrected speed;
2. **the model's points**: for a footprint that is not the reference circle (a
   wheelchair's rectangle), each obstacle point is mapped onto the footprint's boundary
   (:func:`avoidance.footprint.model_points`) before the model, so that its walls are
   measured from the boundary (:class:`FootprintPoints`);
3. **the guard**: :class:`~avoidance.safety.SafetyLayer` after the model when
   ``profile.safety.enabled`` (the ``paper`` profile has none: the model alone);
4. **the tracker** (a differential drive): the wheel speed from the profile's speed and
   the wheel acceleration from its emergency deceleration, so that the drive can brake
   as hard as the layer's stopping rule assumes; the turn rate from the layer's
   ``max_angular_speed`` each period (the loop passes it on);
5. **the latency** the layer assumes is the frame's age plus the command period (the loop
   measures both; the profile's ``latency_budget`` is the least it assumes).

The guard brakes for the points that bound each obstacle as seen from the footprint,
not for one point per obstacle (the one nearest the robot's centre is not the one
nearest a wheelchair's corner): :mod:`wallguard.runtime.guard_points` builds them from
every source (``Perceived.guard_points_world``); :class:`OutlinePerceiver` gives an
oracle built without the footprint the scene's outlines, sampled every
:data:`OUTLINE_SPACING` metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from avoidance.footprint import model_points
from avoidance.safety import ProfileError, RobotProfile, SafetyLayer, load_profile
from wallguard.runtime.guard_points import GUARD_RANGE, GUARD_SPACING

if TYPE_CHECKING:
    from interfaces.frames import Frame
    from interfaces.scene import Scene
    from robot.tracker import TrackerParams
    from wallguard.runtime.loop import LoopParams, Perceived

FloatArray = npt.NDArray[np.float64]
Pose = tuple[float, float, float]

#: The robot profile of a run that names none (the Create 2 of the shipped scenes).
DEFAULT_PROFILE = "create2"
#: Metres between the outline points of exact obstacles given to the guard (a corner can
#: poke at most half of it between two points of a straight edge: well inside the stop
#: margin); :data:`wallguard.runtime.guard_points.GUARD_SPACING`.
OUTLINE_SPACING = GUARD_SPACING
#: Metres beyond the footprint within which outline points are passed on (the longest
#: stop of a shipped profile, 1.5 m/s at 1 m/s^2 comfort with its latency, is 1.7 m);
#: :data:`wallguard.runtime.guard_points.GUARD_RANGE`.
OUTLINE_RANGE = GUARD_RANGE
#: Metres between the outline samples of boxes, drop-offs and mesh sections in
#: :func:`footprint_clearances` (the clearance metric).
CLEARANCE_SPACING = 0.005


def resolve_profile(
    choice: RobotProfile | str | Path | None = None, scene: Scene | None = None
) -> RobotProfile:
    """The run's robot profile: ``choice`` (a profile, a shipped name or a TOML file), else
    the scene's ``[robot] profile``, else :data:`DEFAULT_PROFILE`."""
    if isinstance(choice, RobotProfile):
        return choice
    if choice is not None and str(choice):
        where, name = "--profile", str(choice)
    else:
        named = getattr(scene.robot, "profile", None) if scene is not None else None
        where = f"{scene.source or scene.name} [robot] profile" if named and scene else ""
        name = named or DEFAULT_PROFILE
    try:
        return load_profile(name)
    except (ProfileError, FileNotFoundError) as exc:
        message = f"{where or 'robot profile'} {name!r}: {exc}"
        raise ProfileError(message) from exc


class FootprintPoints:
    """The loop's ``model_points`` for a footprint: obstacle points -> the virtual points the
    paper's model sees (:func:`avoidance.footprint.model_points`)."""

    def __init__(self, profile: RobotProfile) -> None:
        self.footprint = profile.footprint
        self.reference_radius = profile.reference_radius

    def __call__(self, pose: Pose, points_world: FloatArray) -> FloatArray:
        return model_points(self.footprint, pose, points_world, self.reference_radius)


@dataclass(frozen=True, slots=True, eq=False)
class Guarding:
    """A run's avoidance from its profile (see the module docstring).

    Attributes:
        profile: the robot profile.
        speed_limit: m/s, the operator's command (and the model's speed) is clipped to it.
        guard: the safety layer, or None with the layer off.
        model_points: the loop's ``model_points`` (None: the reference circle).
        tracker: the differential drive's tracker parameters (None: a holonomic base).
    """

    profile: RobotProfile
    speed_limit: float
    guard: SafetyLayer | None
    model_points: FootprintPoints | None
    tracker: TrackerParams | None

    def loop_settings(self, settings: LoopParams) -> LoopParams:
        """``settings`` with the speed limit of this run."""
        return replace(settings, speed_limit=self.speed_limit)

    def loop_arguments(self) -> dict[str, Any]:
        """The keyword arguments of :class:`~wallguard.runtime.loop.Loop` this guarding sets
        (``guard``, ``model_points`` and, for a differential drive, ``tracker``)."""
        out: dict[str, Any] = {"guard": self.guard, "model_points": self.model_points}
        if self.tracker is not None:
            out["tracker"] = self.tracker
        return out


def guarding_for(
    profile: RobotProfile,
    *,
    speed_limit: float = math.inf,
    wheel_base: float | None = None,
    max_wheel_speed: float | None = None,
) -> Guarding:
    """The avoidance of a run with ``profile``.

    Args:
        profile: the robot profile.
        speed_limit: m/s, the robot's own limit (a scene's ``max_speed``); the run's is the
            smaller of it and the profile's ``max_speed``.
        wheel_base: metres: a differential drive (the tracker's parameters are built);
            None: a holonomic base or none.
        max_wheel_speed: m/s, the drive's wheel limit (default: the run's speed limit).
    """
    limit = min(float(speed_limit), profile.limits.max_speed)
    if not math.isfinite(limit):
        message = (
            f"robot profile {profile.name!r} sets no speed limit: the run needs one "
            "(a scene's max_speed or the profile's limits.max_speed)"
        )
        raise ValueError(message)
    guard = SafetyLayer(profile) if profile.safety.enabled else None
    mapping = (
        None
        if profile.footprint.is_reference_circle(profile.reference_radius)
        else FootprintPoints(profile)
    )
    tracker = None
    if wheel_base is not None:
        from robot.tracker import TrackerParams

        wheels = limit if max_wheel_speed is None else min(max_wheel_speed, limit)
        braking = profile.limits.emergency_deceleration
        tracker = (
            TrackerParams(wheel_base=wheel_base, max_wheel_speed=wheels, max_wheel_accel=braking)
            if guard is not None and math.isfinite(braking)
            else TrackerParams(wheel_base=wheel_base, max_wheel_speed=wheels)
        )
    return Guarding(
        profile=profile, speed_limit=limit, guard=guard, model_points=mapping, tracker=tracker
    )


def needs_outline(profile: RobotProfile, scene: Scene) -> bool:
    """Whether exact obstacles need their outlines for this footprint: it is not the
    scene's circle about the rotation centre (whose nearest points the oracle gives)."""
    fp = profile.footprint
    return profile.safety.enabled and not (
        fp.shape == "circle"
        and fp.rotation_centre == (0.0, 0.0)
        and math.isclose(fp.radius, scene.robot.radius)
    )


class OutlinePerceiver:
    """An exact perceiver (the oracle) whose report carries the guard's points for a
    footprint: every obstacle's outline within reach of ``footprint`` (a mesh's
    cross-section), nearest first, built by the one function every source uses
    (:class:`wallguard.runtime.guard_points.SceneOutlines`), in
    ``Perceived.guard_points_world``, which the loop hands the guard.

    An :class:`~wallguard.runtime.perceivers.OraclePerceiver` fills
    ``guard_points_world`` itself (the same function, with its own footprint): those
    points are passed on as they are.
    """

    def __init__(
        self,
        perceiver: Any,
        scene: Scene,
        true_pose: Any,
        *,
        spacing: float = OUTLINE_SPACING,
        reach: float = OUTLINE_RANGE,
        footprint: Any = None,
    ) -> None:
        from wallguard.runtime.guard_points import GuardPointParams, SceneOutlines

        self.perceiver = perceiver
        self.true_pose = true_pose
        self.footprint = footprint
        self.outlines = SceneOutlines(scene, GuardPointParams(spacing=spacing, reach=reach))

    def perceive(self, frame: Frame, pose: Pose) -> Perceived:
        perceived = self.perceiver.perceive(frame, pose)
        points = perceived.guard_points_world
        if points is None:  # an oracle of its own, not OraclePerceiver
            seen_from = self.true_pose() if self.true_pose is not None else pose
            t = frame.timestamp - float(getattr(self.perceiver, "time_offset", 0.0))
            points = self.outlines.guard_points(t, seen_from, pose, self.footprint).points
        return replace(perceived, guard_points_world=points)


def footprint_clearances(
    scene: Scene, profile: RobotProfile, poses: FloatArray, times: FloatArray
) -> FloatArray:
    """(T,) metres: the smallest signed clearance between the profile's footprint at each of
    ``poses`` ((T, 3) x, y, theta) at ``times`` ((T,) s) and the scene's obstacles and
    drop-offs; negative on contact; NaN without any. Points and circles are exact; boxes
    and drop-off openings through their outlines every 5 mm, meshes through their
    cross-section between the floor and :data:`datasets.sections.SECTION_TOP` sampled
    every 5 mm (:func:`wallguard.runtime.guard_points.scene_outline`): a corner between two
    samples of a straight edge is off by at most 2.5 mm."""
    from interfaces.scene import CircleObstacle, PointObstacle
    from wallguard.runtime.guard_points import scene_outline

    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    out = np.full(len(poses), np.nan)
    count = len(scene.obstacles) + len(scene.dropoffs)
    if count == 0 or len(poses) == 0:
        return out
    fp = profile.footprint
    rows, radii, speeds = [], [], []
    for o in scene.obstacles:
        if isinstance(o, (PointObstacle, CircleObstacle)):
            rows.append(o.position if isinstance(o, PointObstacle) else o.center)
            radii.append(o.radius if isinstance(o, CircleObstacle) else 0.0)
            speeds.append(o.velocity)
    pts, owner, owner_velocity = scene_outline(scene, CLEARANCE_SPACING)
    exact = np.array(
        [isinstance(o, (PointObstacle, CircleObstacle)) for o in scene.obstacles]
        + [False] * len(scene.dropoffs),
        dtype=bool,
    )
    keep = ~exact[owner]
    points = np.concatenate([np.asarray(rows, dtype=np.float64).reshape(-1, 2), pts[keep]])
    velocity = np.concatenate(
        [np.asarray(speeds, dtype=np.float64).reshape(-1, 2), owner_velocity[keep]]
    )
    grow = np.concatenate([np.asarray(radii, dtype=np.float64), np.zeros(int(keep.sum()))])
    if len(points) == 0:
        return out
    from wallguard.runtime.geometry_kernels import footprint_min_distances

    centre = fp.centre_base
    footprint_min_distances(
        np.ascontiguousarray(poses),
        np.ascontiguousarray(times),
        np.ascontiguousarray(points),
        np.ascontiguousarray(velocity),
        np.ascontiguousarray(grow),
        fp.shape != "circle",
        float(fp.radius),
        fp.length / 2.0,
        fp.width / 2.0,
        float(centre[0]),
        float(centre[1]),
        out,
    )
    return out


def _signed_distance(footprint: Any, poses: FloatArray, points: FloatArray) -> FloatArray:
    """(T, N) metres from the footprint at each of ``poses`` (T, 3) to ``points`` (T, N, 2)
    (negative inside): the exact signed distance of a circle or a rectangle."""
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    dx = points[:, :, 0] - poses[:, None, 0]
    dy = points[:, :, 1] - poses[:, None, 1]
    centre = footprint.centre_base
    lx = c * dx + s * dy - centre[0]
    ly = -s * dx + c * dy - centre[1]
    if footprint.shape == "circle":
        return np.asarray(np.hypot(lx, ly) - footprint.radius)
    qx = np.abs(lx) - footprint.length / 2.0
    qy = np.abs(ly) - footprint.width / 2.0
    outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
    inside = np.minimum(np.maximum(qx, qy), 0.0)
    return np.asarray(outside + inside)


__all__ = [
    "DEFAULT_PROFILE",
    "OUTLINE_RANGE",
    "OUTLINE_SPACING",
    "FootprintPoints",
    "Guarding",
    "OutlinePerceiver",
    "footprint_clearances",
    "guarding_for",
    "needs_outline",
    "resolve_profile",
]
