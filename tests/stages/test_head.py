"""§3.6–3.8 on analytic cases: sphere SDF, repulsion, Shepard, the median rule, scalp growth."""

from __future__ import annotations

import numpy as np
import pytest

from usdhair.curves import resample
from usdhair.geometry import MeshProximity, close_holes, sample_triangles
from usdhair.stages.flowfield import FlowField, median_filter, shepard
from usdhair.stages.headsdf import HeadSDF
from usdhair.stages.repulsion import repulse_guides
from usdhair.stages.scalp import connect_to_scalp, scalp_point_cloud

from ..stagekit import sphere

R = 80.0


@pytest.fixture(scope="module")
def ball():
    pts, tris = sphere(R, 5)
    return pts, tris, HeadSDF(pts, tris, voxel_size=1.0)


def test_sphere_sdf_value_and_gradient(ball):
    _, _, sdf = ball
    rng = np.random.default_rng(3)
    dirs = rng.normal(size=(500, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    radii = rng.uniform(5.0, 130.0, size=(500, 1))  # deep inside, in the band, far outside
    p = dirs * radii
    f = sdf.distance(p)
    # the mesh is a polyhedron inscribed in the sphere: at most its sagitta (~0.03 mm) inside
    np.testing.assert_allclose(f, radii[:, 0] - R, atol=0.15)
    g = sdf.gradient(p)
    cos = np.einsum("ij,ij->i", g, dirs)
    assert np.percentile(cos, 5) > np.cos(np.radians(3.0))
    from usdhair import vdb
    assert vdb.is_level_set(sdf.grid) and sdf.grid.name == "headSdf"


def test_open_head_is_closed_before_voxelising():
    pts, tris = sphere(R, 4)
    keep = pts[tris].mean(axis=1)[:, 1] > -60.0  # cut the "neck" off
    sdf = HeadSDF(pts, tris[keep])
    assert sdf.holes_closed == 1
    # inside near the cut, and deep inside, are negative; outside below the cut is positive;
    # the centre is 60 mm from the patch that closes the cut, nearer than the sphere
    f = sdf.distance(np.array([[0.0, -50.0, 0.0], [0.0, 0.0, 0.0], [0.0, -90.0, 0.0]]))
    assert f[0] < 0 and f[1] == pytest.approx(-60.0, abs=1.0) and f[2] > 0


def test_repulsion_of_a_line_through_a_sphere(ball):
    _, _, sdf = ball
    line = resample(np.array([[-150.0, 20.0, 0.0], [150.0, 20.0, 0.0]]), 2.0)
    rep = repulse_guides([line], sdf, push_offset=0.2)
    (out,) = rep.guides
    assert rep.moved[0] and rep.inside_after == 0
    assert rep.max_penetration_before == pytest.approx(R - 20.0, abs=0.2)
    f = sdf.distance(out)
    assert f.min() >= 0.0
    # Shape kept away from the head: the ends are where they were.
    np.testing.assert_allclose(out[0], line[0], atol=1.0)
    np.testing.assert_allclose(out[-1], line[-1], atol=1.0)
    far = np.abs(out[:, 0]) > 110
    assert np.allclose(out[far, 1], 20.0, atol=1.0)


def test_guides_outside_are_untouched(ball):
    _, _, sdf = ball
    arc = np.stack([np.linspace(-50, 50, 51), np.full(51, R + 10.0), np.zeros(51)], 1)
    rep = repulse_guides([arc], sdf)
    assert not rep.moved.any()
    np.testing.assert_array_equal(rep.guides[0], arc)


def test_shepard_with_two_known_voxels():
    src = np.array([[0.0, 0.0, 0.0], [30.0, 0.0, 0.0]])
    val = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    tgt = np.array([[10.0, 0.0, 0.0], [15.0, 0.0, 0.0], [0.0, 9.0, 0.0]])
    out = shepard(tgt, src, val, power=4.0)
    for t, o in zip(tgt, out):
        w = 1.0 / np.linalg.norm(src - t, axis=1) ** 4
        expected = (w[:, None] * val).sum(0)
        np.testing.assert_allclose(o, expected / np.linalg.norm(expected), atol=1e-12)
    np.testing.assert_allclose(out[1], [np.sqrt(0.5), np.sqrt(0.5), 0.0], atol=1e-12)  # midway: equal
    np.testing.assert_allclose(shepard(tgt, src, val, neighbours=2), out, atol=1e-12)


def _grid(n=9):
    g = np.argwhere(np.ones((n, n, n), dtype=bool))
    return g


@pytest.mark.parametrize("tilt,replaced", [(10.0, False), (40.0, True)])
def test_median_filter_18_degree_rule(tilt, replaced):
    idx = _grid()
    dirs = np.tile([0.0, 0.0, 1.0], (len(idx), 1))
    centre = np.flatnonzero((idx == 4).all(axis=1))[0]
    a = np.radians(tilt)
    dirs[centre] = [np.sin(a), 0.0, np.cos(a)]
    out, changed = median_filter(idx, dirs, voxel_size=3.0, radius=9.0, angle=18.0)
    assert changed == int(replaced)
    expected = [0.0, 0.0, 1.0] if replaced else dirs[centre]
    np.testing.assert_allclose(out[centre], expected, atol=1e-6)
    others = np.delete(np.arange(len(idx)), centre)
    np.testing.assert_allclose(out[others], dirs[others], atol=1e-6)


def test_median_is_the_neighbour_most_aligned_with_the_sum():
    rng = np.random.default_rng(5)
    idx = _grid(7)
    dirs = rng.normal(size=(len(idx), 3)) * 0.6 + [0, 0, 1]
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    out, _ = median_filter(idx, dirs, voxel_size=1.0, radius=2.5, angle=18.0)
    # brute force Eq. 4-5 for every voxel
    for i in range(0, len(idx), 17):
        nb = np.flatnonzero(np.sum((idx - idx[i]) ** 2, axis=1) < 2.5 ** 2)
        cost = [np.sum(np.linalg.norm(dirs[h] - dirs[nb], axis=1) ** 2) for h in nb]
        dm = dirs[nb[int(np.argmin(cost))]]
        want = dm if np.degrees(np.arccos(np.clip(dm @ dirs[i], -1, 1))) > 18.0 else dirs[i]
        np.testing.assert_allclose(out[i], want, atol=1e-5)


def test_growth_on_a_sphere_lands_every_root_on_the_cap(ball):
    pts, tris, sdf = ball
    cap = pts[sdf.triangles].mean(axis=1)[:, 1] > 50.0  # a cap on top of the sphere
    cloud = scalp_point_cloud(sdf.points, sdf.triangles, cap, max_triangle_area=8.0)
    guides = []
    for phi in np.linspace(0, 2 * np.pi, 12, endpoint=False):
        for elev in (1.0, 0.3, -0.5):   # roots above the cap, beside it, and by the "cheeks"
            # guides 12 mm off the sphere, falling along its meridians
            e = np.linspace(elev, elev - 0.6, 31)[:, None]
            guides.append((R + 12.0) * np.hstack([np.cos(e) * np.cos(phi), np.sin(e), np.cos(e) * np.sin(phi)]))
    flow = FlowField(3.0, np.round(np.concatenate(guides) / 3.0).astype(np.int64),
                     np.tile([0.0, -1.0, 0.0], (sum(len(g) for g in guides), 1)),
                     np.ones(sum(len(g) for g in guides), dtype=bool))
    res = connect_to_scalp(guides, sdf=sdf, flow=flow, scalp_points=cloud, scalp_triangle=cap)
    assert res.on_scalp.all()
    assert np.all(res.root_distance < 1.0)
    mp = MeshProximity(sdf.points, sdf.triangles)
    _, d, tri = mp.query(np.array([g[0] for g in res.guides]))
    assert np.all(d < 1.0) and cap[tri].all()
    assert res.steered[[i for i in range(len(guides)) if i % 3 == 2]].any()  # cheek roots were steered
    for g in res.guides:
        assert np.linalg.norm(np.diff(g, axis=0), axis=1).max() <= 2.0 + 1e-6
        assert sdf.distance(g[1:]).min() > -0.5  # growth stays outside (the clearance pass does the rest)


def test_sample_triangles_respects_area():
    tri = np.array([[0, 0, 0], [20, 0, 0], [0, 20, 0]], dtype=float)
    pts = sample_triangles(tri, np.array([[0, 1, 2]]), max_area=8.0)
    n = 6  # the smallest n with 200 / n² < 8 mm²
    assert len(pts) == (n + 1) * (n + 2) // 2
    assert 200 / n ** 2 < 8.0


def test_close_holes_keeps_orientation():
    import trimesh

    pts, tris = sphere(30.0, 3)
    keep = pts[tris].mean(axis=1)[:, 2] < 20.0
    P, T, holes = close_holes(pts, tris[keep])
    m = trimesh.Trimesh(P, T, process=False)
    assert holes == 1 and m.is_watertight and m.is_winding_consistent and m.volume > 0


def test_tracing_in_a_uniform_field_gives_straight_guides_of_the_expected_length(ball):
    from usdhair.stages.tracing import blue_noise, trace_from_scalp

    _, _, sdf = ball
    # a slab of voxels 120 mm long in x, well away from the sphere, flowing along +x
    ijk = np.argwhere(np.ones((41, 3, 3), dtype=bool)) + np.array([0, 50, -1])
    flow = FlowField(3.0, ijk, np.tile([1.0, 0.0, 0.0], (len(ijk), 1)), np.zeros(len(ijk), dtype=bool))
    seeds = np.array([[0.0, 150.0, 0.0], [0.0, 153.0, 0.0]])
    tr = trace_from_scalp(seeds, flow=flow, sdf=sdf, step=2.0, max_length=400.0, min_length=20.0)
    assert len(tr.guides) == 2 and tr.dropped_short == 0
    for g in tr.guides:
        d = np.diff(g, axis=0)
        assert np.allclose(d[:, 1:], 0.0, atol=1e-9) and np.all(d[:, 0] > 0)       # straight, along +x
        # the slab ends at x = 120; a trace stops once it is more than 2 voxels (6 mm) beyond
        assert 120.0 <= g[-1, 0] <= 128.0 + 1e-9
    short = trace_from_scalp(seeds[:1], flow=flow, sdf=sdf, step=2.0, max_length=30.0)
    assert np.linalg.norm(short.guides[0][-1] - short.guides[0][0]) == pytest.approx(30.0, abs=1e-6)
    # blue noise keeps points apart and is deterministic
    pts = np.random.default_rng(0).uniform(0, 50, size=(2000, 3))
    idx = blue_noise(pts, 6.0)
    from scipy.spatial import cKDTree
    d, _ = cKDTree(pts[idx]).query(pts[idx], k=2)
    assert d[:, 1].min() >= 6.0 and np.array_equal(idx, blue_noise(pts, 6.0))
