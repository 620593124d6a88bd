"""The ``groove`` strategy (beyond the paper; usdhair/stages/grooves.py) and the extension of
guides along their grooves, on surfaces with parallel sinusoidal grooves of known spacing:
a plane z = -a cos(2πx/λ) (valleys along y at x = kλ) and a sector of a cylinder whose
radius dips the same way around it (valleys along its axis)."""

from __future__ import annotations

import numpy as np
import pytest

from usdhair.geometry import MeshProximity
from usdhair.params import CurvatureParams, GuidesParams
from usdhair.stages.curvature import vertex_curvature
from usdhair.stages.grooves import PARTING_CLEAR, groove_guides
from usdhair.stages.guides import extend_along_grooves, generate_guides

from ..stagekit import grid_quads
from .test_curvature import wavy

LAM, AMP = 8.0, 0.6           # groove spacing and depth (mm)
HALF = (2.5 * LAM, 30.0)       # the plane's half extents: its x borders on crests
CURV = CurvatureParams()
UP = lambda q: np.tile([0.0, 0.0, 1.0], (len(q), 1))  # noqa: E731
DOWN = lambda q: np.tile([0.0, 0.0, -1.0], (len(q), 1))  # noqa: E731


@pytest.fixture(scope="module")
def grooved():
    pts, tris = wavy(LAM, AMP, step=0.5, half=HALF)
    curv = vertex_curvature(pts, tris, CURV, outward=UP)
    guides = groove_guides(pts, tris, curv, GuidesParams(), threshold=CURV.threshold)
    return pts, tris, curv, guides


def valley_offset(x, lam=LAM):
    """Signed distance (mm) across the grooves to the nearest valley line."""
    return np.mod(x + lam / 2, lam) - lam / 2


def test_guides_lie_on_the_valleys_and_run_along_them(grooved):
    pts, tris, _, guides = grooved
    assert len(guides) >= 5 and set(guides.kind.tolist()) == {"groove"}
    prox = MeshProximity(pts, tris)
    for c in guides.curves:
        assert np.abs(valley_offset(c[:, 0])).max() < 0.5          # on a valley line (within 0.5 mm)
        assert np.ptp(c[:, 0]) < 0.5                                # one valley, all along
        t = np.diff(c, axis=0)
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        inside = np.abs(c[:, 1]) < HALF[1] - 0.5
        # along it (y), not across, wherever there is surface to run along (past the mesh's
        # end the sculpt's strand direction is its border vertices', which the trace follows)
        assert np.abs(t[inside[:-1] & inside[1:], 1]).min() > 0.98
        _, d, _ = prox.query(c)
        assert d[inside].max() < 0.1                                # on the surface, at the bottom
        np.testing.assert_allclose(c[inside, 2], -AMP, atol=0.1)
        # past the mesh's end a trace runs on until it has no surface under it (3 mm)
        assert d.max() <= 3.0


def test_every_valley_is_covered_once(grooved):
    _, _, _, guides = grooved
    valleys = np.arange(-2, 3) * LAM   # the five valleys between the crests at x = ±2.5 λ
    ys = np.linspace(-HALF[1] + 1.0, HALF[1] - 1.0, 117)
    for v in valleys:
        on = [c for c in guides.curves if abs(np.mean(c[:, 0]) - v) < 1.0]
        assert on, f"no guide along the valley x = {v}"
        # each y of the valley is reached by exactly one guide (pieces meet, 1.2 mm apart at
        # most, where one trace reaches another: grooves meet in a Y)
        cover = np.array([[c[:, 1].min() <= y <= c[:, 1].max() for y in ys] for c in on])
        assert cover.any(axis=0).mean() > 0.97
        overlap = [min(a[:, 1].max(), b[:, 1].max()) - max(a[:, 1].min(), b[:, 1].min())
                   for i, a in enumerate(on) for b in on[i + 1:]]
        assert all(o < 2.5 for o in overlap), overlap
    # nothing along the crests
    assert all(abs(abs(valley_offset(np.mean(c[:, 0]))) - LAM / 2) > 1.0 for c in guides.curves)


def test_seen_from_the_other_side_the_crests_are_the_grooves():
    pts, tris = wavy(LAM, AMP, step=0.5, half=HALF)
    curv = vertex_curvature(pts, tris[:, ::-1], CURV, outward=DOWN)
    guides = groove_guides(pts, tris[:, ::-1], curv, GuidesParams(), threshold=CURV.threshold)
    assert len(guides) >= 4
    for c in guides.curves:
        assert np.abs(np.abs(valley_offset(c[:, 0])) - LAM / 2).max() < 0.5  # the former crests
    # and a surface turned towards the head (no outer vertex) has no groove to trace
    inner = vertex_curvature(pts, tris, CURV, outward=DOWN)
    assert not inner.outer.any()
    assert len(groove_guides(pts, tris, inner, GuidesParams(), threshold=CURV.threshold)) == 0


def test_no_grooves_no_guides_and_min_length(grooved):
    pts, tris, curv, guides = grooved
    flat, ftris = wavy(LAM, 0.0, step=0.5, half=(10.0, 10.0))
    fc = vertex_curvature(flat, ftris, CURV, outward=UP)
    assert len(groove_guides(flat, ftris, fc, GuidesParams(), threshold=CURV.threshold)) == 0
    # groove_min_length is what a trace must have run in a valley: none is 100 mm long here
    assert len(groove_guides(pts, tris, curv, GuidesParams(groove_min_length=100.0), threshold=CURV.threshold)) == 0
    # generate_guides runs the strategy by name
    again = generate_guides(pts, tris, None, GuidesParams(strategy="groove"), curvature=curv,
                            threshold=CURV.threshold)
    assert len(again) == len(guides)
    for a, b in zip(again.curves, guides.curves):
        np.testing.assert_allclose(a, b)


def test_grooves_round_a_cylinder():
    # a 60° sector of a cylinder of radius 60 mm, 48 grooves around it (7.85 mm apart), 50 mm long
    r0, n = 60.0, 48
    th = np.arange(-np.pi / 6, np.pi / 6 + 1e-9, 0.5 / r0)
    z = np.arange(-25.0, 25.0 + 1e-9, 0.5)
    T, Z = np.meshgrid(th, z, indexing="ij")
    r = r0 - AMP * np.cos(n * T)
    pts = np.stack([r * np.cos(T), r * np.sin(T), Z], -1).reshape(-1, 3)
    q = grid_quads(*T.shape)
    tris = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])

    def radial(p):
        return np.column_stack([p[:, :2], np.zeros(len(p))]) / np.linalg.norm(p[:, :2], axis=1)[:, None]
    curv = vertex_curvature(pts, tris, CURV, outward=radial)
    guides = groove_guides(pts, tris, curv, GuidesParams(), threshold=CURV.threshold)
    spacing = 2 * np.pi / n
    valleys = set()
    for c in guides.curves:
        a = np.arctan2(c[:, 1], c[:, 0])
        off = (np.mod(a / spacing + 0.5, 1.0) - 0.5) * spacing * r0   # mm around, to the valley
        # the valleys at the sector's sides are halves (the mesh ends at their bottoms): the
        # snap sees one wall only, and the sculpt's strand direction there is its border's; a
        # guide along one lies within 1 mm of its bottom, 0.25 mm of its depth
        side = abs(np.mean(a)) > np.pi / 6 - spacing / 2
        assert np.abs(off).max() < (1.0 if side else 0.5)
        np.testing.assert_allclose(np.linalg.norm(c[:, :2], axis=1), r0 - AMP, atol=0.25 if side else 0.1)
        t = np.diff(c, axis=0)
        assert np.all(np.abs(t[:, 2]) / np.linalg.norm(t, axis=1) > 0.98)  # along the axis
        valleys.add(int(np.round(np.mean(a) / spacing)))
    # every valley away from the sector's sides has its guide
    assert valleys >= set(range(-3, 4))


def test_extension_carries_a_guide_on_along_its_groove(grooved):
    pts, tris, curv, _ = grooved
    from usdhair.guides import Guides

    middle = np.stack([np.zeros(41), np.linspace(-10.0, 10.0, 41), np.full(41, -AMP)], 1)
    along, _ = curv.along()
    rec = Guides.make([middle], "shortest", group=[3])
    out, added = extend_along_grooves(rec, pts, tris, curv.k_min, along, outer=curv.outer, threshold=CURV.threshold,
                                      length=12.0)
    (c,) = out.curves
    # 12 mm at each end, along the valley, on the surface
    assert c[:, 1].min() == pytest.approx(-22.0, abs=1.0) and c[:, 1].max() == pytest.approx(22.0, abs=1.0)
    assert added == pytest.approx(24.0, abs=1.5)
    assert np.abs(c[:, 0]).max() < 0.5 and out.get("group").tolist() == [3]
    np.testing.assert_array_equal(rec.curves[0], middle)  # the input is untouched
    # it stops short of a painted parting that crosses the groove
    parting = np.stack([np.linspace(-4, 4, 17), np.full(17, 18.0), np.full(17, -AMP)], 1)
    out, _ = extend_along_grooves(rec, pts, tris, curv.k_min, along, outer=curv.outer, threshold=CURV.threshold,
                                  length=12.0, parting_points=parting)
    (c,) = out.curves
    assert c[:, 1].max() <= 18.0 - PARTING_CLEAR + 0.5 and c[:, 1].min() == pytest.approx(-22.0, abs=1.0)
    # and where the groove fades: across a crest there is nothing to follow
    across = np.stack([np.linspace(-3.0, 3.0, 13), np.zeros(13), np.full(13, -AMP)], 1)
    out, added = extend_along_grooves(Guides.make([across], "shortest"), pts, tris, curv.k_min, along,
                                      outer=curv.outer, threshold=CURV.threshold, length=12.0)
    assert added == 0


def test_inputs_are_not_mutated():
    pts, tris = wavy(LAM, AMP, step=0.5, half=(1.5 * LAM, 15.0))
    curv = vertex_curvature(pts, tris, CURV, outward=UP)
    before = [a.copy() for a in (pts, tris, curv.k_min, curv.points, curv.normals, curv.outer)]
    guides = groove_guides(pts, tris, curv, GuidesParams(), threshold=CURV.threshold)
    assert len(guides) >= 1
    for a, b in zip((pts, tris, curv.k_min, curv.points, curv.normals, curv.outer), before):
        np.testing.assert_array_equal(a, b)


def test_the_partings_crease_is_not_traced(grooved):
    pts, tris, curv, _ = grooved
    # a parting painted along the valley x = 0: its crease must not become a guide
    parting = np.stack([np.zeros(61), np.linspace(-30.0, 30.0, 61), np.full(61, -AMP)], 1)
    guides = groove_guides(pts, tris, curv, GuidesParams(), threshold=CURV.threshold,
                           parting_points=parting)
    assert len(guides) > 0
    for c in guides.curves:
        assert np.abs(c[:, 0]).min() > PARTING_CLEAR - 1.0


def test_the_parting_keeps_exactly_the_vertices_within_its_clearance(grooved):
    from scipy.spatial import cKDTree

    from usdhair.stages.grooves import SurfaceQuery

    _, _, curv, _ = grooved
    parting = np.stack([np.zeros(61), np.linspace(-30.0, 30.0, 61), np.full(61, -AMP)], 1)
    # one parting point exactly PARTING_CLEAR from a vertex: the bounded query must not
    # change the strict test there
    parting = np.concatenate([parting, curv.points[:1] + [PARTING_CLEAR, 0.0, 0.0]])
    q = SurfaceQuery(curv, parting)
    d, _ = cKDTree(parting).query(curv.points)  # unbounded
    expected = (curv.outer if curv.outer is not None else True) & (d > PARTING_CLEAR)
    np.testing.assert_array_equal(q.usable, expected)
    assert not q.usable[0] and (~q.usable).sum() > 100 and q.usable.sum() > 100


def _snap(profile) -> float:
    """The compiled step's offset to the valley's bottom on a profile ``profile(s)`` across
    (s mm from the trace's point)."""
    from usdhair import kernels
    from usdhair.stages.grooves import _SNAP_S, _SNAP_W, SNAP_MOVE, SNAP_SHARP, TILT_DEPTH

    z = np.ascontiguousarray(profile(_SNAP_S), dtype=np.float64)
    return float(kernels.valley_offset(_SNAP_S, z, _SNAP_W, TILT_DEPTH, SNAP_MOVE, SNAP_SHARP, np.empty(len(z))))


def test_the_snap_finds_a_valley_on_a_tilted_base():
    from usdhair.stages.grooves import SNAP_HALF, SNAP_MOVE, SNAP_SHARP, TILT_DEPTH

    def valley(s, s0=1.0, width=2.0, depth=0.8):
        u = np.clip(np.abs(s - s0) / width, 0.0, 1.0)
        return -depth * np.cos(0.5 * np.pi * u) ** 2

    # the base plane tilted more than the walls rise: the lowest sample of the profile is its
    # far left end (-1.2 mm against the bottom's -0.4), the valley's bottom is 1 mm to the right
    tilted = lambda s: valley(s) + 0.4 * s  # noqa: E731
    assert tilted(np.array([-SNAP_HALF])) < tilted(np.array([1.0]))
    assert _snap(tilted) == pytest.approx(SNAP_MOVE)     # towards the bottom, not downhill
    # with the bottom within one move, the snap lands on the valley's own bottom: the tilt (a
    # line) is all that was taken out
    assert _snap(lambda s: valley(s, s0=0.3) + 0.4 * s) == pytest.approx(0.3, abs=0.02)
    # a tilt over a dip shallower than TILT_DEPTH (a noisy sculpt's flat part) is read as it
    # is: the lowest sample is the segment's end, where the profile is a straight slope, which
    # shows no bottom: no move
    assert _snap(lambda s: valley(s, depth=0.5 * TILT_DEPTH) + 0.4 * s) == pytest.approx(0.0, abs=1e-6)
    assert _snap(lambda s: 0.4 * s) == pytest.approx(0.0, abs=1e-6)
    # a profile whose lowest sample lies inside is read as it is: a wide valley's wall (its
    # bottom 2 mm away, past a move) sends the trace down it; taking the line through the
    # segment's ends out of this parabola would have put its vertex at the middle, no move. Its
    # curvature is 0.2 mm⁻¹: the move is that share of SNAP_SHARP's
    assert _snap(lambda s: 0.1 * (s - 2.0) ** 2) == pytest.approx(SNAP_MOVE * 0.2 / SNAP_SHARP)
    assert _snap(lambda s: 0.1 * (s + 2.0) ** 2) == pytest.approx(-SNAP_MOVE * 0.2 / SNAP_SHARP)
    # a flat bottom (a wide, shallow groove under noise) moves the trace in proportion to its
    # curvature, a crest not at all
    assert _snap(lambda s: 0.05 * (s - 1.0) ** 2) == pytest.approx(SNAP_MOVE * 0.1 / SNAP_SHARP)
    assert _snap(lambda s: -0.1 * (s - 1.0) ** 2) == 0.0
    # a parabola's vertex within the move is found exactly (the least-squares fit of an exact
    # parabola), on either side of the lowest sample and between samples
    for s0 in (-0.37, -0.1, 0.0, 0.2, 0.43):
        assert _snap(lambda s: 0.3 * (s - s0) ** 2 - 1.0) == pytest.approx(s0, abs=1e-9)


def _numpy_steps(q, x, t, gap, *, step, threshold, max_gap):
    """The step as NumPy computed it before it was compiled (a4e59c2 and before; the new
    direction's weights since): the oracle of :meth:`SurfaceQuery.steps`."""
    from usdhair.stages.grooves import (ALONG, BASE_NEIGHBOURS, MAX_TURN_COS, SNAP_HALF, SNAP_MOVE, SNAP_SAMPLES,
                                        SNAP_SHARP, TILT_DEPTH)

    def height(p, origin, normal, k=8):
        d, j = q.grid.query(p, k=k)
        w = 1.0 / np.maximum(d, 1e-3)
        z = np.einsum("pkj,pj->pk", q.p[j] - origin[:, None, :], normal)
        return (w * z).sum(axis=1) / w.sum(axis=1)

    def snap(y, n, b):
        s = np.linspace(-SNAP_HALF, SNAP_HALF, SNAP_SAMPLES)
        pts = y[:, None, :] + s[None, :, None] * b[:, None, :]
        z = height(pts.reshape(-1, 3), np.repeat(y, len(s), axis=0), np.repeat(n, len(s), axis=0)).reshape(len(y), -1)
        i = np.argmin(z, axis=1)
        tilted = np.flatnonzero((i == 0) | (i == len(s) - 1))
        if len(tilted):
            u = (s - s[0]) / (s[-1] - s[0])
            zt = z[tilted]
            level = zt - (zt[:, :1] + (zt[:, -1:] - zt[:, :1]) * u[None, :])
            valley = level.min(axis=1) < -TILT_DEPTH
            z[tilted[valley]] = level[valley]
            i[tilted[valley]] = np.argmin(level[valley], axis=1)
        w = int(round(0.75 / (s[1] - s[0])))
        k = np.clip(i[:, None] + np.arange(-w, w + 1)[None, :], 0, len(s) - 1)
        ss = s[k] - s[i][:, None]
        zz = np.take_along_axis(z, k, axis=1)
        S = np.stack([ss ** 2, ss, np.ones_like(ss)], axis=2)
        abc = np.linalg.solve(np.einsum("pki,pkj->pij", S, S) + 1e-9 * np.eye(3),
                              np.einsum("pki,pk->pi", S, zz)[..., None])[..., 0]
        vertex = np.where(abc[:, 0] > 1e-6, -abc[:, 1] / (2 * np.maximum(abc[:, 0], 1e-6)), 0.0)
        most = SNAP_MOVE * np.minimum(1.0, np.maximum(2.0 * abc[:, 0], 0.0) / SNAP_SHARP)
        return np.clip(s[i] + np.clip(vertex, -0.75, 0.75), -most, most)

    unit = lambda v: v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)  # noqa: E731
    y, j, moved = q.project(x + step * t)
    nrm = unit(q._sub_grid.neighbour_sums(y, min(BASE_NEIGHBOURS, len(q._sub_n)), q._sub_n))
    tt = unit(t - np.einsum("ij,ij->i", t, nrm)[:, None] * nrm)
    b = np.cross(nrm, tt)
    d4, j4 = q.grid.query(y, k=4)
    w4 = 1.0 / np.maximum(d4, 1e-3)
    in_valley = (w4 * q.k[j4]).sum(axis=1) / w4.sum(axis=1) < threshold
    off = np.zeros(len(y))
    if in_valley.any():
        off[in_valley] = snap(y[in_valley], nrm[in_valley], b[in_valley])
    y = y + off[:, None] * b
    a = q.along[j] * np.sign(np.einsum("ij,ij->i", q.along[j], tt))[:, None]
    wa = (ALONG * q.trust[j])[:, None]
    new_t = unit(np.where(in_valley[:, None], (1.0 - wa) * tt + wa * a, tt))
    gap = np.where(in_valley, 0.0, gap + step)
    stop = (moved > 3.0) | ~q.usable[j] | (gap > max_gap) | (np.einsum("ij,ij->i", new_t, t) < MAX_TURN_COS)
    return y, new_t, in_valley, stop, gap


def test_the_compiled_step_is_the_numpy_step(grooved):
    """Every output of :meth:`SurfaceQuery.steps` (compiled) against the NumPy step it
    replaced, from points on, over and beside the grooves (some in valleys, some on crests,
    some past the mesh's edge), in every direction."""
    from usdhair.stages.grooves import SurfaceQuery

    pts, _, curv, _ = grooved
    q = SurfaceQuery(curv)
    rng = np.random.default_rng(7)
    # every trust in the sculpt's strand direction between none and full (the grooved plane's
    # own is 1 nearly everywhere)
    q.trust = rng.uniform(0.0, 1.0, len(q.p))
    x = pts[rng.integers(0, len(pts), 600)] + rng.normal(0.0, 0.4, (600, 3))
    x[:40, 1] = HALF[1] + rng.uniform(-1.0, 4.0, 40)        # at and past the mesh's end
    t = rng.normal(size=(600, 3))
    t[300:, 1] *= 8.0                                     # half of them mostly along the valleys
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    gap = rng.uniform(0.0, 25.0, 600)
    kw = dict(step=0.5, threshold=CURV.threshold, max_gap=20.0)
    got = q.steps(x, t, gap, **kw)
    want = _numpy_steps(q, x, t, gap, **kw)
    for g, w in zip(got, want):
        if g.dtype == bool:
            np.testing.assert_array_equal(g, w)
        else:
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-9)
    iv, stop = want[2], want[3]
    # the cases the comparison is meant to cover all occur
    assert 50 < iv.sum() < 550 and 10 < stop.sum() < 590 and (stop & iv).any() and (~stop & ~iv).any()
    # one row at a time gives the same bits (a row's step does not depend on the others)
    one = [q.steps(x[i:i + 1], t[i:i + 1], gap[i:i + 1], **kw) for i in range(0, 600, 37)]
    for k, out in enumerate(got):
        np.testing.assert_array_equal(np.concatenate([o[k] for o in one]), out[::37])


def _python_trace_valleys(q, seeds, t0, *, threshold, step, max_gap, max_length, taken_points, ids):
    """The tracer's loop as NumPy and k-d trees ran it before it was compiled (a4e59c2 and
    before, the round's points in one tree): the oracle of :func:`trace_valleys`."""
    from scipy.spatial import cKDTree

    from usdhair.stages.grooves import MERGE

    n = len(seeds)
    x = seeds.copy()
    t = t0 / np.maximum(np.linalg.norm(t0, axis=1, keepdims=True), 1e-12)
    paths = [[p] for p in seeds]
    last_good = np.ones(n, dtype=np.int64)
    valley_steps = np.zeros(n, dtype=np.int64)
    gap = np.zeros(n)
    active = np.ones(n, dtype=bool)
    taken = cKDTree(taken_points) if len(taken_points) else None
    round_p, round_o = [seeds], [np.arange(n)]
    for it in range(int(max_length / step)):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        y, new_t, in_valley, stop, gap[idx] = q.steps(x[idx], t[idx], gap[idx], step=step, threshold=threshold,
                                                      max_gap=max_gap)
        merged = np.zeros(len(idx), dtype=bool)
        if taken is not None:
            merged = np.isfinite(taken.query(y, distance_upper_bound=MERGE)[0]) & ~stop
        if it > 3:
            pts, own_all = np.concatenate(round_p), np.concatenate(round_o)
            d, i = cKDTree(pts).query(y, k=4, distance_upper_bound=MERGE)
            own = np.where(np.isfinite(d), own_all[np.minimum(i, len(own_all) - 1)], -1)
            other = np.isfinite(d) & (own != idx[:, None]) & (ids[own] != ids[idx][:, None])
            merged |= other.any(axis=1) & ~stop
        stop |= merged
        grow = ~stop | merged
        for k in np.flatnonzero(grow):
            paths[idx[k]].append(y[k])
        round_p.append(y[grow])
        round_o.append(idx[grow])
        good = idx[(~stop & in_valley) | merged]
        last_good[good] = [len(paths[g]) for g in good]
        valley_steps[idx[~stop & in_valley]] += 1
        x[idx[~stop]] = y[~stop]
        t[idx[~stop]] = new_t[~stop]
        active[idx[stop]] = False
    return [np.array(paths[k][:max(last_good[k], 1)]) for k in range(n)], valley_steps * step


@pytest.mark.parametrize("surface", ["grooved", "curly", "long"])
def test_the_compiled_round_is_the_numpy_round(surface, grooved):
    """:func:`trace_valleys` (one compiled loop over the steps, point hashes for the merges)
    against the NumPy loop it replaced, on a round with traces that merge into a valley of a
    round before, into each other (seeds on one valley, and across), run out of valley, leave
    the mesh and turn: the same points within 1e-9 mm, the same valley lengths. On 300 mm
    grooves the round's points outgrow their first hash and the traces their first rows."""
    from usdhair.stages.grooves import SurfaceQuery, _Taken, trace_valleys

    if surface == "grooved":
        pts, _, curv, _ = grooved
    elif surface == "long":
        pts, tris = wavy(LAM, AMP, step=0.5, half=(2.5 * LAM, 150.0))
        curv = vertex_curvature(pts, tris, CURV, outward=UP)
    else:
        lam, curl, period = 6.0, 5.0, 25.0
        gx, gy = np.arange(-15.0, 15.01, 0.5), np.arange(-50.0, 50.01, 0.5)
        X, Y = np.meshgrid(gx, gy, indexing="ij")
        phase = (X - curl * np.sin(2 * np.pi * Y / period)).ravel()
        pts = np.stack([X.ravel(), Y.ravel(), -0.8 * np.cos(2 * np.pi * phase / lam)], 1)
        qd = grid_quads(*X.shape)
        curv = vertex_curvature(pts, np.concatenate([qd[:, [0, 1, 2]], qd[:, [0, 2, 3]]]), CURV, outward=UP)
    q = SurfaceQuery(curv, threshold=CURV.threshold)
    if surface == "curly":
        # a curl lowers the coherence: the trust is partial at some of the vertices
        assert 0.01 < np.mean(q.trust < 1.0) < 0.9
    rng = np.random.default_rng(5)
    seeds = curv.points[rng.choice(np.flatnonzero(curv.k_min < CURV.threshold), 14, replace=False)]
    seeds = np.concatenate([seeds, seeds[:4] + [0.0, 7.0, 0.0]])          # pairs on one valley
    d = q.along[np.argmin(np.linalg.norm(curv.points[None] - seeds[:, None], axis=2), axis=1)]
    d[::5] = rng.normal(size=(len(d[::5]), 3))                            # some across the grooves
    both, dirs = np.concatenate([seeds, seeds]), np.concatenate([d, -d])
    ids = np.tile(np.arange(len(seeds)), 2)
    # a valley traced in a round before, along x = 0
    prior = np.stack([np.zeros(81), np.linspace(-20.0, 20.0, 81), np.full(81, -0.6)], 1)
    taken = _Taken()
    taken.add(prior)
    taken.rebuild()
    kw = dict(threshold=CURV.threshold, step=0.75, max_gap=20.0, max_length=600.0)
    got, got_len = trace_valleys(q, both, dirs, taken=taken, ids=ids, **kw)
    want, want_len = _python_trace_valleys(q, both, dirs, taken_points=prior, ids=ids, **kw)
    assert [len(g) for g in got] == [len(w) for w in want]
    np.testing.assert_allclose(np.concatenate(got), np.concatenate(want), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(got_len, want_len)
    # the round had long traces, short ones, and merges
    lengths = np.array([len(w) for w in want])
    assert (lengths > 20).sum() >= 4 and (want_len < 5.0).sum() >= 2
    assert len(np.unique(lengths)) > 6
    if surface == "long":
        assert lengths.max() > 128 and lengths.sum() > 1024    # the rows doubled twice, the hash once

    def merged_into(k):
        end = want[k][-1]
        others = [w for j, w in enumerate(want) if ids[j] != ids[k]] + [prior]
        return min(np.linalg.norm(o - end, axis=1).min() for o in others) < 1.2
    assert sum(merged_into(k) for k in range(len(want))) >= 3


def test_traces_stay_in_narrow_curly_grooves_of_uneven_depth():
    """Valleys 6 mm apart, alternately 0.4 and 1.2 mm deep, curling 5 mm to either side every
    25 mm (in the plane): the base normal's disc takes in more of the deeper neighbour than of
    the shallower one, and tilts; before the snap took the tilt out, a third of the guide
    points lay more than 1 mm off their valley (0.69 within 1 mm, 0.60 within 0.5 mm)."""
    lam, amp, curl, period = 6.0, 0.8, 5.0, 25.0
    half = (2.5 * lam, 50.0)
    x, y = np.arange(-half[0], half[0] + 1e-9, 0.5), np.arange(-half[1], half[1] + 1e-9, 0.5)
    X, Y = np.meshgrid(x, y, indexing="ij")
    phase = (X - curl * np.sin(2 * np.pi * Y / period)).ravel()
    depth = amp * (1.0 + 0.5 * np.cos(np.pi * phase / lam))
    pts = np.stack([X.ravel(), Y.ravel(), -depth * np.cos(2 * np.pi * phase / lam)], 1)
    q = grid_quads(*X.shape)
    tris = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    curv = vertex_curvature(pts, tris, CURV, outward=UP)
    guides = groove_guides(pts, tris, curv, GuidesParams(), threshold=CURV.threshold)
    p = np.concatenate(guides.curves)
    p = p[np.abs(p[:, 1]) < half[1] - 2.0]
    off = np.abs(valley_offset(p[:, 0] - curl * np.sin(2 * np.pi * p[:, 1] / period), lam))
    assert len(guides) >= 10
    assert np.mean(off < 1.0) >= 0.85 and np.mean(off < 0.5) >= 0.8


def _interrupted(length: float) -> tuple[np.ndarray, np.ndarray]:
    """The grooved plane 120 mm long, its grooves fading out over 2 mm, flat for ``length`` mm
    about y = 0, and back."""
    pts, tris = wavy(LAM, AMP, step=0.5, half=(2.5 * LAM, 60.0))
    pts = pts.copy()
    pts[:, 2] *= np.clip((np.abs(pts[:, 1]) - length / 2) / 2.0, 0.0, 1.0)
    return pts, tris


def _bridged(length: float, gap: float) -> bool:
    """Whether a guide along the middle valley (x = 0) runs across the interruption."""
    pts, tris = _interrupted(length)
    curv = vertex_curvature(pts, tris, CURV, outward=UP)
    guides = groove_guides(pts, tris, curv, GuidesParams(groove_gap=gap), threshold=CURV.threshold)
    mid = [c for c in guides.curves if abs(np.mean(c[:, 0])) < 1.0]
    assert mid, "no guide along the middle valley"
    return any(c[:, 1].min() < -length / 2 - 1.0 and c[:, 1].max() > length / 2 + 1.0 for c in mid)


def test_a_fade_shorter_than_the_gap_is_bridged_a_longer_one_is_not():
    """``guides.groove_gap`` on an interrupted groove: 8 mm of flat surface (with its fades)
    within the 12 mm default is bridged into one guide; 24 mm is not, at 12 or 20 mm."""
    assert GuidesParams().groove_gap == 12.0
    assert _bridged(8.0, 12.0)
    assert not _bridged(24.0, 12.0) and not _bridged(24.0, 20.0)


@pytest.mark.xfail(strict=True, reason="library: where the groove dies out, the trace's last valley steps veer "
                   "(0.4 mm over 2 mm), and the bridge, straight on along the last step, comes out 2.5 mm to "
                   "the side of its groove, on the wall, and never catches it again")
def test_a_14_mm_fade_is_bridged_by_a_20_mm_gap():
    assert _bridged(14.0, 20.0)


def _oblique_interruption(gap: float, slope: float = 0.5, fade: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """The grooved plane (valleys along y at x = kλ, 120 mm long) with every groove dying out
    over ``fade`` mm (a smoothstep) into a flat band ``gap`` mm wide whose edges run
    obliquely, y = slope x ± gap / 2, and coming back: each groove ends in a cap cut at an
    angle to it."""
    x, y = np.arange(-20.0, 20.01, 0.5), np.arange(-60.0, 60.01, 0.5)
    X, Y = np.meshgrid(x, y, indexing="ij")
    f = np.clip((np.abs(Y - slope * X) - gap / 2) / fade, 0.0, 1.0)
    z = -AMP * np.cos(2 * np.pi * X / LAM) * f * f * (3.0 - 2.0 * f)
    q = grid_quads(*X.shape)
    return np.stack([X.ravel(), Y.ravel(), z.ravel()], 1), np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])


def test_a_trace_goes_straight_on_through_a_groove_cap_cut_at_an_angle():
    """Where a groove dies out at an angle, the cap's rim votes across the groove and the line
    field turns (its coherence drops well under the groove's own); a trace that took the
    line there veered towards the next wall and stopped short of the groove beyond (two
    guides, one 2 mm off its valley, before the trust). Now the trace trusts the line by its
    coherence: the middle valley's guide crosses the interruption, within 1.5 mm of it."""
    from usdhair.stages.grooves import SurfaceQuery

    gap, slope = 6.0, 0.5
    pts, tris = _oblique_interruption(gap, slope)
    curv = vertex_curvature(pts, tris, CURV, outward=UP)
    q = SurfaceQuery(curv, threshold=CURV.threshold)
    valley = np.abs(pts[:, 0]) < 0.3
    band = np.abs(pts[:, 1] - slope * pts[:, 0])
    assert np.all(q.trust[valley & (band > gap / 2 + 10.0) & (np.abs(pts[:, 1]) < 50.0)] == 1.0)
    assert q.trust[valley & (band > gap / 2) & (band < gap / 2 + 3.0)].min() == 0.0
    guides = groove_guides(pts, tris, curv, GuidesParams(), threshold=CURV.threshold)
    mid = [c for c in guides.curves if abs(np.median(c[:, 0])) < 2.0]
    assert len(mid) == 1
    c = mid[0]
    assert c[:, 1].min() < -gap / 2 - 20.0 and c[:, 1].max() > gap / 2 + 20.0
    assert np.abs(c[:, 0]).max() < 1.5
