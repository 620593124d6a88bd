"""§3.6–3.7 on analytic cases: sphere SDF, repulsion, Shepard, the median rule; hole closing
and surface sampling. (Growth to the scalp, clearance and completion: test_scalp.py.)"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from usdhair.curves import resample
from usdhair.geometry import close_holes, sample_triangles
from usdhair.guides import Guides
from usdhair.params import RepulsionParams
from usdhair.stages.flowfield import known_directions, median_filter, shepard
from usdhair.stages.repulsion import repulse_guides

from ..stagekit import sphere
from .conftest import R, head_sdf, inside_convex


def repulse(curves, sdf, push_offset=0.2, **kw):
    return repulse_guides(Guides.make(list(curves), "shortest"), sdf, RepulsionParams(push_offset=push_offset),
                          segment_length=2.0, order=6, **kw)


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
    # the exact distance, the inside test and the outward direction agree with the sphere
    exact, closest = sdf.exact_distance(p)
    np.testing.assert_allclose(exact, radii[:, 0] - R, atol=0.05)
    np.testing.assert_allclose(np.linalg.norm(closest, axis=1), R, atol=0.05)
    clear = np.abs(radii[:, 0] - R) > 0.2
    np.testing.assert_array_equal(sdf.is_inside(p)[clear], radii[clear, 0] < R)
    out = sdf.outward(p)
    assert np.percentile(np.einsum("ij,ij->i", out, dirs), 1) > np.cos(np.radians(3.0))
    assert sdf.holes_closed == 0 and sdf.own_triangles == len(sdf.triangles)


def test_the_distance_after_the_outward_direction_reuses_its_closest_points_and_is_the_same():
    """The outward direction of a large array remembers its exact closest points; the
    distance of the same array reads them where it needs them, another array's does not, and
    the values are those of a field that remembers nothing (bit for bit)."""
    from usdhair.stages import headsdf

    pts, tris = sphere(R, 4)
    rng = np.random.default_rng(5)
    dirs = rng.normal(size=(headsdf.MEMO_POINTS + 500, 3))
    p = dirs / np.linalg.norm(dirs, axis=1, keepdims=True) * rng.uniform(5.0, 130.0, (len(dirs), 1))
    fresh, memo = head_sdf(pts, tris), head_sdf(pts, tris)
    asked = []
    query = memo.proximity.query
    memo.proximity.query = lambda q: asked.append(len(q)) or query(q)  # noqa: E731
    np.testing.assert_array_equal(memo.outward(p), fresh.outward(p))
    np.testing.assert_array_equal(memo.distance(p), fresh.distance(p))
    assert asked == [len(p)]                                  # the distance asked nothing more
    q = p.copy()
    q[0] *= 1.5
    np.testing.assert_array_equal(memo.distance(q), fresh.distance(q))
    assert len(asked) == 2 and asked[1] < len(q)              # only its far points, as before
    small = p[:100]
    np.testing.assert_array_equal(memo.outward(small), fresh.outward(small))
    np.testing.assert_array_equal(memo.distance(p), fresh.distance(p))
    assert len(asked) == 3                                    # a small array is not remembered


def test_open_head_is_closed_before_voxelising():
    pts, tris = sphere(R, 4)
    keep = pts[tris].mean(axis=1)[:, 1] > -60.0  # cut the "neck" off
    sdf = head_sdf(pts, tris[keep], voxel_size=1.0)
    assert sdf.holes_closed == 1 and sdf.own_triangles == int(keep.sum()) < len(sdf.triangles)
    # inside near the cut, and deep inside, are negative; outside below the cut is positive;
    # the centre is 60 mm from the patch that closes the cut, nearer than the sphere
    f = sdf.distance(np.array([[0.0, -50.0, 0.0], [0.0, 0.0, 0.0], [0.0, -90.0, 0.0]]))
    assert f[0] < 0 and f[1] == pytest.approx(-60.0, abs=1.0) and f[2] > 0


def test_the_exact_clearance_moves_what_it_would_if_it_asked_every_point(ball, monkeypatch):
    """The last clearance asks the exact distance only of points the level set puts within two
    voxels (plus the tolerance) of the head or in it, or, off the level set's crop, within the
    tolerance of the head's bounding box; the points it moves, and
    where to, are those of asking every point: points 2 mm in, 0.05 mm in, 0.03 and 0.08 mm out
    (within half the 0.2 mm offset), and none of those 0.15, 0.5, 2.5, 3, 10, 40 or 150 mm out."""
    from usdhair.stages import repulsion

    _, _, sdf = ball
    rng = np.random.default_rng(5)
    offsets = np.array([-2.0, -0.05, 0.03, 0.08, 0.15, 0.5, 2.5, 3.0, 10.0, 40.0, 150.0])
    u = rng.normal(size=(4, len(offsets), 3))
    u /= np.linalg.norm(u, axis=2, keepdims=True)
    curves = [np.concatenate([[[0.0, 0.0, 200.0]], (R + offsets)[:, None] * u[i]]) for i in range(4)]
    offset = 0.2

    # the reference: every point asked
    body = np.concatenate([g[1:] for g in curves])
    d, c = sdf.exact_distance(body)
    near = d < 0.5 * offset
    away = (body[near] - c[near]) * np.where(d[near] < 0, -1.0, 1.0)[:, None]
    expect = body.copy()
    expect[near] = c[near] + offset * away / np.linalg.norm(away, axis=1, keepdims=True)
    assert near.sum() == 4 * 4

    asked = []
    exact = sdf.exact_distance
    monkeypatch.setattr(sdf, "exact_distance", lambda p: (asked.append(p.copy()), exact(p))[1])
    out = [g.copy() for g in curves]
    moved = np.zeros(len(out), dtype=bool)
    assert repulsion._exact_clearance(out, sdf, offset, 1, moved) == 16
    assert moved.all()
    np.testing.assert_array_equal(np.concatenate([g[1:] for g in out]), expect)
    np.testing.assert_array_equal(np.stack([g[0] for g in out]), np.stack([g[0] for g in curves]))
    # asked: every point within 0.5 mm of the head; none 10 mm out or farther (on the crop or off)
    (q,) = asked
    was_asked = (np.abs(body[:, None, :] - q[None]).max(axis=2) == 0).any(axis=1)
    assert was_asked[np.abs(d) <= 0.5].all() and not was_asked[d > 9.0].any()
    assert 16 < len(q) < len(body)


def test_repulsion_of_a_line_through_a_sphere(ball):
    _, _, sdf = ball
    line = resample(np.array([[-150.0, 20.0, 0.0], [150.0, 20.0, 0.0]]), 2.0)
    before = line.copy()
    guides, rep = repulse([line], sdf, push_offset=0.2)
    (out,) = guides.curves
    assert rep.moved[0] and rep.inside_after == 0 and guides.get("repelled").tolist() == [1]
    assert rep.max_penetration_before == pytest.approx(R - 20.0, abs=0.2)
    assert rep.summary()["guides_moved"] == 1
    f = sdf.distance(out)
    assert f.min() >= 0.0
    # exactly: no point inside the sphere's polyhedron (a half-space test per face)
    assert not inside_convex(out, sdf).any()
    np.testing.assert_array_equal(line, before)  # the input is untouched
    # Shape kept away from the head: the ends are where they were.
    np.testing.assert_allclose(out[0], line[0], atol=1.0)
    np.testing.assert_allclose(out[-1], line[-1], atol=1.0)
    far = np.abs(out[:, 0]) > 110
    assert np.allclose(out[far, 1], 20.0, atol=1.0)


def test_guides_outside_are_untouched(ball):
    _, _, sdf = ball
    arc = np.stack([np.linspace(-50, 50, 51), np.full(51, R + 10.0), np.zeros(51)], 1)
    guides, rep = repulse([arc], sdf)
    assert not rep.moved.any() and rep.max_penetration_before == 0.0
    assert guides.get("repelled").tolist() == [0]
    np.testing.assert_array_equal(guides.curves[0], arc)


def test_keep_first_leaves_the_root_where_it_is(ball):
    _, _, sdf = ball
    # a root 1 mm inside the head (as growth may leave it), the guide dipping 15 mm in
    a = np.linspace(0.0, 1.0, 40)
    root = np.array([0.0, R - 1.0, 0.0])
    body = np.stack([60 * a, R - 1.0 - 15 * np.sin(np.pi * a), np.zeros_like(a)], 1)
    g = resample(np.concatenate([root[None], body[1:]]), 2.0)
    guides, rep = repulse([g], sdf, keep_first=True)
    (out,) = guides.curves
    np.testing.assert_array_equal(out[0], g[0])
    assert rep.inside_after == 0 and not inside_convex(out[1:], sdf).any()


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


@pytest.mark.parametrize("power", [4.0, 3.0])
def test_shepard_is_the_exact_sum_over_every_source(power):
    # the compiled sum against the formula term by term, a target on a source included (its
    # distance clamped: that source alone decides)
    rng = np.random.default_rng(3)
    src, val = rng.normal(size=(700, 3)) * 30, rng.normal(size=(700, 3))
    tgt = np.vstack([rng.normal(size=(1500, 3)) * 30, src[:1]])
    out = shepard(tgt, src, val, power=power)
    d2 = np.maximum(((tgt[:, None, :] - src[None, :, :]) ** 2).sum(axis=2), 1e-18)
    want = (d2 ** (-0.5 * power)) @ val
    want /= np.linalg.norm(want, axis=1, keepdims=True)
    np.testing.assert_allclose(out, want, atol=1e-12)
    np.testing.assert_allclose(out[-1], val[0] / np.linalg.norm(val[0]), atol=1e-12)


def _grid(n=9):
    g = np.argwhere(np.ones((n, n, n), dtype=bool))
    return g


def test_known_directions_follow_a_guide_not_its_wiggles():
    """A guide along x that wiggles 0.3 mm sideways with a 4 mm period (a groove's noise kept
    within the spline's smoothing): each point's neighbours turn by up to 17°, the chord over
    two points each side by none (it spans a whole period), so every voxel a guide point
    sets points along x, root to tip, but at an end, where the chord is shorter."""
    x = np.arange(0.0, 60.0, 1.0)
    wiggle = np.stack([x, 0.3 * np.sin(2 * np.pi * x / 4.0), np.zeros_like(x)], axis=1)
    naive = np.gradient(wiggle, axis=0)
    naive /= np.linalg.norm(naive, axis=1, keepdims=True)
    assert np.degrees(np.arccos(naive[:, 0].min())) > 15.0
    ijk, dirs = known_directions(np.zeros((0, 3), dtype=np.int64), 3.0, [wiggle])
    assert len(ijk) == len(np.unique(np.round(wiggle / 3.0), axis=0))
    exact = np.abs(dirs[:, 0] - 1.0) < 1e-12
    assert exact.sum() >= len(dirs) - 1 and (dirs[:, 0] > np.cos(np.radians(20.0))).all()
    # and a guide running the other way gives the opposite directions
    _, back = known_directions(np.zeros((0, 3), dtype=np.int64), 3.0, [wiggle[::-1]])
    np.testing.assert_allclose(back, -dirs, atol=1e-12)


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


def _in_slices(k):
    """A stand-in for ``core_slices``: ``range(n)`` in ``k`` contiguous slices, whatever the size."""
    def slices(n, least=2048):
        edges = np.linspace(0, n, k + 1).astype(int)
        return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]
    return slices


def test_median_filter_and_shepard_do_not_depend_on_how_rows_are_shared(monkeypatch):
    # the cores share the candidates (and Shepard's targets): any split gives the same field,
    # bit for bit, as one pass
    from usdhair.stages import flowfield

    rng = np.random.default_rng(11)
    idx = _grid(16)
    dirs = rng.normal(size=(len(idx), 3)) * 0.5 + [0, 0, 1]
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    src, val = rng.normal(size=(300, 3)) * 20, rng.normal(size=(300, 3))
    tgt = rng.normal(size=(5000, 3)) * 20

    def run(k):
        monkeypatch.setattr(flowfield, "core_slices", _in_slices(k))
        return (median_filter(idx, dirs, voxel_size=1.0, radius=2.5, angle=18.0),
                shepard(tgt, src, val))
    (one, n1), s1 = run(1)
    (three, n3), s3 = run(3)
    assert n1 == n3 and n1 > 100
    np.testing.assert_array_equal(one, three)
    np.testing.assert_array_equal(s1, s3)


def _centres_near(points, triangles, voxel_size, lo, hi):
    """Every voxel centre of the box [lo, hi] (indices), its exact distance to the mesh
    (libigl) and its winding number."""
    import igl

    axes = [np.arange(a, b + 1) for a, b in zip(lo, hi)]
    ijk = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    c = ijk * voxel_size
    d = np.sqrt(igl.point_mesh_squared_distance(c, points.astype(np.float64), triangles.astype(np.int64))[0])
    w = igl.winding_number(points.astype(np.float64), triangles.astype(np.int64), c)
    return ijk, d, w


@pytest.mark.parametrize("closed", [True, False])
def test_hair_voxels_are_the_centres_within_half_a_diagonal_and_inside(closed, monkeypatch):
    # against every centre of the box, by libigl's exact distance (and its winding number
    # for the inside): a sphere off the grid's axes, and an open cap of it; the rows shared
    # between any number of threads give the same voxels
    from usdhair.stages import flowfield

    pts, tris = sphere(23.0, subdivisions=3, centre=(1.3, -0.7, 2.1))
    if not closed:
        keep = pts[tris].mean(axis=1)[:, 2] > 8.0
        tris = tris[keep]
    vs = 3.0
    near = 0.5 * np.sqrt(3.0) * vs
    vox = flowfield.hair_voxels(pts, tris, voxel_size=vs, closed=closed)
    assert len(vox) and np.array_equal(vox, np.unique(vox, axis=0))  # sorted, no repeats
    ijk, d, w = _centres_near(pts, tris, vs, vox.min(axis=0) - 2, vox.max(axis=0) + 2)
    clear = np.abs(d - near) > 1e-9  # (no centre sits on the bound to rounding)
    want = (d < near) | ((w > 0.5) if closed else False)
    got = np.zeros(len(ijk), dtype=bool)
    lo = ijk.min(axis=0)
    dims = ijk.max(axis=0) - lo + 1
    flat = lambda a: ((a[:, 0] - lo[0]) * dims[1] + (a[:, 1] - lo[1])) * dims[2] + (a[:, 2] - lo[2])
    got[flat(vox)] = True
    assert clear.all()
    np.testing.assert_array_equal(got, want)
    if closed:  # the inside is there, not only the shell
        assert (want & (d > 2 * near)).sum() > 500
    for k in (3, 7):
        monkeypatch.setattr(flowfield, "core_slices", _in_slices(k))
        np.testing.assert_array_equal(flowfield.hair_voxels(pts, tris, voxel_size=vs, closed=closed), vox)


def test_hair_voxels_of_one_triangle_and_of_none():
    from usdhair.stages.flowfield import hair_voxels

    pts = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 10.0, 0.0], [500.0, 500.0, 500.0]])
    tri = np.array([[0, 1, 2]])
    vox = hair_voxels(pts, tri, voxel_size=3.0, closed=False)
    # an unused point far off neither widens the grid nor adds voxels; the triangle lies in
    # the plane z = 0 through the centres of layer k = 0: layers ±1 are 3 mm off, beyond 2.6 mm
    assert set(vox[:, 2]) == {0}
    ijk, d, _ = _centres_near(pts[:3], tri, 3.0, (-3, -3, -1), (6, 6, 1))
    np.testing.assert_array_equal(vox, ijk[d < 0.5 * np.sqrt(3.0) * 3.0])  # both in (i, j, k) order
    assert hair_voxels(pts, np.zeros((0, 3), dtype=np.int64), voxel_size=3.0, closed=True).shape == (0, 3)


def test_hair_voxels_check_the_memory_budget_before_the_mask():
    # a sculpt read in the wrong units (a head-sized sphere 1000 times too large) meets the
    # budget's error, which says what to fix, not NumPy's; at its size it passes
    from usdhair.errors import InputError
    from usdhair.limits import MemoryBudget
    from usdhair.stages.flowfield import hair_voxels

    pts, tris = sphere(100.0, subdivisions=2)
    with pytest.raises(InputError, match=r"the hair's voxels .* at 3 mm.*check the sculpt's units"):
        hair_voxels(pts * 1000.0, tris, voxel_size=3.0, closed=True, budget=MemoryBudget(64.0))
    small = hair_voxels(pts, tris, voxel_size=3.0, closed=True, budget=MemoryBudget(64.0))
    np.testing.assert_array_equal(small, hair_voxels(pts, tris, voxel_size=3.0, closed=True))


def test_trilinear_sampling_is_exact_on_a_linear_field_and_the_same_sums_compiled():
    # a linear function is reproduced exactly by trilinear interpolation; the compiled scalar
    # path (kernels.trilinear_flat) gives the NumPy path's sums bit for bit, and NaN (or the
    # value asked) where a point's 8 neighbours are not all in the block
    from usdhair import vdb

    rng = np.random.default_rng(4)
    i, j, k = np.meshgrid(np.arange(30), np.arange(20), np.arange(25), indexing="ij")
    origin = np.array([4, -7, 2])
    w2i = np.diag([1 / 1.5, 1 / 1.5, 1 / 1.5, 1.0])
    w2i[3, :3] = [0.4, -0.2, 0.9]

    def f(ijk):  # in index space, of the block's element coordinates
        return 0.5 * ijk[..., 0] - 2.0 * ijk[..., 1] + 0.25 * ijk[..., 2] + 3.0

    vals = f(np.stack([i, j, k], axis=-1).astype(np.float64)).astype(np.float32)
    pts = rng.uniform(-5, 45, size=(20000, 3))
    got = vdb.sample_trilinear(vals, origin, w2i, pts)
    rel = pts @ w2i[:3, :3] + w2i[3, :3] - origin
    inside = np.all((np.floor(rel) >= 0) & (np.floor(rel) + 1 < vals.shape), axis=1)
    assert 0.2 < inside.mean() < 0.8
    np.testing.assert_allclose(got[inside], f(rel[inside]), atol=2e-5)
    assert np.isnan(got[~inside]).all()
    assert (vdb.sample_trilinear(vals, origin, w2i, pts, outside=7.0)[~inside] == 7.0).all()
    noisy = rng.normal(size=vals.shape).astype(np.float32)
    np.testing.assert_array_equal(vdb.sample_trilinear(noisy, origin, w2i, pts),
                                  vdb.sample_trilinear(noisy[..., None], origin, w2i, pts)[:, 0])


def _wavy_sheet(extent=60.0, spacing=1.5, slope=np.radians(30.0), wavelength=20.0):
    """A flat open sheet (z = 0) whose strands wave in its plane about +x: their direction at
    x is (1, tan(slope) cos(2 pi x / wavelength), 0), unsigned as the sculpt shows it."""
    from usdhair.stages.flowfield import SculptLines

    g = np.arange(0.0, extent + 1e-9, spacing)
    x, y = np.meshgrid(g, g, indexing="ij")
    pts = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    n = len(g)
    q = np.arange(n * n).reshape(n, n)
    a, b, c, d = q[:-1, :-1].ravel(), q[1:, :-1].ravel(), q[1:, 1:].ravel(), q[:-1, 1:].ravel()
    tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    line = np.stack([np.ones(len(pts)), np.tan(slope) * np.cos(2 * np.pi * pts[:, 0] / wavelength),
                     np.zeros(len(pts))], 1)
    line /= np.linalg.norm(line, axis=1, keepdims=True)
    sign = np.where(np.arange(len(pts)) % 2 == 0, 1.0, -1.0)[:, None]  # the sculpt's lines have no sign
    return pts, tris, SculptLines(pts, line * sign, np.full(len(pts), 0.1))


@pytest.mark.parametrize("written", ["blend", "guides"])
def test_blend_turns_the_guides_field_onto_the_sculpts_waves_and_keeps_its_sign(written):
    from usdhair.limits import MemoryBudget
    from usdhair.params import FlowfieldParams
    from usdhair.stages.flowfield import flow_field

    pts, tris, lines = _wavy_sheet()
    # one guide, straight along +x at the sheet's edge: Shepard's field is +x everywhere
    guide = resample(np.array([[0.0, 0.0, 0.0], [60.0, 0.0, 0.0]]), 2.0)
    field = flow_field(pts, tris, [guide], FlowfieldParams(), closed=False, budget=MemoryBudget(4096.0),
                       lines=lines, source=written)
    far = np.abs(field.centres[:, 1]) > 9.0  # voxels well away from the guide's own
    d = field.directions[far]
    _, j = cKDTree(lines.points).query(field.centres[far])
    wave = np.abs(lines.directions[j])  # the true direction: +x and the wave's sign
    wave[:, 1] = lines.directions[j, 1] * np.sign(lines.directions[j, 0])
    err = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", d, wave), -1, 1)))
    if written == "blend":
        assert err.max() < 1e-4  # every voxel takes its line (degrees), signed the guide's way
    else:
        assert np.all(np.abs(d[:, 0]) > np.cos(np.radians(1.0))) and np.percentile(err, 75) > 15.0


def test_blend_keeps_the_guides_field_across_a_line_too_far_turned_out_of_reach_or_not_shown():
    from usdhair.limits import MemoryBudget
    from usdhair.params import FlowfieldParams
    from usdhair.stages.flowfield import BLEND_REACH, SculptLines, flow_field

    pts, tris, lines = _wavy_sheet()
    guide = resample(np.array([[0.0, 0.0, 0.0], [60.0, 0.0, 0.0]]), 2.0)
    x, y = pts[:, 0], pts[:, 1]
    # x < 20: lines 60 degrees off the flow; 20-40: waves not shown; x >= 40: waves shown,
    # but only up to y = 30
    turned = np.where((x < 20.0)[:, None], [[np.cos(np.radians(60)), np.sin(np.radians(60)), 0.0]], lines.directions)
    strength = np.where((x >= 20.0) & (x < 40.0), 0.0, 0.1)
    keep = (x < 40.0) | (y <= 30.0)
    some = SculptLines(pts[keep], turned[keep], strength[keep])
    kw = dict(closed=False, budget=MemoryBudget(4096.0), lines=some)
    blend = flow_field(pts, tris, [guide], FlowfieldParams(), source="blend", **kw)
    plain = flow_field(pts, tris, [guide], FlowfieldParams(), source="guides", **kw)
    c = blend.centres
    waves = (c[:, 0] >= 41.0) & (c[:, 1] <= 30.0) & (c[:, 1] > 3.0)
    kept = ~((c[:, 0] >= 38.0) & (c[:, 1] <= 30.0 + BLEND_REACH + 1.0))
    assert waves.sum() > 20 and kept.sum() > 100
    np.testing.assert_array_equal(blend.directions[kept], plain.directions[kept])
    turn = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", blend.directions[waves], plain.directions[waves]), -1, 1)))
    assert np.percentile(turn, 75) > 15.0


@pytest.mark.parametrize("weight", [0.0, 0.5, 1.0])
def test_a_sculpt_field_turns_the_voxels_guides_pass_through_towards_the_sculpts_line(weight):
    """In a ``sculpt`` field each voxel a guide passes through takes the unit mean of the
    guide's chord (Eq. 1) and the sculpt's line at the sculpt point nearest its centre, signed
    like the chord, weighted by ``flowfield.line_weight`` (0: the chord alone); where that
    line is 60° off the chord (beyond 45°) or the sculpt shows none, the chord alone."""
    from usdhair.errors import ParamError
    from usdhair.limits import MemoryBudget
    from usdhair.params import FlowfieldParams
    from usdhair.stages.flowfield import SculptLines, flow_field

    pts, tris, lines = _wavy_sheet()
    x = pts[:, 0]
    # x < 15: lines 60 degrees off the flow; 15-27: waves not shown; beyond: the waves
    turned = np.where((x < 15.0)[:, None], [[np.cos(np.radians(60)), np.sin(np.radians(60)), 0.0]], lines.directions)
    strength = np.where((x >= 15.0) & (x < 27.0), 0.0, 0.1)
    lines = SculptLines(pts, turned, strength)
    # a straight guide along +x across the middle of the sheet: its chord is +x everywhere
    guide = resample(np.array([[0.0, 30.0, 0.0], [60.0, 30.0, 0.0]]), 2.0)
    field = flow_field(pts, tris, [guide], FlowfieldParams(line_weight=weight), closed=False,
                       budget=MemoryBudget(4096.0), lines=lines, source="sculpt")
    d, c = field.directions[field.known], field.centres[field.known]
    assert len(d) >= 20 and np.all(np.abs(c[:, 1] - 30.0) <= 1.5 + 1e-9)
    # the voxel centres are sheet points (the grid's 3 mm is two of its 1.5 mm steps)
    _, j = cKDTree(pts).query(c)
    np.testing.assert_allclose(pts[j], c, atol=1e-9)
    wave = lines.directions[j] * np.sign(lines.directions[j, :1])
    expect = (1.0 - weight) * np.array([1.0, 0.0, 0.0]) + weight * wave
    expect /= np.linalg.norm(expect, axis=1, keepdims=True)
    shown = c[:, 0] >= 27.0
    assert shown.sum() >= 10 and (~shown).sum() >= 8
    np.testing.assert_allclose(d[shown], expect[shown], atol=1e-12)
    np.testing.assert_array_equal(d[~shown], np.tile([1.0, 0.0, 0.0], ((~shown).sum(), 1)))
    if weight == 0.5:  # the waves turn the lines by up to 30 degrees, the voxels by half that
        turn = np.degrees(np.arccos(np.clip(d[shown, 0], -1, 1)))
        assert 14.0 < turn.max() <= 15.0 + 1e-9
    with pytest.raises(ParamError, match="line_weight"):
        FlowfieldParams(line_weight=1.5)


def test_a_finer_sculpt_field_takes_the_guides_field_where_the_sculpt_shows_no_strand():
    """The written field at 2 mm over the traced one at 3 mm (``guide_field``): where the sculpt
    shows no strand (20 <= x < 40) each voxel takes the traced field's direction at its
    centre, unfiltered again; elsewhere the sculpt's line, signed like the traced field; the
    voxels the guide passes through keep Eq. 1 with the line, as without it."""
    from usdhair.errors import ParamError, UsdhairError
    from usdhair.limits import MemoryBudget
    from usdhair.params import FlowfieldParams
    from usdhair.stages.flowfield import SculptLines, flow_field

    pts, tris, lines = _wavy_sheet()
    x = pts[:, 0]
    lines = SculptLines(pts, lines.directions, np.where((x >= 20.0) & (x < 40.0), 0.0, 0.1))
    guide = resample(np.array([[0.0, 30.0, 0.0], [60.0, 30.0, 0.0]]), 2.0)
    kw = dict(closed=False, budget=MemoryBudget(4096.0), lines=lines)
    # the traced field from a guide 20° off the other's, so that taking it shows
    tilted = resample(np.array([[0.0, 20.0, 0.0], [60.0, 20.0 + 60.0 * np.tan(np.radians(20.0)), 0.0]]), 2.0)
    traced = flow_field(pts, tris, [tilted], FlowfieldParams(), source="guides", **kw)
    fine = flow_field(pts, tris, [guide], FlowfieldParams(voxel_size=2.0), source="sculpt", guide_field=traced, **kw)
    alone = flow_field(pts, tris, [guide], FlowfieldParams(voxel_size=2.0), source="sculpt", **kw)
    assert fine.voxel_size == 2.0 and fine.median_replaced == 0
    np.testing.assert_array_equal(fine.index, alone.index)
    c, d = fine.centres, fine.directions
    bare = ~fine.known & (c[:, 0] > 23.0) & (c[:, 0] < 37.0)
    shown = ~fine.known & ((c[:, 0] < 17.0) | (c[:, 0] > 43.0))
    assert bare.sum() > 100 and shown.sum() > 300
    np.testing.assert_array_equal(d[bare], traced.sample(c[bare]))
    np.testing.assert_allclose(alone.directions[bare] @ [1.0, 0.0, 0.0], 1.0, atol=1e-9)  # its own guide's
    assert np.all(d[bare] @ [1.0, 0.0, 0.0] < np.cos(np.radians(15.0)))
    _, j = cKDTree(lines.points).query(c[shown])
    line = lines.directions[j] * np.sign(np.einsum("ij,ij->i", lines.directions[j], traced.sample(c[shown])))[:, None]
    np.testing.assert_allclose(d[shown], line, atol=1e-12)
    np.testing.assert_array_equal(d[fine.known], alone.directions[alone.known])
    # no median runs over it, so its budget holds no grid padded by the median's radius: at
    # 1 MiB the field is made (34 x 34 x 4 voxels, 0.3 MiB), its own median's grid is refused
    kw["budget"] = MemoryBudget(1.0)
    small = flow_field(pts, tris, [guide], FlowfieldParams(voxel_size=2.0), source="sculpt", guide_field=traced, **kw)
    np.testing.assert_array_equal(small.directions, fine.directions)
    with pytest.raises(UsdhairError, match="written_voxel_size"):
        flow_field(pts, tris, [guide], FlowfieldParams(voxel_size=2.0), source="sculpt", **kw)
    with pytest.raises(ParamError, match="written_voxel_size"):
        FlowfieldParams(written_voxel_size=-1.0)
    assert FlowfieldParams().written_voxel == 2.0 and FlowfieldParams(written_voxel_size=0.0).written_voxel == 3.0


def _grid_sheet(x0, x1, y0, y1, z, spacing=1.5):
    """An open flat sheet at height ``z`` over [x0, x1] × [y0, y1] (mm): points, triangles."""
    gx, gy = np.arange(x0, x1 + 1e-9, spacing), np.arange(y0, y1 + 1e-9, spacing)
    x, y = np.meshgrid(gx, gy, indexing="ij")
    pts = np.stack([x.ravel(), y.ravel(), np.full(x.size, float(z))], 1)
    q = np.arange(x.size).reshape(x.shape)
    a, b, c, d = q[:-1, :-1].ravel(), q[1:, :-1].ravel(), q[1:, 1:].ravel(), q[:-1, 1:].ravel()
    return pts, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def test_a_sculpt_field_runs_down_hanging_hair_that_no_guide_reaches():
    """Hair lying at z = 0 rises (+y) to a tie, the one guide on it; 12 mm in front hangs a
    tail (z = 12, its lines vertical, a top band's 45° off vertical) that no guide reaches. The
    guides' sign carries the rising hair's direction onto the tail: up. Given where hair
    hangs and which way is down, the tail's steep voxels run down; its top band (beyond
    :data:`HANG_CONE` of vertical, as a tail's arc over its tie) and the lying hair keep the
    guides' sign."""
    from usdhair.limits import MemoryBudget
    from usdhair.params import FlowfieldParams
    from usdhair.stages.flowfield import HANG_CONE, HANG_GAP, SculptLines, flow_field

    assert HANG_CONE < 45.0
    lp, lt = _grid_sheet(0.0, 60.0, 0.0, 90.0, 0.0)
    tp, tt = _grid_sheet(20.0, 40.0, 10.0, 80.0, 12.0)
    pts, tris = np.concatenate([lp, tp]), np.concatenate([lt, tt + len(lp)])
    band = (pts[:, 2] > 6.0) & (pts[:, 1] > 70.0)
    tilted = np.array([np.sin(np.radians(45.0)), np.cos(np.radians(45.0)), 0.0])
    # the sculpt's lines have no sign: every other one is reversed
    sign = np.where(np.arange(len(pts)) % 2 == 0, 1.0, -1.0)[:, None]
    lines = SculptLines(pts, np.where(band[:, None], tilted, [0.0, 1.0, 0.0]) * sign, np.full(len(pts), 0.1))
    guide = resample(np.array([[30.0, 0.0, 0.0], [30.0, 90.0, 0.0]]), 2.0)
    kw = dict(closed=False, budget=MemoryBudget(4096.0), lines=lines, source="sculpt")
    hangs = lambda q: np.atleast_2d(q)[:, 2] > 6.0  # noqa: E731
    down = np.array([0.0, -1.0, 0.0])
    plain = flow_field(pts, tris, [guide], FlowfieldParams(), **kw)
    hung = flow_field(pts, tris, [guide], FlowfieldParams(), hangs=hangs, down=down, **kw)
    np.testing.assert_array_equal(plain.index, hung.index)
    c = hung.centres
    tail, top = (c[:, 2] > 6.0) & (c[:, 1] <= 69.0), (c[:, 2] > 6.0) & (c[:, 1] >= 72.0)
    lying = c[:, 2] < 3.0
    assert tail.sum() >= 50 and top.sum() >= 5 and lying.sum() >= 200
    assert cKDTree(c[hung.known]).query(c[tail])[0].min() > HANG_GAP
    # before: the tail took the rising hair's sign
    assert np.all(plain.directions[tail] @ down < -0.99)
    np.testing.assert_allclose(hung.directions[tail], np.tile(down, (tail.sum(), 1)), atol=1e-9)
    np.testing.assert_array_equal(hung.directions[top], plain.directions[top])
    np.testing.assert_allclose(hung.directions[top] @ tilted, 1.0, atol=1e-9)
    np.testing.assert_array_equal(hung.directions[lying], plain.directions[lying])


def test_along_sculpt_takes_the_mean_signed_line_of_the_near_points_that_show_one():
    """Points on a line of sculpt points 1 mm apart, each showing the line turned 30° off the
    field (every other one with the opposite sign, which carries no information): each query
    takes the mean of its neighbours, signed like the field; lines 60° off, weak, or out of
    reach, or fewer than ``min_count`` good ones, leave the field as it is."""
    from usdhair.stages.flowfield import SculptLines, along_sculpt

    x = np.arange(0.0, 40.0)
    pts = np.stack([x, np.zeros_like(x), np.zeros_like(x)], 1)
    a30, a60 = np.radians(30.0), np.radians(60.0)
    d30 = np.array([np.cos(a30), np.sin(a30), 0.0])
    d60 = np.array([np.cos(a60), np.sin(a60), 0.0])
    sign = np.where(np.arange(len(x)) % 2 == 0, 1.0, -1.0)[:, None]
    dirs = np.where((x < 20.0)[:, None], d30 * sign, d60 * sign)
    strength = np.where((x >= 10.0) & (x < 15.0), 0.001, 0.1)
    lines = SculptLines(pts, dirs, strength)
    q = np.array([[3.0, 0.5, 0.0], [25.0, 0.5, 0.0], [12.0, 0.5, 0.0], [3.0, 30.0, 0.0]])
    field = np.tile([[-1.0, 0.0, 0.0]], (len(q), 1))
    out = along_sculpt(q, field, lines, reach=6.0, max_angle=45.0, min_strength=0.02, neighbours=4, min_count=2)
    np.testing.assert_allclose(out[0], -d30, atol=1e-12)        # the field's sign, the line's axis
    np.testing.assert_array_equal(out[1:], field[1:])            # 60° off; weak; out of reach
    # one good neighbour of four is fewer than min_count = 2: the field stays
    edge = along_sculpt(np.array([[13.6, 0.5, 0.0]]), field[:1], lines, reach=6.0, max_angle=45.0,
                        min_strength=0.02, neighbours=4, min_count=2)
    np.testing.assert_array_equal(edge, field[:1])
    np.testing.assert_allclose(along_sculpt(np.array([[13.6, 0.5, 0.0]]), field[:1], lines, reach=6.0,
                                            max_angle=45.0, min_strength=0.02, neighbours=4, min_count=1),
                               -d30[None], atol=1e-12)


def test_far_from_the_guides_the_interpolated_field_is_combed_along_the_sculpt():
    """:func:`combed_far_from_guides` on a flat sculpt (z = 0), the field along +x. With the comb
    in the sculpt's plane (straight down, -y): within ``distance`` of the guides' voxels the
    field is kept, at twice that and beyond it is the comb, between them the unit mean by the
    share of the way (at 1.5 times: 45° between the two). With the comb 45° into the sculpt its
    part in the plane weighs by its size, sin 45°: at twice the distance the field keeps 1 − sin
    45° of its weight. Nearly along the sculpt's normal (5.7° off it) the field leads however
    far; exactly along it, the field is kept."""
    from usdhair.geometry import MeshProximity
    from usdhair.stages.flowfield import combed_far_from_guides

    pts, tris = _grid_sheet(-100.0, 100.0, -100.0, 100.0, 0.0, spacing=10.0)
    prox = MeshProximity(pts, tris)
    known = np.array([[0.0, 0.0, 1.0]])
    centres = np.array([[10.0, 0.0, 1.0], [0.0, 30.0, 1.0], [0.0, 45.0, 1.0], [60.0, 0.0, 1.0], [0.0, 90.0, 1.0]])
    field = np.tile([1.0, 0.0, 0.0], (len(centres), 1))
    down = np.array([0.0, -1.0, 0.0])

    def comb(c):
        return combed_far_from_guides(centres, field, known, np.asarray(c, dtype=float), distance=30.0, proximity=prox)
    flat = comb(down)
    np.testing.assert_array_equal(flat[:2], field[:2])
    np.testing.assert_allclose(flat[2], np.array([1.0, -1.0, 0.0]) / np.sqrt(2.0), atol=1e-12)
    np.testing.assert_allclose(flat[3:], np.tile(down, (2, 1)), atol=1e-12)
    tilted = comb(np.array([0.0, -1.0, -1.0]) / np.sqrt(2.0))
    s = 1.0 / np.sqrt(2.0)
    np.testing.assert_array_equal(tilted[:2], field[:2])
    np.testing.assert_allclose(tilted[3], np.array([1.0 - s, -s, 0.0]) / np.hypot(1.0 - s, s), atol=1e-12)
    np.testing.assert_allclose(tilted[2], np.array([1.0 - s / 2, -s / 2, 0.0]) / np.hypot(1.0 - s / 2, s / 2),
                               atol=1e-12)
    steep = comb(np.array([0.0, -0.1, -1.0]) / np.hypot(0.1, 1.0))
    assert np.all(np.degrees(np.arccos(steep[3:] @ field[0])) < 6.5)
    np.testing.assert_allclose(comb([0.0, 0.0, -1.0]), field, atol=1e-12)


def test_a_smooth_shell_far_below_its_only_guide_is_combed_down_not_along_it():
    """A smooth hanging sheet 200 mm tall (z = 0), its only guide running across its top (+x):
    Shepard's sum carries that guide's direction down the whole sheet. With the comb (gravity)
    and ``comb_distance`` 30 mm the voxels farther than 60 mm from the guide's voxels, and the
    median's 30 mm beyond, run straight down; those within 15 mm are the plain field's; and
    the farther a voxel, the nearer down."""
    from usdhair.geometry import MeshProximity
    from usdhair.limits import MemoryBudget
    from usdhair.params import FlowfieldParams
    from usdhair.stages.flowfield import flow_field

    pts, tris = _grid_sheet(0.0, 90.0, 0.0, 200.0, 0.0, spacing=3.0)
    guide = resample(np.array([[5.0, 190.0, 0.0], [85.0, 190.0, 0.0]]), 2.0)
    kw = dict(closed=False, budget=MemoryBudget(4096.0), source="guides")
    down = np.array([0.0, -1.0, 0.0])
    plain = flow_field(pts, tris, [guide], FlowfieldParams(), **kw)
    combed = flow_field(pts, tris, [guide], FlowfieldParams(comb_distance=30.0), comb=down,
                        proximity=MeshProximity(pts, tris), **kw)
    np.testing.assert_array_equal(plain.index, combed.index)
    np.testing.assert_array_equal(plain.known, combed.known)
    c = combed.centres
    gap = cKDTree(c[combed.known]).query(c)[0]
    far, near = gap > 90.0, (gap > 0) & (gap < 15.0)
    assert far.sum() >= 300 and near.sum() >= 50
    assert np.all(plain.directions[far] @ np.array([1.0, 0.0, 0.0]) > 0.99)
    np.testing.assert_allclose(combed.directions[far], np.tile(down, (far.sum(), 1)), atol=1e-9)
    np.testing.assert_array_equal(combed.directions[near], plain.directions[near])
    band = [(combed.directions[(gap >= lo) & (gap < lo + 15.0)] @ down).mean() for lo in (15.0, 30.0, 45.0, 60.0)]
    assert np.all(np.diff(band) > 0)
    off = flow_field(pts, tris, [guide], FlowfieldParams(comb_distance=0.0), comb=down,
                     proximity=MeshProximity(pts, tris), **kw)
    np.testing.assert_array_equal(off.directions, plain.directions)
