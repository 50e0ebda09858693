"""The errors of the ``datasets`` package.

:class:`DatasetError` (defined with the scene format in :mod:`datasets.scene`) is the
base of all of them; every message names the file and, where there is one, the line,
field or topic, and what was expected.
"""

from __future__ import annotations

from datasets.scene import DatasetError, SceneFileError


class RecordingError(DatasetError, ValueError):
    """A recording (sequence folder, image, bag) is malformed or inconsistent."""


class TopicNotFoundError(RecordingError):
    """A bag does not hold a requested topic (the message lists the topics it has)."""


class SensorPresetError(DatasetError, ValueError):
    """A sensor preset name is unknown or a preset / noise file has a bad field."""


class RenderError(DatasetError, ValueError):
    """A scene cannot be rendered as asked (no mount, bad trajectory, ...)."""


__all__ = [
    "DatasetError",
    "RecordingError",
    "RenderError",
    "SceneFileError",
    "SensorPresetError",
    "TopicNotFoundError",
]
