"""Floor-plane geometry: levelling, plane transforms, least-squares fits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.mount import (
    angle_between,
    fit_plane,
    level_transform,
    plane_heights,
    rotation_between,
    transform_plane,
)

unit = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(
    lambda v: np.linalg.norm(v) > 0.1
)


@given(a=unit, b=unit)
@settings(max_examples=80, deadline=None)
def test_rotation_between_is_a_rotation_taking_one_direction_to_the_other(a, b) -> None:  # type: ignore[no-untyped-def]
    na = np.asarray(a) / np.linalg.norm(a)
    nb = np.asarray(b) / np.linalg.norm(b)
    r = rotation_between(na, nb)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(r) == pytest.approx(1.0)
    np.testing.assert_allclose(r @ na, nb, atol=1e-9)


@given(
    tilt=st.floats(0.0, 0.6),
    azimuth=st.floats(-math.pi, math.pi),
    d=st.floats(-1.0, 1.0),
    xy=st.tuples(st.floats(-3, 3), st.floats(-3, 3)),
)
@settings(max_examples=80, deadline=None)
def test_levelling_puts_the_plane_at_z0_and_keeps_heights(tilt, azimuth, d, xy) -> None:  # type: ignore[no-untyped-def]
    n = np.array(
        [math.sin(tilt) * math.cos(azimuth), math.sin(tilt) * math.sin(azimuth), math.cos(tilt)]
    )
    plane = (*n, d)
    t = level_transform(plane)  # type: ignore[arg-type]
    p = np.array([xy[0], xy[1], 0.7])
    p_level = t[:3, :3] @ p + t[:3, 3]
    assert p_level[2] == pytest.approx(plane_heights(p[None], plane)[0], abs=1e-9)  # type: ignore[arg-type]
    # the levelled plane is z = 0
    assert transform_plane(plane, t) == pytest.approx((0.0, 0.0, 1.0, 0.0), abs=1e-9)  # type: ignore[arg-type]


def test_levelling_turns_about_a_horizontal_axis_and_keeps_the_heading() -> None:
    pitch = math.radians(10)
    t = level_transform((-math.sin(pitch), 0.0, math.cos(pitch), 0.5))
    forward = t[:3, :3] @ np.array([1.0, 0.0, 0.0])
    assert forward[1] == pytest.approx(0.0, abs=1e-12)  # no yaw added
    assert angle_between(t[:3, :3] @ [0, 1.0, 0], [0, 1.0, 0]) == pytest.approx(0.0, abs=1e-12)


def test_fit_plane_recovers_a_noisy_tilted_floor_with_its_normal_up() -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(-2, 2, (500, 2))
    n = np.array([0.05, -0.03, 1.0])
    n /= np.linalg.norm(n)
    z = -(n[0] * xy[:, 0] + n[1] * xy[:, 1] + 0.3) / n[2] + rng.normal(0, 0.002, 500)
    a, b, c, d = fit_plane(np.column_stack([xy, z]), np.array([0.0, 0.0, 1.0]))
    assert angle_between((a, b, c), n) < math.radians(0.2)
    assert d == pytest.approx(0.3, abs=0.005)
    # the normal is flipped to point up even when the eigenvector points down
    _, _, c2, _ = fit_plane(np.column_stack([xy, z]), np.array([0.0, 0.0, -1.0]))
    assert c2 < 0
