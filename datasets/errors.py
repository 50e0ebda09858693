"""The errors of the ``datasets`` package.

:class:`DatasetError` is the base of all of them; every message names the file and,
where there is one, the line, field or topic, and what was expected.
"""

from __future__ import annotations

from interfaces.errors import WallGuardError


class DatasetError(WallGuardError):
    """Base class of the ``datasets`` package's errors."""


class SceneFileError(DatasetError, ValueError):
    """A scene file is unreadable or breaks a rule; the message names file and field."""


class RecordingError(DatasetError, ValueError):
    """A recording (sequence folder, image, bag) is malformed or inconsistent."""


class TopicNotFoundError(RecordingError):
    """A bag does not hold a requested topic (the message lists the topics it has)."""


class SensorPresetError(DatasetError, ValueError):
    """A sensor preset name is unknown or a preset / noise file has a bad field."""


class CameraError(DatasetError, ValueError):
    """A live camera cannot be opened or started (none connected, wrong serial number,
    a stream the device does not offer)."""


class RenderError(DatasetError, ValueError):
    """A scene cannot be rendered as asked (no mount, bad trajectory, ...)."""


__all__ = [
    "CameraError",
    "DatasetError",
    "RecordingError",
    "RenderError",
    "SceneFileError",
    "SensorPresetError",
    "TopicNotFoundError",
]
