"""One rule for every scalar setting: a finite real number within a range.

Every frozen parameter dataclass checks its numbers in ``__post_init__``; they all call
:func:`check_number` so that the rule and the wording of its error are the same
everywhere::

    check_number("TrackerParams.wheel_base", 0.235, low=0.0, low_open=True, high=5.0)

The error names the field (with the file or table it came from, when the caller passes
it in ``where``), the value with ``!r`` and the range that was expected.
"""

from __future__ import annotations

import math
from typing import Any

from interfaces.errors import ValidationError


def _format(value: float) -> str:
    """``1000000`` for whole numbers below 1e15, else ``%g`` (``0.0001``, ``1.5708``, ``1e+300``)."""
    if float(value).is_integer() and abs(value) < 1e15:
        return str(int(value))
    return f"{value:g}"


def _bound(value: float, is_open: bool, side: str) -> str:
    if side == "low":
        return f"{'>' if is_open else '>='} {_format(value)}"
    return f"{'<' if is_open else '<='} {_format(value)}"


def describe_range(
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> str:
    """The range in words: ``"a finite number > 0 and <= 10"``."""
    parts = []
    if low is not None:
        parts.append(_bound(low, low_open, "low"))
    if high is not None:
        parts.append(_bound(high, high_open, "high"))
    return "a finite number" + (" " + " and ".join(parts) if parts else "")


def check_number(
    where: str,
    value: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    integer: bool = False,
    allow_inf: bool = False,
    error: type[Exception] = ValidationError,
) -> float:
    """``value`` as a float, or ``error`` naming ``where`` and the expected range.

    Args:
        where: the field's name as the user knows it (``"sensor.toml: intrinsics.fx"``).
        value: anything; booleans are refused although Python counts them as numbers.
        low, high: the bounds (None: unbounded on that side).
        low_open, high_open: whether the bound itself is excluded.
        integer: the value must be a whole number (returned as a float all the same;
            use :func:`check_integer` for an ``int``).
        allow_inf: +inf is accepted (a limit that is off), whatever ``high`` is: the
            bound applies to the finite values.
        error: the exception class to raise (a package's own ``ValidationError`` kin).
    """
    expected = describe_range(low, high, low_open=low_open, high_open=high_open)
    if integer:
        expected = expected.replace("a finite number", "a whole number", 1)
    if allow_inf:
        expected += " (or inf: off)"
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    number = float(value) if ok else math.nan
    if ok and not math.isfinite(number):
        ok = allow_inf and number == math.inf
    if ok and integer and math.isfinite(number) and number != math.floor(number):
        ok = False
    if ok and low is not None and (number < low or (low_open and number == low)):
        ok = False
    if (
        ok
        and high is not None
        and number != math.inf
        and (number > high or (high_open and number == high))
    ):
        ok = False
    if not ok:
        message = f"{where} must be {expected}, got {value!r}"
        raise error(message)
    return number


def check_integer(
    where: str,
    value: Any,
    *,
    low: int | None = None,
    high: int | None = None,
    allow_float: bool = True,
    error: type[Exception] = ValidationError,
) -> int:
    """``value`` as an int within [low, high].

    A whole float such as ``3.0`` is accepted unless ``allow_float`` is false (a field
    that is stored as given and used as an index must be an ``int`` already).
    """
    if not allow_float and isinstance(value, float):
        expected = describe_range(low, high).replace("a finite number", "an integer", 1)
        message = f"{where} must be {expected}, got {value!r}"
        raise error(message)
    number = check_number(where, value, low=low, high=high, integer=True, error=error)
    return int(number)


__all__ = ["check_integer", "check_number", "describe_range"]
