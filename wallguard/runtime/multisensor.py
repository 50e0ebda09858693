"""Several sensors on one robot (``--sensor`` repeated): one merged frame source and the
space they see together.

:class:`MergedSource` reads each sensor's live source in a thread of its own and hands
the loop whichever frame comes first (``perceivers.MultiSensorPerceiver`` then keeps one
perception pipeline per sensor and merges their obstacles). Each sensor keeps its own
mount, so a forward camera and a rear scanner each see their own side.

:func:`seen_sectors` is the union of what the sensors see now, as angular intervals in
the robot base frame: the input of ``avoidance.safety.contract.SafetyRequest.seen_sectors``
(the safety layer yields only into space the sensors see).
"""

from __future__ import annotations

import contextlib
import math
import queue
import threading
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import numpy.typing as npt

from interfaces.frames import Frame
from interfaces.sensor import SensorDescription

FloatArray = npt.NDArray[np.float64]


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def sensor_sector(sensor: SensorDescription | None) -> tuple[float, float] | None:
    """The horizontal interval [start, end] (radians, counter-clockwise, robot base frame)
    that ``sensor`` sees, or None when its mount or its field of view is unknown.

    A depth camera or an organised cloud: its optical axis's bearing (from the mount)
    plus and minus half the horizontal field of view, ``atan(width / (2 fx))``; a
    scanner: its beams' angles turned by the mount's yaw. A sector that covers the whole
    circle is returned as [-pi, pi].
    """
    if sensor is None or sensor.mount is None:
        return None
    if sensor.kind == "scan":
        scan = sensor.scan
        if scan is None:
            return None
        yaw = sensor.mount.rpy[2]
        first = scan.angle_min
        last = scan.angle_min + scan.angle_increment * (scan.n_beams - 1)
        low, high = min(first, last), max(first, last)
        if high - low >= 2 * math.pi - 1e-9:
            return (-math.pi, math.pi)
        return (_wrap(yaw + low), _wrap(yaw + high))
    intr = sensor.intrinsics
    if intr is None:
        return None
    axis = sensor.mount.optical2base()[:3, 2]  # the optical z axis in the base frame
    bearing = math.atan2(axis[1], axis[0])
    half = math.atan(intr.width / (2.0 * intr.fx))
    return (_wrap(bearing - half), _wrap(bearing + half))


def seen_sectors(sensors: Sequence[SensorDescription | None]) -> FloatArray | None:
    """(S, 2) radians, robot base frame: the intervals [start, end] (counter-clockwise
    from start to end; an interval across the rear has start > end) that the sensors see,
    one per sensor whose geometry is known; None when none is (the safety layer then
    assumes its profile's forward field of view)."""
    sectors = [s for s in (sensor_sector(d) for d in sensors) if s is not None]
    if not sectors:
        return None
    return np.array(sectors, dtype=np.float64).reshape(-1, 2)


def sees(sectors: FloatArray | None, bearing: float) -> bool:
    """Whether a bearing (radians, base frame) lies in one of ``sectors``."""
    if sectors is None:
        return False
    b = _wrap(bearing)
    for start, end in np.asarray(sectors, dtype=np.float64).reshape(-1, 2):
        if end - start >= 2 * math.pi - 1e-9:
            return True
        if start <= end and start <= b <= end:
            return True
        if start > end and (b >= start or b <= end):
            return True
    return False


def unique_names(sensors: Sequence[SensorDescription | None]) -> list[SensorDescription | None]:
    """The descriptions with names made unique (``name#2``...): the multi-sensor
    perceiver keeps one pipeline per name, so two sensors of one model must differ."""
    seen: dict[str, int] = {}
    out: list[SensorDescription | None] = []
    for k, sensor in enumerate(sensors):
        if sensor is None:
            out.append(None)
            continue
        name = sensor.name or f"sensor{k + 1}"
        count = seen.get(name, 0) + 1
        seen[name] = count
        out.append(replace(sensor, name=name if count == 1 else f"{name}#{count}"))
    return out


class MergedSource:
    """Frames of several live sources as one (``wallguard.runtime.loop.LiveSource``).

    Args:
        sources: each with ``next_frame(timeout)`` and ``close()``.
        sensors: each source's description with a unique name (:func:`unique_names`), or
            None to keep the frames' own; frames are relabelled with it.
        capacity: frames held at most (the oldest are dropped: the loop wants the
            latest, and memory stays bounded when perception falls behind).
    """

    def __init__(
        self,
        sources: Sequence[Any],
        sensors: Sequence[SensorDescription | None] | None = None,
        *,
        capacity: int = 8,
    ) -> None:
        if not sources:
            message = "MergedSource needs at least one source"
            raise ValueError(message)
        self.sources = list(sources)
        self.sensors = list(sensors) if sensors is not None else [None] * len(self.sources)
        self._queue: queue.Queue[tuple[Frame, float]] = queue.Queue(maxsize=capacity)
        self._stop = threading.Event()
        self._done = [False] * len(self.sources)
        self.errors: list[BaseException] = []
        self.dropped = 0
        self._threads = [
            threading.Thread(
                target=self._pump, args=(k,), name=f"wallguard-sensor-{k}", daemon=True
            )
            for k in range(len(self.sources))
        ]
        for thread in self._threads:
            thread.start()

    @property
    def stalled_at(self) -> float | None:
        """The first source's stall time (fault injection applies to the first sensor)."""
        return getattr(self.sources[0], "stalled_at", None)

    @property
    def exhausted(self) -> bool:
        """Every source ran out (recordings) and every frame was handed out."""
        return all(self._done) and self._queue.empty()

    def _pump(self, k: int) -> None:
        source = self.sources[k]
        relabel = self.sensors[k]
        try:
            while not self._stop.is_set():
                got = source.next_frame(0.05)
                if got is None:
                    if getattr(source, "exhausted", False):
                        break
                    continue
                frame, arrival = got
                if relabel is not None and frame.sensor is not relabel:
                    frame = replace(frame, sensor=relabel)  # type: ignore[type-var]
                while True:
                    try:
                        self._queue.put_nowait((frame, arrival))
                        break
                    except queue.Full:
                        with contextlib.suppress(queue.Empty):
                            self._queue.get_nowait()
                            self.dropped += 1
        except BaseException as exc:  # a failed sensor: its frames stop, the stall stop acts
            self.errors.append(exc)
        finally:
            self._done[k] = True

    def next_frame(self, timeout: float) -> tuple[Frame, float] | None:
        try:
            return self._queue.get(timeout=max(0.0, timeout))
        except queue.Empty:
            return None

    def close(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        errors = []
        for source in self.sources:
            try:
                source.close()
            except Exception as exc:
                errors.append(exc)
        if errors:
            raise errors[0]


__all__ = ["MergedSource", "seen_sectors", "sees", "sensor_sector", "unique_names"]
