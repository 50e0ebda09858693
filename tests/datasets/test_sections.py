"""A mesh's cross-section between two heights (datasets.sections): sampled along its
outline, whatever the mesh's vertices are."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from datasets.meshes import cuboid_mesh, obj_text, table_mesh
from datasets.sections import mesh_section_points, section_points, slab_segments
from interfaces.scene import MeshObstacle


def rectangle_boundary(xmin: float, xmax: float, ymin: float, ymax: float) -> np.ndarray:
    """Points every millimetre along a rectangle's boundary."""
    xs = np.arange(xmin, xmax + 1e-9, 1e-3)
    ys = np.arange(ymin, ymax + 1e-9, 1e-3)
    return np.concatenate(
        [
            np.stack([xs, np.full(len(xs), ymin)], 1),
            np.stack([xs, np.full(len(xs), ymax)], 1),
            np.stack([np.full(len(ys), xmin), ys], 1),
            np.stack([np.full(len(ys), xmax), ys], 1),
        ]
    )


def gaps_to(samples: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distance from each of ``points`` to its nearest sample."""
    from scipy.spatial import cKDTree

    return cKDTree(samples).query(points)[0]


def wall_obj(folder: Path) -> Path:
    """A 3.0 x 0.1 x 1.0 m wall as an 8-vertex OBJ, centred on its footprint."""
    mesh = cuboid_mesh((0.0, 0.0, 0.5), (3.0, 0.1, 1.0))
    assert len(mesh.vertices) == 8
    path = folder / "wall3m.obj"
    path.write_text(obj_text(mesh), encoding="utf-8")
    return path


def test_an_eight_vertex_wall_is_sampled_every_two_centimetres_along_its_whole_outline(tmp_path):
    wall = MeshObstacle(path=str(wall_obj(tmp_path)), position=(4.0, 1.0, 0.0), height=1.0)
    samples = mesh_section_points(wall, spacing=0.02)
    outline = rectangle_boundary(2.5, 5.5, 0.95, 1.05)
    # every point of the wall's outline is within half the spacing of a sample
    assert gaps_to(samples, outline).max() <= 0.01 + 1e-9
    # and every sample lies on the wall's footprint (none outside it)
    assert samples[:, 0].min() >= 2.5 - 1e-9 and samples[:, 0].max() <= 5.5 + 1e-9
    assert samples[:, 1].min() >= 0.95 - 1e-9 and samples[:, 1].max() <= 1.05 + 1e-9
    # consecutive samples along the long face (y = 0.95) are at most 2 cm apart
    face = np.sort(samples[np.abs(samples[:, 1] - 0.95) < 1e-9, 0])
    assert face[0] == pytest.approx(2.5) and face[-1] == pytest.approx(5.5)
    assert np.diff(face).max() <= 0.02 + 1e-9


def test_a_table_below_its_top_is_its_four_legs_and_up_to_the_robot_its_whole_top():
    table = table_mesh()  # 1.2 x 0.7, top at 0.72 m, legs 5 cm square at the corners
    legs = section_points(table.vertices, table.triangles, 0.0, 0.3)
    # every leg sample lies in a corner square (nothing between the legs)
    inner_x = np.abs(legs[:, 0]) >= 0.6 - 0.05 - 1e-9
    inner_y = np.abs(legs[:, 1]) >= 0.35 - 0.05 - 1e-9
    assert (inner_x & inner_y).all()
    for sx in (-1, 1):
        for sy in (-1, 1):
            corner = (legs[:, 0] * sx > 0) & (legs[:, 1] * sy > 0)
            assert corner.sum() >= 8  # each leg's square outline
    whole = section_points(table.vertices, table.triangles, 0.0, 1.5)
    assert gaps_to(whole, rectangle_boundary(-0.6, 0.6, -0.35, 0.35)).max() <= 0.01 + 1e-9


def test_a_slab_cuts_a_sloped_face_where_it_crosses_the_planes():
    # one triangle from z = 0 to z = 2 over x = 0..2: the slab 0.5..1.0 keeps x 0.5..1.0
    vertices = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 2.0], [2.0, 1.0, 2.0]])
    segments = slab_segments(vertices, np.array([[0, 1, 2]]), 0.5, 1.0)
    xs = segments[:, :, 0]
    assert xs.min() == pytest.approx(0.5) and xs.max() == pytest.approx(1.0)
    points = section_points(vertices, np.array([[0, 1, 2]]), 2.5, 3.0)
    assert points.shape == (0, 2)  # nothing of the mesh in the slab


def test_a_slab_upside_down_is_refused():
    with pytest.raises(ValueError, match="z_low <= z_high"):
        slab_segments(np.zeros((3, 3)), np.array([[0, 1, 2]]), 1.0, 0.5)
