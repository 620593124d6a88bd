"""Triangulation and mesh validation."""

from __future__ import annotations

import numpy as np
import pytest

from usdhair.errors import MeshError
from usdhair.mesh import TriangleMesh, triangulate, vertex_normals


def test_fan_triangulation_of_mixed_polygons():
    counts = [3, 4, 5]
    idx = [0, 1, 2, 2, 1, 3, 4, 4, 3, 5, 6, 7]
    tris, face = triangulate(counts, idx, 8)
    np.testing.assert_array_equal(tris, [[0, 1, 2], [2, 1, 3], [2, 3, 4], [4, 3, 5], [4, 5, 6], [4, 6, 7]])
    np.testing.assert_array_equal(face, [0, 1, 1, 2, 2, 2])
    left, _ = triangulate(counts, idx, 8, left_handed=True)
    np.testing.assert_array_equal(left, tris[:, ::-1])


@pytest.mark.parametrize("counts,idx,n,match", [
    ([3, 2], [0, 1, 2, 0, 1], 3, "face 1 has 2 vertices"),
    ([3, 3], [0, 1, 2, 0, 1], 3, "inconsistent"),
    ([3], [0, 1, 7], 3, "reference vertex 7"),
    ([], [], 3, "no faces"),
])
def test_bad_topology(counts, idx, n, match):
    with pytest.raises(MeshError, match=match):
        triangulate(counts, idx, n)


def test_mesh_rejects_nan_points_and_is_read_only():
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    tris = np.array([[0, 1, 2]])
    m = TriangleMesh(pts.copy(), tris, np.array([0]), 1, "/m")
    assert m.triangle_areas()[0] == pytest.approx(0.5)
    with pytest.raises(ValueError):
        m.points[0, 0] = 5.0
    bad = pts.copy()
    bad[1, 2] = np.nan
    with pytest.raises(MeshError, match="/m: 1 point"):
        TriangleMesh(bad, tris, np.array([0]), 1, "/m")


def test_vertex_normals_of_a_tetrahedron_point_outwards():
    pts = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float)
    tris = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
    n = vertex_normals(pts, tris)
    np.testing.assert_allclose(n, pts / np.sqrt(3), atol=1e-12)
