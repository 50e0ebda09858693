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

The names below are imported on first use (PEP 562), so that importing a light
sub-module (``interfaces.errors``, ``interfaces.validation``, ``interfaces.stages``) does
not load numpy: ``wallguard --help`` and the error classes stay cheap.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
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

#: Where each public name lives (the sub-module imported when the name is first read).
_HOMES = {
    "BoxObstacle": "interfaces.scene",
    "CircleObstacle": "interfaces.scene",
    "CloudFrame": "interfaces.frames",
    "DepthFrame": "interfaces.frames",
    "Frame": "interfaces.frames",
    "Intrinsics": "interfaces.sensor",
    "MeshObstacle": "interfaces.scene",
    "Mount": "interfaces.sensor",
    "Obstacle": "interfaces.obstacle",
    "PointObstacle": "interfaces.scene",
    "RobotSpec": "interfaces.scene",
    "RobotState": "interfaces.state",
    "ScanFrame": "interfaces.frames",
    "ScanGeometry": "interfaces.sensor",
    "Scene": "interfaces.scene",
    "SceneObstacle": "interfaces.scene",
    "SensorDescription": "interfaces.sensor",
    "VelocityCommand": "interfaces.state",
    "WallGuardError": "interfaces.errors",
}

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


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        message = f"module 'interfaces' has no attribute {name!r}"
        raise AttributeError(message)
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value  # later reads skip this function
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_HOMES])
