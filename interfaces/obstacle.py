"""An obstacle as the impedance model sees it."""

from __future__ import annotations

import math
from dataclasses import dataclass

from interfaces.errors import ValidationError


def _finite(name: str, values: tuple[float, ...], length: int) -> None:
    if len(values) != length:
        message = f"{name} must have {length} elements, got {len(values)}: {values!r}"
        raise ValidationError(message)
    if not all(math.isfinite(v) for v in values):
        message = f"{name} must be finite, got {values!r}"
        raise ValidationError(message)


@dataclass(frozen=True, slots=True)
class Obstacle:
    """One obstacle (a cluster of points, a tracked object, or an exact scene primitive).

    Attributes:
        id: stable identifier (track id across frames, or the scene's obstacle index).
        nearest: (x, y) metres, robot base frame: the obstacle's point nearest the robot
            centre, projected on the ground plane. This is the model's X_o.
        centroid: (x, y, z) metres, robot base frame.
        extent: (dx, dy, dz) metres, axis-aligned size in the robot base frame.
        height: metres, top of the obstacle above the floor.
        n_points: number of sensor points supporting it (0 for exact obstacles).
        velocity: (vx, vy) m/s of the obstacle in the same frame as ``nearest``
            (zero for static ones or untracked clusters).
    """

    id: int
    nearest: tuple[float, float]
    centroid: tuple[float, float, float] = (0.0, 0.0, 0.0)
    extent: tuple[float, float, float] = (0.0, 0.0, 0.0)
    height: float = 0.0
    n_points: int = 0
    velocity: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        _finite("Obstacle.nearest", self.nearest, 2)
        _finite("Obstacle.centroid", self.centroid, 3)
        _finite("Obstacle.extent", self.extent, 3)
        _finite("Obstacle.velocity", self.velocity, 2)
        if self.n_points < 0:
            message = f"Obstacle.n_points must be >= 0, got {self.n_points!r}"
            raise ValidationError(message)

    def to_json(self) -> dict[str, object]:
        """The JSON form used by ``wallguard perceive`` and ``obstacles.jsonl``."""
        return {
            "id": self.id,
            "nearest": list(self.nearest),
            "centroid": list(self.centroid),
            "extent": list(self.extent),
            "height": self.height,
            "n_points": self.n_points,
            "velocity": list(self.velocity),
        }
