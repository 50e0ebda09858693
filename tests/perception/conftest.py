"""Fixtures of the perception tests: the real recordings and the synthetic renderer."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:  # the helper module perception_synthetic beside this file
    sys.path.insert(0, str(HERE))

#: The real recordings, kept in the project (tests/data/real, with their licences).
REAL_DATA = Path(__file__).resolve().parents[1] / "data" / "real"


@pytest.fixture(scope="session")
def real_data() -> Path:
    """The folder of real recordings; missing is a failure, never a skip."""
    folder = REAL_DATA.resolve()
    assert folder.is_dir(), f"real recordings not found at {folder} (tests/data/real)"
    return folder
