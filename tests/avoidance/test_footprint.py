"""Footprints: boundary distances (sides, corners, inside), normals, and the model's points."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from avoidance import Footprint, FootprintError, model_points

CHAIR = Footprint.rectangle(1.10, 0.66, rotation_centre=(-0.25, 0.0))


def test_a_point_ahead_of_the_chair_is_measured_from_its_front_not_its_centre():
    # the front is 0.25 + 0.55 = 0.80 m ahead of the axle
    distance, boundary, normal = CHAIR.nearest((0.0, 0.0, 0.0), [[1.2, 0.0]])
    assert distance[0] == pytest.approx(0.40)
    np.testing.assert_allclose(boundary[0], [0.80, 0.0])
    np.testing.assert_allclose(normal[0], [1.0, 0.0])


def test_sides_and_rear_are_measured_along_their_normals():
    points = [[0.0, 0.50], [0.0, -1.0], [-0.60, 0.1]]
    distance, boundary, normal = CHAIR.nearest((0.0, 0.0, 0.0), points)
    np.testing.assert_allclose(distance, [0.50 - 0.33, 1.0 - 0.33, 0.60 - 0.30])
    np.testing.assert_allclose(boundary, [[0.0, 0.33], [0.0, -0.33], [-0.30, 0.1]])
    np.testing.assert_allclose(normal, [[0, 1], [0, -1], [-1, 0]], atol=1e-12)


def test_beyond_a_corner_the_distance_is_to_the_corner_and_the_normal_points_away_from_it():
    corner = np.array([0.80, 0.33])
    point = corner + 0.3 * np.array([math.cos(0.6), math.sin(0.6)])
    distance, boundary, normal = CHAIR.nearest((0.0, 0.0, 0.0), [point])
    assert distance[0] == pytest.approx(0.3)
    np.testing.assert_allclose(boundary[0], corner, atol=1e-12)
    np.testing.assert_allclose(normal[0], [math.cos(0.6), math.sin(0.6)], atol=1e-12)


def test_a_point_inside_has_a_negative_distance_to_its_nearest_side():
    distance, boundary, normal = CHAIR.nearest((0.0, 0.0, 0.0), [[0.70, 0.05], [0.25, 0.30]])
    np.testing.assert_allclose(distance, [-0.10, -0.03])
    np.testing.assert_allclose(boundary, [[0.80, 0.05], [0.25, 0.33]])
    np.testing.assert_allclose(normal, [[1, 0], [0, 1]], atol=1e-12)


def test_the_footprint_turns_and_moves_with_the_pose():
    # heading 90 deg at (2, 1): the front is now 0.8 m to +y of the axle
    distance, boundary, _ = CHAIR.nearest((2.0, 1.0, math.pi / 2), [[2.0, 2.5]])
    assert distance[0] == pytest.approx(0.70)
    np.testing.assert_allclose(boundary[0], [2.0, 1.8], atol=1e-12)


def test_a_circle_is_measured_from_its_rim():
    disc = Footprint.circle(0.17)
    distance, boundary, normal = disc.nearest((1.0, 1.0, 0.3), [[1.0, 2.0], [1.05, 1.0]])
    np.testing.assert_allclose(distance, [1.0 - 0.17, 0.05 - 0.17])
    np.testing.assert_allclose(boundary, [[1.0, 1.17], [1.17, 1.0]])
    np.testing.assert_allclose(normal, [[0, 1], [1, 0]], atol=1e-12)


def test_for_the_reference_circle_the_model_points_are_the_obstacle_points():
    disc = Footprint.circle(0.17)
    points = np.array([[0.5, 0.2], [-1.0, 3.0], [0.1, 0.0]])
    np.testing.assert_array_equal(model_points(disc, (0.0, 0.0, 1.0), points, 0.17), points)
    # the same circle through the general path (offset rotation centre of 0) agrees
    moved = model_points(Footprint.circle(0.17, (1e-12, 0.0)), (0.0, 0.0, 1.0), points, 0.17)
    np.testing.assert_allclose(moved, points, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-3.0, 3.0),
    st.floats(-3.0, 3.0),
    st.floats(-math.pi, math.pi),
    st.floats(0.0, 0.4),
)
def test_a_model_point_lies_at_boundary_distance_plus_reference_radius_along_the_normal(
    x, y, theta, r_ref
):
    pose = (0.3, -0.2, theta)
    distance, _, normal = CHAIR.nearest(pose, [[x, y]])
    virtual = model_points(CHAIR, pose, [[x, y]], r_ref)[0]
    offset = virtual - np.array(pose[:2])
    assert np.hypot(*offset) == pytest.approx(max(distance[0] + r_ref, 0.0), abs=1e-9)
    if distance[0] + r_ref > 1e-9:
        # (a point at the rotation centre of a barely turned chair: the two directions
        # agree to the rounding of cos/sin of theta, a few 1e-9)
        np.testing.assert_allclose(offset / np.hypot(*offset), normal[0], atol=1e-8)


def test_a_wall_acts_at_the_same_clearance_from_every_side_of_the_chair():
    # an obstacle 0.3 m from the front, the side and the rear gives the model the same radius
    pose = (0.0, 0.0, 0.0)
    points = np.array([[0.80 + 0.3, 0.0], [0.0, 0.33 + 0.3], [-0.30 - 0.3, 0.0]])
    virtual = model_points(CHAIR, pose, points, 0.17)
    np.testing.assert_allclose(np.hypot(*virtual.T), [0.47, 0.47, 0.47])


def test_the_sweep_radius_is_the_farthest_corner_from_the_axle():
    assert CHAIR.sweep_radius == pytest.approx(math.hypot(0.80, 0.33))
    assert Footprint.circle(0.17).sweep_radius == 0.0
    assert Footprint.circle(0.2, (0.1, 0.0)).sweep_radius == pytest.approx(0.1)


@settings(max_examples=60, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(-0.5, 0.5))
def test_turning_changes_no_boundary_distance_by_more_than_the_sweep(theta, turn):
    points = np.random.default_rng(3).uniform(-2.5, 2.5, size=(40, 2))
    before = CHAIR.signed_distance((0.0, 0.0, theta), points)
    after = CHAIR.signed_distance((0.0, 0.0, theta + turn), points)
    assert np.all(np.abs(after - before) <= CHAIR.sweep_radius * abs(turn) + 1e-9)


def test_outlines_close_around_the_footprint():
    outline = CHAIR.outline((0.0, 0.0, 0.0))
    np.testing.assert_allclose(CHAIR.signed_distance((0.0, 0.0, 0.0), outline), 0.0, atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [
        ({"shape": "triangle"}, "shape must be 'circle' or 'rectangle'"),
        ({"shape": "circle", "radius": 0.0}, "Footprint.radius (m) must be a finite number > 0"),
        ({"shape": "rectangle", "length": 1.0, "width": math.inf}, "Footprint.width (m)"),
        ({"shape": "circle", "radius": 0.2, "rotation_centre": (0.1,)}, "a pair [x, y]"),
    ],
)
def test_bad_footprints_are_refused_naming_the_field(kwargs, expected):
    with pytest.raises(FootprintError) as info:
        Footprint(**kwargs)
    assert expected in str(info.value)


def test_points_must_be_pairs():
    with pytest.raises(FootprintError, match=r"shape \(P, 2\)"):
        CHAIR.nearest((0.0, 0.0, 0.0), np.zeros((3, 3)))
    assert CHAIR.signed_distance((0.0, 0.0, 0.0), np.zeros((0, 2))).shape == (0,)
