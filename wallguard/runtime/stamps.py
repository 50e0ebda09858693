"""Per-frame timestamps through the loop, and their percentiles.

Every frame the loop handles carries monotonic timestamps (``time.perf_counter``
seconds): when it arrived, after each perception stage, after the impedance model's
force, and after the wheel command was written to the robot. From these come the
latencies that matter for a robot that must stop in time:

* ``perception_to_force``: arrival -> force computed (what the model reacts to is this
  old when it reacts);
* ``arrival_to_command``: arrival -> command written to the robot (adds the tracker and
  the serial write);
* one duration per perception stage (``ground``, ``deproject``, ``voxel``, ``cluster``,
  ``track``), the model (``force``) and the command (``command``).

Stage timestamps are the perception's own per-stage durations accumulated from the
moment perception started, so that the stage stamps and the measured end of perception
agree (the remainder, if any, is perception's overhead between stages).

This module is on the loop's per-frame path and is imported without numpy (the
percentile helpers import it when called): building a :class:`FrameTimes` costs a few
microseconds, and a frame without perception timings (the simulator's oracle) skips
the stage loop.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from interfaces.errors import ValidationError
from interfaces.stages import STAGES

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

_N_STAGES = len(STAGES)

#: Durations derived from a :class:`FrameTimes`, milliseconds (``latency.csv`` columns).
DURATIONS: tuple[str, ...] = (
    *STAGES,
    "perception",
    "force",
    "command",
    "perception_to_force",
    "arrival_to_command",
)

#: Percentiles reported by :func:`summarise`.
PERCENTILES: tuple[float, ...] = (50.0, 95.0, 99.0)


@dataclass(frozen=True, slots=True)
class FrameTimes:
    """Monotonic timestamps of one frame through the loop, seconds (``time.perf_counter``).

    Attributes:
        frame: the frame's index in its sequence.
        timestamp: the frame's own time (recording or sensor clock), seconds.
        arrival: when the frame reached the loop.
        perception_start: when perception started on it (after any queueing).
        stages: the time after each of :data:`STAGES`, in that order.
        perception_end: when perception returned its obstacles.
        force: when the impedance model's force and corrected velocity were computed.
        command: when the wheel command had been written to the robot.
    """

    frame: int
    timestamp: float
    arrival: float
    perception_start: float
    stages: tuple[float, ...]
    perception_end: float
    force: float
    command: float

    def __post_init__(self) -> None:
        stages = self.stages
        if len(stages) != _N_STAGES:
            message = (
                f"FrameTimes.stages must have {_N_STAGES} entries ({', '.join(STAGES)}), "
                f"got {len(stages)}"
            )
            raise ValidationError(message)
        # one pass over the stamps in order (a NaN fails every comparison: refused too)
        previous = self.arrival
        for stamp in (
            self.perception_start,
            *stages,
            self.perception_end,
            self.force,
            self.command,
        ):
            if not stamp >= previous - 1e-9:
                order = (
                    self.arrival,
                    self.perception_start,
                    *stages,
                    self.perception_end,
                    self.force,
                    self.command,
                )
                message = (
                    f"FrameTimes of frame {self.frame}: timestamps must not decrease, got {order!r}"
                )
                raise ValidationError(message)
            previous = stamp

    @classmethod
    def from_timings(
        cls,
        *,
        frame: int,
        timestamp: float,
        arrival: float,
        perception_start: float,
        timings: Mapping[str, float],
        perception_end: float,
        force: float,
        command: float,
    ) -> FrameTimes:
        """Build from perception's per-stage durations (seconds; missing stages count 0).

        The stage stamps are ``perception_start`` plus the running sum of the durations,
        capped at ``perception_end``. Without timings (a perceiver that has no stages,
        the oracle) every stage stamp is ``perception_start``.
        """
        if not timings:
            stages: tuple[float, ...] = (perception_start,) * _N_STAGES
        else:
            stamps: list[float] = []
            t = perception_start
            for name in STAGES:
                duration = float(timings.get(name, 0.0))
                if not (math.isfinite(duration) and duration >= 0.0):
                    message = (
                        f"perception timing {name!r} must be a finite number >= 0 s, "
                        f"got {duration!r}"
                    )
                    raise ValidationError(message)
                t = min(t + duration, perception_end)
                stamps.append(t)
            stages = tuple(stamps)
        return cls(
            frame,
            timestamp,
            arrival,
            perception_start,
            stages,
            perception_end,
            force,
            command,
        )

    def durations_ms(self) -> dict[str, float]:
        """The :data:`DURATIONS` of this frame, milliseconds."""
        out: dict[str, float] = {}
        previous = self.perception_start
        for name, stamp in zip(STAGES, self.stages):
            out[name] = (stamp - previous) * 1e3
            previous = stamp
        out["perception"] = (self.perception_end - self.perception_start) * 1e3
        out["force"] = (self.force - self.perception_end) * 1e3
        out["command"] = (self.command - self.force) * 1e3
        out["perception_to_force"] = (self.force - self.arrival) * 1e3
        out["arrival_to_command"] = (self.command - self.arrival) * 1e3
        return out


#: ``latency.csv`` columns: stamps are seconds since the run's first arrival.
CSV_COLUMNS: tuple[str, ...] = (
    "frame",
    "timestamp",
    "arrival",
    *(f"after_{name}" for name in STAGES),
    "after_perception",
    "after_force",
    "after_command",
    *(f"{name}_ms" for name in DURATIONS),
)


def csv_row(times: FrameTimes, origin: float) -> list[str]:
    """One ``latency.csv`` row; stamps relative to ``origin`` (monotonic seconds)."""
    stamps = (
        times.arrival,
        *times.stages,
        times.perception_end,
        times.force,
        times.command,
    )
    durations = times.durations_ms()
    return [
        str(times.frame),
        f"{times.timestamp:.6f}",
        *(f"{s - origin:.6f}" for s in stamps),
        *(f"{durations[name]:.4f}" for name in DURATIONS),
    ]


def percentiles(values_ms: npt.ArrayLike) -> dict[str, float]:
    """``{"p50", "p95", "p99", "max", "n"}`` of durations in milliseconds (NaN when empty)."""
    import numpy as np

    values = np.asarray(values_ms, dtype=np.float64).reshape(-1)
    if values.size == 0:
        nan = float("nan")
        return {"p50": nan, "p95": nan, "p99": nan, "max": nan, "n": 0}
    p = np.percentile(values, PERCENTILES)
    return {
        "p50": float(p[0]),
        "p95": float(p[1]),
        "p99": float(p[2]),
        "max": float(values.max()),
        "n": int(values.size),
    }


def duration_table(frames: Iterable[FrameTimes]) -> dict[str, npt.NDArray[np.float64]]:
    """Each of :data:`DURATIONS` over the frames, (N,) float64 milliseconds."""
    import numpy as np

    rows = [f.durations_ms() for f in frames]
    return {name: np.array([r[name] for r in rows], dtype=np.float64) for name in DURATIONS}


def summarise(frames: Sequence[FrameTimes]) -> dict[str, dict[str, float]]:
    """Percentiles (:func:`percentiles`) of every duration over the frames."""
    table = duration_table(frames)
    return {name: percentiles(values) for name, values in table.items()}


__all__ = [
    "CSV_COLUMNS",
    "DURATIONS",
    "PERCENTILES",
    "STAGES",
    "FrameTimes",
    "csv_row",
    "duration_table",
    "percentiles",
    "summarise",
]
