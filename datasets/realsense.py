"""Intel RealSense cameras and recordings (``.bag``, and ``.db3`` from librealsense 2.58+)
through pyrealsense2.

:class:`RealSenseBag` reads a recording as fast as it can be read (not in real time):
frames come from the playback device's depth sensor through a callback that blocks
while the reader is behind, so no frame is dropped (a ``pipeline`` would drop frames
whose timestamps lie close together, and a full frame queue drops silently).

:class:`RealSenseCamera` is the live camera (or a recording played back at its recorded
pace, as a camera would deliver it): a ``pipeline`` on a background thread keeps only
the newest frame, so a slow reader drops frames rather than falling behind.

:func:`record_depth` writes a RealSense ``.db3`` from depth images through a
``software_device`` and the librealsense recorder: the same files a camera would give,
for tests and for handing synthetic sequences to RealSense tools.
"""

from __future__ import annotations

import contextlib
import math
import queue
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from datasets.errors import CameraError, RecordingError
from datasets.reader import FrameSource
from interfaces.frames import DepthFrame, Frame
from interfaces.sensor import Intrinsics, Mount, SensorDescription

#: Seconds to wait for the next frame before asking whether playback has ended.
_POLL_S = 0.2
#: Seconds without a frame while playback claims to run before giving up.
_STALL_S = 10.0


def _rs() -> Any:
    try:
        import pyrealsense2 as rs
    except ImportError as exc:  # pragma: no cover - aarch64 without wheels
        message = "reading RealSense recordings needs pyrealsense2 (x86_64 wheels on PyPI)"
        raise RecordingError(message) from exc
    return rs


def _depth_scale(units: float) -> float:
    """Raw units per metre from librealsense's metres per unit (0.001 -> 1000.0)."""
    scale = 1.0 / units
    return float(f"{scale:.6g}")


class RealSenseBag(FrameSource):
    """Depth frames of a RealSense recording.

    Args:
        path: the ``.bag`` or ``.db3`` file.
        mount: where the camera sat on the robot (recordings do not say); without it
            the sensor description has ``ground = "auto"``.
        min_range, max_range: metres, for the sensor description.
        skip_bad: skip and count undecodable frames instead of raising.

    Each frame's ``timestamp`` is the camera's frame timestamp in seconds; ``meta``
    holds ``frame_number``, ``timestamp_domain`` and ``file``.
    """

    kind = "realsense"

    def __init__(
        self,
        path: str | Path,
        mount: Mount | None = None,
        min_range: float = 0.1,
        max_range: float = 10.0,
        skip_bad: bool = False,
    ) -> None:
        p = Path(path)
        super().__init__(str(p), skip_bad)
        if not p.is_file():
            message = f"RealSense recording not found: {str(p)!r}"
            raise FileNotFoundError(message)
        self.file = p
        self.mount = mount
        self.min_range = min_range
        self.max_range = max_range
        self._sensor: SensorDescription | None = None
        self._probe()

    def _open(self) -> tuple[Any, Any, Any, Any, Any]:
        """(context, device, playback, depth sensor, z16 depth profile) of a new playback."""
        rs = _rs()
        context = rs.context()
        try:
            device = context.load_device(str(self.file))
        except RuntimeError as exc:
            message = f"{self.file}: librealsense cannot open it as a recording ({exc})"
            raise RecordingError(message) from exc
        playback = device.as_playback()
        playback.set_real_time(False)
        for sensor in device.query_sensors():
            if not sensor.is_depth_sensor():
                continue
            for profile in sensor.get_stream_profiles():
                if profile.stream_type() == rs.stream.depth and profile.format() == rs.format.z16:
                    return context, device, playback, sensor, profile
        names = [s.get_info(rs.camera_info.name) for s in device.query_sensors()]
        message = f"{self.file}: no z16 depth stream in this recording (sensors: {names!r})"
        raise RecordingError(message)

    def _probe(self) -> None:
        rs = _rs()
        _context, device, _, sensor, profile = self._open()
        intr = profile.as_video_stream_profile().get_intrinsics()
        units = (
            sensor.get_option(rs.option.depth_units)
            if sensor.supports(rs.option.depth_units)
            else 0.001
        )
        try:
            name = device.get_info(rs.camera_info.name)
        except RuntimeError:
            name = "RealSense"
        self.distortion = (str(intr.model), tuple(float(c) for c in intr.coeffs))
        self._sensor = SensorDescription(
            kind="depth",
            intrinsics=Intrinsics(
                int(intr.width), int(intr.height), intr.fx, intr.fy, intr.ppx, intr.ppy
            ),
            depth_scale=_depth_scale(units),
            min_range=self.min_range,
            max_range=self.max_range,
            mount=self.mount,
            ground="known" if self.mount is not None else "auto",
            name=name,
        )
        self.fps = int(profile.fps())

    @property
    def sensor(self) -> SensorDescription:
        assert self._sensor is not None
        return self._sensor

    def _frames(self) -> Iterator[Frame]:
        rs = _rs()
        context, device, playback, sensor, profile = self._open()
        frames: queue.Queue[tuple[float, int, str, npt.NDArray[np.uint16] | None, str]] = (
            queue.Queue(maxsize=4)
        )
        closing = threading.Event()

        def on_frame(frame: Any) -> None:
            # runs on librealsense's thread; blocking here holds playback back
            item: tuple[float, int, str, npt.NDArray[np.uint16] | None, str]
            try:
                depth = frame.as_depth_frame()
                item = (
                    float(depth.get_timestamp()) / 1000.0,
                    int(depth.get_frame_number()),
                    str(depth.get_frame_timestamp_domain()),
                    np.array(np.asanyarray(depth.get_data()), dtype=np.uint16, copy=True),
                    "",
                )
            except RuntimeError as exc:
                item = (math.nan, -1, "", None, str(exc))
            while not closing.is_set():
                try:
                    frames.put(item, timeout=_POLL_S)
                    return
                except queue.Full:
                    continue

        sensor.open(profile)
        sensor.start(on_frame)
        index = 0
        waited = 0.0
        try:
            while True:
                try:
                    stamp, number, domain, data, error = frames.get(timeout=_POLL_S)
                except queue.Empty:
                    if playback.current_status() == rs.playback_status.stopped:
                        break
                    waited += _POLL_S
                    if waited > _STALL_S:
                        message = (
                            f"{self.file}: playback stalled ({_STALL_S:.0f} s without a frame)"
                        )
                        raise RecordingError(message) from None
                    continue
                waited = 0.0
                if data is None:
                    self._bad(
                        f"{self.file} frame {index}", f"librealsense could not decode it ({error})"
                    )
                    index += 1
                    continue
                intr = self.sensor.intrinsics
                assert intr is not None
                if data.shape != (intr.height, intr.width):
                    self._bad(
                        f"{self.file} frame {number}",
                        f"depth is {data.shape}, the stream is {(intr.height, intr.width)}",
                    )
                    index += 1
                    continue
                meta = {
                    "file": str(self.file),
                    "frame_number": number,
                    "timestamp_domain": domain,
                    "source": self.kind,
                }
                yield DepthFrame(
                    timestamp=stamp, depth=data, sensor=self.sensor, index=index, meta=meta
                )
                index += 1
        finally:
            closing.set()
            while True:
                try:
                    frames.get_nowait()
                except queue.Empty:
                    break
            try:
                sensor.stop()
                sensor.close()
            except RuntimeError:
                pass
            del context, device, playback


def record_depth(
    path: str | Path,
    frames: Iterable[tuple[float, npt.NDArray[np.uint16]]],
    intrinsics: Intrinsics,
    depth_units: float = 0.001,
    fps: int = 30,
    name: str = "WallGuard synthetic camera",
) -> int:
    """Record depth images as a RealSense ``.db3`` through a ``software_device``.

    Args:
        path: output file; must end in ``.db3`` (pyrealsense2 >= 2.58 records only
            ROS 2 bags). Written to a temporary name first, then renamed.
        frames: (timestamp seconds, (H, W) uint16 raw depth) in time order.
        intrinsics: of the images.
        depth_units: metres per raw unit.
        fps: the nominal frame rate stored in the stream profile.

    Returns:
        The number of frames recorded.
    """
    rs = _rs()
    out = Path(path)
    if out.suffix != ".db3":
        message = f"{out}: a RealSense recording written by pyrealsense2 must end in .db3"
        raise RecordingError(message)
    tmp = out.with_name(f".{out.stem}.partial.db3")
    tmp.unlink(missing_ok=True)
    device = rs.software_device()
    device.register_info(rs.camera_info.name, name)
    device.register_info(rs.camera_info.serial_number, "0")
    depth_sensor = device.add_sensor("Depth")
    stream_intrinsics = rs.intrinsics()
    stream_intrinsics.width = intrinsics.width
    stream_intrinsics.height = intrinsics.height
    stream_intrinsics.fx = intrinsics.fx
    stream_intrinsics.fy = intrinsics.fy
    stream_intrinsics.ppx = intrinsics.cx
    stream_intrinsics.ppy = intrinsics.cy
    stream_intrinsics.model = rs.distortion.none
    stream_intrinsics.coeffs = [0.0] * 5
    stream = rs.video_stream()
    stream.type = rs.stream.depth
    stream.index = 0
    stream.uid = 0
    stream.width = intrinsics.width
    stream.height = intrinsics.height
    stream.fps = fps
    stream.bpp = 2
    stream.fmt = rs.format.z16
    stream.intrinsics = stream_intrinsics
    profile = depth_sensor.add_video_stream(stream)
    depth_sensor.add_read_only_option(rs.option.depth_units, depth_units)
    recorder = rs.recorder(str(tmp), device)
    recording_sensor = recorder.query_sensors()[0]
    echo = rs.frame_queue(4)
    count = 0
    try:
        recording_sensor.open(profile)
        recording_sensor.start(echo)
        for stamp, depth in frames:
            image = np.ascontiguousarray(depth, dtype=np.uint16)
            if image.shape != (intrinsics.height, intrinsics.width):
                message = f"frame {count}: depth is {image.shape}, expected {(intrinsics.height, intrinsics.width)}"
                raise RecordingError(message)
            frame = rs.software_video_frame()
            frame.pixels = image
            frame.stride = 2 * intrinsics.width
            frame.bpp = 2
            frame.timestamp = stamp * 1000.0
            frame.domain = rs.timestamp_domain.system_time
            # frame numbers start at 1: playback drops a frame numbered 0
            frame.frame_number = count + 1
            frame.profile = profile.as_video_stream_profile()
            depth_sensor.on_video_frame(frame)
            # wait until the recorder has seen it: pushing faster loses frames in playback
            echo.wait_for_frame(5000)
            count += 1
        recording_sensor.stop()
        recording_sensor.close()
    except BaseException:
        del recording_sensor, recorder
        tmp.unlink(missing_ok=True)
        raise
    del recording_sensor, recorder  # closes the file
    tmp.replace(out)
    return count


class RealSenseCamera:
    """Depth frames from ``pyrealsense2``: a live camera, or a recording played back.

    A background thread waits for frames and keeps only the newest (a slow reader drops
    frames rather than falling behind; ``frames_dropped`` counts them). The sensor
    description takes its intrinsics and depth scale from the device; the mount, range
    limits and ground mode from ``template`` (default: ``datasets/sensors/realsense-d435.toml``).

    Args:
        config: a ``pyrealsense2.config`` factory (a recording: one that calls
            ``enable_device_from_file``); default: the live camera (``serial`` if given)
            streaming ``width`` x ``height`` z16 at ``fps``.
        template: the sensor description whose mount and limits apply.
        now: the clock that stamps arrival times, seconds (default ``time.perf_counter``).
        real_time: for playback, release frames at their recorded pace.
        wait_ms: how long the thread waits for a frame before asking again.

    Raises:
        CameraError: no camera, an unknown serial number, or a pipeline that will not start.
    """

    def __init__(
        self,
        *,
        config: Callable[[], Any] | None = None,
        serial: str | None = None,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        template: SensorDescription | None = None,
        now: Callable[[], float] = time.perf_counter,
        real_time: bool = True,
        wait_ms: int = 1000,
    ) -> None:
        try:
            rs = _rs()
        except RecordingError as exc:
            raise CameraError(str(exc).replace("recordings", "cameras")) from exc
        self.rs = rs
        self._now = now
        if config is None:
            serials = [
                d.get_info(rs.camera_info.serial_number) for d in rs.context().query_devices()
            ]
            if not serials:
                message = "no RealSense camera is connected (librealsense finds none: check the USB 3 cable)"
                raise CameraError(message)
            if serial and serial not in serials:
                message = f"no RealSense camera with serial number {serial!r}; connected: {', '.join(serials)}"
                raise CameraError(message)

            def live_config() -> Any:
                cfg = rs.config()
                if serial:
                    cfg.enable_device(serial)
                cfg.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
                return cfg

            config = live_config
        self.pipeline = rs.pipeline()
        try:
            profile = self.pipeline.start(config())
        except RuntimeError as exc:
            message = f"cannot start the RealSense pipeline: {exc}"
            raise CameraError(message) from exc
        device = profile.get_device()
        self.playback = None
        with contextlib.suppress(RuntimeError):
            pb = device.as_playback()
            if pb:
                pb.set_real_time(real_time)
                self.playback = pb
        stream = profile.get_stream(rs.stream.depth).as_video_stream_profile()
        intr = stream.get_intrinsics()
        depth_units = float(device.first_depth_sensor().get_depth_scale())
        self.sensor = sensor_from_realsense(
            width=intr.width,
            height=intr.height,
            fx=intr.fx,
            fy=intr.fy,
            cx=intr.ppx,
            cy=intr.ppy,
            depth_units=depth_units,
            template=template,
        )
        self.exhausted = False
        self._queue: queue.Queue[tuple[Frame, float]] = queue.Queue(maxsize=1)
        self._running = True
        self._wait_ms = wait_ms
        self._t0: float | None = None
        self.frames_dropped = 0
        self._thread = threading.Thread(target=self._run, name="wallguard-realsense", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        index = 0
        while self._running:
            try:
                ok, frames = self.pipeline.try_wait_for_frames(self._wait_ms)
            except RuntimeError:
                ok = False
            if not ok:
                if self.playback is not None:
                    self.exhausted = True
                    return
                continue
            depth = frames.get_depth_frame()
            if not depth:
                continue
            arrival = self._now()
            stamp_ms = float(depth.get_timestamp())
            if self._t0 is None:
                self._t0 = stamp_ms
            image = np.asanyarray(depth.get_data()).copy()
            frame = DepthFrame(
                timestamp=(stamp_ms - self._t0) / 1000.0,
                depth=image,
                sensor=self.sensor,
                index=index,
                meta={
                    "frame_number": int(depth.get_frame_number()),
                    "device_timestamp_ms": stamp_ms,
                },
            )
            index += 1
            try:
                self._queue.put_nowait((frame, arrival))
            except queue.Full:
                with contextlib.suppress(queue.Empty):
                    self._queue.get_nowait()
                    self.frames_dropped += 1
                self._queue.put_nowait((frame, arrival))

    def next_frame(self, timeout: float) -> tuple[Frame, float] | None:
        """The newest frame and its arrival time (``now``'s seconds), or None after
        ``timeout`` seconds without one."""
        try:
            return self._queue.get(timeout=max(0.0, timeout))
        except queue.Empty:
            return None

    def close(self) -> None:
        """Stop the thread and the pipeline (idempotent)."""
        self._running = False
        self._thread.join(timeout=2.0)
        with contextlib.suppress(RuntimeError):
            self.pipeline.stop()


def sensor_from_realsense(
    *,
    width: int,
    height: int,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    depth_units: float,
    template: SensorDescription | None = None,
) -> SensorDescription:
    """A sensor description from a RealSense stream's intrinsics and depth units (m per raw
    unit), with the mount, range limits and ground mode of ``template``."""
    if template is None:
        template = default_realsense_template()
    scale = 1.0 / depth_units
    if abs(scale - round(scale)) < 1e-6 * scale:
        scale = float(round(scale))  # 0.001 m stored as float32 reads 999.99995
    return replace(
        template,
        kind="depth",
        intrinsics=Intrinsics(
            width=int(width),
            height=int(height),
            fx=float(fx),
            fy=float(fy),
            cx=float(cx),
            cy=float(cy),
        ),
        depth_scale=scale,
    )


def default_realsense_template() -> SensorDescription:
    """The shipped D435 description (``datasets/sensors/realsense-d435.toml``)."""
    from datasets.sensor_models import load_preset

    return load_preset("realsense-d435").sensor


def is_realsense_recording(topics: Iterable[str]) -> bool:
    """Whether a bag's topics are those of a RealSense recording."""
    return any(t.startswith("/device_0/") for t in topics)


__all__ = [
    "RealSenseBag",
    "RealSenseCamera",
    "default_realsense_template",
    "is_realsense_recording",
    "record_depth",
    "sensor_from_realsense",
]
