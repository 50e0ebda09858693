"""Assembling a live or simulated run from its specifications (``wallguard live``).

``--sensor realsense[:SERIAL|:FILE.bag] | bag:FILE | seq:DIR | synthetic:SCENE`` and
``--robot create2:PORT | emulator | sim`` become a frame source, a robot back-end, a
perceiver and an operator around one :class:`wallguard.runtime.loop.Loop`. The same assembly on
a :class:`~wallguard.runtime.loop.VirtualClock` is a closed-loop simulation with perception in
the loop (:func:`simulate_perceived`).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from interfaces.errors import WallGuardError

if TYPE_CHECKING:
    from avoidance import ImpedanceParams
    from interfaces.scene import Scene
    from interfaces.sensor import SensorDescription
    from wallguard.runtime.loop import Clock, LoopParams, RunReport, Sink, Tick
    from wallguard.runtime.operators import Operator

Pose = tuple[float, float, float]
PerceptionMode = Literal["depth", "oracle"]


def _loop_params() -> LoopParams:
    from wallguard.runtime.loop import LoopParams

    return LoopParams()


class SessionError(WallGuardError, ValueError):
    """A ``--sensor`` / ``--robot`` specification that cannot be used."""


SENSOR_HELP = (
    "realsense[:SERIAL|:FILE.bag] | bag:FILE | seq:DIR | synthetic:SCENE, each optionally "
    "followed by @SENSOR.toml (its own sensor file: mount and limits; for synthetic, the "
    "camera preset or file); repeat --sensor for several sensors"
)
ROBOT_HELP = "create2:PORT | emulator | sim"


@dataclass(frozen=True, slots=True)
class SensorSpec:
    """A parsed ``--sensor``: ``kind`` in realsense / bag / seq / synthetic, its argument,
    and its own sensor file (``...@front.toml``: mount and limits; for a synthetic sensor
    the camera preset or file), "" for the session's default."""

    kind: Literal["realsense", "bag", "seq", "synthetic"]
    argument: str = ""
    sensor_file: str = ""

    @classmethod
    def parse(cls, text: str) -> SensorSpec:
        body, at, sensor_file = text.rpartition("@")
        if not at or ("/" in sensor_file and not sensor_file.endswith(".toml")):
            body, sensor_file = text, ""
        elif not sensor_file:
            message = (
                f"--sensor {text!r}: nothing after '@' (expected @SENSOR.toml or a preset name)"
            )
            raise SessionError(message)
        kind, _, argument = body.partition(":")
        kind = kind.strip().lower()
        if kind == "realsense":
            return cls("realsense", argument, sensor_file)
        if kind in ("bag", "seq", "synthetic"):
            if not argument:
                message = f"--sensor {text!r}: {kind} needs an argument ({kind}:...); expected {SENSOR_HELP}"
                raise SessionError(message)
            return cls(kind, argument, sensor_file)  # type: ignore[arg-type]
        message = f"--sensor {text!r}: unknown sensor kind {kind!r}; expected {SENSOR_HELP}"
        raise SessionError(message)


@dataclass(frozen=True, slots=True)
class RobotBackendSpec:
    """A parsed ``--robot``: ``kind`` in create2 / emulator / sim, and the port."""

    kind: Literal["create2", "emulator", "sim"]
    port: str = ""

    @classmethod
    def parse(cls, text: str) -> RobotBackendSpec:
        kind, _, argument = text.partition(":")
        kind = kind.strip().lower()
        if kind == "create2":
            if not argument:
                message = f"--robot {text!r}: create2 needs the serial port (create2:/dev/ttyUSB0)"
                raise SessionError(message)
            return cls("create2", argument)
        if kind in ("emulator", "sim"):
            if argument:
                message = f"--robot {text!r}: {kind} takes no argument"
                raise SessionError(message)
            return cls(kind)  # type: ignore[arg-type]
        message = f"--robot {text!r}: unknown robot {kind!r}; expected {ROBOT_HELP}"
        raise SessionError(message)


@dataclass(frozen=True, slots=True)
class SessionOptions:
    """Everything a session needs besides the specifications.

    Attributes:
        params: the impedance model.
        nominal: the ``--nominal`` operator specification (None: the scene's own motion
            for synthetic runs, arrow keys otherwise).
        perception: "depth" (the perception pipeline) or "oracle" (the scene's exact
            obstacles; synthetic scenes only).
        camera: the synthetic camera's sensor preset or file.
        width, height: synthetic render resolution.
        rate: synthetic frames per second.
        noise: the synthetic camera's noise model on or off.
        seed: the noise's seed.
        sensor_file: a sensor description (mount, limits) for realsense / bag / seq.
        perception_params: ``perception.PerceptionParams`` or None for the defaults.
        loop: the loop's settings (speed limit, stall timeout).
        stall_at, stall_for: fault injection of the synthetic sensor, seconds.
        replay_speed: bag / seq replay speed (1 = real time).
        virtual_time: run a simulated robot on a virtual clock (as fast as it goes).
        profile: the robot profile (a profile, a shipped name or a TOML file; None: the
            scene's ``[robot] profile``, else ``create2``): the run's avoidance is built
            from it (:func:`wallguard.runtime.guarding.guarding_for`).
    """

    params: ImpedanceParams
    nominal: str | None = None
    perception: PerceptionMode = "depth"
    camera: str = "realsense-d435"
    width: int = 320
    height: int = 240
    rate: float = 15.0
    noise: bool = True
    seed: int = 0
    sensor_file: Path | None = None
    perception_params: Any = None
    loop: LoopParams = field(default_factory=_loop_params)
    stall_at: float | None = None
    stall_for: float = math.inf
    replay_speed: float = 1.0
    virtual_time: bool = False
    profile: Any = None


class Session:
    """A source, a robot and a loop, ready to :meth:`run`; close it in a ``finally``.

    ``scene`` replaces loading ``synthetic:SCENE`` from a file (a scene built in code).
    ``sensor`` may be several specifications (a forward camera and a rear scanner, each
    with its own mount): their frames are merged (:class:`~wallguard.runtime.multisensor.
    MergedSource`) and perceived by one ``MultiSensorPerceiver``; :attr:`seen_sectors` is
    the union of what they see.
    """

    def __init__(
        self,
        sensor: SensorSpec | Sequence[SensorSpec],
        robot: RobotBackendSpec,
        options: SessionOptions,
        *,
        scene: Scene | None = None,
        clock: Clock | None = None,
        sinks: list[Sink] | None = None,
    ) -> None:
        from wallguard.runtime.loop import Loop, VirtualClock
        from wallguard.runtime.perceivers import PipelinePerceiver

        self.sensor_specs: tuple[SensorSpec, ...] = (
            (sensor,) if isinstance(sensor, SensorSpec) else tuple(sensor)
        )
        if not self.sensor_specs:
            message = "a session needs at least one --sensor"
            raise SessionError(message)
        sensor = self.sensor_spec = self.sensor_specs[0]
        scenes = {s.argument for s in self.sensor_specs if s.kind == "synthetic"}
        if len(scenes) > 1 or (scenes and sensor.kind != "synthetic"):
            message = f"--sensor: synthetic sensors must all render one scene and come first, got {sorted(scenes)}"
            raise SessionError(message)
        if len(self.sensor_specs) > 1 and options.virtual_time:
            message = "several --sensor run in real time only (not with a virtual clock)"
            raise SessionError(message)
        self.sensors: list[SensorDescription | None] = []
        self.robot_spec = robot
        self.options = options
        self.scene: Scene | None = None
        self.emulator: Any = None
        self._closers: list[Callable[[], None]] = []
        if options.virtual_time and robot.kind != "sim":
            message = "virtual time needs --robot sim (a real or emulated robot runs in real time)"
            raise SessionError(message)
        if options.virtual_time and sensor.kind != "synthetic":
            message = "virtual time needs --sensor synthetic:SCENE"
            raise SessionError(message)
        from wallguard.runtime.loop import RealClock

        self.clock: Clock = (
            clock
            if clock is not None
            else (VirtualClock() if options.virtual_time else RealClock())
        )
        if sensor.kind == "synthetic":
            from datasets.scene import load_scene

            self.scene = scene if scene is not None else load_scene(sensor.argument)
        if options.perception == "oracle" and self.scene is None:
            message = "--perception oracle needs --sensor synthetic:SCENE (the exact obstacles come from the scene)"
            raise SessionError(message)
        from wallguard.runs import DEFAULT_WHEEL_BASE
        from wallguard.runs import wheel_base as drive_wheel_base
        from wallguard.runtime.guarding import guarding_for, resolve_profile

        self.profile = resolve_profile(options.profile, self.scene)
        wheel_base = (
            drive_wheel_base(self.scene, self.profile)
            if self.scene is not None
            else DEFAULT_WHEEL_BASE
        )
        self.guarding = guarding_for(
            self.profile, speed_limit=options.loop.speed_limit, wheel_base=wheel_base
        )
        try:
            self.robot = self._robot()
            self._closers.append(self.robot.close)
            self.source, sensor_description = self._source()
            self._closers.insert(0, self.source.close)
            self.perceiver = self._perceiver(sensor_description)
            if isinstance(self.perceiver, PipelinePerceiver):
                self.perceiver.warm_up()  # compile before the robot moves, not on its first frame
            self.operator = self._operator()
            self._closers.insert(0, self.operator.close)
            self.loop = Loop(
                self.perceiver,
                options.params,
                self.operator,
                self.robot,
                settings=self.guarding.loop_settings(options.loop),
                sinks=sinks or [],
                seen_sectors=self.seen_sectors,
                virtual_time=options.virtual_time,
                **self.guarding.loop_arguments(),
            )
        except BaseException:
            self.close()
            raise

    # -- assembly ------------------------------------------------------------------------

    def _start_pose(self) -> Pose:
        if self.scene is not None:
            r = self.scene.robot
            return (r.x, r.y, r.theta)
        return (0.0, 0.0, 0.0)

    def _robot(self) -> Any:
        from wallguard.runtime.robot_backends import create2_on_port, emulated_create2

        spec = self.robot_spec
        pose = self._start_pose()
        if spec.kind == "sim":
            # the one simulated robot (wallguard.runs.make_backend): a differential drive
            # with the profile's drive limits, its wheels and braking the tracker's
            from wallguard.runs import make_backend

            return make_backend(
                self.scene,
                self.profile,
                "diffdrive",
                guarding=self.guarding,
                speed_limit=self.guarding.speed_limit,
                start_time=self.clock.now(),
            ).robot
        if spec.kind == "emulator":
            robot, self.emulator = emulated_create2(self.scene, pose=pose)
            return robot
        return create2_on_port(spec.port, initial_pose=pose)

    def true_pose(self, t: float) -> Pose:
        """Where the robot really is at clock time ``t`` (what the renderer draws from)."""
        self.robot.advance(t)
        return self.robot.true_pose()

    def _sensor_template(self) -> SensorDescription | None:
        from interfaces.sensor import SensorDescription

        if self.options.sensor_file is None:
            return None
        return SensorDescription.load(self.options.sensor_file)

    def _source(self) -> tuple[Any, SensorDescription | None]:
        """The run's frame source and its sensor (None for several: their frames say)."""
        if len(self.sensor_specs) == 1:
            source, description = self._source_for(self.sensor_spec)
            self.sensors = [description]
            return source, description
        from wallguard.runtime.multisensor import MergedSource, unique_names

        sources: list[Any] = []
        descriptions: list[SensorDescription | None] = []
        try:
            for spec in self.sensor_specs:
                source, description = self._source_for(spec)
                sources.append(source)
                descriptions.append(description)
        except BaseException:
            for source in sources:
                with contextlib.suppress(Exception):
                    source.close()
            raise
        self.sensors = unique_names(descriptions)
        self._several_sensors = True
        return MergedSource(sources, self.sensors), None

    @property
    def seen_sectors(self) -> Any:
        """(S, 2) radians, robot base frame: what the sensors see together, for the safety
        layer's ``SafetyRequest.seen_sectors`` (None when no sensor's geometry is known)."""
        from wallguard.runtime.multisensor import seen_sectors

        return seen_sectors(self.sensors)

    def _source_for(self, spec: SensorSpec) -> tuple[Any, SensorDescription | None]:
        from interfaces.sensor import SensorDescription
        from wallguard.runtime.frame_sources import (
            RealSenseSource,
            ReplaySource,
            SceneCamera,
            SyntheticSource,
            TickFrames,
        )

        o = self.options
        if spec.sensor_file:
            o = replace(
                o,
                camera=spec.sensor_file if spec.kind == "synthetic" else o.camera,
                sensor_file=Path(spec.sensor_file) if spec.kind != "synthetic" else o.sensor_file,
            )
        if spec.kind == "synthetic":
            assert self.scene is not None
            renderer: Any
            if o.perception == "oracle":
                renderer = TickFrames()
            else:
                renderer = SceneCamera(
                    self.scene, o.camera, width=o.width, height=o.height, noise=o.noise, seed=o.seed
                )
            source = SyntheticSource(
                renderer,
                self.clock,
                self.true_pose,
                rate=o.rate,
                stall_at=o.stall_at,
                stall_for=o.stall_for,
            )
            return source, getattr(renderer, "sensor", None)
        if spec.kind == "realsense":
            argument = spec.argument
            template = SensorDescription.load(o.sensor_file) if o.sensor_file else None
            if argument.endswith((".bag", ".db3")):
                path = Path(argument)
                if not path.is_file():
                    message = f"RealSense recording not found: {argument!r}"
                    raise FileNotFoundError(message)
                import pyrealsense2 as rs

                def from_file() -> Any:
                    cfg = rs.config()
                    cfg.enable_device_from_file(str(path), repeat_playback=False)
                    return cfg

                rs_source = RealSenseSource(
                    config=from_file, template=template, clock=self.clock, real_time=True
                )
            else:
                rs_source = RealSenseSource(
                    serial=argument or None, template=template, clock=self.clock
                )
            return rs_source, rs_source.sensor
        # bag:FILE / seq:DIR through the datasets readers, at the recording's pace
        from datasets.factory import open_source

        path = Path(spec.argument)
        if not path.exists():
            message = f"--sensor {spec.kind}:{spec.argument}: not found"
            raise FileNotFoundError(message)
        reader = (
            open_source(str(path), sensor=o.sensor_file)
            if o.sensor_file
            else open_source(str(path))
        )
        sensor = reader.sensor
        self._several_sensors = (
            getattr(self, "_several_sensors", False) or len(getattr(reader, "sensors", {})) > 1
        )
        return ReplaySource(
            iter(reader), self.clock, speed=o.replay_speed, on_close=reader.close
        ), sensor

    def _perceiver(self, sensor: SensorDescription | None) -> Any:
        from wallguard.runtime.frame_sources import SourceError
        from wallguard.runtime.perceivers import (
            MultiSensorPerceiver,
            OraclePerceiver,
            PipelinePerceiver,
        )

        footprint = self.profile.footprint
        if self.options.perception == "oracle":
            assert self.scene is not None
            # every obstacle's outline within reach of the footprint: the guard's points
            return OraclePerceiver(self.scene, self.robot.true_pose, footprint=footprint)
        if getattr(self, "_several_sensors", False):
            # e.g. front and rear scanners; each known sensor's pipeline is built and
            # compiled now, not on its first frame while the robot moves
            multi = MultiSensorPerceiver(self.options.perception_params, footprint=footprint)
            for known in self.sensors:
                if known is not None:
                    pipeline = PipelinePerceiver.for_sensor(
                        known, self.options.perception_params, footprint=footprint
                    )
                    pipeline.warm_up()
                    multi._perceivers[MultiSensorPerceiver.key(known)] = pipeline
            return multi
        if sensor is None:
            message = f"--sensor {self.sensor_spec.kind}:{self.sensor_spec.argument}: the source has no sensor description"
            raise SourceError(message)
        return PipelinePerceiver.for_sensor(
            sensor, self.options.perception_params, footprint=footprint
        )

    def _operator(self) -> Operator:
        from wallguard.runtime.operators import operator_from_spec

        spec = self.options.nominal
        if spec is None:
            spec = "scene" if self.scene is not None else "keys"
        return operator_from_spec(spec, self.scene)

    # -- running -------------------------------------------------------------------------

    def run(
        self,
        duration: float = math.inf,
        *,
        on_tick: Callable[[Tick], None] | None = None,
        on_event: Callable[[str, float], None] | None = None,
    ) -> RunReport:
        from wallguard.runtime.loop import run_live

        return run_live(
            self.loop,
            self.source,
            self.clock,
            duration=duration,
            on_tick=on_tick,
            on_event=on_event,
        )

    def close(self) -> None:
        """Stop everything: the source, the operator's terminal, and the robot (left in
        Passive); every closer runs even if one fails."""
        errors: list[BaseException] = []
        while self._closers:
            closer = self._closers.pop(0)
            try:
                closer()
            except Exception as exc:
                errors.append(exc)
        if errors:
            raise errors[0]

    def __enter__(self) -> Session:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(slots=True)
class ClosedLoopResult:
    """A perception-in-the-loop simulation (see :func:`simulate_perceived`).

    Attributes:
        ticks: every tick of the loop.
        report: how the run ended.
        summary: the one summary schema of simulated runs (docs/simulation.md).
    """

    ticks: list[Tick]
    report: RunReport
    summary: dict[str, Any]


def closed_loop_summary(
    scene: Scene,
    ticks: list[Tick],
    report: RunReport,
    *,
    perception: str = "depth",
    control_period: float | None = None,
    speed_limit: float | None = None,
    profile: Any = None,
    guard: Any = None,
) -> dict[str, Any]:
    """The run's summary in the one schema of every run (:func:`wallguard.runs.summarise`,
    docs/outputs.md) from its ticks: the true poses (the executed motion, with the
    clearance of ``profile``'s footprint: a profile, a name or None for the scene's), the
    commanded velocities, forces, commands and emergencies."""
    import numpy as np

    from wallguard.runs import (
        goal_reached,
        run_details,
        strict_json,
        summarise,
        trajectory_from_ticks,
    )
    from wallguard.runtime.guarding import resolve_profile
    from wallguard.sim import nominal_velocity

    r = scene.robot
    chosen = resolve_profile(profile, scene)
    start = np.array([r.x, r.y])
    details = run_details(
        ticks,
        robot="diffdrive",
        perception=perception,
        control_period=control_period if control_period is not None else scene.dt,
        substep=None,
        limit=speed_limit if speed_limit is not None else r.max_speed,
        requested=nominal_velocity(scene, start),
        end=report.reason,
        # a guard that acted says so in its ticks (a live run's summary reads them so)
        guard=guard
        if guard is not None or not any(t.guard_reason != "off" for t in ticks)
        else True,
        profile=chosen.name,
    )
    velocities = np.array([t.velocity for t in ticks], dtype=np.float64).reshape(-1, 2)
    trajectory = trajectory_from_ticks(scene, chosen, ticks, velocities)
    reached, time_to_goal = goal_reached(scene, trajectory)
    summary = summarise(trajectory, scene, reached, time_to_goal, ticks)
    summary.update(details)
    return strict_json(summary)  # type: ignore[no-any-return]


def simulate_perceived(
    scene: Scene,
    params: ImpedanceParams,
    *,
    perception: PerceptionMode = "depth",
    camera: str = "realsense-d435",
    width: int = 160,
    height: int = 120,
    rate: float = 15.0,
    noise: bool = True,
    seed: int = 0,
    duration: float | None = None,
    speed_limit: float = 0.5,
    perception_params: Any = None,
    profile: Any = None,
) -> ClosedLoopResult:
    """The scene on a virtual clock with the camera rendered at the simulated robot's pose
    and perception in the loop (or the exact obstacles), a differential-drive robot
    tracking the corrected velocity (eqs. 11-13); stops at the goal. ``profile``: the
    robot profile (None: the scene's, else ``create2``; ``"paper"``: the model alone)."""
    from wallguard.runtime.loop import LoopParams

    options = SessionOptions(
        params=params,
        nominal="scene",
        perception=perception,
        camera=camera,
        width=width,
        height=height,
        rate=rate,
        noise=noise,
        seed=seed,
        perception_params=perception_params,
        loop=LoopParams(
            speed_limit=min(speed_limit, scene.robot.max_speed), frame_period=1.0 / rate
        ),
        virtual_time=True,
        profile=profile,
    )
    ticks: list[Tick] = []
    with Session(
        SensorSpec("synthetic", scene.name or "scene"),
        RobotBackendSpec("sim"),
        options,
        scene=scene,
    ) as session:
        report = session.run(scene.duration if duration is None else duration, on_tick=ticks.append)
        limit = session.loop.settings.speed_limit
        chosen, guard = session.profile, session.guarding.guard
    summary = closed_loop_summary(
        scene,
        ticks,
        report,
        perception=perception,
        control_period=1.0 / rate,
        speed_limit=limit,
        profile=chosen,
        guard=guard,
    )
    return ClosedLoopResult(ticks, report, summary)


__all__ = [
    "ROBOT_HELP",
    "SENSOR_HELP",
    "ClosedLoopResult",
    "RobotBackendSpec",
    "SensorSpec",
    "Session",
    "SessionError",
    "SessionOptions",
    "closed_loop_summary",
    "simulate_perceived",
]
