"""The ground-plane grid: square cells of ``voxel_size`` (voxel columns spanning the height
band), and the compiled passes that bin sensor data into it.

The depth path makes two passes over the pixels (numba, compiled once and cached; each
splits the rows into blocks processed in parallel):

1. :func:`depth_cells` - deproject with the precomputed rays, apply the range limits,
   transform to the (levelled) base frame, test the height band and compute the cell
   key, for every pixel, branch-free so that LLVM vectorises it; writes one int32 key per
   pixel (-1 = not an obstacle point).
2. :func:`depth_cell_stats` - for the obstacle pixels only, the per-cell statistics: point
   count, sums of x, y and height, their minima and maxima, and the point nearest the
   robot centre in the ground plane. A cell is a voxel column: these statistics are the
   voxel-downsampled cloud, with the exact extremes kept.

Clouds and scans take one pass (:func:`cloud_cell_stats`).

Cell ``(ix, iy)`` covers ``x0 + ix*cell <= x < x0 + (ix+1)*cell`` (same for y) and has the
flat key ``ix * ny + iy``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np
import numpy.typing as npt

from perception.errors import PerceptionError

if not {"NUMBA_THREADING_LAYER", "NUMBA_THREADING_LAYER_PRIORITY"} & set(os.environ):
    # Prefer OpenMP: numba tries TBB first and warns when the installed TBB is too old.
    setattr(nb.config, "THREADING_LAYER_PRIORITY", ["omp", "tbb", "workqueue"])  # noqa: B010


@dataclass(frozen=True, slots=True)
class GridSpec:
    """A grid of ``nx * ny`` square cells of side ``cell`` metres starting at ``(x0, y0)``."""

    x0: float
    y0: float
    cell: float
    nx: int
    ny: int

    @property
    def size(self) -> int:
        return self.nx * self.ny

    @classmethod
    def covering(
        cls,
        xmin: float,
        xmax: float,
        ymin: float,
        ymax: float,
        cell: float,
        max_cells: int,
        margin: int = 2,
    ) -> GridSpec:
        """The grid aligned to multiples of ``cell`` that covers the box, plus ``margin`` cells.

        Cells are aligned to the origin (a point's cell does not depend on the extent
        of the data), so results are reproducible from frame to frame.
        """
        if not all(math.isfinite(v) for v in (xmin, xmax, ymin, ymax)):
            message = f"grid bounds must be finite, got x {xmin}..{xmax}, y {ymin}..{ymax}"
            raise PerceptionError(message)
        ix0 = math.floor(xmin / cell) - margin
        iy0 = math.floor(ymin / cell) - margin
        nx = math.floor(xmax / cell) + margin + 1 - ix0
        ny = math.floor(ymax / cell) + margin + 1 - iy0
        if nx * ny > max_cells:
            message = (
                f"the ground grid would need {nx} x {ny} = {nx * ny} cells of {cell} m for "
                f"x {xmin:.2f}..{xmax:.2f} m, y {ymin:.2f}..{ymax:.2f} m, more than "
                f"max_grid_cells = {max_cells}; raise voxel_size or lower the sensor's max_range"
            )
            raise PerceptionError(message)
        return cls(ix0 * cell, iy0 * cell, cell, nx, ny)

    def centres(self) -> npt.NDArray[np.float64]:
        """(nx * ny, 2) float64 cell centres (x, y), metres, in flat-key order."""
        ix, iy = np.meshgrid(np.arange(self.nx), np.arange(self.ny), indexing="ij")
        return np.stack(
            [self.x0 + (ix.ravel() + 0.5) * self.cell, self.y0 + (iy.ravel() + 0.5) * self.cell],
            axis=1,
        )

    def keys(self, xy: npt.NDArray[np.floating]) -> npt.NDArray[np.int64]:
        """(N,) int64 flat keys of (N, 2) points (-1 outside the grid), float64; the
        float32 depth passes may round a point on a cell border to the other side."""
        inv = 1.0 / self.cell  # as the compiled passes
        fx = np.floor((np.asarray(xy[:, 0], dtype=np.float64) - self.x0) * inv)
        fy = np.floor((np.asarray(xy[:, 1], dtype=np.float64) - self.y0) * inv)
        inside = (fx >= 0) & (fy >= 0) & (fx < self.nx) & (fy < self.ny)
        out = np.full(fx.shape, -1, dtype=np.int64)
        out[inside] = fx[inside].astype(np.int64) * self.ny + fy[inside].astype(np.int64)
        return out


def frustum_grid(
    rays_x: npt.NDArray[np.floating],
    rays_y: npt.NDArray[np.floating],
    optical2base: npt.NDArray[np.float64],
    min_range: float,
    max_range: float,
    cell: float,
    max_cells: int,
) -> GridSpec:
    """The grid covering the camera frustum between ``min_range`` and ``max_range``
    (optical-axis depth) projected on the ground plane of ``optical2base``."""
    corners = []
    for rx in (float(rays_x[0]), float(rays_x[-1])):
        for ry in (float(rays_y[0]), float(rays_y[-1])):
            for z in (min_range, max_range):
                corners.append((rx * z, ry * z, z))
    pts = np.asarray(corners) @ optical2base[:3, :3].T + optical2base[:3, 3]
    return GridSpec.covering(
        float(pts[:, 0].min()),
        float(pts[:, 0].max()),
        float(pts[:, 1].min()),
        float(pts[:, 1].max()),
        cell,
        max_cells,
    )


class parallel_bands:
    """Context: numba's parallel loops use ``n_threads`` threads and hand out their
    iterations one at a time (chunk size 1); the previous settings come back on exit."""

    __slots__ = ("_before", "n_threads")

    def __init__(self, n_threads: int) -> None:
        self.n_threads = n_threads
        self._before = 0

    def __enter__(self) -> parallel_bands:
        self._before = nb.get_num_threads()
        nb.set_num_threads(self.n_threads)
        nb.set_parallel_chunksize(1)
        return self

    def __exit__(self, *exc: object) -> None:
        nb.set_parallel_chunksize(0)
        nb.set_num_threads(self._before)


# -- compiled passes --------------------------------------------------------------------
# Arguments are plain scalars and arrays so that numba compiles one specialisation per
# depth dtype (uint16, float32, float64) and layout (contiguous, strided) and caches it.

#: Columns of the per-cell statistics table (float32) of the binning passes.
CELL_SX, CELL_SY, CELL_SH, CELL_XMIN, CELL_XMAX, CELL_YMIN, CELL_YMAX = range(7)
CELL_HMIN, CELL_HMAX, CELL_ND2, CELL_NX, CELL_NY = range(7, 12)
N_CELL_STATS = 12


@nb.njit(cache=True, fastmath=True, nogil=True)
def depth_cells_serial(
    depth: Any,
    inv_scale: float,
    zmin: float,
    zmax: float,
    ray_x: Any,
    ray_y: Any,
    m: Any,
    hmin: float,
    hmax: float,
    x0: float,
    y0: float,
    inv_cell: float,
    nx: int,
    ny: int,
    out: Any,
    row_count: Any,
) -> int:
    """Pass 1 on one band of rows, in the calling thread (see :func:`depth_cells`);
    ``row_count`` as there. Returns the number of valid pixels."""
    h_px, w_px = depth.shape
    f0 = np.float32(0.0)
    zmin32 = np.float32(zmin)
    zmax32 = np.float32(zmax)
    hmin32 = np.float32(hmin)
    hmax32 = np.float32(hmax)
    sc = np.float32(inv_scale)
    gx0 = np.float32(x0)
    gy0 = np.float32(y0)
    ic = np.float32(inv_cell)
    fnx = np.float32(nx)
    fny = np.float32(ny)
    ny32 = np.int32(ny)
    r00, r01, r02, tx = m[0, 0], m[0, 1], m[0, 2], m[0, 3]
    r10, r11, r12, ty = m[1, 0], m[1, 1], m[1, 2], m[1, 3]
    r20, r21, r22, tz = m[2, 0], m[2, 1], m[2, 2], m[2, 3]
    n_valid = 0
    for v in range(h_px):
        by = ray_y[v]
        c0 = r01 * by + r02
        c1 = r11 * by + r12
        c2 = r21 * by + r22
        row = depth[v]
        orow = out[v]
        n_row = 0
        for u in range(w_px):
            z = np.float32(row[u]) * sc
            ax = ray_x[u]
            px = tx + z * (c0 + r00 * ax)
            py = ty + z * (c1 + r10 * ax)
            h = tz + z * (c2 + r20 * ax)
            gx = (px - gx0) * ic
            gy = (py - gy0) * ic
            valid = (z > f0) & (z >= zmin32) & (z <= zmax32)
            n_valid += int(valid)
            ok = (
                valid
                & (h >= hmin32)
                & (h <= hmax32)
                & (gx >= f0)
                & (gy >= f0)
                & (gx < fnx)
                & (gy < fny)
            )
            key = np.int32(gx) * ny32 + np.int32(gy)
            orow[u] = key if ok else np.int32(-1)
            n_row += int(ok)
        row_count[v] = n_row
    return n_valid


@nb.njit(cache=True, fastmath=True, nogil=True, parallel=True)
def depth_cells(
    depth: Any,
    inv_scale: float,
    zmin: float,
    zmax: float,
    ray_x: Any,
    ray_y: Any,
    m: Any,
    hmin: float,
    hmax: float,
    x0: float,
    y0: float,
    inv_cell: float,
    nx: int,
    ny: int,
    out: Any,
    row_count: Any,
    n_blocks: int,
) -> int:
    """Pass 1 (deproject): the cell key of every pixel (-1 = no data, out of range, floor
    or overhead), in ``n_blocks`` bands of rows processed in parallel.

    Args:
        depth: (H, W) uint16 raw units or float metres.
        inv_scale: metres per raw unit (1 for float depth).
        zmin, zmax: optical-axis depth limits, metres.
        ray_x, ray_y: (W,), (H,) float32 separable rays.
        m: (3, 4) float32 optical -> levelled base transform (row 2 gives the height).
        hmin, hmax: height band above the floor, metres.
        x0, y0, inv_cell, nx, ny: the grid.
        out: (H, W) int32, written.
        row_count: (H,) int32, receives the number of obstacle pixels of each row.
        n_blocks: bands of rows, handed to the threads one by one when called inside
            :class:`parallel_bands` (several bands per thread balance the load).

    Returns:
        the number of valid pixels (data within the range limits).
    """
    h_px = depth.shape[0]
    totals = np.zeros(n_blocks, dtype=np.int64)
    for b in nb.prange(n_blocks):
        lo = b * h_px // n_blocks
        hi = (b + 1) * h_px // n_blocks
        totals[b] = depth_cells_serial(
            depth[lo:hi],
            inv_scale,
            zmin,
            zmax,
            ray_x,
            ray_y[lo:hi],
            m,
            hmin,
            hmax,
            x0,
            y0,
            inv_cell,
            nx,
            ny,
            out[lo:hi],
            row_count[lo:hi],
        )
    return totals.sum()


@nb.njit(cache=True, fastmath=True, nogil=True)
def depth_cell_stats_serial(
    depth: Any,
    keys: Any,
    row_count: Any,
    inv_scale: float,
    ray_x: Any,
    ray_y: Any,
    m: Any,
    count: Any,
    cells: Any,
    touched: Any,
    n_touched: int,
) -> int:
    """Pass 2 on one band of rows, in the calling thread (see :func:`depth_cell_stats`),
    into one table (``count``, ``cells``, ``touched`` 1-D/2-D, that of one thread),
    continuing from ``n_touched`` touched cells; returns the new number."""
    h_px, w_px = depth.shape
    sc = np.float32(inv_scale)
    r00, r01, r02, tx = m[0, 0], m[0, 1], m[0, 2], m[0, 3]
    r10, r11, r12, ty = m[1, 0], m[1, 1], m[1, 2], m[1, 3]
    r20, r21, r22, tz = m[2, 0], m[2, 1], m[2, 2], m[2, 3]
    for v in range(h_px):
        left = row_count[v]
        if left == 0:
            continue
        krow = keys[v]
        drow = depth[v]
        by = ray_y[v]
        c0 = r01 * by + r02
        c1 = r11 * by + r12
        c2 = r21 * by + r22
        for u in range(w_px):
            key = krow[u]
            if key < 0:
                continue
            left -= 1
            z = np.float32(drow[u]) * sc
            ax = ray_x[u]
            x = tx + z * (c0 + r00 * ax)
            y = ty + z * (c1 + r10 * ax)
            h = tz + z * (c2 + r20 * ax)
            # (written out: a helper taking arrays costs reference counting per call)
            d2 = x * x + y * y
            if count[key] == 0:
                touched[n_touched] = key
                n_touched += 1
                cells[key, 0] = x
                cells[key, 1] = y
                cells[key, 2] = h
                cells[key, 3] = x
                cells[key, 4] = x
                cells[key, 5] = y
                cells[key, 6] = y
                cells[key, 7] = h
                cells[key, 8] = h
                cells[key, 9] = d2
                cells[key, 10] = x
                cells[key, 11] = y
            else:
                cells[key, 0] += x
                cells[key, 1] += y
                cells[key, 2] += h
                cells[key, 3] = min(cells[key, 3], x)
                cells[key, 4] = max(cells[key, 4], x)
                cells[key, 5] = min(cells[key, 5], y)
                cells[key, 6] = max(cells[key, 6], y)
                cells[key, 7] = min(cells[key, 7], h)
                cells[key, 8] = max(cells[key, 8], h)
                if d2 < cells[key, 9]:
                    cells[key, 9] = d2
                    cells[key, 10] = x
                    cells[key, 11] = y
            count[key] += 1
            if left == 0:  # the rest of the row has no obstacle pixel
                break
    return n_touched


@nb.njit(cache=True, nogil=True)
def merge_blocks(count: Any, cells: Any, touched: Any, n_touched: Any) -> int:
    """Merge the per-block tables ``[1:]`` into block 0; returns block 0's touched count.

    Args:
        count: (B, n_cells) int32; cells: (B, n_cells, 12) float32; touched: (B, n_cells)
            int32; n_touched: (B,) int64.
    """
    nt = n_touched[0]
    for b in range(1, count.shape[0]):
        for j in range(n_touched[b]):
            key = touched[b, j]
            if count[0, key] == 0:
                touched[0, nt] = key
                nt += 1
                for c in range(N_CELL_STATS):
                    cells[0, key, c] = cells[b, key, c]
            else:
                for c in range(3):
                    cells[0, key, c] += cells[b, key, c]
                for c in (3, 5, 7):
                    cells[0, key, c] = min(cells[0, key, c], cells[b, key, c])
                    cells[0, key, c + 1] = max(cells[0, key, c + 1], cells[b, key, c + 1])
                if cells[b, key, 9] < cells[0, key, 9]:
                    cells[0, key, 9] = cells[b, key, 9]
                    cells[0, key, 10] = cells[b, key, 10]
                    cells[0, key, 11] = cells[b, key, 11]
            count[0, key] += count[b, key]
            count[b, key] = 0
    return nt


@nb.njit(cache=True, fastmath=True, nogil=True, parallel=True)
def depth_cell_stats(
    depth: Any,
    keys: Any,
    row_count: Any,
    inv_scale: float,
    ray_x: Any,
    ray_y: Any,
    m: Any,
    count: Any,
    cells: Any,
    touched: Any,
    n_blocks: int,
) -> int:
    """Pass 2 (voxel): per-cell point counts and statistics of the obstacle pixels.

    Args:
        depth, inv_scale, ray_x, ray_y, m: as for :func:`depth_cells`.
        keys, row_count: (H, W) int32 and (H,) int32 from :func:`depth_cells`.
        count: (T, n_cells) int32, all zero on entry (and rows 1.. zero again on exit);
            row 0 receives the points per cell. T is the number of threads (as set
            by :class:`parallel_bands`): each thread sums its bands of rows into its own
            row (``numba.get_thread_id()``), then the rows are merged.
        cells: (T, n_cells, 12) float32 scratch; in row 0 the touched cells receive the
            sums of x, y and height, their minima and maxima (columns 3-8: x min, x max,
            y min, y max, h min, h max), and the point nearest the base origin in the
            ground plane (squared distance, x, y). Untouched rows are not written.
        touched: (T, n_cells) int32; row 0, entries [0, n_touched) receive the touched keys.
        n_blocks: bands of rows (as for :func:`depth_cells`).

    Returns:
        n_touched.
    """
    n_tables = count.shape[0]
    h_px = depth.shape[0]
    nt = np.zeros(n_tables, dtype=np.int64)
    for b in nb.prange(n_blocks):
        lo = b * h_px // n_blocks
        hi = (b + 1) * h_px // n_blocks
        t = nb.get_thread_id()  # each thread adds its bands to its own table
        nt[t] = depth_cell_stats_serial(
            depth[lo:hi],
            keys[lo:hi],
            row_count[lo:hi],
            inv_scale,
            ray_x,
            ray_y[lo:hi],
            m,
            count[t],
            cells[t],
            touched[t],
            nt[t],
        )
    return merge_blocks(count, cells, touched, nt)


@nb.njit(cache=True, fastmath=True, nogil=True)
def all_depth_points(
    depth: Any,
    keys: Any,
    inv_scale: float,
    zmin: float,
    zmax: float,
    ray_x: Any,
    ray_y: Any,
    m: Any,
    out_xyz: Any,
    out_keys: Any,
) -> int:
    """Every valid pixel's point in the (levelled) base frame (for visualisation).

    Args:
        keys: (H, W) int32 cell keys of the frame from :func:`depth_cells` (the same
            compiled arithmetic, so a point's cell here is its cell in the pipeline).

    Writes rows [0, n) of ``out_xyz`` ((H*W, 3) float32, metres, x, y, height) and of
    ``out_keys`` ((H*W,) int32, the cell key, -1 outside the height band); returns n.
    """
    h_px, w_px = depth.shape
    sc = np.float32(inv_scale)
    zmin32 = np.float32(zmin)
    zmax32 = np.float32(zmax)
    r00, r01, r02, tx = m[0, 0], m[0, 1], m[0, 2], m[0, 3]
    r10, r11, r12, ty = m[1, 0], m[1, 1], m[1, 2], m[1, 3]
    r20, r21, r22, tz = m[2, 0], m[2, 1], m[2, 2], m[2, 3]
    n = 0
    for v in range(h_px):
        by = ray_y[v]
        c0 = r01 * by + r02
        c1 = r11 * by + r12
        c2 = r21 * by + r22
        for u in range(w_px):
            z = np.float32(depth[v, u]) * sc
            if not (z > 0 and z >= zmin32 and z <= zmax32):
                continue
            ax = ray_x[u]
            out_xyz[n, 0] = tx + z * (c0 + r00 * ax)
            out_xyz[n, 1] = ty + z * (c1 + r10 * ax)
            out_xyz[n, 2] = tz + z * (c2 + r20 * ax)
            out_keys[n] = keys[v, u]
            n += 1
    return n


@nb.njit(cache=True, nogil=True)
def sample_depth(
    depth: Any,
    step: int,
    inv_scale: float,
    zmin: float,
    zmax: float,
    ray_x: Any,
    ray_y: Any,
    m: Any,
    out: Any,
) -> int:
    """The valid pixels of a sparse lattice (every ``step``-th row and column, starting at
    ``step // 2``) as float64 points through ``m`` ((3, 4) float64, optical -> stated frame):
    the floor estimator's samples. Writes rows [0, n) of ``out`` ((>= lattice size, 3)
    float64); returns n."""
    h_px, w_px = depth.shape
    n = 0
    for v in range(step // 2, h_px, step):
        by = np.float64(ray_y[v])
        for u in range(step // 2, w_px, step):
            z = np.float64(depth[v, u]) * inv_scale
            if not (z > 0 and z >= zmin and z <= zmax):
                continue
            x = np.float64(ray_x[u]) * z
            y = by * z
            for k in range(3):
                out[n, k] = m[k, 0] * x + m[k, 1] * y + m[k, 2] * z + m[k, 3]
            n += 1
    return n


@nb.njit(cache=True, fastmath=True, nogil=True)
def cloud_cell_stats(
    points: Any,
    m: Any,
    rmin: float,
    rmax: float,
    hmin: float,
    hmax: float,
    x0: float,
    y0: float,
    inv_cell: float,
    nx: int,
    ny: int,
    count: Any,
    cells: Any,
    touched: Any,
    out_keys: Any,
) -> Any:
    """Bin a point cloud in one pass: range limits, transform, height band, per-cell
    counts and statistics (as :func:`depth_cell_stats`, one block).

    Args:
        points: (N, 3) float metres, sensor frame; non-finite rows are no data.
        m: (3, 4) float64 sensor -> levelled base transform (row 2 gives the height).
        rmin, rmax: Euclidean range limits from the sensor origin, metres.
        hmin, hmax: height band, metres (-inf, inf keeps every height).
        count: (n_cells,) int32, zero on entry; cells: (n_cells, 12) float32;
            touched: (n_cells,) int32.
        out_keys: (N,) int32, receives each point's cell key (-2: no data or out of
            range, -1: outside the band or the grid).

    Returns:
        (n_valid, n_points, n_touched): points with data within range, obstacle points,
        touched cells.
    """
    r00, r01, r02, tx = m[0, 0], m[0, 1], m[0, 2], m[0, 3]
    r10, r11, r12, ty = m[1, 0], m[1, 1], m[1, 2], m[1, 3]
    r20, r21, r22, tz = m[2, 0], m[2, 1], m[2, 2], m[2, 3]
    rmin2 = rmin * rmin
    rmax2 = rmax * rmax
    n_points = 0
    n_valid = 0
    n_touched = 0
    for i in range(points.shape[0]):
        out_keys[i] = -2
        qx = np.float64(points[i, 0])
        qy = np.float64(points[i, 1])
        qz = np.float64(points[i, 2])
        r2 = qx * qx + qy * qy + qz * qz
        if not (r2 >= rmin2 and r2 <= rmax2):  # False for NaN and inf too
            continue
        n_valid += 1
        out_keys[i] = -1
        hq = r20 * qx + r21 * qy + r22 * qz + tz
        if not (hq >= hmin and hq <= hmax):
            continue
        px = r00 * qx + r01 * qy + r02 * qz + tx
        py = r10 * qx + r11 * qy + r12 * qz + ty
        gx = (px - x0) * inv_cell
        gy = (py - y0) * inv_cell
        if not (gx >= 0 and gy >= 0 and gx < nx and gy < ny):
            continue
        key = np.int64(gx) * ny + np.int64(gy)
        out_keys[i] = key
        # the cell table is float32, like the depth path's
        x, y, h = np.float32(px), np.float32(py), np.float32(hq)
        d2 = x * x + y * y
        if count[key] == 0:
            touched[n_touched] = key
            n_touched += 1
            cells[key, 0] = x
            cells[key, 1] = y
            cells[key, 2] = h
            cells[key, 3] = x
            cells[key, 4] = x
            cells[key, 5] = y
            cells[key, 6] = y
            cells[key, 7] = h
            cells[key, 8] = h
            cells[key, 9] = d2
            cells[key, 10] = x
            cells[key, 11] = y
        else:
            cells[key, 0] += x
            cells[key, 1] += y
            cells[key, 2] += h
            cells[key, 3] = min(cells[key, 3], x)
            cells[key, 4] = max(cells[key, 4], x)
            cells[key, 5] = min(cells[key, 5], y)
            cells[key, 6] = max(cells[key, 6], y)
            cells[key, 7] = min(cells[key, 7], h)
            cells[key, 8] = max(cells[key, 8], h)
            if d2 < cells[key, 9]:
                cells[key, 9] = d2
                cells[key, 10] = x
                cells[key, 11] = y
        count[key] += 1
        n_points += 1
    return n_valid, n_points, n_touched
