"""Shared types of WallGuard: frozen dataclasses with validation, no behaviour.

Every core package (``perception``, ``avoidance``, ``robot``, ``datasets``) may import
this package; none of them imports another core package or the application package
``wallguard``.

Conventions (all packages):

* SI units: metres, seconds, radians, newtons, kilograms.
* Robot base frame: x forward, y left, z up, origin on the floor under the robot's centre.
* Camera optical frame: z forward, x right, y down (OpenCV).
* Pixel ``(u, v)`` (column, row) has its centre at integer coordinates: a depth ``z`` at
  pixel ``(u, v)`` deprojects to ``x = (u - cx) z / fx``, ``y = (v - cy) z / fy``.
* Transforms are named ``a2b`` (maps coordinates in frame ``a`` to frame ``b``), points by
  frame (``points_cam``, ``points_base``).
"""

from interfaces.errors import WallGuardError
from interfaces.frames import CloudFrame, DepthFrame, Frame, ScanFrame
from interfaces.obstacle import Obstacle
from interfaces.scene import (
    BoxObstacle,
    CircleObstacle,
    MeshObstacle,
    PointObstacle,
    RobotSpec,
    Scene,
    SceneObstacle,
)
from interfaces.sensor import Intrinsics, Mount, ScanGeometry, SensorDescription
from interfaces.state import RobotState, VelocityCommand

__all__ = [
    "BoxObstacle",
    "CircleObstacle",
    "CloudFrame",
    "DepthFrame",
    "Frame",
    "Intrinsics",
    "MeshObstacle",
    "Mount",
    "Obstacle",
    "PointObstacle",
    "RobotSpec",
    "RobotState",
    "ScanFrame",
    "ScanGeometry",
    "Scene",
    "SceneObstacle",
    "SensorDescription",
    "VelocityCommand",
    "WallGuardError",
]
