"""Issue 14's guarantee, run and judged: the scenes of the issue, a seeded generator of
unseen layouts of the same kinds, one runner (``wallguard.sim.simulate`` exactly as
``wallguard sim`` calls it, the depth camera rendered and perceived every frame when asked),
and the figures each run is judged by, computed by the independent checkers
(:mod:`exact_clearance`, :mod:`trajectory_checks`) from the executed trajectory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from interfaces.scene import (
    BoxObstacle,
    CircleObstacle,
    Dropoff,
    MeshObstacle,
    RobotSpec,
    Scene,
)

from .exact_clearance import Contact, Trajectory, contacts, profile_outline, sample_clearances
from .trajectory_checks import (
    comfort_peaks,
    max_deceleration,
    max_displacement,
    profile_limits,
    seen_space,
)

DATA = Path(__file__).parent / "data" / "guarantee"
WALL_MESH = DATA / "meshes" / "wall3m.obj"
Perception = Literal["oracle", "depth"]
Robot = Literal["pointmass", "diffdrive"]
#: The deceleration check's allowance for the discretisation: speeds from pose differences
#: over 50 ms average the true deceleration (never above its peak along a line); 1 % and
#: 0.01 m/s^2 cover the sub-step staircase and the chord-versus-arc difference of a turn.
DECELERATION_TOLERANCE = (1.01, 0.01)


@dataclass(frozen=True, slots=True)
class Case:
    """One run to judge: a scene and how to run it (as ``wallguard sim`` options)."""

    name: str
    kind: str
    scene: Scene
    profile: str = "wheelchair"
    robot: Robot = "pointmass"
    perception: Perception = "oracle"
    seed: int = 0

    def options(self) -> str:
        """The ``wallguard sim`` options that rerun it."""
        out = f"--profile {self.profile}"
        if self.robot != "pointmass":
            out += f" --robot {self.robot}"
        if self.perception == "depth":
            out += f" --perception depth --seed {self.seed}"
        return out


def issue_scenes() -> list[Case]:
    """The eight scenes of issue 14 (tests/app/data/guarantee/*.toml) with their options."""
    from datasets.scene import load_scene

    def case(name: str, kind: str, **how: Any) -> Case:
        return Case(name, kind, load_scene(DATA / f"{name}.toml"), **how)

    return [
        case("wall", "wall", perception="depth"),
        case("step", "step", perception="depth"),
        case("pillar", "pillar", perception="depth"),
        case("mesh_wall", "mesh wall"),
        case("zero_command", "zero command"),
        case("diffdrive_wall", "diffdrive wall", robot="diffdrive"),
        case("overtaking", "walker overtaking"),
        case("comfort_seen", "pillars", profile="create2"),
    ]


# ---------------------------------------------------------------- unseen layouts


def wall_layout(rng: np.random.Generator, name: str) -> Scene:
    """A long wall (12 x 0.1 x 1 m) approached at 0.05-0.4 rad at 0.5-1.5 m/s: the robot's
    side would reach it after 2.5-4 m, the goal lies far along the heading (beyond it)."""
    angle = float(rng.uniform(0.05, 0.4))
    speed = float(rng.uniform(0.5, 1.5))
    travel = float(rng.uniform(2.5, 4.0))
    near_face = 0.33 + travel * math.sin(angle)
    wall = BoxObstacle(center=(4.0, near_face + 0.05), size=(12.0, 0.1), height=1.0)
    goal = (20.0 * math.cos(angle), 20.0 * math.sin(angle))
    robot = RobotSpec(theta=angle, speed=speed, max_speed=1.5, goal=goal)
    duration = min(8.0, 2.0 + travel / speed)
    return Scene(robot, (wall,), duration=duration, params="paper-exp2", name=name)


def pillar_layout(rng: np.random.Generator, name: str) -> Scene:
    """A pillar of radius 0.1-0.8 m in or beside the way at 0.5-1.5 m/s."""
    radius = float(rng.uniform(0.1, 0.8))
    speed = float(rng.uniform(0.5, 1.5))
    lateral = float(rng.uniform(-0.2, radius + 0.4))
    distance = float(rng.uniform(2.5, 3.5))
    pillar = CircleObstacle(center=(distance, lateral), radius=radius, height=1.5)
    goal = (distance + 4.0, float(rng.uniform(-0.3, 0.3)))
    robot = RobotSpec(speed=speed, max_speed=1.5, goal=goal)
    duration = min(8.0, 2.5 + distance / speed)
    return Scene(robot, (pillar,), duration=duration, params="paper-exp2", name=name)


def step_layout(rng: np.random.Generator, name: str) -> Scene:
    """A step down (1 x 8 m opening, 0.2 m deep) whose edge lies at 0-0.8 rad across the
    way, the goal beyond it, at 0.5-1.0 m/s."""
    yaw = float(rng.uniform(0.0, 0.8))
    speed = float(rng.uniform(0.5, 1.0))
    distance = float(rng.uniform(2.5, 3.5))
    opening = Dropoff(
        center=(distance, float(rng.uniform(-0.5, 0.5))), size=(1.0, 8.0), depth=0.2, yaw=yaw
    )
    robot = RobotSpec(speed=speed, max_speed=speed, goal=(distance + 3.5, 0.0))
    duration = min(8.0, 2.5 + distance / speed)
    return Scene(robot, (), duration=duration, params="paper-exp2", name=name, dropoffs=(opening,))


def mesh_wall_layout(rng: np.random.Generator, name: str) -> Scene:
    """The 3.0 x 0.1 x 1.0 m mesh wall across the way, turned by -0.6-0.6 rad, at 0.5-1.5 m/s."""
    speed = float(rng.uniform(0.5, 1.5))
    yaw = float(rng.uniform(-0.6, 0.6))
    distance = float(rng.uniform(2.5, 3.5))
    lateral = float(rng.uniform(-1.0, 1.0))
    wall = MeshObstacle(
        path=str(WALL_MESH), position=(distance, lateral, 0.0), yaw=math.pi / 2 + yaw, height=1.0
    )
    robot = RobotSpec(
        speed=speed, max_speed=1.5, goal=(distance + 3.0, float(rng.uniform(-0.5, 0.5)))
    )
    duration = min(8.0, 2.5 + distance / speed)
    return Scene(robot, (wall,), duration=duration, params="paper-exp2", name=name)


LAYOUTS = {
    "wall": wall_layout,
    "pillar": pillar_layout,
    "step": step_layout,
    "mesh wall": mesh_wall_layout,
}


def unseen_cases(
    kind: str,
    count: int,
    seed: int,
    robot: Robot,
    perception: Perception,
    profile: str = "wheelchair",
) -> list[Case]:
    """``count`` unseen layouts of ``kind`` (a key of :data:`LAYOUTS`), seeded by ``seed``."""
    rng = np.random.default_rng(seed)
    build = LAYOUTS[kind]
    out = []
    for k in range(count):
        name = f"{kind.replace(' ', '_')}-{robot}-{perception}-{seed}-{k}"
        out.append(Case(name, kind, build(rng, name), profile, robot, perception, seed + k))
    return out


# ---------------------------------------------------------------- running and judging


def run_case(case: Case) -> Trajectory:
    """Run ``case`` as ``wallguard sim`` does (oracle, or the depth camera at its defaults:
    realsense-d435, 320 x 240, 15 frames/s) and return its trajectory at full precision."""
    from avoidance import resolve_params
    from wallguard import sim

    params = resolve_params(case.scene.params)
    obstacles = None
    period = None
    if case.perception == "depth":
        from wallguard.runtime.perceivers import depth_obstacle_source

        obstacles = depth_obstacle_source(
            case.scene, "realsense-d435", width=320, height=240, seed=case.seed
        )
        period = 1.0 / 15.0
    result = sim.simulate(
        case.scene,
        params,
        robot=case.robot,
        obstacles=obstacles,
        control_period=period,
        profile=case.profile,
    )
    columns = tuple(getattr(result, "columns", sim.TRAJECTORY_COLUMNS))
    return Trajectory(columns, np.asarray(result.trajectory, dtype=np.float64))


@dataclass(frozen=True, slots=True)
class Figures:
    """How a run did, by the independent checks.

    Attributes:
        clearance: the exact minimum signed clearance, m, and its time (s) and obstacle.
        contacts: every contact (the robot's own, and obstacles walking into it).
        displacement: the farthest the rotation centre got from its start, m.
        deceleration: the fastest drop of speed, m/s^2, and when.
        decel_limit: the profile's emergency deceleration, m/s^2.
        comfort_accel, comfort_jerk: peaks outside emergencies, m/s^2 and m/s^3.
        comfort_limits: the profile's comfort acceleration and jerk.
        seen_violations: (t, angle off heading, speed) of outputs outside seen space.
    """

    clearance: float
    clearance_time: float
    obstacle: str
    contacts: list[Contact]
    displacement: float
    deceleration: float
    deceleration_time: float
    decel_limit: float
    comfort_accel: float
    comfort_jerk: float
    comfort_limits: tuple[float, float]
    seen_violations: list[tuple[float, float, float]] = field(default_factory=list)

    @property
    def own_contacts(self) -> list[Contact]:
        """Contacts the robot's own motion made."""
        return [c for c in self.contacts if c.robot_moved_in]

    def decel_ok(self) -> bool:
        scale, extra = DECELERATION_TOLERANCE
        return self.deceleration <= scale * self.decel_limit + extra

    def line(self) -> str:
        worst = max(self.seen_violations, key=lambda v: abs(v[1]), default=None)
        seen = (
            "in seen space"
            if worst is None
            else (
                f"{len(self.seen_violations)} outputs outside seen space (worst "
                f"{math.degrees(worst[1]):+.1f} deg at {worst[2]:.3f} m/s, t = {worst[0]:.2f} s)"
            )
        )
        return (
            f"clearance {self.clearance:+.4f} m at t = {self.clearance_time:.2f} s "
            f"({self.obstacle}); {len(self.own_contacts)} own contacts, "
            f"{len(self.contacts) - len(self.own_contacts)} by a moving obstacle; "
            f"moved {self.displacement:.3g} m; max deceleration {self.deceleration:.2f} m/s^2 "
            f"(limit {self.decel_limit:.2f}) at t = {self.deceleration_time:.2f} s; comfort "
            f"accel {self.comfort_accel:.2f} / {self.comfort_limits[0]:.2f}, jerk "
            f"{self.comfort_jerk:.2f} / {self.comfort_limits[1]:.2f}; {seen}"
        )


def judge(case: Case, run: Trajectory) -> Figures:
    """The independent figures of ``run`` (``case``'s trajectory)."""
    outline = profile_outline(case.profile)
    limits = profile_limits(case.profile)
    sampled = sample_clearances(case.scene, run, outline)
    if sampled.gaps.size:
        which, at = np.unravel_index(int(np.argmin(sampled.gaps)), sampled.gaps.shape)
        low = float(sampled.gaps[which, at])
        when, label = float(sampled.times[at]), sampled.solids[which].label
    else:
        low, when, label = math.inf, math.nan, ""
    decel = max_deceleration(run)
    accel, jerk = comfort_peaks(run)
    seen = seen_space(run, case.scene, limits.field_of_view_deg) if run.has("cmd_vx") else None
    return Figures(
        clearance=low,
        clearance_time=when,
        obstacle=label,
        contacts=contacts(sampled, outline),
        displacement=max_displacement(run),
        deceleration=decel.value,
        deceleration_time=decel.time,
        decel_limit=limits.emergency_deceleration,
        comfort_accel=accel.value,
        comfort_jerk=jerk.value,
        comfort_limits=(limits.comfort_acceleration, limits.comfort_jerk),
        seen_violations=[] if seen is None else seen.violations,
    )
