"""Rays, deprojection and the compiled pass that replaces it in the pipeline."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from interfaces.sensor import Intrinsics, Mount
from perception import grid
from perception.camera import check_depth, check_intrinsics_fit, deproject, rays_for
from perception.errors import FrameError

INTR = Intrinsics(width=64, height=48, fx=50.0, fy=52.0, cx=31.5, cy=23.0)


def test_rays_put_pixel_centres_at_integer_coordinates() -> None:
    rays = rays_for(INTR)
    assert rays.ray_x[0] == pytest.approx((0 - 31.5) / 50.0)
    assert rays.ray_x[63] == pytest.approx((63 - 31.5) / 50.0)
    assert rays.ray_y[23] == 0.0  # the principal point's row has a ray straight ahead
    image = rays.image()
    assert image.shape == (48, 64, 3)
    assert np.all(image[:, :, 2] == 1.0)


def test_rays_are_cached_per_intrinsics_and_stride() -> None:
    assert rays_for(INTR, 2) is rays_for(INTR, 2)
    assert rays_for(INTR, 2).shape == (24, 32)
    assert rays_for(INTR, 3).ray_x[1] == pytest.approx((3 - 31.5) / 50.0)


@given(
    u=st.integers(0, 63),
    v=st.integers(0, 47),
    z=st.floats(0.2, 9.0),
)
@settings(max_examples=60, deadline=None)
def test_deproject_inverts_the_pinhole_projection(u: int, v: int, z: float) -> None:
    depth = np.zeros((48, 64), dtype=np.float64)
    depth[v, u] = z
    points, pixels = deproject(depth, INTR)
    assert pixels.tolist() == [[u, v]]
    x, y, zz = points[0]
    assert zz == z
    # projecting back lands on the pixel centre
    assert INTR.fx * x / zz + INTR.cx == pytest.approx(u, abs=1e-9)
    assert INTR.fy * y / zz + INTR.cy == pytest.approx(v, abs=1e-9)


def test_deproject_drops_zero_nan_inf_and_out_of_range_pixels() -> None:
    depth = np.full((48, 64), 2.0, dtype=np.float32)
    depth[0, 0] = 0.0
    depth[0, 1] = np.nan
    depth[0, 2] = np.inf
    depth[0, 3] = 0.05
    depth[0, 4] = 20.0
    points, _ = deproject(depth, INTR, min_range=0.1, max_range=10.0)
    assert points.shape == (48 * 64 - 5, 3)


def test_uint16_depth_is_divided_by_the_depth_scale() -> None:
    depth = np.full((48, 64), 5000, dtype=np.uint16)
    points, _ = deproject(depth, INTR, depth_scale=5000.0)
    assert np.all(points[:, 2] == 1.0)


@pytest.mark.parametrize(
    ("depth", "match"),
    [
        (np.zeros((48, 64, 3), dtype=np.uint16), "2-D .* colour image"),
        (np.zeros(48 * 64, dtype=np.uint16), "2-D"),
        (np.zeros((48, 64), dtype=np.int32), "dtype must be uint16"),
        (np.zeros((48, 64), dtype=np.uint8), "dtype must be uint16"),
        (np.zeros((64, 48), dtype=np.uint16), r"48x64 \(WxH\) but .* for 64x48"),
        ([[0.0]], "numpy array"),
    ],
)
def test_bad_depth_images_are_refused_with_what_was_expected(depth: object, match: str) -> None:
    with pytest.raises(FrameError, match=match):
        check_depth(depth, INTR)


def test_a_principal_point_outside_the_image_does_not_fit() -> None:
    with pytest.raises(FrameError, match=r"cx = 640.0 lies outside the 64x48 image"):
        check_intrinsics_fit(Intrinsics(64, 48, 50.0, 50.0, 640.0, 23.0))
    check_intrinsics_fit(INTR)  # fits


@pytest.mark.parametrize("dtype", [np.uint16, np.float32, np.float64])
@pytest.mark.parametrize("stride", [1, 3])
def test_the_compiled_pass_matches_the_numpy_deprojection(dtype: type, stride: int) -> None:
    rng = np.random.default_rng(3)
    metres = rng.uniform(0.3, 6.0, (48, 64))
    metres[rng.random((48, 64)) < 0.2] = 0.0
    depth = (metres * 1000).astype(np.uint16) if dtype is np.uint16 else metres.astype(dtype)
    scale = 1000.0
    mount = Mount.from_rpy(0.1, 0.02, 0.6, 0.05, math.radians(20), -0.1)
    o2b = mount.optical2base()
    view = depth[::stride, ::stride]
    rays = rays_for(INTR, stride)
    m = o2b[:3].astype(np.float32)
    out = np.empty((view.size, 3), dtype=np.float32)
    out_keys = np.empty(view.size, dtype=np.int32)
    inv = 1.0 / scale if dtype is np.uint16 else 1.0
    spec = grid.GridSpec.covering(-6.0, 6.0, -6.0, 6.0, 0.05, 10**6)
    keys = np.empty(view.shape, dtype=np.int32)
    rows = np.empty(view.shape[0], dtype=np.int32)
    n_valid = grid.depth_cells(
        view,
        inv,
        0.5,
        5.0,
        rays.ray_x,
        rays.ray_y,
        m,
        0.05,
        2.0,
        spec.x0,
        spec.y0,
        1.0 / spec.cell,
        spec.nx,
        spec.ny,
        keys,
        rows,
        2,
    )
    n = grid.all_depth_points(view, keys, inv, 0.5, 5.0, rays.ray_x, rays.ray_y, m, out, out_keys)
    assert n == n_valid
    assert rows.sum() == np.count_nonzero(keys >= 0)
    # numpy reference on the same pixels
    z = view.astype(np.float64) * inv
    vv, uu = np.nonzero((z >= 0.5) & (z <= 5.0))
    u = uu * stride
    v = vv * stride
    zz = z[vv, uu]
    cam = np.stack([(u - INTR.cx) / INTR.fx * zz, (v - INTR.cy) / INTR.fy * zz, zz], axis=1)
    base = cam @ o2b[:3, :3].T + o2b[:3, 3]
    assert n == base.shape[0]
    np.testing.assert_allclose(out[:n], base, atol=2e-5)
    # the cell keys are those of the band and grid (away from cell borders, where the
    # float32 pass may round either way)
    in_band = (base[:, 2] >= 0.05) & (base[:, 2] <= 2.0)
    expected = np.where(in_band, spec.keys(base[:, :2]), -1)
    frac = (base[:, :2] - [spec.x0, spec.y0]) / spec.cell % 1.0
    clear = np.all((frac > 1e-3) & (frac < 1 - 1e-3), axis=1) & (np.abs(base[:, 2] - 0.05) > 1e-4)
    np.testing.assert_array_equal(out_keys[:n][clear], expected[clear])
