"""The outline grid binned in pass 2 (perception.outline.depth_cell_stats_outline): the
cell statistics are those of perception.grid's pass 2 exactly, and each fine cell lies in
one cell and holds the point of its cell's points nearest the robot."""

from __future__ import annotations

import math

import numpy as np
from perception_synthetic import Box, Cylinder, camera_sensor, render
from scipy.spatial import cKDTree

from interfaces.sensor import Intrinsics
from perception import grid as grid_mod
from perception.camera import rays_for
from perception.mount import optical2base_from
from perception.outline import OUTLINE_REFINE, depth_cell_stats_outline, fine_outline

INTRINSICS = Intrinsics(width=320, height=240, fx=195.2, fy=195.2, cx=165.4, cy=120.8)


def test_pass_two_with_the_outline_grid_keeps_the_statistics_and_nests_its_fine_cells():
    sensor = camera_sensor(INTRINSICS, x=0.1, z=0.5, pitch_deg=15.0, max_range=5.0)
    shapes = (
        Box(center=(1.6, -0.4), size=(0.5, 1.2), height=0.8, yaw=0.5),
        Cylinder(center=(2.4, 0.7), radius=0.3, height=1.0),
        Box(center=(3.5, 0.0), size=(0.1, 4.0), height=1.2, yaw=-0.3),
    )
    depth = render(shapes, sensor).depth
    rays = rays_for(INTRINSICS, 1)
    o2b = optical2base_from(sensor.mount.body2base())
    m = np.ascontiguousarray(o2b[:3], dtype=np.float32)
    spec = grid_mod.GridSpec.covering(-0.5, 5.5, -5.0, 5.0, 0.05, 10**6)
    keys = np.empty(depth.shape, dtype=np.int32)
    rows = np.empty(depth.shape[0], dtype=np.int32)
    grid_mod.depth_cells_serial(
        depth, 1.0, 0.3, 5.0, rays.ray_x, rays.ray_y, m, 0.05, 2.0,
        spec.x0, spec.y0, 1.0 / spec.cell, spec.nx, spec.ny, keys, rows,
    )  # fmt: skip
    n_points = int(rows.sum())
    assert n_points > 5000

    def tables():
        return (
            np.zeros(spec.size, dtype=np.int32),
            np.zeros((spec.size, grid_mod.N_CELL_STATS), dtype=np.float32),
            np.zeros(spec.size, dtype=np.int32),
        )

    args = (depth, keys, rows, 1.0, rays.ray_x, rays.ray_y, m)
    want = tables()
    n_want = grid_mod.depth_cell_stats_serial(*args, *want, 0)
    got = tables()
    slot = np.full(spec.size * OUTLINE_REFINE**2, -1, dtype=np.int32)
    fine_xy = np.empty((n_points, 2), dtype=np.float32)
    fine_d2 = np.empty(n_points, dtype=np.float32)
    fine_key = np.empty(n_points, dtype=np.int32)
    fine_cell = np.empty(n_points, dtype=np.int32)
    n_got, n_fine = depth_cell_stats_outline(
        *args, *got, spec.x0, spec.y0, 1.0 / spec.cell, spec.ny,
        slot, fine_xy, fine_d2, fine_key, fine_cell,
    )  # fmt: skip
    assert n_got == n_want
    touched = want[2][:n_want]
    assert np.array_equal(got[2][:n_got], touched)
    assert np.array_equal(got[0], want[0])
    assert np.array_equal(got[1][touched], want[1][touched])
    assert np.all(slot == -1)  # left as found
    # each fine cell once, inside its cell; at most 16 per cell
    fine, cell = fine_key[:n_fine], fine_cell[:n_fine]
    assert len(np.unique(fine)) == n_fine
    nfy = spec.ny * OUTLINE_REFINE
    assert np.array_equal((fine // nfy) // OUTLINE_REFINE, cell // spec.ny)
    assert np.array_equal((fine % nfy) // OUTLINE_REFINE, cell % spec.ny)
    assert np.bincount(cell).max() <= OUTLINE_REFINE**2
    # every obstacle point is within a fine cell's diagonal of its cell's fine points, and
    # the fine points are obstacle points, the nearest ones: none of the cell is nearer
    points = np.empty((depth.size, 3), dtype=np.float32)
    point_keys = np.empty(depth.size, dtype=np.int32)
    k = grid_mod.all_depth_points(
        depth, keys, 1.0, 0.3, 5.0, rays.ray_x, rays.ray_y, m, points, point_keys
    )
    inside = point_keys[:k] >= 0
    xy = points[:k][inside, :2].astype(np.float64)
    owner = point_keys[:k][inside]
    bound = math.sqrt(2.0) * spec.cell / OUTLINE_REFINE
    fxy = fine_xy[:n_fine].astype(np.float64)
    for c in np.unique(owner)[::7]:
        mine = fxy[cell == c]
        there = xy[owner == c]
        assert cKDTree(mine).query(there)[0].max() <= bound + 1e-5
        assert cKDTree(there).query(mine)[0].max() <= 1e-5
        assert np.hypot(*mine.T).min() <= np.hypot(*there.T).min() + 1e-5
    # the clusters keep whole fine cells, in order
    detection = np.full(spec.size, -1, dtype=np.int32)
    detection[touched[::2]] = 3
    out_xy = np.empty((n_fine, 2))
    out_det = np.empty(n_fine, dtype=np.int32)
    kept = fine_outline(fine_xy, fine_cell, n_fine, detection, out_xy, out_det)
    chosen = detection[cell] >= 0
    assert kept == int(chosen.sum()) and np.all(out_det[:kept] == 3)
    assert np.array_equal(out_xy[:kept], fxy[chosen])
