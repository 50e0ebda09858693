"""The root of WallGuard's exception tree."""


class WallGuardError(Exception):
    """Base class of every error WallGuard raises on purpose.

    Each package derives its own (``AvoidanceError``, ``PerceptionError``, ...), and a
    ``ValueError``-like message always names the offending value, field, file or byte.
    """


class ValidationError(WallGuardError, ValueError):
    """A value of a shared type breaks a rule; the message names the field and the rule."""
