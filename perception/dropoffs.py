"""Drop-offs: steps down, curbs, stair openings and holes, seen by a depth camera.

A forward depth camera that sees the floor also sees where the floor is not. Each
sampled pixel whose ray goes down meets the floor plane (z = 0 of the levelled base
frame) at an *expected floor point* E. Within ``max_range`` of the robot, the pixel is
evidence of a drop-off when

* it returns a point more than ``min_drop`` below the floor (the lower level of a step,
  seen past its edge: its ray passed over the edge, so E lies just beyond it), or
* with ``no_return`` (off by default), it returns nothing, or nothing within the
  sensor's range, although its ray meets the floor within range at an incidence angle
  no flatter than ``max_incidence`` (a stairwell too deep to return, a black hole);
  flatter rays are left out, since stereo and structured-light cameras lose a grazing
  floor anyway. Off by default because real cameras have large holes of their own: on
  the shared real Kinect and TUM frames (``tests/perception/test_real_frames.py``) the
  infrared shadows and dark patches on the floor became drop-offs. A stairwell is still
  found by the returns from its lower level or walls below the floor.

A pixel that returns the floor (within ``min_drop``) is floor seen; one that returns a
point above it is an occluder (an obstacle, seen by the obstacle pipeline) and counts
for nothing. The samples (every ``stride``-th pixel) are judged in image blocks of
``block`` x ``block`` samples, so every block holds the same number of samples at any
distance: a block is a drop-off block when at least ``min_cell_points`` of its samples
and ``min_fraction`` of those counted are evidence; connected drop-off blocks
(8-connected) with ``min_cluster_points`` evidence samples whose expected floor points
span ``min_extent`` form a drop-off. Its *nearest* point bounds the edge on the
robot's side: from each evidence sample the detector walks to nearer lattice
neighbours across at most ``max_walk`` samples that are evidence too or returned
nothing at grazing incidence (unknown: the flying pixels at the edge's depth jump are
dropped so) to the first that saw the floor; the edge lies beyond that sample, so its
expected floor point is reported; blocks next to a drop-off that hold evidence but too
little to count themselves (the block the edge crosses) lend it their nearer bounds.
The reported edge is early by one to a few sample spacings, which grow with the square
of the distance: up to about 15 cm at 1 m and 45 cm at 2 m at 320 x 240, about half
that at 640 x 480 (the braking is early, never late). Per-pixel dropout, flying
pixels, speckles (a few pixels of bogus depth) and a noisy floor fill a small share of
a block and do not make one (:mod:`tests.perception.test_dropoffs` measures the false
rate over hundreds of noisy frames of every depth preset).

The floor lattice (which pixels meet the floor where, and how steeply) depends only on
the camera's pose on the floor, so it is computed once per floor plane and cached; a
frame costs one gather over the lattice's pixels.

A drop-off becomes an :class:`~interfaces.obstacle.Obstacle` (``height`` 0: it is flush
with the floor; ``extent[2]`` the deepest point seen below the floor, 0 when nothing
returned) of the pipeline (:mod:`perception.pipeline`), tracked by its own
:class:`~perception.tracking.Tracker` (so it is confirmed, keeps its id, and is
remembered once the robot is so close that the edge is below the image).

A frame that sees no floor at all (fewer than ``min_cluster_points`` floor samples: a
covered lens, an image without data) has no drop-offs: it is blind, not above a hole.

Limits: the floor must be known (``ground = "known"``, or estimated); a drop-off
narrower than a couple of cells, or one seen only at grazing incidence beyond the
incidence limit and returning nothing, is not reported; a dark or specular floor that
returns nothing over a large patch looks like a hole (the safe side).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np
import numpy.typing as npt
from scipy import ndimage

from interfaces.validation import check_integer, check_number
from perception.clusters import (
    G_CX,
    G_CY,
    G_CZ,
    G_EX,
    G_EY,
    G_EZ,
    G_HEIGHT,
    G_NX,
    G_NY,
    G_POINTS,
    N_GEOMETRY,
)
from perception.errors import ParameterError

#: Columns of the per-block evidence statistics of :func:`dropoff_cells` (float32); the
#: first two are filled in from the counts after the pass.
D_EXPECT, D_DROP, D_ND2, D_NX, D_NY, D_SX, D_SY = range(7)
D_XMIN, D_XMAX, D_YMIN, D_YMAX, D_DEEPEST = range(7, 12)
N_DROPOFF_STATS = 12

_NONE = np.zeros((0, N_GEOMETRY))
_NONE.setflags(write=False)


@dataclass(frozen=True, slots=True)
class DropoffParams:
    """Drop-off detection (see the module docstring); lengths in metres, angles in radians.

    Attributes:
        enabled: detect drop-offs in depth images at all.
        min_drop: a return this far below the floor is the lower level.
        max_range: only expected floor points within this distance of the robot centre
            count (the near field).
        max_incidence: a ray that returns nothing counts only if it meets the floor at
            most this far from the floor's normal (default 70 degrees).
        stride: use every stride-th pixel in both directions; 0 picks one so that about
            160 columns are sampled (4 at 640 x 480, 2 at 320 x 240).
        block: samples per side of the image blocks that are judged together.
        min_cell_points: evidence samples a drop-off block needs.
        min_fraction: share of a block's samples (evidence plus floor seen) that must be
            evidence.
        min_cluster_points: evidence samples a drop-off needs.
        min_extent: metres; a drop-off's evidence must span at least this much in x or y.
        max_walk: evidence or unknown samples (no return at grazing incidence) crossed
            at most when bounding the edge from the evidence towards the robot.
        no_return: a steep ray that returns nothing is evidence (a stairwell too deep
            to return, a black hole); false: only returns below the floor count (for
            sensors with large holes of their own, such as a Kinect's infrared shadows).
    """

    enabled: bool = True
    min_drop: float = 0.05
    max_range: float = 3.0
    max_incidence: float = 1.22
    stride: int = 0
    block: int = 4
    min_cell_points: int = 4
    min_fraction: float = 0.6
    min_cluster_points: int = 16
    min_extent: float = 0.08
    max_walk: int = 2
    no_return: bool = False

    def __post_init__(self) -> None:
        w = "PerceptionParams.dropoffs"
        for name in ("enabled", "no_return"):
            if not isinstance(getattr(self, name), bool):
                message = f"{w}.{name} must be true or false, got {getattr(self, name)!r}"
                raise ParameterError(message)
        num: dict[str, Any] = {"error": ParameterError}
        check_number(f"{w}.min_drop", self.min_drop, low=0.0, low_open=True, high=1.0, **num)
        check_number(f"{w}.max_range", self.max_range, low=0.0, low_open=True, high=50.0, **num)
        check_number(
            f"{w}.max_incidence",
            self.max_incidence,
            low=0.0,
            low_open=True,
            high=math.pi / 2,
            high_open=True,
            **num,
        )
        check_integer(f"{w}.stride", self.stride, low=0, high=64, allow_float=False, **num)
        check_integer(f"{w}.block", self.block, low=1, high=64, allow_float=False, **num)
        check_integer(f"{w}.min_cell_points", self.min_cell_points, low=1, allow_float=False, **num)
        check_number(
            f"{w}.min_fraction", self.min_fraction, low=0.0, low_open=True, high=1.0, **num
        )
        check_integer(
            f"{w}.min_cluster_points", self.min_cluster_points, low=1, allow_float=False, **num
        )
        check_number(f"{w}.min_extent", self.min_extent, low=0.0, high=10.0, **num)
        check_integer(f"{w}.max_walk", self.max_walk, low=0, high=1000, allow_float=False, **num)

    def stride_for(self, width: int) -> int:
        """The pixel stride for images ``width`` pixels wide."""
        return self.stride if self.stride > 0 else max(1, round(width / 160))


@dataclass(frozen=True, slots=True, eq=False)
class FloorLattice:
    """The sampled pixels whose rays meet the floor in the near field, for one camera
    pose on the floor (computed once per floor plane and cached).

    Attributes:
        v, u: (n,) int32 pixel rows and columns (of the image the pipeline reads).
        keys: (n,) int32 image block of each sample (``block_row * n_block_cols + col``).
        ex, ey: (n,) float32 the expected floor points, base frame, metres.
        d2: (n,) float32 their squared distance from the robot centre, m^2.
        nearer: (n,) int32 the sample's lattice neighbour (of four) nearest the robot
            when nearer than the sample itself, else -1.
        dz: (n,) float32 the rays' base-frame z per metre of optical depth (< 0).
        steep: (n,) bool the ray meets the floor steeply enough that no return counts.
        tz: the camera's height above the floor, metres.
        blocks: (rows, columns) of the block grid.
    """

    v: npt.NDArray[np.int32]
    u: npt.NDArray[np.int32]
    keys: npt.NDArray[np.int32]
    ex: npt.NDArray[np.float32]
    ey: npt.NDArray[np.float32]
    d2: npt.NDArray[np.float32]
    nearer: npt.NDArray[np.int32]
    dz: npt.NDArray[np.float32]
    steep: npt.NDArray[np.bool_]
    tz: float
    blocks: tuple[int, int]


def floor_lattice(
    shape: tuple[int, int],
    stride: int,
    zmin: float,
    zmax: float,
    ray_x: npt.NDArray[np.floating],
    ray_y: npt.NDArray[np.floating],
    optical2base: npt.NDArray[np.floating],
    params: DropoffParams,
) -> FloorLattice:
    """Every ``stride``-th pixel of an image of ``shape`` whose ray meets the floor
    (z = 0 of the base frame ``optical2base`` maps into) within the sensor's depth
    range and within ``params.max_range`` of the robot centre (see :class:`FloorLattice`)."""
    m = np.asarray(optical2base, dtype=np.float64)
    tz = float(m[2, 3])
    vs = np.arange(0, shape[0], stride, dtype=np.int32)
    us = np.arange(0, shape[1], stride, dtype=np.int32)
    vv, uu = np.meshgrid(vs, us, indexing="ij")
    ax = np.asarray(ray_x, dtype=np.float64)[uu]
    by = np.asarray(ray_y, dtype=np.float64)[vv]
    dx = m[0, 0] * ax + m[0, 1] * by + m[0, 2]
    dy = m[1, 0] * ax + m[1, 1] * by + m[1, 2]
    dz = m[2, 0] * ax + m[2, 1] * by + m[2, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dz < 0.0, -tz / dz, np.inf)
        ex = m[0, 3] + t * dx
        ey = m[1, 3] + t * dy
    d2 = ex * ex + ey * ey
    ok = (tz > 0.0) & (dz < 0.0) & (t >= zmin) & (t <= zmax) & (d2 <= params.max_range**2)
    # each sample's lattice neighbour nearest the robot, if nearer than itself: the way
    # to walk from evidence towards the robot until the floor is seen
    index = np.full(ex.shape, -1, dtype=np.int64)
    index[ok] = np.arange(int(ok.sum()))
    d2_ok = np.where(ok, d2, np.inf)
    best = np.full(ex.shape, -1, dtype=np.int64)
    best_d2 = d2_ok.copy()
    rows, cols = ex.shape
    for dv, du in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        nv = np.clip(np.arange(rows) + dv, 0, rows - 1)
        nu = np.clip(np.arange(cols) + du, 0, cols - 1)
        n_d2 = d2_ok[nv][:, nu]
        n_index = index[nv][:, nu]
        better = n_d2 < best_d2
        best = np.where(better, n_index, best)
        best_d2 = np.where(better, n_d2, best_d2)
    cos = -dz / np.sqrt(dx * dx + dy * dy + dz * dz)
    block = params.block
    n_cols = -(-len(us) // block)
    keys = (np.arange(len(vs))[:, None] // block) * n_cols + np.arange(len(us))[None, :] // block
    return FloorLattice(
        v=np.ascontiguousarray(vv[ok], dtype=np.int32),
        u=np.ascontiguousarray(uu[ok], dtype=np.int32),
        keys=np.ascontiguousarray(keys[ok], dtype=np.int32),
        ex=ex[ok].astype(np.float32),
        ey=ey[ok].astype(np.float32),
        d2=d2[ok].astype(np.float32),
        nearer=np.ascontiguousarray(best[ok], dtype=np.int32),
        dz=dz[ok].astype(np.float32),
        steep=np.ascontiguousarray(cos[ok] >= math.cos(params.max_incidence)),
        tz=tz,
        blocks=(-(-len(vs) // block), n_cols),
    )


@nb.njit(cache=True, fastmath=True, nogil=True)
def dropoff_cells(
    depth: Any,
    inv_scale: float,
    zmin: float,
    zmax: float,
    min_drop: float,
    tz: float,
    v: Any,
    u: Any,
    keys: Any,
    ex: Any,
    ey: Any,
    d2: Any,
    nearer: Any,
    dz: Any,
    steep: Any,
    no_return: bool,
    max_walk: int,
    min_block_points: int,
    min_fraction: float,
    state: Any,
    counts: Any,
    stats: Any,
    touched: Any,
    chosen: Any,
) -> tuple[int, int, int]:
    """Two passes over a floor lattice's pixels of a depth image: classify each sample
    (``state``: 0 occluder, 1 floor seen, 2 evidence, 3 no return at grazing incidence:
    unknown), then per image block count the samples (evidence plus floor seen) and
    the evidence, with the evidence's sums and bounds and its nearest *edge bound*: from
    each evidence sample, walk to nearer lattice neighbours across at most ``max_walk``
    evidence or unknown samples; the edge lies beyond the first that saw the floor, so
    that sample's expected floor point bounds it on the robot's side (the last one
    crossed when the walk ends without seeing the floor).

    Args:
        depth: (H, W) raw depth (uint16 units of ``inv_scale`` m, or float metres).
        tz, v ... steep: the :class:`FloorLattice` of this camera pose.
        no_return: whether a steep ray without a return is evidence (else unknown).
        max_walk: evidence or unknown samples crossed at most towards the robot.
        state: (n,) int8 scratch.
        counts: (blocks, 2) int32 samples (evidence plus floor seen) and evidence per
            block, zero on entry for every block; filled.
        stats: (blocks, N_DROPOFF_STATS) float32 evidence statistics (columns from
            ``D_ND2``), valid where the evidence count is positive; filled.
        touched: (blocks,) int32 scratch.
        chosen: (blocks,) int32, filled: the drop-off blocks' keys first, then the weak
            ones (evidence, but too little to count); ``stats[key, D_DROP]`` holds their
            evidence counts; ``counts`` is zero again on return.

    Returns:
        (drop-off blocks, weak blocks, floor samples seen).
    """
    f0 = np.float32(0.0)
    sc = np.float32(inv_scale)
    zmin32 = np.float32(zmin)
    zmax32 = np.float32(zmax)
    drop32 = np.float32(min_drop)
    tz32 = np.float32(tz)
    n = v.size
    for i in range(n):
        z = np.float32(depth[v[i], u[i]]) * sc
        height = tz32 + z * dz[i]
        if (not z > f0) | (z > zmax32):  # 0, NaN or beyond the range: no return
            state[i] = 2 if no_return and steep[i] else 3
        elif (z < zmin32) | (height > drop32):
            state[i] = 0  # an occluder: above the floor, or nearer than the minimum range
        elif height < -drop32:
            state[i] = 2
        else:
            state[i] = 1
    n_touched = 0
    for i in range(n):
        s = state[i]
        if s == 0 or s == 3:
            continue
        key = keys[i]
        if counts[key, 0] == 0:
            touched[n_touched] = key
            n_touched += 1
        counts[key, 0] += 1
        if s != 2:
            continue
        # the edge bound: walk towards the robot across samples that returned nothing
        j = i
        k = nearer[i]
        steps = 0
        while k >= 0 and state[k] >= 2 and steps < max_walk:
            j = k
            k = nearer[k]
            steps += 1
        b = k if k >= 0 and state[k] == 1 else j
        x = ex[i]
        y = ey[i]
        z = np.float32(depth[v[i], u[i]]) * sc
        deep = f0 if (not z > f0) | (z > zmax32) else -(tz32 + z * dz[i])
        if counts[key, 1] == 0:
            stats[key, D_ND2] = d2[b]
            stats[key, D_NX] = ex[b]
            stats[key, D_NY] = ey[b]
            stats[key, D_SX] = x
            stats[key, D_SY] = y
            stats[key, D_XMIN] = x
            stats[key, D_XMAX] = x
            stats[key, D_YMIN] = y
            stats[key, D_YMAX] = y
            stats[key, D_DEEPEST] = deep
        else:
            if d2[b] < stats[key, D_ND2]:
                stats[key, D_ND2] = d2[b]
                stats[key, D_NX] = ex[b]
                stats[key, D_NY] = ey[b]
            stats[key, D_SX] += x
            stats[key, D_SY] += y
            stats[key, D_XMIN] = min(stats[key, D_XMIN], x)
            stats[key, D_XMAX] = max(stats[key, D_XMAX], x)
            stats[key, D_YMIN] = min(stats[key, D_YMIN], y)
            stats[key, D_YMAX] = max(stats[key, D_YMAX], y)
            stats[key, D_DEEPEST] = max(stats[key, D_DEEPEST], deep)
        counts[key, 1] += 1
    # judge the touched blocks (and leave every count zero for the next frame)
    n_good = 0
    n_floor = 0
    for t in range(n_touched):
        key = touched[t]
        drop = counts[key, 1]
        n_floor += counts[key, 0] - drop
        if drop >= min_block_points and drop >= min_fraction * counts[key, 0]:
            chosen[n_good] = key
            n_good += 1
            stats[key, D_DROP] = drop
    n_weak = 0
    for t in range(n_touched):
        key = touched[t]
        drop = counts[key, 1]
        if drop > 0 and not (drop >= min_block_points and drop >= min_fraction * counts[key, 0]):
            chosen[n_good + n_weak] = key
            n_weak += 1
            stats[key, D_DROP] = drop
        counts[key, 0] = 0
        counts[key, 1] = 0
    return n_good, n_weak, n_floor


class DropoffDetector:
    """Per-frame drop-off detections of depth images (one per pipeline; reuses buffers)."""

    def __init__(self, params: DropoffParams | None = None) -> None:
        self.params = params if params is not None else DropoffParams()
        self._lattices: dict[tuple[Any, ...], FloorLattice] = {}
        self._size = -1
        self._scratch = np.empty(0, dtype=np.int8)
        #: (E, 3) float64 the last frame's edge bounds: the drop-off's row in the returned
        #: geometry, then x, y (base frame, metres); one per block of the drop-off (and
        #: per weak block that lends it a bound).
        self.last_edges = np.zeros((0, 3))

    def _buffers(self, size: int) -> None:
        if size != self._size:
            self._counts = np.zeros((size, 2), dtype=np.int32)
            self._stats = np.zeros((size, N_DROPOFF_STATS), dtype=np.float32)
            self._touched = np.empty(size, dtype=np.int32)
            self._chosen = np.empty(size, dtype=np.int32)
            self._mask = np.zeros(size, dtype=bool)
            self._size = size

    def _state(self, n: int) -> npt.NDArray[np.int8]:
        if self._scratch.size < n:
            self._scratch = np.empty(n, dtype=np.int8)
        return self._scratch

    def lattice(
        self,
        shape: tuple[int, int],
        zmin: float,
        zmax: float,
        ray_x: npt.NDArray[np.floating],
        ray_y: npt.NDArray[np.floating],
        optical2base: npt.NDArray[np.floating],
    ) -> FloorLattice:
        """The (cached) floor lattice of images of ``shape`` from this camera pose."""
        stride = self.params.stride_for(shape[1])
        m = np.asarray(optical2base)
        key = (m.tobytes(), shape, stride, float(zmin), float(zmax))
        lattice = self._lattices.get(key)
        if lattice is None:
            if len(self._lattices) > 16:
                self._lattices.clear()
            lattice = floor_lattice(shape, stride, zmin, zmax, ray_x, ray_y, m, self.params)
            self._lattices[key] = lattice
        return lattice

    def detect(
        self,
        depth: npt.NDArray[Any],
        inv_scale: float,
        zmin: float,
        zmax: float,
        ray_x: npt.NDArray[np.float32],
        ray_y: npt.NDArray[np.float32],
        optical2base: npt.NDArray[np.float32],
    ) -> npt.NDArray[np.float64]:
        """Drop-offs of one depth image.

        Args:
            depth: (H, W) raw depth image at full resolution.
            inv_scale: metres per raw unit (1 for float metres).
            zmin, zmax: the sensor's range limits (optical depth), metres.
            ray_x, ray_y: full-resolution rays (:func:`perception.camera.rays_for` stride 1).
            optical2base: (3, 4) float32 optical frame -> levelled base frame.

        Returns:
            (k, 10) float64 obstacle geometry (:data:`perception.clusters.G_NX` ...),
            base frame, metres, nearest first.
        """
        p = self.params
        self.last_edges = np.zeros((0, 3))
        lt = self.lattice(depth.shape, zmin, zmax, ray_x, ray_y, optical2base)
        self._buffers(lt.blocks[0] * lt.blocks[1])
        n = dropoff_cells(
            depth, inv_scale, zmin, zmax, p.min_drop, lt.tz,
            lt.v, lt.u, lt.keys, lt.ex, lt.ey, lt.d2, lt.nearer, lt.dz, lt.steep,
            p.no_return, p.max_walk, p.min_cell_points, p.min_fraction,
            self._state(lt.v.size), self._counts, self._stats, self._touched, self._chosen,
        )  # fmt: skip
        n_good, n_weak, n_floor = n
        if n_good == 0 or n_floor < p.min_cluster_points:
            # nothing, or no floor seen at all: then the camera is blind (covered, no
            # data), not above a hole; the loop's input checks handle a frame without data
            return _NONE
        good = self._chosen[:n_good].copy()
        weak = self._chosen[n_good : n_good + n_weak].copy()  # evidence too thin to count
        rows = self._stats[good].astype(np.float64)
        weak_rows = self._stats[weak].astype(np.float64)
        return self._clusters(good, rows, weak, weak_rows, lt.blocks)

    def _clusters(
        self,
        keys: npt.NDArray[np.int32],
        rows: npt.NDArray[np.float64],
        weak_keys: npt.NDArray[np.int32],
        weak_rows: npt.NDArray[np.float64],
        blocks: tuple[int, int],
    ) -> npt.NDArray[np.float64]:
        p = self.params
        mask = self._mask
        mask[keys] = True
        labels, _ = ndimage.label(mask.reshape(blocks), structure=np.ones((3, 3), dtype=bool))
        mask[keys] = False
        label_of = labels.reshape(-1)[keys] - 1
        if weak_keys.size:
            # a weak block touching a drop-off lends it its nearer edge bounds
            around = ndimage.grey_dilation(labels, size=(3, 3)).reshape(-1)[weak_keys] - 1
            lent = around >= 0
            near_rows = np.concatenate([rows, weak_rows[lent]])
            near_label = np.concatenate([label_of, around[lent]])
        else:
            near_rows, near_label = rows, label_of
        k = int(label_of.max()) + 1
        points = np.bincount(label_of, rows[:, D_DROP], k)
        sx = np.bincount(label_of, rows[:, D_SX], k)
        sy = np.bincount(label_of, rows[:, D_SY], k)

        def reduce(column: int, ufunc: Any, start: float) -> npt.NDArray[np.float64]:
            acc = np.full(k, start)
            ufunc.at(acc, label_of, rows[:, column])
            return acc

        xmin, xmax = reduce(D_XMIN, np.minimum, np.inf), reduce(D_XMAX, np.maximum, -np.inf)
        ymin, ymax = reduce(D_YMIN, np.minimum, np.inf), reduce(D_YMAX, np.maximum, -np.inf)
        deepest = reduce(D_DEEPEST, np.maximum, 0.0)
        # each drop-off's nearest evidence: its cells sorted by their nearest, the first
        by_label = np.lexsort((near_rows[:, D_ND2], near_label))
        first = np.ones(by_label.size, dtype=bool)
        first[1:] = near_label[by_label[1:]] != near_label[by_label[:-1]]
        best = by_label[first]
        out = np.zeros((k, N_GEOMETRY))
        out[:, G_NX] = near_rows[best, D_NX]
        out[:, G_NY] = near_rows[best, D_NY]
        out[:, G_CX] = sx / points
        out[:, G_CY] = sy / points
        out[:, G_CZ] = -0.5 * deepest
        out[:, G_EX] = xmax - xmin
        out[:, G_EY] = ymax - ymin
        out[:, G_EZ] = deepest
        out[:, G_HEIGHT] = 0.0
        out[:, G_POINTS] = points
        keep = (points >= p.min_cluster_points) & (
            np.maximum(out[:, G_EX], out[:, G_EY]) >= p.min_extent
        )
        out = out[keep]
        order = np.argsort(np.hypot(out[:, G_NX], out[:, G_NY]), kind="stable")
        final = np.full(k, -1, dtype=np.int64)
        final[np.flatnonzero(keep)[order]] = np.arange(order.size)
        row = final[near_label]
        mine = row >= 0
        edges = np.empty((int(mine.sum()), 3))
        edges[:, 0] = row[mine]
        edges[:, 1] = near_rows[mine, D_NX]
        edges[:, 2] = near_rows[mine, D_NY]
        self.last_edges = edges
        return out[order]


__all__ = [
    "DropoffDetector",
    "DropoffParams",
    "FloorLattice",
    "dropoff_cells",
    "floor_lattice",
]
