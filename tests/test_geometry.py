"""usdhair.geometry against brute force: exact closest points (libigl's AABB tree) and inside
tests (fast winding numbers) on the real heads in ../shared/data, and the blue-noise subset.

The brute force is written here in NumPy: every point against every triangle (Ericson's
closest point on a triangle, in chunks), and the sign of the distance from the angle-weighted
pseudo-normal of the closest feature (Bærentzen & Aanæs 2005), which is exact on a closed
mesh. The heads are read and closed the way the sculpt zoo and the pipeline do:
``samples/zoolib/heads.py`` reads and scales them, :func:`usdhair.geometry.close_holes`
closes them (as :class:`usdhair.stages.headsdf.HeadSDF` does).
"""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest
from scipy.spatial.distance import cdist, pdist

from usdhair.geometry import MeshProximity, blue_noise, close_holes

from .conftest import SAMPLES
from .stagekit import grid_quads


def _zoo_heads():
    name = "usdhair_samples_zoolib_heads"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, SAMPLES / "zoolib" / "heads.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


HEADS = tuple(_zoo_heads().REAL_HEADS)


def real_head(name: str, data_dir) -> tuple[np.ndarray, np.ndarray, int]:
    """A real head in mm (the zoo's scale: 120 mm from the eye line to the crown), closed:
    points, triangles, and how many of the triangles are the head's own (the rest close its
    holes). The zoo's canonical placement is skipped (its radial field costs seconds per head)."""
    heads = _zoo_heads()
    rel, mm, eye, _ = heads.REAL_HEADS[name]
    src, faces = heads.read_obj(data_dir / rel)
    tris, _ = heads.fan_triangles(faces)
    p = src * mm
    p = (p - [0.0, eye * mm, 0.0]) * (heads.EYE_TO_CROWN / (p[:, 1].max() - eye * mm))
    p -= 0.5 * (p.max(axis=0) + p.min(axis=0))
    pts, closed, _ = close_holes(p, tris)
    return pts, closed, len(tris)


# --------------------------------------------------------------------------- brute force
def closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """Closest points of points ``p`` on triangles ``(a, b, c)`` (all (..., 3), broadcast):
    (closest, squared distance, feature) with feature 0 the face, 1-3 the vertices a, b, c,
    4 the edge ab, 5 bc, 6 ca (Ericson, Real-Time Collision Detection §5.1.5)."""
    ab, ac, ap = b - a, c - a, p - a
    bp, cp = p - b, p - c
    dot = lambda x, y: np.einsum("...i,...i->...", x, y)  # noqa: E731
    d1, d2 = dot(ab, ap), dot(ac, ap)
    d3, d4 = dot(ab, bp), dot(ac, bp)
    d5, d6 = dot(ab, cp), dot(ac, cp)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab = d1 / (d1 - d3)
        t_ca = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        den = va + vb + vc
        v_f, w_f = vb / den, vc / den
    conds = [(d1 <= 0) & (d2 <= 0),
             (d3 >= 0) & (d4 <= d3),
             (vc <= 0) & (d1 >= 0) & (d3 <= 0),
             (d6 >= 0) & (d5 <= d6),
             (vb <= 0) & (d2 >= 0) & (d6 <= 0),
             (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)]
    feature = np.select(conds, [1, 2, 4, 3, 6, 5], default=0)
    # barycentric (v, w) of the closest point a + v ab + w ac in each case
    v = np.select(conds, [0.0, 1.0, t_ab, 0.0, 0.0, 1.0 - t_bc], default=v_f)
    w = np.select(conds, [0.0, 0.0, 0.0, 1.0, t_ca, t_bc], default=w_f)
    q = a + v[..., None] * ab + w[..., None] * ac
    return q, dot(p - q, p - q), feature


def brute_force(points: np.ndarray, V: np.ndarray, F: np.ndarray, chunk: int = 256):
    """Every point against every triangle: the nearest triangle, closest point, distance and
    feature of each point.

    Exact, with a conservative cut: a triangle lies entirely within its bounding sphere
    (centroid, farthest corner), so one whose sphere is farther from the point than the
    point's nearest vertex cannot hold the closest point; Ericson's test runs on the others.
    """
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    centre = (a + b + c) / 3.0
    radius = np.max(np.stack([np.linalg.norm(x - centre, axis=1) for x in (a, b, c)]), axis=0)
    used = V[np.unique(F)]
    n = len(points)
    tri, q, d, feat = np.zeros(n, dtype=np.int64), np.zeros((n, 3)), np.zeros(n), np.zeros(n, dtype=np.int64)
    for lo in range(0, n, chunk):
        p = points[lo:lo + chunk]
        bound = cdist(p, used).min(axis=1)                       # >= the distance to the mesh
        rows, cols = np.nonzero(cdist(p, centre) - radius[None, :] <= bound[:, None] + 1e-9)
        qq, d2, ff = closest_on_triangles(p[rows], a[cols], b[cols], c[cols])
        order = np.lexsort((cols, d2, rows))                     # per point: nearest, then lowest index
        first = order[np.concatenate([[True], np.diff(rows[order]) > 0])]
        k = lo + rows[first]
        tri[k], q[k], d[k], feat[k] = cols[first], qq[first], np.sqrt(d2[first]), ff[first]
    return tri, q, d, feat


def winding_numbers(points: np.ndarray, V: np.ndarray, F: np.ndarray, chunk: int = 32) -> np.ndarray:
    """Exact generalized winding numbers: the solid angles of all triangles seen from each
    point, summed (van Oosterom & Strackee 1983), over 4π."""
    A, B, C = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    out = np.zeros(len(points))
    for lo in range(0, len(points), chunk):
        p = points[lo:lo + chunk, None, :]
        (ax, ay, az), (bx, by, bz), (cx, cy, cz) = ((X[None] - p).transpose(2, 0, 1) for X in (A, B, C))
        la, lb, lc = np.sqrt(ax * ax + ay * ay + az * az), np.sqrt(bx * bx + by * by + bz * bz), \
            np.sqrt(cx * cx + cy * cy + cz * cz)
        det = ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)
        den = la * lb * lc + (ax * bx + ay * by + az * bz) * lc + (bx * cx + by * cy + bz * cz) * la \
            + (cx * ax + cy * ay + cz * az) * lb
        out[lo:lo + chunk] = 2.0 * np.arctan2(det, den).sum(axis=1) / (4.0 * np.pi)
    return out


def pseudo_normals(V: np.ndarray, F: np.ndarray):
    """Face normals; the pseudo-normals of the edges (the sum of the adjacent faces' normals),
    as sorted edge keys and their normals; and those of the vertices (the incident faces'
    normals weighted by their angles there)."""
    e1, e2 = V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]
    fn = np.cross(e1, e2)
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    vn = np.zeros_like(V)
    for k in range(3):
        u = V[F[:, (k + 1) % 3]] - V[F[:, k]]
        w = V[F[:, (k + 2) % 3]] - V[F[:, k]]
        cos = np.einsum("ij,ij->i", u, w) / np.maximum(np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1), 1e-300)
        np.add.at(vn, F[:, k], np.arccos(np.clip(cos, -1, 1))[:, None] * fn)
    keys = edge_keys(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), len(V))
    uniq, inv = np.unique(keys, return_inverse=True)
    en = np.zeros((len(uniq), 3))
    np.add.at(en, inv.ravel(), np.tile(fn, (3, 1)))
    return fn, (uniq, en), vn


def edge_keys(pairs: np.ndarray, n: int) -> np.ndarray:
    s = np.sort(pairs, axis=1)
    return s[:, 0] * n + s[:, 1]


def brute_signed(points, V, F):
    """Brute-force signed distances (negative inside, by the pseudo-normal of the closest
    feature), the closest points and triangles."""
    tri, q, d, feat = brute_force(points, V, F)
    fn, (keys, en), vn = pseudo_normals(V, F)
    f = F[tri]
    normal = fn[tri].copy()
    for kind, corner in ((1, 0), (2, 1), (3, 2)):
        m = feat == kind
        normal[m] = vn[f[m, corner]]
    for kind, (i, j) in ((4, (0, 1)), (5, (1, 2)), (6, (2, 0))):
        m = feat == kind
        normal[m] = en[np.searchsorted(keys, edge_keys(f[m][:, [i, j]], len(V)))]
    sign = np.where(np.einsum("ij,ij->i", points - q, normal) < 0, -1.0, 1.0)
    return sign * d, q, tri


def near_points(V, F, n, seed):
    """Points within ±12 mm of the surface (area-weighted, along the face normals), and a few
    over the whole bounding box."""
    rng = np.random.default_rng(seed)
    tri = V[F]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    f = rng.choice(len(F), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    on = (1 - s)[:, None] * tri[f, 0] + (s * (1 - r2))[:, None] * tri[f, 1] + (s * r2)[:, None] * tri[f, 2]
    nrm = np.cross(tri[f, 1] - tri[f, 0], tri[f, 2] - tri[f, 0])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    near = on + rng.uniform(-12.0, 12.0, size=(n, 1)) * nrm
    box = rng.uniform(V.min(axis=0) - 10, V.max(axis=0) + 10, size=(n // 8, 3))
    return np.concatenate([near, box])


def test_brute_force_is_right_on_a_single_triangle():
    a, b, c = np.array([0.0, 0, 0]), np.array([4.0, 0, 0]), np.array([0.0, 3, 0])
    cases = [([1.0, 1.0, 2.0], [1.0, 1.0, 0.0], 0),     # over the face
             ([-1.0, -2.0, 0.0], [0.0, 0.0, 0.0], 1),   # beyond a
             ([6.0, -1.0, 1.0], [4.0, 0.0, 0.0], 2),    # beyond b
             ([-1.0, 5.0, 0.0], [0.0, 3.0, 0.0], 3),    # beyond c
             ([2.0, -3.0, 0.0], [2.0, 0.0, 0.0], 4),    # beside ab
             ([-2.0, 1.0, 1.0], [0.0, 1.0, 0.0], 6)]    # beside ca
    for p, want, feature in cases:
        q, d2, feat = closest_on_triangles(np.array(p), a, b, c)
        np.testing.assert_allclose(q, want, atol=1e-12)
        assert d2 == pytest.approx(np.sum((np.array(p) - want) ** 2)) and int(feat) == feature
    # beside bc: the foot of the perpendicular from p on the hypotenuse
    p = np.array([4.0, 3.0, 0.0])
    q, _, feat = closest_on_triangles(p, a, b, c)
    t = np.dot(p - b, c - b) / np.dot(c - b, c - b)
    np.testing.assert_allclose(q, b + t * (c - b), atol=1e-12)
    assert int(feat) == 5


@pytest.mark.parametrize("name", HEADS)
def test_closest_points_on_real_heads_match_brute_force(name, shared_data):
    V, F, own = real_head(name, shared_data)
    assert len(F) >= own > 4000
    points = near_points(V, F, 720, seed=len(name))
    prox = MeshProximity(V, F)
    closest, dist, tri = prox.query(points)
    b_tri, b_closest, b_dist, _ = brute_force(points, V, F)
    assert np.max(np.abs(dist - b_dist)) <= 1e-4
    # the closest points agree too, and lie on the triangle reported, at the distance reported
    assert np.max(np.linalg.norm(closest - b_closest, axis=1)) <= 1e-3
    np.testing.assert_allclose(np.linalg.norm(points - closest, axis=1), dist, atol=1e-9)
    q, d2, _ = closest_on_triangles(closest, V[F[tri, 0]], V[F[tri, 1]], V[F[tri, 2]])
    assert np.sqrt(d2).max() <= 1e-6
    # the face normals are the triangles' unit normals
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    good = np.linalg.norm(n, axis=1) > 1e-9
    np.testing.assert_allclose(prox.face_normals[good], n[good] / np.linalg.norm(n[good], axis=1, keepdims=True),
                               atol=1e-9)


@pytest.mark.parametrize("name", HEADS)
def test_winding_numbers_on_real_heads_match_the_solid_angles(name, shared_data):
    V, F, _ = real_head(name, shared_data)
    points = near_points(V, F, 96, seed=3 + len(name))
    _, _, d, _ = brute_force(points, V, F)
    clear = d > 0.5
    exact = winding_numbers(points, V, F)
    prox = MeshProximity(V, F)
    assert np.max(np.abs(prox.winding(points)[clear] - exact[clear])) < 0.01
    np.testing.assert_array_equal(prox.is_inside(points)[clear], exact[clear] > 0.5)


#: heads whose closed mesh is a solid. The VALID crops are open over the scalp along one
#: boundary loop of 180 vertices (153 x 265 x 136 mm); the fan that closes it cuts through the
#: head, so that their closed mesh intersects itself, and the sign of a distance to it is not
#: defined everywhere (a tenth of the points near it get a sign their winding number denies).
SOLID_HEADS = ("makehuman", "ict", "leeperrysmith")


@pytest.mark.parametrize("name", SOLID_HEADS)
def test_inside_agrees_with_the_sign_of_the_distance(name, shared_data):
    V, F, own = real_head(name, shared_data)
    points = near_points(V, F, 720, seed=7 + len(name))
    sd, _, tri = brute_signed(points, V, F)
    # not too close to the surface, and nearest to the head's own triangles: a fan closing a
    # non-planar opening may fold over itself (MakeHuman's neck), and beside a fold the sign
    # of the distance is not defined either
    clear = (np.abs(sd) > 0.5) & (tri < own)
    prox = MeshProximity(V, F)
    inside = prox.is_inside(points)
    w = prox.winding(points)
    assert clear.sum() > 500 and (sd[clear] < 0).sum() > 100 and (sd[clear] > 0).sum() > 100
    np.testing.assert_array_equal(inside[clear], sd[clear] < 0)
    # on a closed mesh the winding number is about 1 inside and 0 outside
    assert np.all(np.abs(w[clear] - (sd[clear] < 0)) < 0.05)


def test_the_tree_finds_the_nearest_triangle_exactly_anywhere():
    """Against every triangle tried in turn (the kernel's own closest point): on a crumpled mesh
    with slivers, zero-area faces and a few triangles far larger than the rest, from points on
    it, near it and far from it (1 m off), the distance is the least of all, bit for bit;
    equally near triangles (a grid's vertices) give the lowest index; the rows shared between
    the cores give the bits of one row at a time."""
    from usdhair import kernels

    rng = np.random.default_rng(11)
    V = rng.normal(0.0, 30.0, (150, 3))
    F = rng.integers(0, 150, (300, 3))
    F[:20, 1] = F[:20, 0]                                   # zero-area faces
    V = np.concatenate([V, [[-500.0, -500, 0], [500, -500, 0], [0, 500, 0]]])
    F = np.concatenate([F, [[150, 151, 152]] * 3])          # a huge triangle, three times over
    gx, gy = np.meshgrid(np.arange(6.0), np.arange(6.0), indexing="ij")
    G = np.stack([gx.ravel() + 200.0, gy.ravel(), np.full(36, 50.0)], 1)
    q = grid_quads(6, 6) + len(V)
    V = np.concatenate([V, G])
    F = np.concatenate([F, q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    P = np.concatenate([V[rng.integers(0, len(V), 100)], rng.normal(0.0, 40.0, (250, 3)),
                        rng.normal(0.0, 1000.0, (40, 3)), G])
    prox = MeshProximity(V, F)
    closest, dist, tri = prox.query(P)
    best = np.full(len(P), np.inf)
    first = np.full(len(P), -1)
    for f, (a, b, c) in enumerate(V[F]):
        for i, p in enumerate(P):
            x = np.array(kernels.closest_on_triangle(*p, *a, *b, *c))
            d2 = float(np.sum((p - x) ** 2))
            if d2 < best[i]:
                best[i], first[i] = d2, f
    np.testing.assert_array_equal(dist, np.sqrt(best))
    np.testing.assert_array_equal(tri, first)
    np.testing.assert_allclose(np.linalg.norm(P - closest, axis=1), dist, rtol=0, atol=1e-9)
    on_grid = slice(len(P) - len(G), len(P))
    assert np.all(dist[on_grid] == 0.0)
    # each grid vertex is a corner of up to six triangles: the first of them
    incident = np.array([np.flatnonzero((F == len(V) - len(G) + k).any(axis=1)).min() for k in range(len(G))])
    np.testing.assert_array_equal(tri[on_grid], incident)
    for i in range(0, len(P), 23):
        c1, d1, t1 = prox.query(P[i:i + 1])
        assert d1[0] == dist[i] and t1[0] == tri[i] and np.array_equal(c1[0], closest[i])
    from usdhair.geometry import CLOSEST_ROWS_PER_CORE, core_slices

    twice = np.concatenate([P, P[::-1]])
    assert len(core_slices(len(twice), least=CLOSEST_ROWS_PER_CORE)) == min(2, len(core_slices(10 ** 6)))
    c2, d2, t2 = prox.query(twice)
    assert np.array_equal(d2, np.r_[dist, dist[::-1]]) and np.array_equal(t2, np.r_[tri, tri[::-1]])
    assert np.array_equal(c2, np.concatenate([closest, closest[::-1]]))


def test_empty_queries():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    prox = MeshProximity(V, np.array([[0, 1, 2]]))
    c, d, t = prox.query(np.zeros((0, 3)))
    assert c.shape == (0, 3) and d.shape == (0,) and t.shape == (0,)
    assert prox.winding(np.zeros((0, 3))).shape == (0,)
    c, d, t = MeshProximity(V, np.zeros((0, 3), dtype=np.int64)).query(np.ones((2, 3)))
    assert np.all(np.isinf(d))


# --------------------------------------------------------------------------- blue noise
def greedy(points: np.ndarray, spacing: float, order: np.ndarray) -> np.ndarray:
    """Sequential dart throwing in ``order``: the reference maximal subset."""
    kept: list[int] = []
    for i in order:
        if not kept or np.min(np.linalg.norm(points[kept] - points[i], axis=1)) > spacing:
            kept.append(int(i))
    return np.sort(np.array(kept, dtype=np.int64))


@pytest.mark.parametrize("spacing", [3.0, 6.0])
def test_blue_noise_is_a_maximal_separated_subset(spacing):
    pts = np.random.default_rng(0).uniform(0, 50, size=(2500, 3))
    before = pts.copy()
    idx = blue_noise(pts, spacing)
    np.testing.assert_array_equal(pts, before)
    assert len(np.unique(idx)) == len(idx) and np.all(np.diff(idx) > 0)
    kept = pts[idx]
    assert pdist(kept).min() >= spacing                # separated
    assert cdist(pts, kept).min(axis=1).max() <= spacing  # maximal: no point could be added
    np.testing.assert_array_equal(idx, blue_noise(pts, spacing))  # deterministic
    assert not np.array_equal(idx, blue_noise(pts, spacing, seed=1))


def test_blue_noise_with_a_priority_is_greedy_in_that_order():
    rng = np.random.default_rng(4)
    pts = rng.uniform(0, 40, size=(1500, 3))
    priority = rng.permutation(len(pts)).astype(np.float64)
    idx = blue_noise(pts, 5.0, priority=priority)
    np.testing.assert_array_equal(idx, greedy(pts, 5.0, np.argsort(priority)))  # lower first
    assert int(np.argmin(priority)) in idx
    # points on a line 1 mm apart, spacing 2.5: every third from the first in priority
    line = np.stack([np.arange(11.0), np.zeros(11), np.zeros(11)], axis=1)
    assert blue_noise(line, 2.5, priority=np.arange(11)).tolist() == [0, 3, 6, 9]
    assert blue_noise(line, 2.5, priority=-np.arange(11)).tolist() == [1, 4, 7, 10]


def test_blue_noise_edge_cases():
    assert blue_noise(np.zeros((0, 3)), 1.0).shape == (0,)
    assert blue_noise(np.zeros((1, 3)), 1.0).tolist() == [0]
    assert blue_noise(np.zeros((5, 3)), 1.0).shape == (1,)  # coincident points: one kept
    far = np.eye(3) * 100
    assert blue_noise(far, 1.0).tolist() == [0, 1, 2]


@pytest.mark.parametrize("cells", [8, 1000, None])
def test_blue_noise_is_the_greedy_subset_on_any_grid(cells, monkeypatch):
    # the compiled pass over a grid of cells (coarser than ``spacing`` where the box would need
    # more than ``BLUE_NOISE_CELLS``) gives exactly the sequential greedy subset, on random
    # points and on a lattice whose neighbours lie exactly ``spacing`` apart (ties)
    from usdhair import geometry

    if cells is not None:
        monkeypatch.setattr(geometry, "BLUE_NOISE_CELLS", cells)
    rng = np.random.default_rng(2)
    lattice = np.stack(np.meshgrid(np.arange(30.0), np.arange(30.0), [0.0]), -1).reshape(-1, 3) * 2.0
    for pts, spacing in ((rng.uniform(0, 60, size=(3000, 3)), 4.0), (lattice, 2.0)):
        order = np.argsort(-np.random.default_rng(0).permutation(len(pts)))  # the default priority
        np.testing.assert_array_equal(blue_noise(pts, spacing), greedy(pts, spacing, order))
        priority = rng.permutation(len(pts)).astype(float)
        np.testing.assert_array_equal(blue_noise(pts, spacing, priority=priority),
                                      greedy(pts, spacing, np.argsort(priority)))


def test_blue_noise_and_the_grid_refuse_points_that_are_not_finite():
    from usdhair.geometry import GridNeighbours

    bad = np.array([[0.0, 0, 0], [np.nan, 1, 0], [2, 0, 0]])
    with pytest.raises(ValueError, match="finite"):
        blue_noise(bad, 1.0)
    with pytest.raises(ValueError, match="finite"):
        GridNeighbours(np.array([[0.0, 0, 0], [np.inf, 0, 0]]))


def test_blue_noise_takes_read_only_points_and_leaves_them():
    pts = np.random.default_rng(3).uniform(0, 30, size=(500, 3))
    frozen = pts.copy()
    frozen.flags.writeable = False
    np.testing.assert_array_equal(blue_noise(frozen, 3.0), blue_noise(pts, 3.0))


# ---------------------------------------------------------------------------- grid neighbours
def _brute_knn(points, x, k):
    """Every point against every query: distances ascending, ties by index."""
    d = np.sqrt(((x[:, None, :] - points[None, :, :]) ** 2).sum(axis=2))
    j = np.lexsort((np.broadcast_to(np.arange(len(points)), d.shape), d), axis=1)[:, :k]
    return np.take_along_axis(d, j, axis=1), j


@pytest.mark.parametrize("per_cell", [0.5, 3.0, 40.0])
@pytest.mark.parametrize("k", [1, 4, 8, 64])
def test_grid_neighbours_are_the_exact_k_nearest(k, per_cell):
    # a surface (a noisy sphere's shell, as groove tracing queries it) and a cloud, queried
    # near them, far off them and outside the grid's box; the kd-tree agrees bit for bit
    from scipy.spatial import cKDTree

    from usdhair.geometry import GridNeighbours

    rng = np.random.default_rng(k)
    u = rng.normal(size=(3000, 3))
    shell = 80.0 * u / np.linalg.norm(u, axis=1, keepdims=True) + rng.normal(size=(3000, 3)) * 0.3
    for pts in (shell, rng.uniform(-50, 50, size=(2000, 3))):
        x = np.vstack([pts[rng.integers(0, len(pts), 600)] + rng.normal(size=(600, 3)),
                       rng.uniform(-300, 300, size=(60, 3))])
        grid = GridNeighbours(pts, per_cell=per_cell)
        d, j = grid.query(x, k)
        bd, bj = _brute_knn(pts, x, k)
        if k == 1:
            bd, bj = bd[:, 0], bj[:, 0]
        np.testing.assert_allclose(d, bd, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(j, bj)
        kd, kj = cKDTree(pts).query(x, k)
        np.testing.assert_array_equal(d, kd)
        np.testing.assert_array_equal(j, kj)


def test_grid_neighbours_ties_short_sets_and_threads():
    from usdhair.geometry import GridNeighbours

    pts = np.array([[0.0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [1, 0, 0]])  # a duplicate
    grid = GridNeighbours(pts)
    d, j = grid.query([[0.0, 0, 0]], 4)
    np.testing.assert_array_equal(j[0], [0, 1, 2, 3])  # three at distance 1: by index
    np.testing.assert_array_equal(d[0], [0, 1, 1, 1])
    d, j = grid.query([[5.0, 0, 0]], 7)  # fewer points than asked: padded as cKDTree pads
    assert np.isinf(d[0, 5:]).all() and (j[0, 5:] == len(pts)).all()
    np.testing.assert_array_equal(j[0, :2], [1, 4])
    rng = np.random.default_rng(2)
    cloud = rng.uniform(0, 100, size=(5000, 3))
    g = GridNeighbours(cloud)
    q = rng.uniform(0, 100, size=(20000, 3))
    frozen = q.copy()
    frozen.flags.writeable = False  # as USD hands arrays over: the compiled loop takes a copy
    np.testing.assert_array_equal(g.query(frozen, 8)[1], g.query(q, 8)[1])
    one, many = g.query(q, 8), g.query(q, 8, workers=-1)
    np.testing.assert_array_equal(one[0], many[0])
    np.testing.assert_array_equal(one[1], many[1])


@pytest.mark.parametrize("k", [1, 8, 64])
def test_grid_neighbour_sums_are_the_gathered_sums_bit_for_bit(k):
    # the compiled sum adds the k nearest points' values nearest first, as NumPy's sum over
    # the gathered (P, k, 3) block does; fewer than k points adds the ones there are
    from usdhair.geometry import GridNeighbours

    rng = np.random.default_rng(10 + k)
    pts = rng.uniform(-40, 40, size=(4000, 3))
    vals = rng.normal(size=(4000, 3))
    x = np.vstack([pts[:300] + rng.normal(size=(300, 3)), rng.uniform(-200, 200, size=(20, 3))])
    grid = GridNeighbours(pts, per_cell=max(k / 4, 1))
    _, j = grid.query(x, k)
    want = vals[np.atleast_2d(j.T).T].sum(axis=1) if k > 1 else vals[j]
    np.testing.assert_array_equal(grid.neighbour_sums(x, k, vals), want)
    few = GridNeighbours(pts[:5])
    _, j5 = few.query(x[:3], 5)
    np.testing.assert_array_equal(few.neighbour_sums(x[:3], 8, vals[:5]), vals[:5][j5].sum(axis=1))


def test_on_cores_runs_every_item_once_even_when_jobs_nest():
    """Every item runs once, the first in the calling thread; a job that shares its own work
    from a pool thread runs it there (with as many pool threads as jobs, waiting on the pool
    from inside it would never end); an error in any item reaches the caller after all ran."""
    import threading

    from usdhair.geometry import on_cores

    caller = threading.get_ident()
    seen, where = [], {}
    lock = threading.Lock()

    def inner(item):
        with lock:
            seen.append(item)

    def outer(item):
        where[item] = threading.get_ident()
        on_cores(inner, [(item, k) for k in range(4)], 4)

    for _ in range(20):
        seen.clear()
        on_cores(outer, range(8), 8)
        assert sorted(seen) == [(i, k) for i in range(8) for k in range(4)]
        assert where[0] == caller
    done = []

    def failing(item):
        done.append(item)
        if item == 3:
            raise ValueError("item 3")
    with pytest.raises(ValueError, match="item 3"):
        on_cores(failing, range(6), 6)
    assert sorted(done) == list(range(6))


def test_faces_through_a_point_are_every_triangle_it_lies_on():
    # on an icosphere: a face's centre lies on that face alone, an edge's midpoint on the two
    # faces sharing it, a vertex on all its faces (5 or 6), whichever of them is given
    from trimesh.creation import icosphere
    s = icosphere(subdivisions=2, radius=80.0)
    V, F = np.asarray(s.vertices), np.asarray(s.faces, dtype=np.int64)
    prox = MeshProximity(V, F)
    rng = np.random.default_rng(3)
    f = rng.choice(len(F), 40, replace=False)
    centres = V[F[f]].mean(axis=1)
    got = prox.faces_through(centres, f)
    assert [sorted(r[r >= 0]) for r in got] == [[i] for i in f]
    mids = 0.5 * (V[F[f, 0]] + V[F[f, 1]])
    got = prox.faces_through(mids, f)
    share = [sorted(np.flatnonzero(np.isin(F, F[i, :2]).sum(axis=1) == 2)) for i in f]
    assert [sorted(r[r >= 0]) for r in got] == share
    corner = V[F[f, 2]]
    got = prox.faces_through(corner, f)
    ring = [sorted(np.flatnonzero((F == F[i, 2]).any(axis=1))) for i in f]
    assert [sorted(r[r >= 0]) for r in got] == ring
    assert {len(r) for r in ring} == {5, 6}


def _noisy_sphere(radius: float, subdivisions: int, jitter: float, seed: int = 5):
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    p = np.asarray(s.vertices) + np.random.default_rng(seed).normal(scale=jitter, size=s.vertices.shape)
    return p, np.asarray(s.faces, dtype=np.int64)


def _angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0)))


def test_smooth_normals_of_a_noisy_fine_sphere_are_its_radial_directions():
    """A sphere of 40 mm, 0.7 mm edges, each vertex jittered 0.3 mm (a noisy million-triangle
    sculpt's scale): its triangles' normals lie a median tens of degrees off the surface's,
    the normals averaged over 2 mm of it within a few."""
    p, t = _noisy_sphere(40.0, 6, 0.3)
    prox = MeshProximity(p, t)
    radial = p[t].mean(axis=1)
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    raw = _angles_deg(prox.face_normals, radial)
    smooth = prox.smooth_normals(2.0)
    got = _angles_deg(smooth, radial)
    assert np.median(raw) > 25.0                                  # the noise is real
    assert np.median(got) < 3.0 and np.percentile(got, 99) < 8.0
    np.testing.assert_allclose(np.linalg.norm(smooth, axis=1), 1.0, rtol=1e-12)
    assert prox.smooth_normals(2.0) is smooth                     # computed once per radius
    wider = _angles_deg(prox.smooth_normals(4.0), radial)
    assert np.median(wider) < np.median(got)                      # more surface, less noise
    assert prox.smooth_normals(0.0) is prox.face_normals


def test_smooth_normals_never_cross_to_another_piece_or_side():
    """Two concentric spheres 1 mm apart, the inner one facing in (a thin closed shell's two
    sides): averaged over 4 mm, far more than the gap, each side keeps its own way."""
    po, to = _noisy_sphere(40.0, 5, 0.1, seed=1)
    pi_, ti = _noisy_sphere(39.0, 5, 0.1, seed=2)
    p = np.concatenate([po, pi_])
    t = np.concatenate([to, ti[:, ::-1] + len(po)])
    prox = MeshProximity(p, t)
    centre = p[t].mean(axis=1)
    centre /= np.linalg.norm(centre, axis=1, keepdims=True)
    out = np.einsum("ij,ij->i", prox.smooth_normals(4.0), centre)
    assert out[:len(to)].min() > 0.95 and out[len(to):].max() < -0.95
