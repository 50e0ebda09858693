"""Writing output files so that nothing half-written ever looks complete."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


def write_atomic(path: Path, data: bytes | str) -> None:
    """Write ``data`` to ``path`` through a hidden temporary file beside it, flushed to
    disk and then renamed over ``path``: a reader sees the old file or the whole new one.
    The temporary file is removed if the write fails."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    payload = data.encode("utf-8") if isinstance(data, str) else data
    try:
        with tmp.open("wb") as handle:
            handle.write(payload)
            handle.flush()
            os.fsync(handle.fileno())
        tmp.replace(path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_json_atomic(path: Path, document: Any, **dumps: Any) -> None:
    """:func:`write_atomic` of ``document`` as indented JSON with a final newline."""
    write_atomic(path, json.dumps(document, indent=2, **dumps) + "\n")
