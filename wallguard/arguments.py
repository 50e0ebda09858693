"""Argument types of the ``wallguard`` commands: every number bounded, checked at parse time.

``argparse`` calls a ``type=`` function on the text of an option; these raise
:class:`argparse.ArgumentTypeError`, which ``argparse`` turns into the usual
``wallguard CMD: error: argument --fps: ...`` line and exit status 2, before any work
starts. The rule and its wording are :func:`interfaces.validation.check_number`'s::

    parser.add_argument("--fps", type=number(low=0.0, low_open=True, high=MAX_FPS), default=30.0)
    parser.add_argument("--out", type=output_folder, required=True)

This module imports only the standard library and :mod:`interfaces.validation`, so
registering a command stays cheap.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path

from interfaces.errors import ValidationError
from interfaces.validation import check_integer, check_number

#: Frames per second a renderer or a source may be asked for (sensors reach 90; 1000 is generous).
MAX_FPS = 1000.0
#: Seconds one run may simulate, render or record (an hour).
MAX_DURATION_S = 3600.0
#: Frames one ``wallguard render`` may write.
MAX_FRAMES = 1_000_000
#: Image sides a renderer may be asked for, pixels (4K is 3840 x 2160).
MIN_SIDE, MAX_SIDE = 8, 4096
#: Robot damping B_e, N s/m (the paper's experiments use 1 to 6).
MAX_B_E = 1000.0
#: Random seeds: numpy's generators take non-negative integers; 32 bits are plenty.
MAX_SEED = 2**32 - 1


def _parse_float(text: str) -> float:
    try:
        return float(text)
    except ValueError as exc:
        message = f"must be a number, got {text!r}"
        raise argparse.ArgumentTypeError(message) from exc


def number(
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
    unit: str = "",
) -> Callable[[str], float]:
    """A ``type=`` for a finite number in a range (``unit`` is named in the error)."""

    def parse(text: str) -> float:
        value = _parse_float(text)
        try:
            return check_number(
                "the value" + (f" ({unit})" if unit else ""),
                value,
                low=low,
                high=high,
                low_open=low_open,
                high_open=high_open,
                error=argparse.ArgumentTypeError,
            )
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentTypeError(str(exc).replace(repr(value), repr(text))) from None

    parse.__name__ = "number"  # argparse names the type in "invalid number value"
    return parse


def integer(low: int | None = None, high: int | None = None) -> Callable[[str], int]:
    """A ``type=`` for a whole number in [low, high] (``"3"``; ``"3.0"`` and ``"1e3"`` too)."""

    def parse(text: str) -> int:
        try:
            value: float | int = int(text)
        except ValueError:
            value = _parse_float(text)
        return check_integer(
            "the value", value, low=low, high=high, error=argparse.ArgumentTypeError
        )

    parse.__name__ = "integer"
    return parse


#: ``--seed``: a non-negative integer.
seed = integer(0, MAX_SEED)


def output_folder(text: str) -> Path:
    """A ``type=`` for an output folder: it may exist as a folder, or not yet; an existing
    file (or a path through one) is refused before anything is computed."""
    path = Path(text)
    if not text:
        message = "must name a folder, got ''"
        raise argparse.ArgumentTypeError(message)
    if path.exists() and not path.is_dir():
        message = f"{text!r} is an existing file, not a folder; name a folder to write into"
        raise argparse.ArgumentTypeError(message)
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            message = f"{text!r} lies under {str(parent)!r}, which is a file, not a folder"
            raise argparse.ArgumentTypeError(message)
    return path


def number_list(
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    max_items: int = 1000,
) -> Callable[[str], list[float]]:
    """A ``type=`` for comma-separated numbers (``"0.5,1,2"``): at least one, each in range."""
    check = number(low, high, low_open=low_open)

    def parse(text: str) -> list[float]:
        items = [item.strip() for item in text.split(",")]
        if not any(items):
            message = f"must be one or more numbers separated by commas, got {text!r}"
            raise argparse.ArgumentTypeError(message)
        if "" in items:
            message = f"has an empty item between commas: {text!r}"
            raise argparse.ArgumentTypeError(message)
        if len(items) > max_items:
            message = f"has {len(items)} values; at most {max_items}"
            raise argparse.ArgumentTypeError(message)
        values = []
        for k, item in enumerate(items):
            try:
                values.append(check(item))
            except argparse.ArgumentTypeError as exc:
                message = f"item {k + 1}: {exc}"
                raise argparse.ArgumentTypeError(message) from None
        return values

    parse.__name__ = "number list"
    return parse


def resolution(text: str) -> tuple[int, int]:
    """A ``type=`` for ``WIDTHxHEIGHT`` (``"320x240"``), each side in [MIN_SIDE, MAX_SIDE]."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError as exc:
        message = f"must be WIDTHxHEIGHT in pixels (e.g. 320x240), got {text!r}"
        raise argparse.ArgumentTypeError(message) from exc
    for name, side in (("width", width), ("height", height)):
        if not MIN_SIDE <= side <= MAX_SIDE:
            message = f"the {name} must be {MIN_SIDE}..{MAX_SIDE} pixels, got {side} in {text!r}"
            raise argparse.ArgumentTypeError(message)
    return width, height


def as_text(parse: Callable[[str], object]) -> Callable[[str], str]:
    """The same check, handing on the text unchanged (for a command that parses it itself)."""

    def check(text: str) -> str:
        parse(text)
        return text

    check.__name__ = getattr(parse, "__name__", "value")
    return check


def frame_count(duration: float, fps: float, where: str) -> int:
    """Frames in ``duration`` seconds at ``fps``, or :class:`ValidationError` naming
    ``where`` when more than :data:`MAX_FRAMES` (checked before any frame is made)."""
    frames = duration * fps
    if not math.isfinite(frames) or frames > MAX_FRAMES:
        message = (
            f"{where}: {duration:g} s at {fps:g} frames/s is {frames:.3g} frames; "
            f"at most {MAX_FRAMES:,} in one run"
        )
        raise ValidationError(message)
    return int(frames)


__all__ = [
    "MAX_B_E",
    "MAX_DURATION_S",
    "MAX_FPS",
    "MAX_FRAMES",
    "MAX_SEED",
    "MAX_SIDE",
    "MIN_SIDE",
    "as_text",
    "frame_count",
    "integer",
    "number",
    "number_list",
    "output_folder",
    "resolution",
    "seed",
]
