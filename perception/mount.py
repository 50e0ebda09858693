"""Sensor-to-base transforms and floor-plane geometry.

A plane is ``(a, b, c, d)`` with unit normal ``n = (a, b, c)`` pointing up (away from the
floor, towards the sensor): a point ``p`` lies ``n . p + d`` metres above it.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from interfaces.sensor import OPTICAL2BODY, SensorDescription

Plane = tuple[float, float, float, float]

#: The floor of the robot base frame: z = 0, normal +z.
BASE_FLOOR: Plane = (0.0, 0.0, 1.0, 0.0)


def stated_body2base(sensor: SensorDescription) -> npt.NDArray[np.float64]:
    """(4, 4) float64 sensor body frame -> the base frame the sensor description states.

    Without a ``[mount]`` this is the identity: the "stated base frame" is then the
    sensor's own body frame (x forward, y left, z up), and ``ground = "auto"`` finds the
    floor in it.
    """
    if sensor.mount is None:
        return np.eye(4)
    return sensor.mount.body2base()


def optical2base_from(body2base: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """(4, 4) camera optical frame -> base frame, from the body -> base transform."""
    out = body2base.copy()
    out[:3, :3] = body2base[:3, :3] @ OPTICAL2BODY
    return out


def fit_plane(points: npt.NDArray[np.float64], up: npt.NDArray[np.float64]) -> Plane:
    """Least-squares plane through ``points`` (N >= 3, (N, 3) metres), normal towards ``up``."""
    centre = points.mean(axis=0)
    centred = points - centre
    cov = centred.T @ centred
    _, vectors = np.linalg.eigh(cov)
    n = vectors[:, 0]
    if float(n @ up) < 0:
        n = -n
    n = n / np.linalg.norm(n)
    d = -float(n @ centre)
    return (float(n[0]), float(n[1]), float(n[2]), d)


def plane_heights(points: npt.NDArray[np.floating], plane: Plane) -> npt.NDArray[np.float64]:
    """(N,) float64 signed height of each point above ``plane``, metres."""
    a, b, c, d = plane
    p = np.asarray(points, dtype=np.float64)
    return p[:, 0] * a + p[:, 1] * b + p[:, 2] * c + d


def angle_between(n1: npt.ArrayLike, n2: npt.ArrayLike) -> float:
    """Angle between two directions, radians in [0, pi]."""
    a = np.asarray(n1, dtype=np.float64)
    b = np.asarray(n2, dtype=np.float64)
    cos = float(a @ b) / (float(np.linalg.norm(a)) * float(np.linalg.norm(b)))
    return math.acos(max(-1.0, min(1.0, cos)))


def rotation_between(n: npt.ArrayLike, target: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """(3, 3) the smallest rotation R with ``R n = target`` (both unit vectors).

    Its axis is perpendicular to both, so levelling a floor normal towards +z turns the
    frame about a horizontal axis only and keeps the heading.
    """
    a = np.asarray(n, dtype=np.float64)
    a = a / np.linalg.norm(a)
    b = np.asarray(target, dtype=np.float64)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s = float(np.linalg.norm(axis))
    c = float(a @ b)
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        # Opposite directions: half a turn about any axis perpendicular to a.
        perp = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(a, [0.0, 1.0, 0.0])
        perp /= np.linalg.norm(perp)
        return 2.0 * np.outer(perp, perp) - np.eye(3)
    k = axis / s
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + s * kx + (1.0 - c) * (kx @ kx)


def level_transform(plane: Plane) -> npt.NDArray[np.float64]:
    """(4, 4) frame of ``plane`` -> a levelled frame in which the plane is z = 0.

    The rotation is the smallest that turns the plane's normal to +z; the shift moves the
    plane to z = 0 straight up or down. Then the levelled z of a point is its height above
    the plane, and the origin keeps its x, y.
    """
    n = np.asarray(plane[:3], dtype=np.float64)
    t = np.eye(4)
    t[:3, :3] = rotation_between(n, [0.0, 0.0, 1.0])
    t[2, 3] = plane[3]
    return t


def transform_plane(plane: Plane, a2b: npt.NDArray[np.float64]) -> Plane:
    """A plane given in frame a, expressed in frame b (``a2b`` a rigid (4, 4) transform)."""
    n_a = np.asarray(plane[:3], dtype=np.float64)
    r = a2b[:3, :3]
    t = a2b[:3, 3]
    n_b = r @ n_a
    d_b = plane[3] - float(n_b @ t)
    return (float(n_b[0]), float(n_b[1]), float(n_b[2]), d_b)


def se2_matrix(dx: float, dy: float, dtheta: float) -> npt.NDArray[np.float64]:
    """(3, 3) homogeneous 2-D transform of a pose (dx, dy, dtheta)."""
    c, s = math.cos(dtheta), math.sin(dtheta)
    return np.array([[c, -s, dx], [s, c, dy], [0.0, 0.0, 1.0]])
