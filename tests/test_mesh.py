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


def test_fan_triangles_cover_each_polygon_exactly():
    # a convex pentagon and an irregular quad: the fan triangles of each face tile it, whatever
    # the winding asked for, and every triangle maps back to its own face
    pts = np.array([[0, 0, 0], [4, 0, 0], [5, 3, 0], [2, 5, 0], [-1, 3, 0], [9, 0, 0], [8, 4, 0]], dtype=float)
    counts, idx = [5, 4], [0, 1, 2, 3, 4, 1, 5, 6, 2]
    shoelace = []
    for start, n in ((0, 5), (5, 4)):
        xy = pts[idx[start:start + n], :2]
        shoelace.append(0.5 * abs(np.dot(xy[:, 0], np.roll(xy[:, 1], -1)) - np.dot(xy[:, 1], np.roll(xy[:, 0], -1))))
    for left in (False, True):
        tris, face = triangulate(np.array(counts, dtype=np.int32), np.array(idx, dtype=np.int32), len(pts),
                                 left_handed=left)
        m = TriangleMesh(pts, tris, face, 2, "/m", np.array(counts), np.array(idx))
        area = np.bincount(face, weights=m.triangle_areas())
        np.testing.assert_allclose(area, shoelace)
        # right-handed: counter-clockwise seen from +z; left-handed input is turned round
        normal_z = np.cross(pts[tris[:, 1]] - pts[tris[:, 0]], pts[tris[:, 2]] - pts[tris[:, 0]])[:, 2]
        assert np.all(normal_z < 0) if left else np.all(normal_z > 0)
        assert m.face_mask_to_triangles(np.array([False, True])).tolist() == (face == 1).tolist()


@pytest.mark.parametrize("points,tris,match", [
    (np.zeros((0, 3)), np.array([[0, 1, 2]]), "non-empty"),
    (np.zeros((3, 2)), np.array([[0, 1, 2]]), r"shape \(3, 2\)"),
    (np.eye(3), np.zeros((0, 3), dtype=np.int64), "no faces"),
    (np.eye(3), np.array([[0, 1, 3]]), r"out of range 0\.\.2"),
    (np.eye(3), np.array([[-1, 1, 2]]), "out of range"),
])
def test_mesh_rejects_bad_arrays_naming_the_mesh(points, tris, match):
    with pytest.raises(MeshError, match=rf"^/m: .*{match}"):
        TriangleMesh(points, tris, np.zeros(len(tris), dtype=np.int64), 1, "/m")


def test_vertex_normals_of_an_isolated_vertex_are_zero():
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5]], dtype=float)
    n = vertex_normals(pts, np.array([[0, 1, 2]]))
    np.testing.assert_allclose(n[:3], [[0, 0, 1]] * 3)
    np.testing.assert_array_equal(n[3], 0.0)
