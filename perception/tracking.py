"""Tracking: stable obstacle ids and velocities across frames.

Each track is a constant-velocity Kalman filter on a cluster's ground-plane centroid,
state ``(x, y, vx, vy)`` in the current robot base frame, with piecewise-constant white
acceleration noise ``accel_sigma`` and centroid noise ``measurement_sigma``. Noise is the
same on both axes and the axes do not interact, so the 4x4 covariance is
``kron(P2, I2)`` with one 2x2 block ``P2 = [[pxx, pxv], [pxv, pvv]]`` per track, which
stays so under prediction, update and rotation: the filter is exact with three numbers
per track. Per frame:

1. (optional) ego-motion: with the robot's motion since the previous frame
   (``base_motion``), tracks are moved into the new base frame, so that velocities are
   over the ground; without it the robot is taken to stand still and velocities are
   relative to it;
2. predict every track by the time since the previous frame;
3. associate detections with tracks by the minimum total distance between predicted
   and measured centroids (``scipy.optimize.linear_sum_assignment``), pairs farther than
   ``gate`` apart excluded;
4. update matched tracks; start a tentative track for every unmatched detection;
5. a track is confirmed after ``confirm_frames`` hits; a tentative track is dropped at its
   first miss, a confirmed one after more than ``max_misses`` consecutive misses (it
   coasts, shifted by its prediction, until then).

The reported obstacles are the confirmed tracks: the measured geometry of this frame's
cluster (so ``nearest`` is exactly what the sensor saw) with the filtered velocity.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numba as nb
import numpy as np
import numpy.typing as npt
from scipy.optimize import linear_sum_assignment

from interfaces.obstacle import Obstacle
from perception.clusters import (
    G_CX,
    G_CY,
    G_NX,
    G_NY,
    N_GEOMETRY,
    geometry_from_obstacles,
    obstacle_from_geometry,
)
from perception.errors import FrameError
from perception.params import TrackingParams


@nb.njit(cache=True, nogil=True)
def _predict_cost(x: Any, p: Any, dt: float, q: float, z: Any) -> Any:
    """Predict the tracks by ``dt`` in place; returns the (T, D) distance matrix between
    predicted positions and the detections ``z`` ((D, 2) metres)."""
    if dt > 0:
        q11 = q * dt**4 / 4.0
        q12 = q * dt**3 / 2.0
        q22 = q * dt * dt
        for i in range(x.shape[0]):
            x[i, 0] += dt * x[i, 2]
            x[i, 1] += dt * x[i, 3]
            pxx, pxv, pvv = p[i, 0], p[i, 1], p[i, 2]
            # P2 <- F P2 F^T + Q, F = [[1, dt], [0, 1]]
            p[i, 0] = pxx + 2.0 * dt * pxv + dt * dt * pvv + q11
            p[i, 1] = pxv + dt * pvv + q12
            p[i, 2] = pvv + q22
    cost = np.empty((x.shape[0], z.shape[0]))
    for i in range(x.shape[0]):
        for j in range(z.shape[0]):
            cost[i, j] = math.hypot(x[i, 0] - z[j, 0], x[i, 1] - z[j, 1])
    return cost


@nb.njit(cache=True, nogil=True)
def _correct(
    x: Any,
    p: Any,
    hits: Any,
    misses: Any,
    track_geometry: Any,
    geometry: Any,
    rows: Any,
    cols: Any,
    r: float,
    confirm_frames: int,
    max_misses: int,
) -> Any:
    """Update matched tracks (``rows``) with detections (``cols``) in place, count hits and
    misses; returns (T,) bool which tracks stay alive."""
    n = x.shape[0]
    hit = np.zeros(n, dtype=np.bool_)
    for k in range(rows.shape[0]):
        i = rows[k]
        j = cols[k]
        hit[i] = True
        pxx, pxv, pvv = p[i, 0], p[i, 1], p[i, 2]
        k_pos = pxx / (pxx + r)
        k_vel = pxv / (pxx + r)
        for a in range(2):
            innovation = geometry[j, G_CX + a] - x[i, a]
            x[i, a] += k_pos * innovation
            x[i, 2 + a] += k_vel * innovation
        # P2 <- (I - K H) P2, H = [1, 0]
        p[i, 0] = (1.0 - k_pos) * pxx
        p[i, 1] = (1.0 - k_pos) * pxv
        p[i, 2] = pvv - k_vel * pxv
        for c in range(geometry.shape[1]):
            track_geometry[i, c] = geometry[j, c]
    alive = np.empty(n, dtype=np.bool_)
    for i in range(n):
        if hit[i]:
            hits[i] += 1
            misses[i] = 0
        else:
            misses[i] += 1
        if hits[i] >= confirm_frames:
            alive[i] = misses[i] <= max_misses
        else:
            alive[i] = misses[i] == 0
    return alive


@nb.njit(cache=True, nogil=True)
def _report(x: Any, hits: Any, misses: Any, track_geometry: Any, confirm_frames: int) -> Any:
    """Indices of the confirmed tracks and their geometry, coasting ones shifted by their
    prediction."""
    shown = np.flatnonzero(hits >= confirm_frames)
    g = np.empty((shown.size, track_geometry.shape[1]))
    for k in range(shown.size):
        i = shown[k]
        for c in range(track_geometry.shape[1]):
            g[k, c] = track_geometry[i, c]
        if misses[i] > 0:
            dx = x[i, 0] - track_geometry[i, G_CX]
            dy = x[i, 1] - track_geometry[i, G_CY]
            g[k, G_NX] += dx
            g[k, G_NY] += dy
            g[k, G_CX] += dx
            g[k, G_CY] += dy
    return shown, g


class Tracker:
    """Multi-obstacle tracker (see the module docstring); one per sensor stream."""

    def __init__(self, params: TrackingParams | None = None) -> None:
        self.params = params if params is not None else TrackingParams()
        self._next_id = 1
        self.reset()

    def reset(self) -> None:
        """Drop every track (ids keep increasing, so they are never reused)."""
        self._x = np.zeros((0, 4))
        self._p = np.zeros((0, 3))  # pxx, pxv, pvv of each track's 2x2 block
        self._ids = np.zeros(0, dtype=np.int64)
        self._hits = np.zeros(0, dtype=np.int64)
        self._misses = np.zeros(0, dtype=np.int64)
        self._geometry = np.zeros((0, N_GEOMETRY))  # last measured geometry per track
        self._t: float | None = None

    @property
    def n_tracks(self) -> int:
        """Tracks alive, tentative and confirmed."""
        return int(self._ids.size)

    def velocity_sigma(self) -> npt.NDArray[np.float64]:
        """(T,) float64 standard deviation of each track's velocity, m/s, per axis."""
        return np.sqrt(self._p[:, 2])

    def update(
        self,
        detections: Sequence[Obstacle],
        t: float,
        base_motion: tuple[float, float, float] | None = None,
    ) -> tuple[Obstacle, ...]:
        """Advance the tracks to time ``t`` with this frame's detections.

        Args:
            detections: this frame's clusters (base frame).
            t: the frame's time, seconds; must not decrease.
            base_motion: (dx, dy, dtheta) m, m, rad: the pose of the current base frame in
                the previous one (odometry since the previous frame), or None.

        Returns:
            the confirmed tracks as obstacles (ids stable across frames), nearest first.
        """
        return self.update_geometry(geometry_from_obstacles(detections), t, base_motion)

    def update_geometry(
        self,
        geometry: npt.NDArray[np.float64],
        t: float,
        base_motion: tuple[float, float, float] | None = None,
    ) -> tuple[Obstacle, ...]:
        """As :meth:`update`, with the detections as a (k, 10) float64 geometry table
        (:func:`perception.clusters.geometry_of`); the pipeline's fast path."""
        prm = self.params
        if not math.isfinite(t):
            message = f"frame timestamp must be finite, got {t!r}"
            raise FrameError(message)
        dt = 0.0
        if self._t is not None:
            dt = t - self._t
            if dt < 0:
                message = (
                    f"frame timestamp went backwards: {t!r} s after {self._t!r} s "
                    "(reset the pipeline to start a new sequence)"
                )
                raise FrameError(message)
            if dt > prm.max_dt:
                self.reset()
                dt = 0.0
        self._t = t
        if base_motion is not None and self.n_tracks:
            self._apply_motion(base_motion)

        n_det = geometry.shape[0]
        rows = cols = np.zeros(0, dtype=np.int64)
        if self.n_tracks:
            cost = _predict_cost(
                self._x, self._p, dt, prm.accel_sigma**2, geometry[:, G_CX : G_CY + 1]
            )
            if n_det:
                rows, cols = linear_sum_assignment(
                    np.where(cost <= prm.gate, cost, prm.gate * 1e3 + 1.0)
                )
                keep = cost[rows, cols] <= prm.gate
                rows, cols = rows[keep], cols[keep]
            alive = _correct(
                self._x,
                self._p,
                self._hits,
                self._misses,
                self._geometry,
                geometry,
                rows,
                cols,
                prm.measurement_sigma**2,
                prm.confirm_frames,
                prm.max_misses,
            )
            if not alive.all():
                self._keep(alive)
        if cols.size < n_det:
            new = np.ones(n_det, dtype=bool)
            new[cols] = False
            self._start(geometry[new])

        shown, g = _report(self._x, self._hits, self._misses, self._geometry, prm.confirm_frames)
        if shown.size == 0:
            return ()
        ids = self._ids[shown]
        order = np.lexsort((ids, np.hypot(g[:, G_NX], g[:, G_NY]))).tolist()
        vel = self._x[shown, 2:].tolist()
        id_list = ids.tolist()
        return tuple(
            obstacle_from_geometry(id_list[i], g[i], (vel[i][0], vel[i][1])) for i in order
        )

    # -- bookkeeping ----------------------------------------------------------------------

    def _apply_motion(self, base_motion: tuple[float, float, float]) -> None:
        dx, dy, dth = (float(v) for v in base_motion)
        if not all(math.isfinite(v) for v in (dx, dy, dth)):
            message = f"base_motion must be finite (dx, dy, dtheta), got {base_motion!r}"
            raise FrameError(message)
        c, s = math.cos(dth), math.sin(dth)
        rot_t = np.array([[c, s], [-s, c]])  # R(dtheta)^T
        shift = np.array([dx, dy])
        # Positions p_new = R^T (p_old - t), velocities v_new = R^T v_old; the isotropic
        # covariance is unchanged by the rotation.
        self._x[:, :2] = (self._x[:, :2] - shift) @ rot_t.T
        self._x[:, 2:] = self._x[:, 2:] @ rot_t.T
        g = self._geometry
        for a, b in ((G_NX, G_NY), (G_CX, G_CY)):
            g[:, a : b + 1] = (g[:, a : b + 1] - shift) @ rot_t.T

    def _keep(self, alive: npt.NDArray[np.bool_]) -> None:
        self._x = self._x[alive]
        self._p = self._p[alive]
        self._hits = self._hits[alive]
        self._misses = self._misses[alive]
        self._geometry = self._geometry[alive]
        self._ids = self._ids[alive]

    def _start(self, geometry: npt.NDArray[np.float64]) -> None:
        prm = self.params
        n = geometry.shape[0]
        x = np.zeros((n, 4))
        x[:, :2] = geometry[:, G_CX : G_CY + 1]
        p = np.zeros((n, 3))
        p[:, 0] = prm.measurement_sigma**2
        p[:, 2] = prm.initial_velocity_sigma**2
        self._x = np.concatenate([self._x, x])
        self._p = np.concatenate([self._p, p])
        self._geometry = np.concatenate([self._geometry, geometry])
        self._hits = np.concatenate([self._hits, np.ones(n, dtype=np.int64)])
        self._misses = np.concatenate([self._misses, np.zeros(n, dtype=np.int64)])
        self._ids = np.concatenate([self._ids, np.arange(self._next_id, self._next_id + n)])
        self._next_id += n
