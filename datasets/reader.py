"""The common shape of every reader: a context manager and an iterator of frames.

A :class:`FrameSource` yields :data:`interfaces.frames.Frame` objects (depth images,
point clouds or scans) in time order, each carrying its sensor description. Bad input
either raises :class:`~datasets.errors.RecordingError` naming the file and line (or
topic, or message index), or, with ``skip_bad=True``, is skipped: every skip is logged
as a warning and counted in :attr:`FrameSource.skipped`, and :meth:`FrameSource.report`
sums them up. Reading never writes to the input.
"""

from __future__ import annotations

import logging
import weakref
from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass
from types import TracebackType

from datasets.errors import RecordingError
from interfaces.frames import Frame
from interfaces.sensor import SensorDescription

log = logging.getLogger("datasets")


@dataclass(frozen=True, slots=True)
class Skip:
    """One skipped frame: where it is (file and line, topic and message) and why."""

    where: str
    reason: str

    def __str__(self) -> str:
        return f"{self.where}: {self.reason}"


class FrameSource(ABC):
    """Base class of the readers; use as ``with open_source(...) as frames: for f in frames``.

    Attributes:
        path: what is being read.
        skip_bad: skip (and count) bad frames instead of raising.
        skipped: the frames skipped so far.
    """

    #: a short name of the reader, e.g. "tum", "rosbag".
    kind = "source"

    def __init__(self, path: str, skip_bad: bool = False) -> None:
        self.path = path
        self.skip_bad = skip_bad
        self.skipped: list[Skip] = []
        self._closed = False
        self._live: weakref.WeakSet[Iterator[Frame]] = weakref.WeakSet()

    # -- the interface --------------------------------------------------------------

    @property
    @abstractmethod
    def sensor(self) -> SensorDescription | None:
        """The sensor of the frames (the first one where several sensors are read)."""

    @property
    def sensors(self) -> dict[str, SensorDescription]:
        """Every sensor this source yields frames of, by name (topic, file, camera)."""
        return {} if self.sensor is None else {self.sensor.name or self.kind: self.sensor}

    def __len__(self) -> int:
        """Number of frames, where known before reading (else raises TypeError)."""
        message = f"the number of frames of {self.path!r} is not known before reading it"
        raise TypeError(message)

    @abstractmethod
    def _frames(self) -> Iterator[Frame]:
        """Yield the frames (readers implement this)."""

    def __iter__(self) -> Iterator[Frame]:
        if self._closed:
            message = f"{self.path}: the source is closed"
            raise RecordingError(message)
        frames = self._frames()
        self._live.add(frames)
        return frames

    def close(self) -> None:
        """Release files and devices (idempotent); iterations still running are closed
        first, so their clean-up (stopping a playback, closing a bag) runs now rather
        than whenever the garbage collector gets to them."""
        for frames in list(self._live):
            close = getattr(frames, "close", None)
            if close is not None:
                close()
        self._live.clear()
        self._closed = True

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- bad input ------------------------------------------------------------------

    def _bad(self, where: str, reason: str, cause: BaseException | None = None) -> None:
        """Raise a RecordingError, or with ``skip_bad`` count and log the skip."""
        if not self.skip_bad:
            message = f"{where}: {reason}"
            raise RecordingError(message) from cause
        skip = Skip(where, reason)
        self.skipped.append(skip)
        log.warning("skipped %s", skip)

    def report(self) -> str:
        """One line: how many frames were skipped and the first few reasons."""
        if not self.skipped:
            return f"{self.path}: no frames skipped"
        shown = "; ".join(str(s) for s in self.skipped[:3])
        more = f"; ... and {len(self.skipped) - 3} more" if len(self.skipped) > 3 else ""
        return f"{self.path}: skipped {len(self.skipped)} bad frame(s): {shown}{more}"


__all__ = ["FrameSource", "Skip", "log"]
