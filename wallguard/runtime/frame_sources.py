"""Frame sources of the loop.

Live sources (:class:`wallguard.runtime.loop.LiveSource`: ``next_frame(timeout)`` waits at most
``timeout`` seconds of the run's clock and returns ``(frame, arrival)`` or None):

* :class:`SyntheticSource`: a scene rendered at the robot's pose at a fixed frame rate
  (``synthetic:SCENE``; on a virtual clock for simulation); a stall can be injected;
* :class:`ReplaySource`: a recording read by ``datasets`` and released at its own pace
  (``bag:FILE``, ``seq:DIR``);
* :class:`RealSenseSource`: an Intel RealSense camera, or a RealSense ``.bag`` played back
  in real time (``realsense[:SERIAL|:FILE.bag]``): a thin adapter of
  :class:`datasets.realsense.RealSenseCamera`, which reads the camera.

Renderers (``frame(pose, t, index) -> Frame``) used by the synthetic source:

* :class:`SceneCamera`: a depth camera at a robot pose, through ``datasets.synthetic.sense_depth``
  (the same ray casting, noise model and quantisation as ``wallguard render``);
* :class:`TickFrames`: no image at all, only a timestamped empty frame (for the oracle
  perceiver, which reads the scene itself).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from datasets.errors import CameraError
from datasets.realsense import RealSenseCamera, default_realsense_template, sensor_from_realsense
from interfaces.errors import WallGuardError
from interfaces.frames import CloudFrame, DepthFrame, Frame
from interfaces.scene import Scene
from interfaces.sensor import Intrinsics, SensorDescription
from wallguard.runtime.loop import Clock

Pose = tuple[float, float, float]


class SourceError(WallGuardError, ValueError):
    """A frame source cannot be opened (bad specification, missing camera or file)."""


# -- renderers ---------------------------------------------------------------------------


def scaled_sensor(
    sensor: SensorDescription, width: int | None, height: int | None
) -> SensorDescription:
    """The sensor with its intrinsics scaled to ``width`` x ``height`` pixels (same field of view)."""
    intr = sensor.intrinsics
    if intr is None or (width is None and height is None):
        return sensor
    w = width if width is not None else round(intr.width * (height or intr.height) / intr.height)
    h = height if height is not None else round(intr.height * w / intr.width)
    sx, sy = w / intr.width, h / intr.height
    scaled = Intrinsics(
        width=int(w),
        height=int(h),
        fx=intr.fx * sx,
        fy=intr.fy * sy,
        cx=(intr.cx + 0.5) * sx - 0.5,
        cy=(intr.cy + 0.5) * sy - 0.5,
    )
    from dataclasses import replace

    return replace(sensor, intrinsics=scaled, name=f"{sensor.name}@{w}x{h}" if sensor.name else "")


class TickFrames:
    """Timestamped empty point clouds: a "sensor" for the oracle perceiver."""

    def __init__(self) -> None:
        self.sensor = SensorDescription(kind="cloud", ground="auto", name="oracle")
        self._empty = np.zeros((0, 3), dtype=np.float32)

    def frame(self, pose: Pose, t: float, index: int) -> Frame:
        return CloudFrame(
            timestamp=t, points=self._empty, sensor=self.sensor, index=index, meta={"pose": pose}
        )


class SceneCamera:
    """Depth frames of a scene seen from a robot pose: ``datasets.render``'s ray caster,
    the sensor preset's noise model, and raw integer depth as a camera delivers it.

    Args:
        scene: what is rendered (its floor and obstacles; moving obstacles at time t).
        sensor: a sensor preset name or TOML file (``datasets/sensors``; its ``[noise]``
            table is the noise model), or a description (then without noise).
        width, height: render at this resolution (intrinsics scaled, same field of view).
        noise: apply the preset's noise model (seeded by ``seed``).
        raw: deliver uint16 depth in the sensor's raw units (``depth_scale`` per metre)
            rather than float32 metres.
    """

    def __init__(
        self,
        scene: Scene,
        sensor: str | Path | SensorDescription = "realsense-d435",
        *,
        width: int | None = None,
        height: int | None = None,
        noise: bool = True,
        seed: int = 0,
        raw: bool = True,
    ) -> None:
        from datasets.render import SceneRenderer
        from datasets.sensor_models import DepthNoise, load_preset
        from interfaces.validation import check_integer
        from wallguard.arguments import MAX_SEED, MAX_SIDE, MIN_SIDE

        for name, side in (("width", width), ("height", height)):
            if side is not None:
                check_integer(
                    f"synthetic camera: {name} (pixels)",
                    side,
                    low=MIN_SIDE,
                    high=MAX_SIDE,
                    error=SourceError,
                )
        check_integer("synthetic camera: seed", seed, low=0, high=MAX_SEED, error=SourceError)
        if isinstance(sensor, SensorDescription):
            description, model = sensor, None
        else:
            preset = load_preset(sensor)
            description = preset.sensor
            model = preset.noise if isinstance(preset.noise, DepthNoise) else None
        if description.kind != "depth":
            message = f"synthetic camera: sensor {description.name!r} is a {description.kind!r} sensor, not a depth camera"
            raise SourceError(message)
        self.scene = scene
        self.sensor = scaled_sensor(description, width, height)
        self.noise: DepthNoise | None = model if noise else None
        self.raw = raw
        self.rng = np.random.default_rng(seed)
        self._raycaster = SceneRenderer(scene)

    def frame(self, pose: Pose, t: float, index: int) -> DepthFrame:
        from datasets.sensor_models import DepthNoise
        from datasets.synthetic import raw_depth, sense_depth
        from interfaces.state import RobotState

        sensor = self.sensor
        state = RobotState(t=t, x=pose[0], y=pose[1], theta=pose[2])
        noise = self.noise if self.noise is not None else DepthNoise()
        render, z = sense_depth(self._raycaster, sensor, noise, state, self.rng)
        depth = raw_depth(z, sensor) if self.raw else z
        return DepthFrame(
            timestamp=t,
            depth=depth,
            sensor=sensor,
            index=index,
            meta={"pose": tuple(pose), "labels": render.labels},
        )


# -- live sources ------------------------------------------------------------------------


class SyntheticSource:
    """A renderer driven by the run's clock at ``rate`` frames per second.

    Args:
        renderer: ``frame(pose, t, index) -> Frame``.
        clock: the run's clock (real or virtual).
        pose: where the robot really is at clock time t (the simulated robot, or the
            emulator's ground truth); called once per frame.
        rate: frames per second.
        stall_at: seconds after the first frame at which the sensor stalls (fault
            injection), None for never; ``stall_for`` seconds later it delivers again.
    """

    def __init__(
        self,
        renderer: Any,
        clock: Clock,
        pose: Callable[[float], Pose],
        *,
        rate: float = 15.0,
        stall_at: float | None = None,
        stall_for: float = math.inf,
    ) -> None:
        if not (math.isfinite(rate) and rate > 0):
            message = f"synthetic source: rate must be a finite number > 0 fps, got {rate!r}"
            raise SourceError(message)
        self.renderer = renderer
        self.sensor = getattr(renderer, "sensor", None)
        self.clock = clock
        self.pose = pose
        self.period = 1.0 / rate
        self.stall_at = stall_at
        self.stall_for = stall_for
        self.exhausted = False
        self._start: float | None = None
        self._due: float | None = None
        self._index = 0
        self.stalled_at: float | None = None

    def stall(self, duration: float = math.inf) -> None:
        """Stop delivering frames now, for ``duration`` seconds (fault injection)."""
        now = self.clock.now()
        start = self._start if self._start is not None else now
        self.stall_at = now - start
        self.stall_for = duration

    def _stalled(self, t: float) -> bool:
        if self.stall_at is None:
            return False
        return self.stall_at <= t < self.stall_at + self.stall_for

    def next_frame(self, timeout: float) -> tuple[Frame, float] | None:
        now = self.clock.now()
        if self._start is None:
            self._start = now
            self._due = now
        assert self._due is not None
        if self._due - now > timeout:
            self.clock.sleep(timeout)
            return None
        self.clock.sleep(self._due - now)
        t_clock = self.clock.now()
        t = t_clock - self._start
        if self._stalled(t):
            if self.stalled_at is None:
                self.stalled_at = t_clock
            self._due = max(self._due + self.period, t_clock)
            left = timeout - (t_clock - now)
            self.clock.sleep(left)
            return None
        pose = self.pose(t_clock)
        frame = self.renderer.frame(pose, t, self._index)
        self._index += 1
        arrival = self.clock.now()
        self._due += self.period
        if arrival - self._due > self.period:
            self._due = arrival  # fell behind: drop the backlog rather than burst
        return frame, arrival

    def close(self) -> None:
        return None


class ReplaySource:
    """A finite recording released at its own pace (``speed`` times real time).

    Frames are read one ahead from ``frames`` (typically ``datasets.factory.open_source``)
    and released when the run's clock reaches their time stamp; ``exhausted`` turns true
    after the last one.
    """

    def __init__(
        self,
        frames: Iterable[Frame],
        clock: Clock,
        *,
        speed: float = 1.0,
        on_close: Callable[[], None] | None = None,
    ) -> None:
        if not (math.isfinite(speed) and speed > 0):
            message = f"replay speed must be a finite number > 0, got {speed!r}"
            raise SourceError(message)
        self._frames: Iterator[Frame] = iter(frames)
        self.clock = clock
        self.speed = speed
        self.exhausted = False
        self._pending: Frame | None = None
        self._origin: tuple[float, float] | None = None
        self._on_close = on_close

    def next_frame(self, timeout: float) -> tuple[Frame, float] | None:
        start = self.clock.now()
        if self._pending is None and not self.exhausted:
            try:
                self._pending = next(self._frames)
            except StopIteration:
                self.exhausted = True
        if self._pending is None:
            self.clock.sleep(timeout)
            return None
        frame = self._pending
        if self._origin is None:
            self._origin = (start, frame.timestamp)
        due = self._origin[0] + (frame.timestamp - self._origin[1]) / self.speed
        now = self.clock.now()
        if due - start > timeout:
            self.clock.sleep(timeout - (now - start))
            return None
        self.clock.sleep(due - now)
        self._pending = None
        return frame, self.clock.now()

    def close(self) -> None:
        if self._on_close is not None:
            self._on_close()
            self._on_close = None


class RealSenseSource(RealSenseCamera):
    """:class:`datasets.realsense.RealSenseCamera` as a live source of the loop: arrival
    times on the run's ``clock`` (real time only) and a :class:`SourceError` when the
    camera cannot be opened. The keywords are the camera's (``config``, ``serial``,
    ``width``, ``height``, ``fps``, ``template``, ``real_time``, ``wait_ms``)."""

    def __init__(self, *, clock: Clock | None = None, **camera: Any) -> None:
        self.clock = clock
        now = clock.now if clock is not None else time.perf_counter
        try:
            super().__init__(now=now, **camera)
        except CameraError as exc:
            raise SourceError(str(exc)) from exc


__all__ = [
    "RealSenseSource",
    "ReplaySource",
    "SceneCamera",
    "SourceError",
    "SyntheticSource",
    "TickFrames",
    "default_realsense_template",
    "scaled_sensor",
    "sensor_from_realsense",
]
