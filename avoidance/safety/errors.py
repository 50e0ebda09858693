"""Errors of the safety layer and of robot profiles."""

from avoidance.errors import AvoidanceError


class SafetyError(AvoidanceError):
    """Base class of the safety layer's errors."""


class ProfileError(SafetyError, ValueError):
    """A robot profile breaks a rule; the message names the file, the field and the rule."""


__all__ = ["ProfileError", "SafetyError"]
