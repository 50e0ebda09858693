"""Fixtures of the perception tests: the shared real recordings and the synthetic renderer."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:  # the helper module perception_synthetic beside this file
    sys.path.insert(0, str(HERE))

#: ``../shared`` beside the repository root (CI has it there too).
SHARED = Path(__file__).resolve().parents[2] / ".." / "shared"


@pytest.fixture(scope="session")
def real_data() -> Path:
    """The folder of real recordings; missing is a failure, never a skip."""
    folder = (SHARED / "data" / "real").resolve()
    assert folder.is_dir(), (
        f"shared real data not found at {folder}: the tests need ../shared beside the repo"
    )
    return folder
