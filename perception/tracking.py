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
   coasts, shifted by its prediction, until then);
6. memory (with a ``view`` of what the sensor can see this frame,
   :mod:`perception.visibility`, and ``memory_s > 0``): a confirmed track that was not
   detected and whose predicted footprint lies wholly outside the view (beside or
   behind the robot, nearer than the minimum range, beyond the maximum, below the
   image) was not missed - the sensor could not have seen it. It is *remembered*: its
   misses are not counted, it stays where it is in the world (carried by the
   ego-motion only, no prediction), its velocity decays to zero with time constant
   ``memory_decay_s``, and it is dropped once ``memory_s`` seconds have passed since
   it was last detected. Inside the view an undetected track is missed as in step 5,
   so an obstacle removed in view disappears after ``max_misses`` frames.

   Obstacles usually leave the view a part at a time: the detected cluster is only
   the part still in view, and its nearest point slides along the obstacle. So each
   track also remembers the measured nearest points of its detections (static in the
   world, carried by the ego-motion) while they are out of view and younger than
   ``memory_s``; a remembered point that comes back into view is forgotten (the
   sensor sees there again). A track's reported nearest point is the nearer of its
   own and its remembered points, so the clearance follows the robot along an
   obstacle it passes; a confirmed track lost in view (more than ``max_misses``
   misses) whose remembered points are all out of view is kept on those points.
   This is the out-of-view persistence of a costmap (Nav2's spatio-temporal voxel
   layer keeps voxels outside the frustum until they decay), per track.

The reported obstacles are the confirmed tracks: the measured geometry of this frame's
cluster (so ``nearest`` is exactly what the sensor saw) with the filtered velocity;
coasting tracks are their last geometry shifted by their prediction, remembered ones
their last geometry where it was, with ``n_points = 0`` (their ids:
:attr:`Tracker.remembered_ids`).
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
    G_EX,
    G_EY,
    G_EZ,
    G_HEIGHT,
    G_NX,
    G_NY,
    G_POINTS,
    N_GEOMETRY,
    geometry_from_obstacles,
    obstacles_from_geometry,
)
from perception.errors import FrameError
from perception.params import TrackingParams
from perception.visibility import View, footprint_corners_of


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
def _report(
    x: Any, hits: Any, seen: Any, remembered: Any, track_geometry: Any, confirm_frames: int
) -> Any:
    """Indices of the confirmed tracks and their geometry, those not seen this frame
    shifted by their prediction (remembered ones with no supporting points)."""
    shown = np.flatnonzero(hits >= confirm_frames)
    g = np.empty((shown.size, track_geometry.shape[1]))
    for k in range(shown.size):
        i = shown[k]
        for c in range(track_geometry.shape[1]):
            g[k, c] = track_geometry[i, c]
        if not seen[i]:
            dx = x[i, 0] - track_geometry[i, G_CX]
            dy = x[i, 1] - track_geometry[i, G_CY]
            g[k, G_NX] += dx
            g[k, G_NY] += dy
            g[k, G_CX] += dx
            g[k, G_CY] += dy
        if remembered[i]:
            g[k, G_POINTS] = 0.0
    return shown, g


@nb.njit(cache=True, nogil=True)
def _move(
    x: Any, g: Any, footprint: Any, samples: Any, dx: float, dy: float, c: float, s: float
) -> None:
    """Carry the tracks into the new base frame in place: positions p <- R^T (p - t),
    velocities v <- R^T v, with R = R(dtheta) = [[c, -s], [s, c]] and t = (dx, dy)."""
    for i in range(x.shape[0]):
        px = x[i, 0] - dx
        py = x[i, 1] - dy
        x[i, 0] = px * c + py * s
        x[i, 1] = px * -s + py * c
        vx = x[i, 2]
        vy = x[i, 3]
        x[i, 2] = vx * c + vy * s
        x[i, 3] = vx * -s + vy * c
        for a in (G_NX, G_CX):
            px = g[i, a] - dx
            py = g[i, a + 1] - dy
            g[i, a] = px * c + py * s
            g[i, a + 1] = px * -s + py * c
        for k in range(footprint.shape[1]):
            px = footprint[i, k, 0] - dx
            py = footprint[i, k, 1] - dy
            footprint[i, k, 0] = px * c + py * s
            footprint[i, k, 1] = px * -s + py * c
    for j in range(samples.shape[0]):
        px = samples[j, 1] - dx
        py = samples[j, 2] - dy
        samples[j, 1] = px * c + py * s
        samples[j, 2] = px * -s + py * c


@nb.njit(cache=True, nogil=True)
def _nearest_parts(samples: Any, n_tracks: int, shown: Any, g: Any) -> Any:
    """Per shown track, its remembered part nearest the robot centre (the first of
    equals); where that part is nearer than the track's own nearest point, it becomes
    the reported nearest point (``g`` in place). Returns (k,) bool: the shown tracks
    that have remembered parts."""
    best = np.full(n_tracks, -1, dtype=np.int64)
    best_d = np.full(n_tracks, np.inf)
    for j in range(samples.shape[0]):
        track = int(samples[j, 0])
        d = np.hypot(samples[j, 1], samples[j, 2])
        if best[track] < 0 or d < best_d[track]:
            best[track] = j
            best_d[track] = d
    has = np.zeros(shown.size, dtype=np.bool_)
    for k in range(shown.size):
        b = best[shown[k]]
        if b < 0:
            continue
        has[k] = True
        if best_d[shown[k]] < np.hypot(g[k, G_NX], g[k, G_NY]):
            g[k, G_NX] = samples[b, 1]
            g[k, G_NY] = samples[b, 2]
    return has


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
        self._footprint = np.zeros((0, 4, 2))  # last measured footprint corners, m
        # remembered parts: (track row, x, y, z low, z high, time seen), base frame
        self._samples = np.zeros((0, 6))
        self._last_seen = np.zeros(0)  # s, time of each track's last detection
        self._seen = np.zeros(0, dtype=bool)  # detected (or started) this frame
        self._remembered = np.zeros(0, dtype=bool)  # out of view and kept this frame
        self._t: float | None = None
        self._shown_remembered: tuple[int, ...] = ()
        self._detection_ids = np.zeros(0, dtype=np.int64)

    @property
    def detection_ids(self) -> npt.NDArray[np.int64]:
        """(D,) int64 the id of the track each detection of the last update went to (the
        matched track, or the track it started), in the detections' order."""
        return self._detection_ids

    @property
    def track_ids(self) -> npt.NDArray[np.int64]:
        """(T,) int64 the ids of the tracks alive, tentative and confirmed."""
        return self._ids

    @property
    def n_tracks(self) -> int:
        """Tracks alive, tentative and confirmed."""
        return int(self._ids.size)

    @property
    def remembered_ids(self) -> tuple[int, ...]:
        """Ids of the obstacles of the last update that were reported from memory (out
        of the sensor's view, not detected), in the order they were reported."""
        return self._shown_remembered

    def velocity_sigma(self) -> npt.NDArray[np.float64]:
        """(T,) float64 standard deviation of each track's velocity, m/s, per axis."""
        return np.sqrt(self._p[:, 2])

    def update(
        self,
        detections: Sequence[Obstacle],
        t: float,
        base_motion: tuple[float, float, float] | None = None,
        view: View | None = None,
    ) -> tuple[Obstacle, ...]:
        """Advance the tracks to time ``t`` with this frame's detections.

        Args:
            detections: this frame's clusters (base frame).
            t: the frame's time, seconds; must not decrease.
            base_motion: (dx, dy, dtheta) m, m, rad: the pose of the current base frame in
                the previous one (odometry since the previous frame), or None.
            view: what the sensor could see this frame (base frame), or None: then
                every track counts as in view (no memory).

        Returns:
            the confirmed tracks as obstacles (ids stable across frames), nearest first.
        """
        return self.update_geometry(geometry_from_obstacles(detections), t, base_motion, view)

    def update_geometry(
        self,
        geometry: npt.NDArray[np.float64],
        t: float,
        base_motion: tuple[float, float, float] | None = None,
        view: View | None = None,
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
        memory = view is not None and prm.memory_s > 0
        assigned = np.full(n_det, -1, dtype=np.int64)
        if self.n_tracks:
            before = self._x[:, :2].copy()
            cost = _predict_cost(
                self._x, self._p, dt, prm.accel_sigma**2, geometry[:, G_CX : G_CY + 1]
            )
            if n_det:
                rows, cols = linear_sum_assignment(
                    np.where(cost <= prm.gate, cost, prm.gate * 1e3 + 1.0)
                )
                keep = cost[rows, cols] <= prm.gate
                rows, cols = rows[keep], cols[keep]
            hit = np.zeros(self.n_tracks, dtype=bool)
            hit[rows] = True
            assigned[cols] = self._ids[rows]
            held = self._out_of_view(hit, view)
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
            self._last_seen[hit] = t
            if rows.size:
                self._footprint[rows] = footprint_corners_of(self._geometry[rows])
            self._seen = hit
            self._remembered = held
            if memory:
                assert view is not None
                self._forget(view, t)  # what the sensor sees now, or saw too long ago
            if held.any():
                # not missed (the sensor could not see it): coast until the memory lapses
                self._misses[held] -= 1
                alive[held] = t - self._last_seen[held] <= prm.memory_s
            if memory:
                # lost in view, but parts of it out of view are remembered: keep those
                lost = ~hit & ~held & (self._misses > prm.max_misses)
                lost &= self._hits >= prm.confirm_frames
                if lost.any():
                    track = self._samples[:, 0].astype(np.int64)
                    lost &= np.bincount(track, minlength=hit.size) > 0
                    alive[lost] = True
                remembered = held | lost
                self._remembered = remembered
                if remembered.any():
                    # remembered tracks and parts stay where they are in the world (carried
                    # by the ego-motion only; no prediction), their velocity fading
                    self._x[remembered, :2] = before[remembered]
                    self._x[remembered, 2:] *= math.exp(-dt / prm.memory_decay_s)
            if not alive.all():
                self._keep(alive)
        if cols.size < n_det:
            new = np.ones(n_det, dtype=bool)
            new[cols] = False
            first = self._next_id
            self._start(geometry[new], t)
            assigned[new] = np.arange(first, self._next_id)
        self._detection_ids = assigned
        if memory:
            self._remember_seen(t)

        shown, g = _report(
            self._x, self._hits, self._seen, self._remembered, self._geometry, prm.confirm_frames
        )
        self._shown_remembered = ()
        if shown.size == 0:
            return ()
        if self._samples.shape[0]:
            self._nearest_remembered(shown, g)
        ids = self._ids[shown]
        order = np.lexsort((ids, np.hypot(g[:, G_NX], g[:, G_NY])))
        ids = ids[order]
        held = self._remembered[shown][order]
        self._shown_remembered = tuple(ids[held].tolist()) if held.any() else ()
        return obstacles_from_geometry(ids, g[order], self._x[shown[order], 2:])

    def _out_of_view(self, hit: npt.NDArray[np.bool_], view: View | None) -> npt.NDArray[np.bool_]:
        """(T,) bool: confirmed tracks not detected this frame whose predicted footprint
        lies outside ``view`` (all False without a view or with the memory off)."""
        held = np.zeros(hit.size, dtype=bool)
        if view is None or self.params.memory_s <= 0:
            return held
        candidates = np.flatnonzero(~hit & (self._hits >= self.params.confirm_frames))
        if candidates.size == 0:
            return held
        g = self._geometry[candidates]
        corners = self._predicted_footprint(candidates)
        lo = np.empty((candidates.size, 3))
        hi = np.empty((candidates.size, 3))
        lo[:, :2] = corners.min(axis=1)
        hi[:, :2] = corners.max(axis=1)
        lo[:, 2] = g[:, G_HEIGHT] - g[:, G_EZ]
        hi[:, 2] = g[:, G_HEIGHT]
        held[candidates] = ~np.asarray(view.sees(lo, hi), dtype=bool)
        return held

    def _forget(self, view: View, t: float) -> None:
        """Drop the remembered parts that are in view now or older than ``memory_s``."""
        s = self._samples
        if s.shape[0] == 0:
            return
        lo = s[:, [1, 2, 3]]
        hi = s[:, [1, 2, 4]]
        keep = (t - s[:, 5] <= self.params.memory_s) & ~np.asarray(view.sees(lo, hi), dtype=bool)
        self._samples = s[keep]

    def _remember_seen(self, t: float) -> None:
        """Remember the measured nearest point of this frame's detections (a point on the
        obstacle's surface: as the robot passes an obstacle, these points trace the part
        that leaves the view)."""
        seen = np.flatnonzero(self._seen)
        if seen.size == 0:
            return
        g = self._geometry[seen]
        new = np.empty((seen.size, 6))
        new[:, 0] = seen
        new[:, 1:3] = g[:, G_NX : G_NY + 1]
        new[:, 3] = g[:, G_HEIGHT] - g[:, G_EZ]
        new[:, 4] = g[:, G_HEIGHT]
        new[:, 5] = t
        self._samples = np.concatenate([self._samples, new])

    def _nearest_remembered(self, shown: npt.NDArray[np.int64], g: npt.NDArray[np.float64]) -> None:
        """Report the nearest remembered part of each shown track where it is nearer than
        the track's own nearest point; a track lost in view (no measured geometry left)
        gets its centroid and extent from its remembered parts too."""
        s = self._samples
        has = _nearest_parts(s, self.n_tracks, shown, g)
        held = self._remembered[shown]
        if not held.any():
            return
        lost = held & (self._misses[shown] > self.params.max_misses) & has
        track = s[:, 0].astype(np.int64)
        for k in np.flatnonzero(lost):
            part = s[track == shown[k], 1:3]
            g[k, G_CX : G_CY + 1] = part.mean(axis=0)
            g[k, G_EX : G_EY + 1] = part.max(axis=0) - part.min(axis=0)
            nearest = part[np.argmin(np.hypot(part[:, 0], part[:, 1]))]
            g[k, G_NX : G_NY + 1] = nearest

    def _predicted_footprint(self, tracks: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
        """(k, 4, 2) footprint corners of tracks, shifted by their prediction."""
        shift = self._x[tracks, :2] - self._geometry[tracks, G_CX : G_CY + 1]
        return self._footprint[tracks] + shift[:, None, :]

    # -- bookkeeping ----------------------------------------------------------------------

    def _apply_motion(self, base_motion: tuple[float, float, float]) -> None:
        dx, dy, dth = (float(v) for v in base_motion)
        if not all(math.isfinite(v) for v in (dx, dy, dth)):
            message = f"base_motion must be finite (dx, dy, dtheta), got {base_motion!r}"
            raise FrameError(message)
        # Positions p_new = R^T (p_old - t), velocities v_new = R^T v_old; the isotropic
        # covariance is unchanged by the rotation.
        _move(
            self._x,
            self._geometry,
            self._footprint,
            self._samples,
            dx,
            dy,
            math.cos(dth),
            math.sin(dth),
        )

    def _keep(self, alive: npt.NDArray[np.bool_]) -> None:
        self._x = self._x[alive]
        self._p = self._p[alive]
        self._hits = self._hits[alive]
        self._misses = self._misses[alive]
        self._geometry = self._geometry[alive]
        self._ids = self._ids[alive]
        self._last_seen = self._last_seen[alive]
        self._footprint = self._footprint[alive]
        if self._samples.shape[0]:
            track = self._samples[:, 0].astype(np.int64)
            self._samples = self._samples[alive[track]]
            renumber = np.cumsum(alive) - 1
            self._samples[:, 0] = renumber[self._samples[:, 0].astype(np.int64)]
        self._seen = self._seen[alive]
        self._remembered = self._remembered[alive]

    def _start(self, geometry: npt.NDArray[np.float64], t: float) -> None:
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
        self._last_seen = np.concatenate([self._last_seen, np.full(n, t)])
        self._footprint = np.concatenate([self._footprint, footprint_corners_of(geometry)])
        self._seen = np.concatenate([self._seen, np.ones(n, dtype=bool)])
        self._remembered = np.concatenate([self._remembered, np.zeros(n, dtype=bool)])
        self._next_id += n
