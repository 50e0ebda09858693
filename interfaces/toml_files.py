"""Reading a TOML settings file, with one wording for what can be wrong with it.

Every loader of a settings file (impedance parameters, robot profiles, perception
parameters, sensor descriptions and presets, evaluation suites) reads it through
:func:`read_toml` and passes its own error class, so that a file that is not UTF-8 text
or not TOML is refused the same way everywhere, naming the file and the byte or line.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any


def read_toml(path: Path, error: type[Exception]) -> dict[str, Any]:
    """The top-level table of the TOML file ``path``.

    Raises:
        ``error``: the file is not UTF-8 text (the message names the byte offset) or not
            valid TOML (tomllib's line and column), with the path first.
        OSError: the file cannot be read at all (the caller has checked it exists).
    """
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        message = f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason}); expected a TOML file"
        raise error(message) from exc
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        message = f"{path}: not valid TOML: {exc}"
        raise error(message) from exc


__all__ = ["read_toml"]
