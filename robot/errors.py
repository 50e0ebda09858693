"""The ``robot`` package's exceptions: one base class, a few specific ones."""

from __future__ import annotations

from interfaces.errors import WallGuardError


class RobotError(WallGuardError):
    """Base class of every error the ``robot`` package raises on purpose."""


class ParameterError(RobotError, ValueError):
    """A parameter breaks a rule; the message names the field and the rule."""


class ProtocolError(RobotError, ValueError):
    """A Create 2 Open Interface value cannot be encoded or decoded (names the byte/field)."""


class DriverError(RobotError):
    """The Create 2 driver cannot do what was asked (port, start-up, mode)."""


class NotConnectedError(DriverError):
    """The serial port is gone (unplugged) or not yet reopened; the command was not sent."""


class ModeChangeError(DriverError):
    """The robot did not report the requested OI mode within the timeout."""


class SafetyStopError(DriverError):
    """A safety stop (bump, cliff, wheel drop) is latched and refuses the request."""


__all__ = [
    "DriverError",
    "ModeChangeError",
    "NotConnectedError",
    "ParameterError",
    "ProtocolError",
    "RobotError",
    "SafetyStopError",
]
