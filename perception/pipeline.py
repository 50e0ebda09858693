"""The perception pipeline: one sensor frame in, tracked obstacles out, with stage timings.

Stages (``PerceptionResult.timings`` keys, seconds, measured with ``time.perf_counter_ns``):

``ground``
    ``ground = "auto"``: sample a sparse subset of the frame, check the kept floor plane
    on it and re-estimate it by RANSAC when it drifted (:mod:`perception.ground`);
    ``"known"``: nothing to do (the floor is z = 0 of the stated base frame).
``deproject``
    one compiled pass over every pixel (point of a cloud, beam of a scan): deprojection
    with the precomputed rays, range limits, the transform to the (levelled) base frame,
    the height band (ground removal) and the cell key (:func:`perception.grid.depth_cells`).
``voxel``
    a second compiled pass over the obstacle pixels only: per ground-plane cell (a voxel
    column over the height band) the point count, sums, extremes and the point nearest
    the robot centre (:func:`perception.grid.depth_cell_stats`).
``cluster``
    minimum-support filter, connected components, per-cluster geometry
    (:mod:`perception.clusters`).
``track``
    association and Kalman filtering (:mod:`perception.tracking`).
``total``
    the whole :meth:`Pipeline.process` call, validation included.

For clouds, ``deproject`` covers range limits, transform, band and binning in one pass and
``voxel`` is empty; for scans likewise, after turning ranges into points.

Depth images are also searched for drop-offs (:mod:`perception.dropoffs`; timed in
``cluster``), tracked by a tracker of their own and reported among the obstacles
(``PerceptionResult.dropoffs`` holds their ids); every frame's unconfirmed detections
that pass a noise gate are ``PerceptionResult.hazards`` (:mod:`perception.hazards`;
timed in ``track``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numba
import numpy as np
import numpy.typing as npt

from interfaces.frames import CloudFrame, DepthFrame, ScanFrame
from interfaces.obstacle import Obstacle
from interfaces.sensor import OPTICAL2BODY, SensorDescription
from perception import grid as grid_mod
from perception.camera import check_depth, check_intrinsics_fit, rays_for
from perception.clusters import CELLS, HMAX, HMIN, Clusters, cluster, obstacle_from_geometry
from perception.dropoffs import DropoffDetector
from perception.errors import FrameError
from perception.grid import GridSpec
from perception.ground import GroundEstimator, GroundStatus
from perception.hazards import hazards_of
from perception.mount import BASE_FLOOR, Plane, level_transform, stated_body2base
from perception.outline import (
    EMPTY_OUTLINE,
    OUTLINE_REFINE,
    Outline,
    OutlineMemory,
    depth_cell_stats_outline,
    depth_outline,
    edge_polyline,
    fine_outline,
    points_outline,
    take_measured,
)
from perception.params import PerceptionParams
from perception.scan import scan_points
from perception.tracking import Tracker
from perception.visibility import CameraView, RangeView, ScanView, View

STAGES = ("ground", "deproject", "voxel", "cluster", "track")
#: Drop-off obstacles have ids from here on (track ids start at 1 and stay far below).
DROPOFF_ID_OFFSET = 1_000_000_000


@dataclass(frozen=True, slots=True, eq=False)
class _Geometry:
    """What a depth frame's passes need from its floor plane."""

    body2base: npt.NDArray[np.float64]
    m: npt.NDArray[np.float32]  # (3, 4) optical -> base
    spec: GridSpec
    band: tuple[float, float]
    view: CameraView


class _LazyPoints:
    """Computes a frame's full point cloud and per-point labels on first request."""

    __slots__ = ("_compute", "_labels", "_points")

    def __init__(self, compute: Any) -> None:
        self._compute = compute
        self._points: npt.NDArray[np.float32] | None = None
        self._labels: npt.NDArray[np.int32] | None = None

    def get(self) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int32]]:
        if self._points is None or self._labels is None:
            self._points, self._labels = self._compute()
            self._compute = None
        return self._points, self._labels


@dataclass(frozen=True, slots=True, eq=False)
class PerceptionResult:
    """What one frame gave.

    Attributes:
        obstacles: confirmed tracks, robot base frame, nearest first; ``id`` stable across
            frames, ``velocity`` from the Kalman filter.
        clusters: this frame's clusters before tracking (:class:`perception.clusters.Clusters`;
            ``detections`` gives them as obstacles).
        timings: seconds per stage (see :data:`STAGES`) plus ``total``.
        ground_plane: (a, b, c, d) floor plane in the *stated* frame (the sensor
            description's base frame; the sensor body frame without a mount); unit
            normal up, ``a x + b y + c z + d`` is the height above it. (0, 0, 1, 0) for
            ``ground = "known"``; None when no floor is known.
        ground_status: how the floor was obtained (:data:`perception.ground.GroundStatus`).
        body2base: (4, 4) float64 sensor body frame -> the base frame of the outputs. For
            ``ground = "auto"`` the stated base frame is levelled on the estimated floor
            (z = height above it; heading and x, y origin kept), so this is the
            effective, corrected mount.
        timestamp, index: the frame's.
        n_valid: points (pixels) with data within the range limits.
        n_obstacle_points: points within the height band (before the support filters).
        remembered: ids of the obstacles reported from memory: confirmed tracks out of
            the sensor's view this frame, not detected (``tracking.memory_s``;
            :mod:`perception.tracking`); they have ``n_points = 0``.
        hazards: this frame's detections (obstacles and drop-offs) that are not
            confirmed yet but passed the noise gate (:mod:`perception.hazards`), base
            frame, nearest first, velocity 0: what a braking rule may act on at once.
        dropoffs: ids of the obstacles that are drop-off edges (confirmed drop-off
            tracks, :mod:`perception.dropoffs`; ids from :data:`DROPOFF_ID_OFFSET`).
        dropoff_detections: this frame's drop-off detections before tracking.
        outline: the measured points that bound the confirmed obstacles, drop-offs and
            hazards, and those remembered out of view (:mod:`perception.outline`), base
            frame: what a braking rule for a footprint of any shape needs.
    """

    obstacles: tuple[Obstacle, ...]
    clusters: Clusters
    timings: dict[str, float]
    ground_plane: Plane | None
    ground_status: GroundStatus
    body2base: npt.NDArray[np.float64]
    timestamp: float
    index: int
    n_valid: int
    n_obstacle_points: int
    _lazy: _LazyPoints = field(repr=False)
    remembered: tuple[int, ...] = ()
    hazards: tuple[Obstacle, ...] = ()
    dropoffs: tuple[int, ...] = ()
    dropoff_detections: tuple[Obstacle, ...] = ()
    outline: Outline = EMPTY_OUTLINE

    @property
    def detections(self) -> tuple[Obstacle, ...]:
        """This frame's clusters before tracking as obstacles (id = index, velocity 0),
        nearest first."""
        return self.clusters.detections

    @property
    def points_base(self) -> npt.NDArray[np.float32]:
        """(N, 3) float32 every valid point of the frame, metres, base frame (computed on
        first access from the frame's array, which must not have changed since)."""
        return self._lazy.get()[0]

    @property
    def point_labels(self) -> npt.NDArray[np.int32]:
        """(N,) int32 index into :attr:`detections` of each point of :attr:`points_base`,
        -1 for floor, overhead and unsupported points."""
        return self._lazy.get()[1]


def _dropoff_obstacles(geometry: npt.NDArray[np.float64] | None) -> tuple[Obstacle, ...]:
    if geometry is None or geometry.shape[0] == 0:
        return ()
    return tuple(obstacle_from_geometry(i, row) for i, row in enumerate(geometry))


def _labels_of_keys(keys: npt.NDArray[np.int32], clusters: Clusters) -> npt.NDArray[np.int32]:
    """Detection index of each point from its cell key (-1 for none)."""
    per_cell = clusters.cell_detection()
    return np.where(keys >= 0, per_cell[np.maximum(keys, 0)], -1).astype(np.int32)


_WARM = False


def warm_up() -> float:
    """Load (or compile, the first time on a machine) every compiled kernel of the hot
    path on tiny inputs: uint16 depth, float64 clouds, tracks, RANSAC. Called once per
    process by the first :class:`Pipeline`, so that no frame pays for it (a float depth
    image still loads its own specialisation on its first frame). Returns the seconds
    it took."""
    global _WARM
    started = time.perf_counter()
    from interfaces.sensor import Intrinsics
    from perception.clusters import cluster_kernel
    from perception.ground import _band_moments, _score_planes

    rays = rays_for(Intrinsics(2, 2, 1.0, 1.0, 0.5, 0.5), 1)
    depth = np.full((2, 2), 1000, dtype=np.uint16)
    m = np.ascontiguousarray(np.eye(4)[:3], dtype=np.float32)
    keys = np.empty((2, 2), dtype=np.int32)
    rows = np.empty(2, dtype=np.int32)
    grid_mod.depth_cells_serial(
        depth, 1e-3, 0.1, 10.0, rays.ray_x, rays.ray_y, m, -9.0, 9.0, -5.0, -5.0, 10.0, 100, 100, keys, rows
    )  # fmt: skip
    count = np.zeros((1, 10000), dtype=np.int32)
    cells = np.zeros((1, 10000, grid_mod.N_CELL_STATS), dtype=np.float32)
    touched = np.zeros((1, 10000), dtype=np.int32)
    n_touched = grid_mod.depth_cell_stats_serial(
        depth, keys, rows, 1e-3, rays.ray_x, rays.ray_y, m, count[0], cells[0], touched[0], 0
    )
    grid_mod.all_depth_points(
        depth, keys, 1e-3, 0.1, 10.0, rays.ray_x, rays.ray_y, m,
        np.empty((4, 3), dtype=np.float32), np.empty(4, dtype=np.int32),
    )  # fmt: skip
    count.fill(0)
    fine_slot = np.full(10000 * OUTLINE_REFINE**2, -1, dtype=np.int32)
    fine_xy = np.empty((4, 2), dtype=np.float32)
    fine_cell = np.empty(4, dtype=np.int32)
    _, n_fine = depth_cell_stats_outline(
        depth, keys, rows, 1e-3, rays.ray_x, rays.ray_y, m, count[0], cells[0], touched[0],
        -5.0, -5.0, 10.0, 100, fine_slot, fine_xy, np.empty(4, dtype=np.float32),
        np.empty(4, dtype=np.int32), fine_cell,
    )  # fmt: skip
    fine_outline(
        fine_xy, fine_cell, n_fine, np.zeros(10000, dtype=np.int32), np.empty((4, 2)),
        np.empty(4, dtype=np.int32),
    )  # fmt: skip
    count.fill(0)
    slot = np.full(10000, -1, dtype=np.int32)
    cluster_kernel(cells[0], count[0], touched[0], n_touched, 100, 100, 1, 8, slot, 1, 1)
    points = np.array([[1.0, 0.0, 0.5]])
    count[0].fill(0)
    grid_mod.cloud_cell_stats(
        points, np.eye(4)[:3], 0.0, 10.0, -9.0, 9.0, -5.0, -5.0, 10.0, 100, 100,
        count[0], cells[0], touched[0], np.empty(1, dtype=np.int32),
    )  # fmt: skip
    _score_planes(points, np.array([[0.0, 0.0, 1.0]]), np.zeros(1), 0.02, 0.1)
    _band_moments(points, 0.0, 0.0, 1.0, 0.0, 0.02, 0.1)
    grid_mod.sample_depth(
        depth, 1, 1e-3, 0.1, 10.0, rays.ray_x, rays.ray_y, np.eye(4)[:3], np.empty((4, 3))
    )
    tracker = Tracker()
    g = np.zeros((1, 10))
    g[0, 9] = 1.0
    for t in (0.0, 0.1):
        tracker.update_geometry(g, t)
    m_down = np.ascontiguousarray(
        [[0.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.5]], dtype=np.float32
    )
    DropoffDetector().detect(depth, 1e-3, 0.1, 10.0, rays.ray_x, rays.ray_y, m_down)
    _WARM = True
    return time.perf_counter() - started


def _sensor_difference(a: SensorDescription, b: SensorDescription) -> str:
    names = [f.name for f in fields(a) if getattr(a, f.name) != getattr(b, f.name)]
    return ", ".join(names)


class Pipeline:
    """Frames of one sensor -> tracked obstacles.

    Holds the state that lives across frames: the precomputed rays, the reusable
    buffers, the kept floor plane (``ground = "auto"``) and the tracks. One instance per
    sensor stream; not thread-safe.
    """

    def __init__(self, sensor: SensorDescription, params: PerceptionParams | None = None) -> None:
        if not isinstance(sensor, SensorDescription):
            message = f"Pipeline needs a SensorDescription, got {type(sensor).__name__}"
            raise FrameError(message)
        self.sensor = sensor
        self.params = params if params is not None else PerceptionParams()
        if sensor.intrinsics is not None:
            check_intrinsics_fit(sensor.intrinsics, f"sensor {sensor.name or sensor.kind!r}")
        self._stated = stated_body2base(sensor)
        self._optical2stated = self._stated.copy()
        self._optical2stated[:3, :3] = self._stated[:3, :3] @ OPTICAL2BODY
        self._optical2stated = np.ascontiguousarray(self._optical2stated[:3])
        self._auto = sensor.ground == "auto" and sensor.kind != "scan"
        self._ground = GroundEstimator(sensor, self.params.ground) if self._auto else None
        self.tracker = Tracker(self.params.tracking)
        # drop-offs do not move: a (nearly) static model, so a coasting edge stays put
        self.dropoff_tracker = Tracker(
            replace(self.params.tracking, accel_sigma=1e-3, initial_velocity_sigma=1e-3)
        )
        self.outline_memory = OutlineMemory(self.params.tracking.memory_s)
        self._outline_slot = np.zeros(0, dtype=np.int32)
        self._dropoffs: DropoffDetector | None = None
        if sensor.kind == "depth" and self.params.dropoffs.enabled:
            self._dropoffs = DropoffDetector(self.params.dropoffs)
        self._grid_cache: dict[bytes, GridSpec] = {}
        self._geometry_cache: dict[tuple[Plane | None, str], _Geometry] = {}
        self._buffers: dict[str, npt.NDArray[Any]] = {}
        self._n_threads = numba.get_num_threads()
        if self.params.threads:
            self._n_threads = min(self._n_threads, self.params.threads)
        # Bands of rows handed to the threads one by one (several per thread, for balance).
        self._n_blocks = 1 if self._n_threads == 1 else 4 * self._n_threads
        if not _WARM:
            warm_up()

    def reset(self) -> None:
        """Forget the floor plane and the tracks (start of a new sequence)."""
        if self._ground is not None:
            self._ground.reset()
        self.tracker.reset()
        self.dropoff_tracker.reset()
        self.outline_memory.reset()

    # -- public ------------------------------------------------------------------------

    def process(
        self,
        frame: DepthFrame | CloudFrame | ScanFrame,
        base_motion: tuple[float, float, float] | None = None,
    ) -> PerceptionResult:
        """Turn one frame into obstacles.

        Args:
            frame: a depth image, a point cloud or a range scan of this pipeline's sensor.
            base_motion: (dx, dy, dtheta) pose of the robot base at this frame in the base
                frame of the previous frame (odometry), or None; with it, tracked
                velocities are over the ground, without it relative to the robot.
        """
        t_start = time.perf_counter_ns()
        if isinstance(frame, DepthFrame):
            self._check_sensor(frame.sensor, "depth")
            result = self._depth(frame, t_start, base_motion)
        elif isinstance(frame, CloudFrame):
            self._check_sensor(frame.sensor, "cloud")
            result = self._cloud(frame, t_start, base_motion)
        elif isinstance(frame, ScanFrame):
            self._check_sensor(frame.sensor, "scan")
            result = self._scan(frame, t_start, base_motion)
        else:
            message = f"expected a DepthFrame, CloudFrame or ScanFrame, got {type(frame).__name__}"
            raise FrameError(message)
        return result

    # -- helpers -----------------------------------------------------------------------

    def _check_sensor(self, sensor: SensorDescription, kind: str) -> None:
        if self.sensor.kind != kind:
            message = f"a {kind} frame was given to a pipeline for a {self.sensor.kind!r} sensor"
            raise FrameError(message)
        if sensor is not self.sensor and sensor != self.sensor:
            message = (
                "the frame's sensor description differs from the pipeline's in: "
                f"{_sensor_difference(sensor, self.sensor)}"
            )
            raise FrameError(message)

    def _buffer(self, name: str, shape: tuple[int, ...], dtype: type) -> npt.NDArray[Any]:
        buf = self._buffers.get(name)
        if buf is None or buf.shape != shape:
            buf = np.empty(shape, dtype=dtype)
            self._buffers[name] = buf
        return buf

    def _buffer_at_least(
        self, name: str, rows: int, tail: tuple[int, ...], dtype: type
    ) -> npt.NDArray[Any]:
        """A scratch buffer of at least ``rows`` rows (grown by doubling, never shrunk), so
        that a frame with a few more points than the last does not allocate."""
        buf = self._buffers.get(name)
        if buf is None or buf.shape[0] < rows:
            buf = np.empty(
                (max(rows, 2 * (0 if buf is None else buf.shape[0]), 1024), *tail), dtype=dtype
            )
            self._buffers[name] = buf
        return buf

    def _fine_buffers(
        self, spec: GridSpec, n_points: int
    ) -> tuple[
        npt.NDArray[np.int32],
        npt.NDArray[np.float32],
        npt.NDArray[np.float32],
        npt.NDArray[np.int32],
        npt.NDArray[np.int32],
    ]:
        """The outline grid's slot table (all -1) and room for ``n_points`` fine cells
        (points, squared distances, fine indices, cell keys) of
        :func:`depth_cell_stats_outline`."""
        size = spec.size * OUTLINE_REFINE * OUTLINE_REFINE
        if self._outline_slot.shape != (size,):
            self._outline_slot = np.full(size, -1, dtype=np.int32)
        return (
            self._outline_slot,
            self._buffer_at_least("fine_xy", n_points, (2,), np.float32),
            self._buffer_at_least("fine_d2", n_points, (), np.float32),
            self._buffer_at_least("fine_key", n_points, (), np.int32),
            self._buffer_at_least("fine_cell", n_points, (), np.int32),
        )

    def _band(self, status: GroundStatus) -> tuple[float, float]:
        if status == "none":
            return (-math.inf, math.inf)
        return (self.params.min_height, self.params.max_height)

    def _ground_step(
        self, samples_stated: npt.NDArray[np.float64]
    ) -> tuple[Plane | None, GroundStatus]:
        """The floor plane (stated frame) and its status for this frame."""
        if self._ground is None:
            return BASE_FLOOR, "known"
        update = self._ground.update(samples_stated)
        return update.plane, update.status

    def _body2base(self, plane: Plane | None) -> npt.NDArray[np.float64]:
        """Sensor body -> output base frame: the stated mount, levelled on the floor."""
        if self._ground is None or plane is None:
            return self._stated
        return level_transform(plane) @ self._stated

    def _finish(
        self,
        frame: DepthFrame | CloudFrame | ScanFrame,
        clusters: Clusters,
        base_motion: tuple[float, float, float] | None,
        marks: list[int],
        body2base: npt.NDArray[np.float64],
        plane: Plane | None,
        status: GroundStatus,
        n_valid: int,
        n_candidates: int,
        lazy: _LazyPoints,
        view: View | None,
        dropoff_geometry: npt.NDArray[np.float64] | None = None,
        measured: tuple[npt.NDArray[np.float64], npt.NDArray[np.int32]] | None = None,
    ) -> PerceptionResult:
        timestamp = float(frame.timestamp)
        obstacles = self.tracker.update_geometry(clusters.geometry, timestamp, base_motion, view)
        remembered = self.tracker.remembered_ids
        tracks = obstacles
        dropoff_tracks: tuple[Obstacle, ...] = ()
        found_any = dropoff_geometry is not None and dropoff_geometry.shape[0] > 0
        if found_any or self.dropoff_tracker.n_tracks:  # nothing to track: no cost
            found = dropoff_geometry if dropoff_geometry is not None else np.zeros((0, 10))
            dropoff_tracks = self.dropoff_tracker.update_geometry(
                found, timestamp, base_motion, view
            )
        if dropoff_tracks:
            # a drop-off never moves: its velocity is zero whatever its centroid did
            edges = tuple(
                replace(o, id=DROPOFF_ID_OFFSET + o.id, velocity=(0.0, 0.0)) for o in dropoff_tracks
            )
            obstacles = tuple(sorted(obstacles + edges, key=lambda o: math.hypot(*o.nearest)))
            remembered += tuple(DROPOFF_ID_OFFSET + i for i in self.dropoff_tracker.remembered_ids)
        hazards = hazards_of(
            clusters.geometry,
            clusters.table[:, CELLS],
            tracks,
            self.params.hazards,
            dropoff_geometry,
            dropoff_tracks,
        )
        outline = self._outline(
            clusters, measured, tracks, dropoff_tracks, hazards, dropoff_geometry, view,
            timestamp, base_motion,
        )  # fmt: skip
        marks.append(time.perf_counter_ns())
        timings = {name: (marks[i + 1] - marks[i]) * 1e-9 for i, name in enumerate(STAGES)}
        timings["total"] = (marks[-1] - marks[0]) * 1e-9
        return PerceptionResult(
            obstacles=obstacles,
            clusters=clusters,
            timings=timings,
            ground_plane=plane,
            ground_status=status,
            body2base=body2base,
            timestamp=timestamp,
            index=int(frame.index),
            n_valid=n_valid,
            n_obstacle_points=n_candidates,
            _lazy=lazy,
            remembered=remembered,
            hazards=hazards,
            dropoffs=tuple(DROPOFF_ID_OFFSET + o.id for o in dropoff_tracks),
            dropoff_detections=_dropoff_obstacles(dropoff_geometry),
            outline=outline,
        )

    def _outline(
        self,
        clusters: Clusters,
        measured: tuple[npt.NDArray[np.float64], npt.NDArray[np.int32]] | None,
        tracks: tuple[Obstacle, ...],
        dropoff_tracks: tuple[Obstacle, ...],
        hazards: tuple[Obstacle, ...],
        dropoff_geometry: npt.NDArray[np.float64] | None,
        view: View | None,
        t: float,
        base_motion: tuple[float, float, float] | None,
    ) -> Outline:
        """This frame's :class:`~perception.outline.Outline` (see :mod:`perception.outline`):
        the measured points of confirmed tracks, drop-offs and hazards, and the remembered
        ones of the confirmed tracks; the memory updated."""
        memory = self.outline_memory
        memory.move(base_motion)
        track_ids = self.tracker.track_ids
        drop_ids = self.dropoff_tracker.track_ids
        alive = (
            np.concatenate([track_ids, DROPOFF_ID_OFFSET + drop_ids])
            if len(drop_ids)
            else track_ids
        )
        memory.forget(view, t, alive)
        n_det = clusters.geometry.shape[0]
        hazard_ids = np.array([h.id for h in hazards], dtype=np.int64)
        shown_ids = np.array(
            [o.id for o in tracks] + [DROPOFF_ID_OFFSET + o.id for o in dropoff_tracks],
            dtype=np.int64,
        )
        # this frame's measured points of confirmed tracks and hazards
        n_now = 0
        if measured is not None and len(measured[0]) and n_det:
            xy, det = measured
            det_ids = self.tracker.detection_ids
            # a handful of detections and tracks: one comparison table beats np.isin
            confirmed = (det_ids[:, None] == shown_ids[None, : len(tracks)]).any(axis=1)
            owner_of = np.where(confirmed, det_ids, -2)
            # a hazard not confirmed yet (a confirmed track's detection can be one too when
            # the track reports a remembered nearest point: it stays the track's)
            flagged = hazard_ids[hazard_ids < n_det]
            owner_of[flagged] = np.maximum(owner_of[flagged], -1)
            k = len(xy)
            now_xy = self._buffer_at_least("outline_now_xy", k, (2,), np.float64)
            now_owner = self._buffer_at_least("outline_now_owner", k, (), np.int64)
            now_zlo = self._buffer_at_least("outline_now_zlo", k, (), np.float64)
            now_zhi = self._buffer_at_least("outline_now_zhi", k, (), np.float64)
            table = clusters.table
            n_now = take_measured(
                xy, det, owner_of.astype(np.int64), np.ascontiguousarray(table[:, HMIN], dtype=np.float64),
                np.ascontiguousarray(table[:, HMAX], dtype=np.float64), now_xy, now_owner, now_zlo, now_zhi,
            )  # fmt: skip
        lines: list[npt.NDArray[np.float64]] = []
        line_owners: list[int] = []
        edges = self._dropoffs.last_edges if self._dropoffs is not None else None
        if dropoff_geometry is not None and len(dropoff_geometry) and edges is not None:
            det_ids = self.dropoff_tracker.detection_ids
            shown = {o.id for o in dropoff_tracks}  # the drop-off tracker's own ids
            flagged_edges = set((hazard_ids[hazard_ids >= n_det] - n_det).tolist())
            for j in range(len(dropoff_geometry)):
                if j < len(det_ids) and int(det_ids[j]) in shown:
                    who = DROPOFF_ID_OFFSET + int(det_ids[j])
                elif j in flagged_edges:
                    who = -1
                else:
                    continue
                lines.append(edge_polyline(edges[edges[:, 0] == j, 1:3]))
                line_owners.append(who)
        old_xy, old_owner = memory.of(shown_ids)
        n_lines = sum(len(line) for line in lines)
        total = n_now + n_lines + len(old_xy)
        if total == 0:
            return EMPTY_OUTLINE
        points = np.empty((total, 2))
        owner = np.empty(total, dtype=np.int64)
        if n_now:
            points[:n_now] = now_xy[:n_now]
            owner[:n_now] = now_owner[:n_now]
            memory.add_owned(owner[:n_now], points[:n_now], now_zlo[:n_now], now_zhi[:n_now], t)
        at = n_now
        for line, who in zip(lines, line_owners, strict=True):
            points[at : at + len(line)] = line
            owner[at : at + len(line)] = who
            if who >= 0:
                memory.add(owner[at : at + len(line)], line, 0.0, 0.0, t)
            at += len(line)
        points[at:] = old_xy
        owner[at:] = old_owner
        remembered = np.zeros(total, dtype=bool)
        remembered[at:] = True
        return Outline(points, owner, remembered)

    def _bin_buffers(
        self, spec: GridSpec, n_blocks: int
    ) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.float32], npt.NDArray[np.int32]]:
        """Zeroed per-block cell counts, and the cell-statistics and touched-key scratch."""
        count = self._buffer("count", (n_blocks, spec.size), np.int32)
        count.fill(0)
        cells = self._buffer("cells", (n_blocks, spec.size, grid_mod.N_CELL_STATS), np.float32)
        touched = self._buffer("touched", (n_blocks, spec.size), np.int32)
        return count, cells, touched

    def _slot(self, spec: GridSpec) -> npt.NDArray[np.int32]:
        slot = self._buffers.get("slot")
        if slot is None or slot.shape != (spec.size,):
            slot = np.full(spec.size, -1, dtype=np.int32)
            self._buffers["slot"] = slot
        return slot

    def _cluster(
        self,
        bins: tuple[npt.NDArray[np.int32], npt.NDArray[np.float32], npt.NDArray[np.int32]],
        n_touched: int,
        spec: GridSpec,
        *,
        min_cell_points: int,
        min_cluster_points: int,
    ) -> Clusters:
        p = self.params
        count, cells, touched = bins
        return cluster(
            cells[0],
            count[0],
            touched[0],
            n_touched,
            spec,
            self._slot(spec),
            min_cell_points=min_cell_points,
            min_cluster_points=min_cluster_points,
            min_cluster_cells=p.min_cluster_cells,
            connectivity=p.connectivity,
        )

    # -- depth images ------------------------------------------------------------------

    def _depth(
        self, frame: DepthFrame, t_start: int, base_motion: tuple[float, float, float] | None
    ) -> PerceptionResult:
        sensor = self.sensor
        intr = sensor.intrinsics
        assert intr is not None
        p = self.params
        depth = check_depth(frame.depth, intr, f"depth frame {frame.index}")
        stride = p.stride
        view = depth[::stride, ::stride] if stride > 1 else depth
        rays = rays_for(intr, stride)
        inv_scale = 1.0 / sensor.depth_scale if depth.dtype == np.uint16 else 1.0
        zmin, zmax = sensor.min_range, sensor.max_range
        marks = [t_start]

        # ground
        if self._auto:
            plane, status = self._ground_step(self._depth_samples(view, rays, inv_scale))
        else:
            plane, status = BASE_FLOOR, "known"
        geo = self._depth_geometry(plane, status, rays)
        m, spec = geo.m, geo.spec
        hmin, hmax = geo.band
        marks.append(time.perf_counter_ns())

        # deproject: range, transform, band and cell keys in one pass
        keys_img = self._buffer("keys_img", view.shape, np.int32)
        row_count = self._buffer("row_count", (view.shape[0],), np.int32)
        bins = self._bin_buffers(spec, self._n_threads)
        pass1 = (
            view, inv_scale, zmin, zmax, rays.ray_x, rays.ray_y, m, hmin, hmax,
            spec.x0, spec.y0, 1.0 / spec.cell, spec.nx, spec.ny, keys_img, row_count,
        )  # fmt: skip
        pass2 = (view, keys_img, row_count, inv_scale, rays.ray_x, rays.ray_y, m)
        if self._n_threads == 1:  # no thread pool at all: the most predictable
            n_valid = grid_mod.depth_cells_serial(*pass1)
            marks.append(time.perf_counter_ns())
            # voxel: per-cell counts and statistics of the obstacle points, and in the same
            # loop the outline grid (the nearest point per fine cell, perception.outline)
            count, cells, touched = bins
            fine = self._fine_buffers(spec, int(row_count.sum()))
            n_touched, n_fine = depth_cell_stats_outline(
                *pass2, count[0], cells[0], touched[0], spec.x0, spec.y0, 1.0 / spec.cell,
                spec.ny, *fine,
            )  # fmt: skip
            fine_cells = (fine[1], fine[4], n_fine)
        else:
            with grid_mod.parallel_bands(self._n_threads):
                n_valid = grid_mod.depth_cells(*pass1, self._n_blocks)
                marks.append(time.perf_counter_ns())
                n_touched = grid_mod.depth_cell_stats(*pass2, *bins, self._n_blocks)
            fine_cells = None
        n = int(bins[0][0, bins[2][0, :n_touched]].sum())
        marks.append(time.perf_counter_ns())

        clusters = self._cluster(
            bins,
            n_touched,
            spec,
            min_cell_points=p.min_cell_points,
            min_cluster_points=p.min_cluster_points,
        )
        dropoff_geometry = None
        if self._dropoffs is not None and status != "none":
            dropoff_geometry = self._dropoffs.detect(
                view, inv_scale, zmin, zmax, rays.ray_x, rays.ray_y, m
            )
        measured = self._depth_measured(
            view, keys_img, row_count, clusters, inv_scale, rays, m, spec, fine_cells
        )
        marks.append(time.perf_counter_ns())

        def compute() -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int32]]:
            # pass 1 again, the same compiled code: each point gets the pipeline's cell
            keys = np.empty(view.shape, dtype=np.int32)
            rows = np.empty(view.shape[0], dtype=np.int32)
            grid_mod.depth_cells_serial(
                view, inv_scale, zmin, zmax, rays.ray_x, rays.ray_y, m, hmin, hmax,
                spec.x0, spec.y0, 1.0 / spec.cell, spec.nx, spec.ny, keys, rows,
            )  # fmt: skip
            out = np.empty((view.size, 3), dtype=np.float32)
            out_keys = np.empty(view.size, dtype=np.int32)
            k = grid_mod.all_depth_points(
                view, keys, inv_scale, zmin, zmax, rays.ray_x, rays.ray_y, m, out, out_keys
            )
            return out[:k].copy(), _labels_of_keys(out_keys[:k], clusters)

        return self._finish(
            frame,
            clusters,
            base_motion,
            marks,
            geo.body2base,
            plane,
            status,
            int(n_valid),
            int(n),
            _LazyPoints(compute),
            geo.view,
            dropoff_geometry,
            measured,
        )

    def _depth_measured(
        self,
        view: npt.NDArray[Any],
        keys_img: npt.NDArray[np.int32],
        row_count: npt.NDArray[np.int32],
        clusters: Clusters,
        inv_scale: float,
        rays: Any,
        m: npt.NDArray[np.float32],
        spec: GridSpec,
        fine_cells: tuple[npt.NDArray[np.float32], npt.NDArray[np.int32], int] | None = None,
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int32]] | None:
        """The clusters' measured points on the outline grid: (K, 2) base frame and (K,)
        detection index; None without clusters. ``fine_cells``: the fine cells pass 2
        found (:func:`depth_cell_stats_outline`: points, cell keys, count), kept where
        their cell is in a cluster; without them (the threaded passes) a pass of its
        own (:func:`depth_outline`)."""
        if len(clusters) == 0:
            return None
        if fine_cells is not None:
            fine_xy, fine_cell, n_fine = fine_cells
            out_xy = self._buffer_at_least("outline_xy", n_fine, (2,), np.float64)
            det = self._buffer_at_least("outline_det", n_fine, (), np.int32)
            k = fine_outline(fine_xy, fine_cell, n_fine, clusters.cell_detection(), out_xy, det)
            return out_xy[:k], det[:k]
        r = OUTLINE_REFINE
        nfx, nfy = spec.nx * r, spec.ny * r
        if self._outline_slot.shape != (nfx * nfy,):
            self._outline_slot = np.full(nfx * nfy, -1, dtype=np.int32)
        # every fine cell of every clustered cell fits (a fine cell straddling a coarse
        # boundary by rounding is one of the 65536 spare rows)
        cap = max(65536, int(clusters.table[:, CELLS].sum()) * r * r)
        out_xy = self._buffer_at_least("outline_xy", cap, (2,), np.float64)
        det = self._buffer_at_least("outline_det", cap, (), np.int32)
        d2 = self._buffer_at_least("outline_d2", cap, (), np.float32)
        key = self._buffer_at_least("outline_key", cap, (), np.int32)
        n = depth_outline(
            view, keys_img, row_count, clusters.cell_detection(), inv_scale, rays.ray_x, rays.ray_y, m,
            spec.x0, spec.y0, r / spec.cell, nfx, nfy, self._outline_slot, out_xy, det, d2, key,
        )  # fmt: skip
        # views of scratch buffers: :meth:`_outline` copies what it keeps in this frame
        return out_xy[:n], det[:n]

    def _depth_geometry(self, plane: Plane | None, status: GroundStatus, rays: Any) -> _Geometry:
        """The transform, grid and band of a floor plane (cached: the plane is kept for
        many frames, and for ``ground = "known"`` forever)."""
        key = (plane, status)
        geo = self._geometry_cache.get(key)
        if geo is None:
            if len(self._geometry_cache) > 64:
                self._geometry_cache.clear()
            body2base = self._body2base(plane)
            optical2base = body2base.copy()
            optical2base[:3, :3] = body2base[:3, :3] @ OPTICAL2BODY
            zmin = max(self.sensor.min_range, 1e-3)
            spec = grid_mod.frustum_grid(
                rays.ray_x,
                rays.ray_y,
                optical2base,
                zmin,
                self.sensor.max_range,
                self.params.voxel_size,
                self.params.max_grid_cells,
            )
            assert self.sensor.intrinsics is not None
            geo = _Geometry(
                body2base,
                np.ascontiguousarray(optical2base[:3], dtype=np.float32),
                spec,
                self._band(status),
                CameraView.of(
                    self.sensor.intrinsics,
                    optical2base,
                    self.sensor.min_range,
                    self.sensor.max_range,
                ),
            )
            self._geometry_cache[key] = geo
        return geo

    def _depth_samples(
        self, view: npt.NDArray[Any], rays: Any, inv_scale: float
    ) -> npt.NDArray[np.float64]:
        """(N, 3) float64 valid sample points on a sparse pixel lattice, stated frame."""
        h, w = view.shape
        step = max(1, math.floor(math.sqrt(h * w / self.params.ground.samples)))
        size = len(range(step // 2, h, step)) * len(range(step // 2, w, step))
        out = self._buffer("samples", (size, 3), np.float64)
        n = grid_mod.sample_depth(
            view, step, inv_scale, self.sensor.min_range, self.sensor.max_range,
            rays.ray_x, rays.ray_y, self._optical2stated, out,
        )  # fmt: skip
        return out[:n]

    # -- point clouds ------------------------------------------------------------------

    def _cloud(
        self, frame: CloudFrame, t_start: int, base_motion: tuple[float, float, float] | None
    ) -> PerceptionResult:
        points = check_cloud(frame.points, f"cloud frame {frame.index}")
        optical = frame.meta.get("frame") == "optical"
        sensor2body = np.eye(4)
        if optical:
            sensor2body[:3, :3] = OPTICAL2BODY
        marks = [t_start]
        if self._auto:
            step = max(1, points.shape[0] // self.params.ground.samples)
            sub = points[::step].astype(np.float64)
            r = np.linalg.norm(sub, axis=1)
            sub = sub[np.isfinite(r) & (r >= self.sensor.min_range) & (r <= self.sensor.max_range)]
            s2stated = self._stated @ sensor2body
            plane, status = self._ground_step(sub @ s2stated[:3, :3].T + s2stated[:3, 3])
        else:
            plane, status = BASE_FLOOR, "known"
        body2base = self._body2base(plane)
        sensor2base = body2base @ sensor2body
        hmin, hmax = self._band(status)
        spec = self._round_grid(sensor2base[:3, 3], self.sensor.max_range)
        marks.append(time.perf_counter_ns())
        frustum = None
        if self.sensor.intrinsics is not None:
            optical2base = body2base.copy()
            optical2base[:3, :3] = body2base[:3, :3] @ OPTICAL2BODY
            frustum = CameraView.of(
                self.sensor.intrinsics, optical2base, 0.0, self.sensor.max_range
            )
        origin = sensor2base[:3, 3]
        view = RangeView(
            (float(origin[0]), float(origin[1]), float(origin[2])),
            self.sensor.min_range,
            self.sensor.max_range,
            frustum,
        )
        return self._points_path(
            frame,
            points,
            sensor2base,
            self.sensor.min_range,
            self.sensor.max_range,
            hmin,
            hmax,
            spec,
            marks,
            base_motion,
            body2base,
            plane,
            status,
            view,
            min_cell_points=self.params.min_cell_points,
            min_cluster_points=self.params.min_cluster_points,
        )

    def _round_grid(self, origin: npt.NDArray[np.float64], radius: float) -> GridSpec:
        key = origin.tobytes() + np.float64(radius).tobytes()
        spec = self._grid_cache.get(key)
        if spec is None:
            if len(self._grid_cache) > 64:
                self._grid_cache.clear()
            spec = GridSpec.covering(
                float(origin[0]) - radius,
                float(origin[0]) + radius,
                float(origin[1]) - radius,
                float(origin[1]) + radius,
                self.params.voxel_size,
                self.params.max_grid_cells,
            )
            self._grid_cache[key] = spec
        return spec

    def _points_path(
        self,
        frame: CloudFrame | ScanFrame,
        points: npt.NDArray[np.floating],
        sensor2base: npt.NDArray[np.float64],
        rmin: float,
        rmax: float,
        hmin: float,
        hmax: float,
        spec: GridSpec,
        marks: list[int],
        base_motion: tuple[float, float, float] | None,
        body2base: npt.NDArray[np.float64],
        plane: Plane | None,
        status: GroundStatus,
        view: View | None,
        *,
        min_cell_points: int,
        min_cluster_points: int,
    ) -> PerceptionResult:
        m = np.ascontiguousarray(sensor2base[:3], dtype=np.float64)
        bins = self._bin_buffers(spec, 1)
        point_keys = np.empty(points.shape[0], dtype=np.int32)
        n_valid, n, n_touched = grid_mod.cloud_cell_stats(
            points,
            m,
            rmin,
            rmax,
            hmin,
            hmax,
            spec.x0,
            spec.y0,
            1.0 / spec.cell,
            spec.nx,
            spec.ny,
            bins[0][0],
            bins[1][0],
            bins[2][0],
            point_keys,
        )
        marks.append(time.perf_counter_ns())
        marks.append(time.perf_counter_ns())  # voxel: binned in the same pass
        clusters = self._cluster(
            bins,
            n_touched,
            spec,
            min_cell_points=min_cell_points,
            min_cluster_points=min_cluster_points,
        )
        marks.append(time.perf_counter_ns())

        def compute() -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int32]]:
            valid = point_keys >= -1  # the compiled pass's verdict (-2: no data)
            p = np.asarray(points, dtype=np.float64)[valid]
            pts = (p @ m[:, :3].T + m[:, 3]).astype(np.float32)
            return pts, _labels_of_keys(point_keys[valid], clusters)

        measured = None
        if len(clusters):
            inside = point_keys >= 0
            label = clusters.cell_detection()[point_keys[inside]]
            obstacle = label >= 0
            if obstacle.any():
                p = np.asarray(points, dtype=np.float64)[inside][obstacle]
                xy = p @ m[:2, :3].T + m[:2, 3]
                measured = points_outline(xy, label[obstacle], spec.cell / OUTLINE_REFINE)

        return self._finish(
            frame,
            clusters,
            base_motion,
            marks,
            body2base,
            plane,
            status,
            int(n_valid),
            int(n),
            _LazyPoints(compute),
            view,
            None,
            measured,
        )

    # -- scans -------------------------------------------------------------------------

    def _scan(
        self, frame: ScanFrame, t_start: int, base_motion: tuple[float, float, float] | None
    ) -> PerceptionResult:
        points, lo, hi = scan_points(frame)
        marks = [t_start]
        body2base = self._stated
        spec = self._round_grid(body2base[:3, 3], hi)
        view: ScanView | None = None  # an empty range window: no memory
        if hi > lo:
            view = ScanView.of(
                body2base,
                float(frame.angle_min),
                float(frame.angle_increment),
                points.shape[0],
                lo,
                hi,
            )
        marks.append(time.perf_counter_ns())
        return self._points_path(
            frame,
            points,
            body2base,
            lo,
            hi,
            -math.inf,
            math.inf,
            spec,
            marks,
            base_motion,
            body2base,
            BASE_FLOOR,
            "known",
            view,
            min_cell_points=1,
            min_cluster_points=self.params.scan_min_cluster_points,
        )


def check_cloud(points: Any, where: str = "cloud frame") -> npt.NDArray[np.floating]:
    """Validate a point cloud; returns it as (N, 3) (organized (H, W, 3) flattened)."""
    if not isinstance(points, np.ndarray):
        message = f"{where}: points must be a numpy array, got {type(points).__name__}"
        raise FrameError(message)
    if not np.issubdtype(points.dtype, np.floating):
        message = f"{where}: points must be floating point metres, got dtype {points.dtype}"
        raise FrameError(message)
    if points.ndim == 3 and points.shape[2] == 3:
        return points.reshape(-1, 3)
    if points.ndim != 2 or points.shape[1] != 3:
        message = f"{where}: points must be (N, 3) or organized (H, W, 3), got shape {points.shape}"
        raise FrameError(message)
    return points


def cluster_points(
    points: npt.NDArray[np.floating],
    transform: npt.NDArray[np.float64],
    spec: GridSpec,
    params: PerceptionParams,
) -> tuple[npt.NDArray[np.int32], Any]:
    """Bin a cloud into the ground-plane cells of ``spec`` and cluster the occupied cells.

    Args:
        points: (N, 3) float metres, any frame; rows with NaN are skipped.
        transform: (4, 4) or (3, 4) float64 from that frame to the levelled base frame.
        spec: the grid; params: height band and support filters.

    Returns:
        the per-cell point counts (spec.size,) int32 and the clusters.
    """
    count = np.zeros(spec.size, dtype=np.int32)
    cells = np.empty((spec.size, grid_mod.N_CELL_STATS), dtype=np.float32)
    touched = np.empty(spec.size, dtype=np.int32)
    m = np.ascontiguousarray(transform[:3], dtype=np.float64)
    _, _, n_touched = grid_mod.cloud_cell_stats(
        points,
        m,
        0.0,
        math.inf,
        params.min_height,
        params.max_height,
        spec.x0,
        spec.y0,
        1.0 / spec.cell,
        spec.nx,
        spec.ny,
        count,
        cells,
        touched,
        np.empty(points.shape[0], dtype=np.int32),
    )
    clusters = cluster(
        cells,
        count,
        touched,
        n_touched,
        spec,
        np.full(spec.size, -1, dtype=np.int32),
        min_cell_points=params.min_cell_points,
        min_cluster_points=params.min_cluster_points,
        min_cluster_cells=params.min_cluster_cells,
        connectivity=params.connectivity,
    )
    return count, clusters


def detect(
    points_base: npt.NDArray[np.floating],
    params: PerceptionParams | None = None,
    ground_plane: Plane = BASE_FLOOR,
) -> tuple[Obstacle, ...]:
    """Obstacle clusters of one point cloud already in the robot base frame (no tracking).

    Args:
        points_base: (N, 3) float metres, base frame; non-finite rows are ignored.
        params: height band, voxel size and support filters.
        ground_plane: the floor (a, b, c, d) in the base frame; heights are measured from
            it and the points are levelled on it first.

    Returns:
        the clusters, nearest first, ids 0..k-1, velocity 0.
    """
    p = params if params is not None else PerceptionParams()
    pts = check_cloud(points_base, "detect(points_base)")
    level = level_transform(ground_plane)
    finite = np.isfinite(pts).all(axis=1)
    if not finite.any():
        return ()
    lv = pts[finite].astype(np.float64) @ level[:3, :3].T + level[:3, 3]
    spec = GridSpec.covering(
        float(lv[:, 0].min()),
        float(lv[:, 0].max()),
        float(lv[:, 1].min()),
        float(lv[:, 1].max()),
        p.voxel_size,
        p.max_grid_cells,
    )
    _, clusters = cluster_points(pts, level, spec, p)
    return clusters.detections
