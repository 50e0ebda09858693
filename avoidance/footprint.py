"""A robot's footprint on the floor: distances from its boundary and the model's points.

The pose (x, y, theta) is the robot's rotation centre (the drive axle's midpoint of a
differential drive) in the world (odometry) frame; theta is the heading, x forward. A
footprint is convex: a circle of radius R, or a rectangle length x width (length along
the robot's x axis). ``rotation_centre`` is where the rotation centre sits in the
footprint's own frame, measured from the footprint's centre: a wheelchair that turns
about a drive axle 0.25 m behind the seat's centre has ``rotation_centre = (-0.25, 0)``.

Three things are computed for obstacle points P (world frame), all vectorised:

* :meth:`Footprint.nearest`: the signed distance from the boundary (negative inside),
  the nearest boundary point, and the outward unit normal there (pointing from the
  boundary towards the obstacle point; for a point inside, the normal of the nearest side).
* :func:`model_points`: the paper's model (eqs. 1-10) measures its walls q_i from one
  point X_e, the robot's centre. For a footprint that is not the reference circle, each
  obstacle point X_o is replaced by a virtual point

      X_o' = X_e + (d + r_ref) u,

  with d the boundary distance, u the outward normal at the nearest boundary point and
  r_ref the profile's reference radius. Then ||X_e - X_o'|| = d + r_ref: wall i acts at a
  clearance q_i - r_ref from the boundary, wherever on the boundary the obstacle is, and
  the model's force (along n = -u) pushes along the boundary normal. The model runs
  unchanged on X_o'. For a circle of radius r_ref centred on the rotation centre it is the
  identity (u points from the centre to X_o and d + r_ref = ||X_o - X_e||).
* :attr:`Footprint.sweep_radius`: how far any boundary point moves, per radian, when the
  footprint turns about the rotation centre (0 for a circle centred on it): turning by phi
  changes every boundary distance by at most ``sweep_radius * phi``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from avoidance.errors import AvoidanceError
from interfaces.validation import check_number

FloatArray = npt.NDArray[np.float64]
Shape = Literal["circle", "rectangle"]
Pose = tuple[float, float, float]

#: The largest footprint dimension accepted, metres (a vehicle, not a building).
MAX_FOOTPRINT_SIZE = 3.0


class FootprintError(AvoidanceError, ValueError):
    """A footprint's geometry breaks a rule; the message names the field and the rule."""


@dataclass(frozen=True, slots=True)
class Footprint:
    """A convex footprint: ``circle`` (radius) or ``rectangle`` (length x width).

    Attributes:
        shape: "circle" or "rectangle".
        radius: circle radius, metres (circle only).
        length: extent along the robot's x axis, metres (rectangle only).
        width: extent along the robot's y axis, metres (rectangle only).
        rotation_centre: (2,) metres, the rotation centre in the footprint's frame,
            measured from the footprint's centre (x forward, y left).
    """

    shape: Shape
    radius: float = 0.0
    length: float = 0.0
    width: float = 0.0
    rotation_centre: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if self.shape not in ("circle", "rectangle"):
            message = f"Footprint.shape must be 'circle' or 'rectangle', got {self.shape!r}"
            raise FootprintError(message)
        size = dict(low=0.0, low_open=True, high=MAX_FOOTPRINT_SIZE, error=FootprintError)
        if self.shape == "circle":
            r = check_number("Footprint.radius (m)", self.radius, **size)  # type: ignore[arg-type]
            object.__setattr__(self, "radius", r)
        else:
            length = check_number("Footprint.length (m)", self.length, **size)  # type: ignore[arg-type]
            width = check_number("Footprint.width (m)", self.width, **size)  # type: ignore[arg-type]
            object.__setattr__(self, "length", length)
            object.__setattr__(self, "width", width)
        centre = self.rotation_centre
        if not isinstance(centre, (list, tuple)) or len(centre) != 2:
            message = f"Footprint.rotation_centre must be a pair [x, y] (metres), got {centre!r}"
            raise FootprintError(message)
        pair = tuple(
            check_number(
                f"Footprint.rotation_centre[{k}] (m)",
                c,
                low=-MAX_FOOTPRINT_SIZE,
                high=MAX_FOOTPRINT_SIZE,
                error=FootprintError,
            )
            for k, c in enumerate(centre)
        )
        object.__setattr__(self, "rotation_centre", (pair[0], pair[1]))

    @classmethod
    def circle(cls, radius: float, rotation_centre: tuple[float, float] = (0.0, 0.0)) -> Footprint:
        """A circle of ``radius`` metres."""
        return cls("circle", radius=radius, rotation_centre=rotation_centre)

    @classmethod
    def rectangle(
        cls, length: float, width: float, rotation_centre: tuple[float, float] = (0.0, 0.0)
    ) -> Footprint:
        """A rectangle ``length`` (along x) by ``width`` (along y) metres."""
        return cls("rectangle", length=length, width=width, rotation_centre=rotation_centre)

    @property
    def centre_base(self) -> FloatArray:
        """(2,) metres: the footprint's centre in the robot base frame (origin: rotation centre)."""
        return -np.asarray(self.rotation_centre, dtype=np.float64)

    @property
    def sweep_radius(self) -> float:
        """Metres per radian: the most a boundary point moves when the footprint turns
        about the rotation centre (the farthest corner's distance; a circle's offset)."""
        c = self.centre_base
        if self.shape == "circle":
            return float(np.hypot(*c))
        hx, hy = self.length / 2, self.width / 2
        corners = c[None, :] + np.array([[hx, hy], [hx, -hy], [-hx, hy], [-hx, -hy]])
        return float(np.hypot(*corners.T).max())

    @property
    def circumradius(self) -> float:
        """Metres: the farthest footprint point from the rotation centre."""
        if self.shape == "circle":
            return self.radius + float(np.hypot(*self.centre_base))
        return self.sweep_radius

    def is_reference_circle(self, reference_radius: float) -> bool:
        """Whether :func:`model_points` is the identity for this footprint."""
        return (
            self.shape == "circle"
            and self.rotation_centre == (0.0, 0.0)
            and math.isclose(self.radius, reference_radius)
        )

    def nearest(
        self, pose: Pose, points_world: npt.ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Signed boundary distance, nearest boundary point and outward normal.

        Args:
            pose: (x, y, theta) of the rotation centre, world frame, metres and radians.
            points_world: (P, 2) metres, world frame.

        Returns:
            distance: (P,) metres, negative inside the footprint.
            boundary_world: (P, 2) metres, the nearest boundary point.
            normal_world: (P, 2) unit vectors, outward normal at that boundary point
                (from the boundary towards an outside point).
        """
        points = _as_points(points_world)
        x, y, theta = (float(v) for v in pose)
        c, s = math.cos(theta), math.sin(theta)
        base2world = np.array([[c, -s], [s, c]])
        # world -> base (rows times R is R^T applied), then base -> footprint frame
        local = (points - np.array([x, y])) @ base2world - self.centre_base
        if self.shape == "circle":
            distance, boundary, normal = _circle_nearest(local, self.radius)
        else:
            distance, boundary, normal = _rectangle_nearest(local, self.length / 2, self.width / 2)
        boundary_world = (boundary + self.centre_base) @ base2world.T + np.array([x, y])
        normal_world = normal @ base2world.T
        return distance, boundary_world, normal_world

    def signed_distance(self, pose: Pose, points_world: npt.ArrayLike) -> FloatArray:
        """(P,) metres from the boundary to each point (negative inside)."""
        return self.nearest(pose, points_world)[0]

    def outline(self, pose: Pose, n: int = 64) -> FloatArray:
        """(N, 2) metres, world frame: the boundary as a closed polygon (for drawing)."""
        if self.shape == "circle":
            a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
            local = self.radius * np.stack([np.cos(a), np.sin(a)], axis=1)
        else:
            hx, hy = self.length / 2, self.width / 2
            local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        x, y, theta = (float(v) for v in pose)
        c, s = math.cos(theta), math.sin(theta)
        base = local + self.centre_base
        return base @ np.array([[c, s], [-s, c]]) + np.array([x, y])

    def to_dict(self) -> dict[str, Any]:
        """The profile file's ``[footprint]`` table."""
        if self.shape == "circle":
            table: dict[str, Any] = {"shape": "circle", "radius": self.radius}
        else:
            table = {"shape": "rectangle", "length": self.length, "width": self.width}
        table["rotation_centre"] = list(self.rotation_centre)
        return table


def model_points(
    footprint: Footprint, pose: Pose, points_world: npt.ArrayLike, reference_radius: float
) -> FloatArray:
    """The virtual obstacle points X_o' that the paper's model sees (see the module docstring).

    Args:
        footprint: the robot's footprint.
        pose: (x, y, theta) of the rotation centre (X_e), world frame.
        points_world: (P, 2) metres, world frame: the obstacles' nearest points X_o.
        reference_radius: r_ref, metres: the radius the model's walls are measured from.

    Returns:
        (P, 2) metres, world frame: X_o' = X_e + max(d + r_ref, 0) u. A point deeper inside
        the footprint than r_ref maps onto X_e itself (the model has no direction for it;
        the safety layer stops the robot long before that).
    """
    points = _as_points(points_world)
    if footprint.is_reference_circle(reference_radius):
        return points.copy()
    distance, _, normal = footprint.nearest(pose, points)
    reach = np.maximum(distance + reference_radius, 0.0)
    return np.array([pose[0], pose[1]], dtype=np.float64) + reach[:, None] * normal


def _as_points(points: npt.ArrayLike) -> FloatArray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.size == 0:
        return arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        message = f"obstacle points must have shape (P, 2), got {arr.shape}"
        raise FootprintError(message)
    return arr


def _circle_nearest(local: FloatArray, radius: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    r = np.hypot(local[:, 0], local[:, 1])
    safe = np.where(r > 0.0, r, 1.0)
    normal = np.where((r > 0.0)[:, None], local / safe[:, None], np.array([1.0, 0.0]))
    return r - radius, radius * normal, normal


def _rectangle_nearest(
    local: FloatArray, hx: float, hy: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    half = np.array([hx, hy])
    q = np.abs(local) - half  # per-axis excess over the half-size
    outside = (q > 0.0).any(axis=1)
    # outside: the nearest point is the clamp; the normal points from it to the point
    boundary = np.clip(local, -half, half)
    gap = local - boundary
    distance = np.hypot(gap[:, 0], gap[:, 1])
    normal = gap / np.where(distance > 0.0, distance, 1.0)[:, None]
    # inside (or on the boundary): the nearest side, and its outward normal
    flat = ~outside | (distance == 0.0)
    if flat.any():
        sign = np.where(local[flat] >= 0.0, 1.0, -1.0)
        x_side = q[flat, 0] >= q[flat, 1]
        side = local[flat].copy()
        side_normal = np.zeros_like(side)
        side[x_side, 0] = sign[x_side, 0] * hx
        side[~x_side, 1] = sign[~x_side, 1] * hy
        side_normal[x_side, 0] = sign[x_side, 0]
        side_normal[~x_side, 1] = sign[~x_side, 1]
        boundary[flat] = side
        normal[flat] = side_normal
        distance[flat] = np.maximum(q[flat, 0], q[flat, 1])
    return distance, boundary, normal


__all__ = ["Footprint", "FootprintError", "model_points"]
