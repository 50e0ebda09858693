"""Errors of the perception package."""

from interfaces.errors import WallGuardError


class PerceptionError(WallGuardError):
    """Base class of the perception package's errors."""


class ParameterError(PerceptionError, ValueError):
    """A perception parameter breaks a rule; the message names the field and the rule."""


class FrameError(PerceptionError, ValueError):
    """A frame does not fit its sensor (shape, dtype, kind, timestamps)."""


class InputFileError(PerceptionError, ValueError):
    """A depth image or point-cloud file cannot be read as one."""
