"""Fixtures of the datasets tests: the real recordings and small scenes."""

from __future__ import annotations

from pathlib import Path

import pytest

from interfaces.scene import BoxObstacle, CircleObstacle, PointObstacle, RobotSpec, Scene

#: The real recordings, kept in the project (tests/data/real, with their licences).
REAL_DATA = Path(__file__).resolve().parents[1] / "data" / "real"


@pytest.fixture(scope="session")
def real_data() -> Path:
    """The folder of real recordings; missing is a failure, never a skip."""
    folder = REAL_DATA.resolve()
    assert folder.is_dir(), f"real recordings not found at {folder} (tests/data/real)"
    return folder


@pytest.fixture
def small_scene() -> Scene:
    """A box, a cylinder and a pole in front of a robot heading along +x."""
    return Scene(
        robot=RobotSpec(x=0.0, y=0.0, theta=0.0, goal=(4.0, 0.0), speed=0.5),
        obstacles=(
            BoxObstacle(center=(2.0, 0.5), size=(0.4, 0.6), yaw=0.3, height=0.6, name="box"),
            CircleObstacle(center=(1.6, -0.6), radius=0.2, height=0.5, name="bin"),
            PointObstacle(position=(3.0, 0.0), height=0.8, name="pole"),
        ),
        duration=4.0,
        name="small",
    )
