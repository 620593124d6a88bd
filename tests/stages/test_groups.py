"""§3.1 groups: components, the bounding-box and the width filters."""

from __future__ import annotations

import numpy as np

from usdhair.params import GroupsParams
from usdhair.stages.groups import boundary_vertices, obb, strand_groups, triangle_components

from ..stagekit import grid_quads


def plane(width: float, length: float, step: float = 1.0, origin=(0.0, 0.0)):
    nu, nv = int(round(width / step)) + 1, int(round(length / step)) + 1
    u, v = np.meshgrid(np.linspace(0, width, nu), np.linspace(0, length, nv), indexing="ij")
    pts = np.stack([u.ravel() + origin[0], v.ravel() + origin[1], np.zeros(u.size)], 1)
    q = grid_quads(nu, nv)
    return pts, np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])


def test_strip_survives_and_wide_disk_does_not():
    strip_p, strip_t = plane(8.0, 100.0)
    sheet_p, sheet_t = plane(80.0, 80.0, origin=(50.0, 0.0))
    pts = np.concatenate([strip_p, sheet_p])
    tris = np.concatenate([strip_t, sheet_t + len(strip_p)])
    g = strand_groups(pts, tris, np.ones(len(tris), dtype=bool), GroupsParams())
    assert g.before == 2 and g.after_size == 2 and g.count == 1
    np.testing.assert_array_equal(g.labels[: len(strip_t)], 0)
    np.testing.assert_array_equal(g.labels[len(strip_t):], -1)


def test_small_groups_are_dropped():
    small_p, small_t = plane(5.0, 8.0)  # diagonal 9.4 mm < 15 mm
    g = strand_groups(small_p, small_t, np.ones(len(small_t), dtype=bool), GroupsParams())
    assert g.before == 1 and g.after_size == 0 and g.count == 0


def test_width_threshold_is_a_geodesic_distance():
    # A strip 44 mm wide: its centre line is 22 mm from the boundary; 36 mm wide: 18 mm.
    for width, survives in ((44.0, False), (36.0, True)):
        p, t = plane(width, 120.0)
        assert strand_groups(p, t, np.ones(len(t), dtype=bool), GroupsParams()).count == int(survives)


def test_filters_follow_their_parameters():
    small_p, small_t = plane(5.0, 8.0)   # OBB diagonal sqrt(5² + 8²) = 9.43 mm
    keep = np.ones(len(small_t), dtype=bool)
    assert strand_groups(small_p, small_t, keep, GroupsParams(min_obb_diagonal=9.0)).count == 1
    assert strand_groups(small_p, small_t, keep, GroupsParams(min_obb_diagonal=9.9)).count == 0
    # 36 mm wide: the centre line is 18 mm from the boundary along the mesh
    p, t = plane(36.0, 120.0)
    keep = np.ones(len(t), dtype=bool)
    assert strand_groups(p, t, keep, GroupsParams(max_boundary_distance=18.5)).count == 1
    assert strand_groups(p, t, keep, GroupsParams(max_boundary_distance=17.5)).count == 0


def test_boundary_distance_and_submeshes_of_a_strip():
    p, t = plane(8.0, 100.0)
    pts0, tris0 = p.copy(), t.copy()
    g = strand_groups(p, t, np.ones(len(t), dtype=bool), GroupsParams())
    np.testing.assert_array_equal(p, pts0)
    np.testing.assert_array_equal(t, tris0)
    # along grid edges, a vertex's distance to the strip's boundary is its distance to the
    # nearest side (the ends are farther for every vertex more than 4 mm from them)
    x, y = p[:, 0], p[:, 1]
    middle = (y > 5.0) & (y < 95.0)
    np.testing.assert_allclose(g.boundary_distance[middle], np.minimum(x, 8.0 - x)[middle], atol=1e-9)
    (sub,) = list(g.submeshes(t))
    group, verts, local = sub
    assert group == 0 and len(verts) == len(p) and len(local) == len(t)
    np.testing.assert_array_equal(verts[local], t)


def test_components_are_edge_connected_and_numbered_in_order():
    p, t = plane(10.0, 10.0)
    cy = p[t].mean(axis=1)[:, 1]
    mask = (cy < 4) | (cy > 6)  # cut a band out across the square
    lab = triangle_components(t, mask)
    assert set(np.unique(lab[mask])) == {0, 1}
    assert np.all(lab[mask & (cy < 4)] == lab[np.flatnonzero(mask)[0]])
    assert np.all(lab[~mask] == -1)


def test_obb_of_a_rotated_box():
    rng = np.random.default_rng(0)
    local = rng.uniform([-30, -5, -1], [30, 5, 1], size=(4000, 3))
    a = np.radians(30)
    rot = np.array([[np.cos(a), np.sin(a), 0], [-np.sin(a), np.cos(a), 0], [0, 0, 1]])
    _, axes, half = obb(local @ rot + [10, 20, 30])
    np.testing.assert_allclose(np.sort(half), [1, 5, 30], atol=0.2)
    assert abs(abs(axes[0] @ rot[0]) - 1) < 1e-3


def test_boundary_of_a_square():
    p, t = plane(4.0, 4.0)
    b = boundary_vertices(t)
    assert len(b) == 16
