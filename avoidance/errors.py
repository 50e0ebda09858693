"""Errors of the avoidance package."""

from interfaces.errors import WallGuardError


class AvoidanceError(WallGuardError):
    """Base class of the avoidance package's errors."""


class ParameterError(AvoidanceError, ValueError):
    """An impedance parameter breaks a rule; the message names the field and the rule."""
