"""The groom preview's strands, on heads whose answers are known.

* A flat head (a box, the scalp a strip of its top) under a flat open sculpt: two parallel
  straight guides give strands that lie between them, parallel to them, each a translate of
  the guides' common shape, weighted towards the nearer guide.
* The same head parted along a line: a strand rooted just beside the part, nearer to a guide
  of the other side than to any of its own, takes only its own side's guides and never
  crosses the part.
* A sphere head under a cap: strands grown from guides that hug the head and run past the
  cap's edge keep every point but the root out of the head (checked by the sphere
  polyhedron's face planes, and at the clearance by the exact mesh), inside the hair volume
  as the zoo measures it, and end at the cap's edge.
* The same seed gives the same strands; another seed other roots.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from usdhair.curves import length
from usdhair.evaluate import part_crossings, stray_distances
from usdhair.guides import Guides
from usdhair.params import ParamError, StrandsParams
from usdhair.stages.flowfield import FlowField
from usdhair.stages.scalp import Scalp
from usdhair.stages.strands import (CLEARANCE, EXTEND_STEP, INSET, UNDER, SculptSurface, grow_strands, guide_weights,
                                    resample_rows, rotations)
from usdhair.strands import Strands

from ..stagekit import polar
from .conftest import R, flared_hair, head_sdf, inside_convex

UP = np.array([0.0, 0.0, 1.0])
SHEET_Z = 10.0  # the flat sculpt's height over the flat head's top (z = 0)
STILL = dict(jitter=0.0, length_jitter=0.0, fill=0.0, extend=0.0)  # strands exactly as their guides say


def grid_sheet(x: tuple[float, float], y: tuple[float, float], z: float, step: float = 2.0):
    """An open sheet of triangles at height z, its normal +z (away from a head below it)."""
    xs, ys = np.arange(x[0], x[1] + 1e-9, step), np.arange(y[0], y[1] + 1e-9, step)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), np.full(X.size, z)], axis=1)
    g = np.arange(X.size).reshape(X.shape)
    a, b, c, d = g[:-1, :-1].ravel(), g[1:, :-1].ravel(), g[1:, 1:].ravel(), g[:-1, 1:].ravel()
    return pts, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def uniform_flow(direction, lo, hi, voxel: float = 3.0) -> FlowField:
    ijk = np.stack(np.meshgrid(*[np.arange(int(np.floor(a / voxel)), int(np.ceil(b / voxel)) + 1)
                                 for a, b in zip(lo, hi)], indexing="ij"), -1).reshape(-1, 3)
    d = np.asarray(direction, dtype=np.float64) / np.linalg.norm(direction)
    return FlowField(voxel, ijk, np.repeat(d[None], len(ijk), axis=0), np.zeros(len(ijk), dtype=bool))


@pytest.fixture(scope="module")
def flat():
    """A 140 x 80 x 30 mm box head, its top at z = 0, under a flat sheet at SHEET_Z."""
    box = trimesh.creation.box(extents=(140.0, 80.0, 30.0))
    v, f = trimesh.remesh.subdivide_to_size(box.vertices + [50.0, 0.0, -15.0], box.faces, max_edge=2.5)
    sdf = head_sdf(np.asarray(v), np.asarray(f, dtype=np.int64))
    sheet = grid_sheet((-20.0, 150.0), (-40.0, 40.0), SHEET_Z)
    return sdf, SculptSurface(*sheet, sdf=sdf), uniform_flow((1, 0, 0), (-20, -40, -5), (120, 40, 15))


def strip_scalp(sdf, x, y) -> Scalp:
    c = sdf.points[sdf.triangles[:sdf.own_triangles]].mean(axis=1)
    mask = (np.abs(c[:, 2]) < 1e-6) & (c[:, 0] > x[0]) & (c[:, 0] < x[1]) & (c[:, 1] > y[0]) & (c[:, 1] < y[1])
    return Scalp.build(sdf, mask, 2.0)


def straight(root, tip, n: int = 40) -> np.ndarray:
    return np.asarray(root, dtype=float) + np.linspace(0.0, 1.0, n)[:, None] * (np.subtract(tip, root))


def test_two_parallel_guides_give_parallel_strands_between_them(flat):
    sdf, surface, flow = flat
    scalp = strip_scalp(sdf, (0.0, 20.0), (-10.0, 10.0))
    shape = np.array([100.0, 0.0, 6.0])  # both guides: a straight rise from the scalp into the layer
    guides = Guides.make([straight((0, -10, 0), np.array([0, -10, 0]) + shape),
                          straight((0, 10, 0), np.array([0, 10, 0]) + shape)], "groove")
    p = StrandsParams(count=400, neighbours=4, **STILL)
    strands, summary = grow_strands(guides, sdf=sdf, scalp=scalp, flow=flow, surface=surface, params=p, gravity=-UP)
    assert len(strands) == summary["count"] == 400 and summary["flow_steps_share"] == 0.0
    pts = strands.points.reshape(len(strands), -1, 3)
    roots = pts[:, 0]
    # between the guides, and each strand the guides' shape moved to its root (in front of the
    # scalp strip's roots: y within the guides' span all along)
    assert np.all(np.abs(pts[..., 1]) <= 10.0 + 1e-9)
    t = np.linspace(0.0, 1.0, p.point_count)
    want = roots[:, None, :] + t[None, :, None] * shape
    # but for the clearance kept from the head: the first step, which leaves the scalp, is
    # lifted to it, and the rest of the strand with it
    want[:, 1:, 2] += CLEARANCE - t[1] * shape[2]
    np.testing.assert_allclose(pts, want, atol=1e-6)
    # two guides, k = 4: two slots unused; the nearer guide weighs more
    assert strands.k == 4 and np.all(strands.guide_indices[:, 2:] == -1) and np.all(strands.guide_weights[:, 2:] == 0)
    np.testing.assert_allclose(strands.guide_weights.sum(axis=1), 1.0, atol=1e-12)
    w_plus = np.where(strands.guide_indices == 1, strands.guide_weights, 0.0).sum(axis=1)
    assert np.all((w_plus > 0.5) == (roots[:, 1] > 0))
    # Franke-Little, with R beyond the farther guide when there is no (k+1)-th
    d = np.linalg.norm(roots[:, None, :] - guides.roots[None], axis=2)
    big = 1.5 * d.max(axis=1, keepdims=True) + 1.0
    f = ((big - d) / (big * d)) ** 2
    np.testing.assert_allclose(w_plus, f[:, 1] / f.sum(axis=1), rtol=1e-9)
    # the roots are blue noise on the strip: no two closer than the spacing, the strip covered
    d = np.linalg.norm(roots[:, None] - roots[None], axis=2) + np.eye(len(roots)) * 1e9
    assert d.min() >= summary["spacing_mm"] - 1e-9
    assert np.all(np.sort(d, axis=1)[:, 0] < 3.0 * summary["spacing_mm"])


def test_a_strand_next_to_the_part_takes_only_its_own_sides_guides(flat):
    sdf, surface, _ = flat
    scalp = strip_scalp(sdf, (0.0, 40.0), (-8.0, 8.0))
    # the part runs along x at y = 0 on the sculpt; hair falls away from it on both sides
    part = np.stack([np.linspace(-10.0, 60.0, 71), np.zeros(71), np.full(71, SHEET_Z)], axis=1)
    plus = [straight((x, 6.0, 0), (x, 38.0, 6.0)) for x in (0.0, 20.0, 40.0)]
    minus = [straight((x, -1.0, 0), (x, -38.0, 6.0)) for x in (10.0, 30.0)]  # 1 mm from the part
    guides = Guides.make(plus + minus, "groove", region=[1, 1, 1, -1, -1])
    flow = uniform_flow((0, 1, 0), (-20, -40, -5), (120, 40, 15))
    p = StrandsParams(count=600, neighbours=3, **STILL)
    strands, summary = grow_strands(guides, sdf=sdf, scalp=scalp, flow=flow, surface=surface, params=p, gravity=-UP,
                                    parting_points=part)
    roots, side = strands.roots, strands.side
    np.testing.assert_array_equal(side, np.where(roots[:, 1] >= 0, 1, -1))
    idx, w = strands.guide_indices, strands.guide_weights
    own = np.where(side[:, None] > 0, idx <= 2, idx >= 3) & (idx >= 0)
    assert np.all(own | (w == 0)) and np.all(own[:, 0])
    # a strand rooted 1 mm on the + side is nearer to a - guide's root than to any + guide's...
    near = np.flatnonzero((side > 0) & (roots[:, 1] < 1.5) & (np.abs(roots[:, 0] - 10.0) < 3.0))
    assert len(near)
    nearest = np.argmin(np.linalg.norm(roots[near, None] - guides.roots[None], axis=2), axis=1)
    assert np.all(nearest >= 3)
    # ... yet it follows the + side, and no strand crosses the part
    pts = strands.points.reshape(len(strands), -1, 3)
    assert np.all(pts[near, -1, 1] > 20.0)
    assert np.all(np.sign(pts[..., 1]) * side[:, None] >= 0)
    assert not part_crossings(pts, part, -UP, inset=0.0).any()
    # the same strands without the part do follow the nearer guide across it
    free, _ = grow_strands(guides, sdf=sdf, scalp=scalp, flow=flow, surface=surface, params=p, gravity=-UP)
    crossed = free.points.reshape(len(free), -1, 3)[near, -1, 1] < 0
    assert crossed.any()
    # and where a side's own guides lead across the part, its strands stop at it
    across = Guides.make([straight((x, 6.0, 0), (x, -38.0, 6.0)) for x in (0.0, 20.0, 40.0)] + minus, "groove",
                         region=[1, 1, 1, -1, -1])
    stopped, summary = grow_strands(across, sdf=sdf, scalp=scalp, flow=flow, surface=surface, params=p, gravity=-UP,
                                    parting_points=part)
    pts = stopped.points.reshape(len(stopped), -1, 3)
    assert summary["part_blocked_steps"] > 0
    assert np.all(np.sign(pts[..., 1]) * stopped.side[:, None] >= 0)
    assert not part_crossings(pts, part, -UP, inset=0.0).any()


def test_strands_grown_on_several_cores_are_those_grown_on_one(flat, monkeypatch):
    """The growth splits the strands into slabs, one a thread, each with a memo of its own:
    the strands, their order and the stage's counts are those of one slab, bit for bit (here
    with the part stopping steps, clumping and jitter, so that every per-strand array is
    split)."""
    import usdhair.stages.strands as stage

    sdf, surface, _ = flat
    scalp = strip_scalp(sdf, (0.0, 40.0), (-8.0, 8.0))
    part = np.stack([np.linspace(-10.0, 60.0, 71), np.zeros(71), np.full(71, SHEET_Z)], axis=1)
    guides = Guides.make([straight((x, 6.0, 0), (x, -38.0, 6.0)) for x in (0.0, 20.0, 40.0)]
                         + [straight((x, -1.0, 0), (x, -38.0, 6.0)) for x in (10.0, 30.0)], "groove",
                         region=[1, 1, 1, -1, -1])
    kw = dict(sdf=sdf, scalp=scalp, flow=uniform_flow((0, 1, 0), (-20, -40, -5), (120, 40, 15)), gravity=-UP,
              parting_points=part, params=StrandsParams(count=900, neighbours=3, clump=0.3, jitter=1.0))
    monkeypatch.setattr(stage, "core_slices", lambda n, least: [slice(0, n)])
    one, one_summary = grow_strands(guides, surface=surface.with_own_memo(), **kw)
    monkeypatch.setattr(stage, "core_slices", lambda n, least: [slice(0, n // 3), slice(n // 3, n // 2), slice(n // 2, n)])
    three, three_summary = grow_strands(guides, surface=surface.with_own_memo(), **kw)
    assert one_summary["part_blocked_steps"] > 0 and one_summary == three_summary
    for name in ("points", "counts", "guide_indices", "guide_weights", "side", "root_triangle"):
        np.testing.assert_array_equal(getattr(one, name), getattr(three, name), err_msg=name)


def test_the_same_seed_gives_the_same_strands(flat):
    sdf, surface, flow = flat
    scalp = strip_scalp(sdf, (0.0, 20.0), (-10.0, 10.0))
    guides = Guides.make([straight((0, y, 0), (100, y, 6)) for y in (-10.0, 10.0)], "groove")
    kw = dict(sdf=sdf, scalp=scalp, flow=flow, gravity=-UP)
    p = StrandsParams(count=300, jitter=2.0, length_jitter=0.3, clump=0.4)
    a, _ = grow_strands(guides, surface=surface, params=p, **kw)
    # a fresh sculpt memo, filled in another order, answers alike
    b, _ = grow_strands(guides, surface=SculptSurface(*grid_sheet((-20.0, 150.0), (-40.0, 40.0), SHEET_Z), sdf=sdf),
                        params=p, **kw)
    for name in ("points", "counts", "guide_indices", "guide_weights", "side", "root_triangle"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    c, _ = grow_strands(guides, surface=surface, params=StrandsParams(count=300, seed=1, jitter=2.0, extend=20.0), **kw)
    assert len(c) == 300 and not np.isin(c.roots[:, 0], a.roots[:, 0]).any()
    # lengths vary by up to length_jitter, give or take the drift (up to 2 mm along the head,
    # forwards or back) and the lift to the sculpt (a few tenths); clumping, which pulls
    # strands towards their guide's points, is off. Every strand went on past its guides'
    # tips by the whole of strands.extend, 20 mm (the sheet runs on to x = 150, the flow
    # along +x), and is then shortened
    lengths, full = c.lengths(), np.linalg.norm([100, 0, 6]) + 20.0
    assert lengths.max() <= 1.03 * full and lengths.min() >= 0.9 * full - 2.0
    assert np.ptp(lengths) > 0.05 * full
    tips = c.points.reshape(len(c), -1, 3)[:, -1]
    drift = np.abs(tips[:, 1] - c.roots[:, 1])
    assert 0.5 < drift.max() <= 2.0 + 1e-9


def test_strands_go_on_along_the_flow_past_their_guides_tips_to_the_sculpts_edge(flat):
    """Guides that end inside the hair (at x = 100 under a sheet that runs on): the strands go
    on along the flow by ``extend``, end at the sheet's edge where it comes first (at most
    FAR past it, where the sculpt's query says past it), and not at all where the flow turns
    back."""
    sdf, _, flow = flat
    scalp = strip_scalp(sdf, (0.0, 20.0), (-10.0, 10.0))
    guides = Guides.make([straight((0, y, 0), (100, y, 6)) for y in (-10.0, 10.0)], "groove")
    kw = dict(sdf=sdf, scalp=scalp, gravity=-UP)

    def grown(surface, flow, extend):
        s, summary = grow_strands(guides, surface=surface, flow=flow,
                                  params=StrandsParams(count=200, **{**STILL, "extend": extend}), **kw)
        return s.points.reshape(len(s), -1, 3), s.roots, summary

    long_sheet = SculptSurface(*grid_sheet((-20.0, 150.0), (-40.0, 40.0), SHEET_Z), sdf=sdf)
    still, roots, _ = grown(long_sheet, flow, 0.0)
    np.testing.assert_allclose(still[:, -1, 0] - roots[:, 0], 100.0, atol=1e-6)
    on, roots, summary = grown(long_sheet, flow, 30.0)
    assert summary["extended"] == len(on)
    # 30 mm further along +x at the height of the guides' tips, always forwards
    np.testing.assert_allclose(on[:, -1, 0] - roots[:, 0], 130.0, atol=1e-6)
    np.testing.assert_allclose(on[:, -1, 2], still[:, -1, 2], atol=1e-9)
    assert np.all(np.diff(on[..., 0], axis=1) > 0)
    # the sheet ends at x = 110: so do the strands, the tips within 45° past its edge (the
    # sculpt query's cone of "under it", acos(UNDER)) and within one step of it
    sheet = grid_sheet((-20.0, 110.0), (-40.0, 40.0), SHEET_Z)
    edge, roots, _ = grown(SculptSurface(*sheet, sdf=sdf), flow, 30.0)
    tips = edge[:, -1]
    depth = SHEET_Z - tips[:, 2]
    assert np.all(tips[:, 0] <= 110.0 + depth * np.tan(np.arccos(UNDER)) + 1e-6)
    assert np.all(tips[:, 0] >= np.minimum(110.0, roots[:, 0] + 130.0) - EXTEND_STEP)
    assert np.all(stray_distances(edge[:, 1:].reshape(-1, 3), *sheet, sdf.points, sdf.triangles) == 0.0)
    # where the flow turns back past x = 100 (a curl's underside), the strands end with their guides
    back = uniform_flow((1, 0, 0), (-20, -40, -5), (120, 40, 15))
    back.directions[back.index[:, 0] * back.voxel_size > 101.0] *= -1.0
    turned, roots, summary = grown(long_sheet, back, 30.0)
    assert summary["extended"] < len(turned)
    assert np.all(turned[:, -1, 0] - roots[:, 0] <= 100.0 + 2 * EXTEND_STEP)


# ---------------------------------------------------------------------------- a sphere head
CAP_Y = 45.0     # the scalp: triangles of the head above this height
HAIR_R = 92.0    # the sculpt: a sphere cap of this radius ...
HAIR_Y = 30.0    # ... above this height
GUIDE_R = 81.5   # guides hug the head, 1.5 mm over it


def meridian(phi: float, theta0: float, theta1: float, n: int = 80, radius: float = GUIDE_R) -> np.ndarray:
    """A guide from the scalp (radius R) rising to ``radius``, along the meridian at azimuth
    phi from polar angle theta0 down to theta1 (y up)."""
    th = np.linspace(theta0, theta1, n)
    r = R + (radius - R) * np.minimum(1.0, (th - theta0) / 0.1)
    return polar(th, r, phi)


@pytest.fixture(scope="module")
def sphere(ball):
    pts, tris, sdf = ball
    scalp = Scalp.build(sdf, pts[tris].mean(axis=1)[:, 1] > CAP_Y, 4.0)
    ico = trimesh.creation.icosphere(subdivisions=5, radius=HAIR_R)
    cap = np.asarray(ico.vertices), np.asarray(ico.faces)[ico.triangles_center[:, 1] > HAIR_Y]
    surface = SculptSurface(*cap, sdf=sdf)
    # the flow down the meridians, as the guides go
    ijk = np.stack(np.meshgrid(*[np.arange(-34, 35)] * 3, indexing="ij"), -1).reshape(-1, 3)
    c = ijk * 3.0
    rho = np.maximum(np.hypot(c[:, 0], c[:, 2]), 1e-9)
    r = np.maximum(np.linalg.norm(c, axis=1), 1e-9)
    d = np.stack([c[:, 1] / r * c[:, 0] / rho, -rho / r, c[:, 1] / r * c[:, 2] / rho], axis=1)
    flow = FlowField(3.0, ijk, d, np.zeros(len(ijk), dtype=bool))
    return sdf, scalp, surface, flow, cap, (pts, tris)


def test_strands_stay_out_of_the_head_in_the_hair_and_end_at_the_sculpts_edge(sphere):
    sdf, scalp, surface, flow, cap, head = sphere
    guides = Guides.make([meridian(phi, 0.05 + 0.3 * (k % 3) / 2, 1.45)
                          for k, phi in enumerate(np.linspace(0, 2 * np.pi, 24, endpoint=False))], "groove")
    p = StrandsParams(count=1500, jitter=3.0)
    strands, summary = grow_strands(guides, sdf=sdf, scalp=scalp, flow=flow, surface=surface, params=p,
                                    gravity=np.array([0.0, -1.0, 0.0]))
    assert len(strands) >= 0.99 * p.count
    pts = strands.points.reshape(len(strands), -1, 3)
    body = pts[:, 1:].reshape(-1, 3)
    # no point but the root in the head, and none nearer to it than the clearance (which the
    # level set keeps: on this sphere it is within a few hundredths of a mm of the exact mesh)
    r = np.linalg.norm(body, axis=1)
    assert not inside_convex(body[r < R], sdf).any()  # the polyhedron is inside its sphere
    d, _ = sdf.exact_distance(body)
    assert d.min() >= CLEARANCE - 0.05
    assert np.mean(d < CLEARANCE + 0.05) > 0.01  # ... and does hold some strands there
    # the roots on the scalp
    assert scalp.distance(strands.roots).max() < 1e-6
    # in the hair layer: under the cap (by the inset) and over the head
    assert r.max() <= HAIR_R - INSET + 0.05 and r.min() > R
    # the guides run on below the cap's edge, and far below it for strands rooted low (their
    # guides' roots are near the crown): the strands end at the edge, every point in the hair
    # volume as the zoo measures it, and none longer than the longest guide
    assert summary["ended_early"] > 0.5 * len(strands)
    assert np.all(stray_distances(body, *cap, *head) == 0.0)
    assert strands.lengths().max() <= max(length(c) for c in guides.curves) + 1e-6


def test_strands_going_on_past_their_guides_stay_in_a_closed_hair_not_in_the_gap_under_it(sphere):
    """A closed hair volume whose inner surface flares away from the head below 40° from the
    crown (``flared_hair``); guides 8 mm over the head end by 33°. Strands going on down the
    meridians at that height would pass through the inner surface into the gap between it
    and the head (at about 50°, where it is 8 mm off the head): they end at it instead, every
    point they grew past their guides inside the hair, and they do go on first. (Each strand
    follows its nearest guide alone: guides that diverge near the crown would send strands
    along the flow there, under the hair.)"""
    from usdhair.evaluate import winding

    sdf, _, _, flow, _, _ = sphere
    hp, ht = flared_hair(0.0)
    scalp = Scalp.build(sdf, sdf.points[sdf.triangles[:sdf.own_triangles]].mean(axis=1)[:, 1] > R * np.cos(0.25),
                        4.0)
    guides = Guides.make([meridian(phi, 0.02 + 0.1 * (k % 3), 0.37 + 0.1 * (k % 3), radius=R + 8.0)
                          for k, phi in enumerate(np.linspace(0, 2 * np.pi, 24, endpoint=False))], "groove")

    def past_tips(extend):
        s, summary = grow_strands(guides, sdf=sdf, scalp=scalp, flow=flow, surface=SculptSurface(hp, ht, sdf=sdf),
                                  params=StrandsParams(count=400, neighbours=1, **{**STILL, "extend": extend}),
                                  gravity=np.array([0.0, -1.0, 0.0]))
        pts = s.points.reshape(len(s), -1, 3)
        polar = np.degrees(np.arccos(pts[..., 1] / np.linalg.norm(pts, axis=2)))
        return pts[polar > 40.0], polar.max(axis=1), summary
    _, still, _ = past_tips(0.0)
    beyond, reach, summary = past_tips(40.0)
    assert still.max() < 40.0 and summary["extended"] > 0.9 * len(reach)
    assert np.median(reach) > 44.0 and reach.max() < 52.0
    assert np.all(winding(hp, ht, beyond) >= 0.5)


def test_weights_rotations_and_resampling():
    # Franke-Little weights: a strand at a guide's root is that guide; the k+1-th gets 0
    g = np.array([[0.0, 0, 0], [10, 0, 0], [0, 10, 0], [30, 30, 0]])
    idx, w = guide_weights(np.array([[0.0, 0, 0], [4, 3, 0]]), np.zeros(2, dtype=np.int64), g,
                           np.zeros(4, dtype=np.int64), 3)
    assert idx[0, 0] == 0 and w[0, 0] > 1 - 1e-9
    assert set(idx[1].tolist()) == {0, 1, 2} and np.all(w[1] > 0) and w[1, 0] == w[1].max()
    # rotations take a to b and keep lengths
    a = np.array([[0.0, 0, 1], [1, 0, 0]])
    b = np.array([[0.0, 1, 0], [1, 0, 0]])
    rot = rotations(a, b)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", rot, a), b, atol=1e-12)
    np.testing.assert_allclose(rot[1], np.eye(3), atol=1e-12)
    # rows resampled to m points along their first `used` points
    track = np.zeros((2, 5, 3))
    track[:, :, 0] = np.arange(5)
    out = resample_rows(track, np.array([5, 3]), 5)
    np.testing.assert_allclose(out[0, :, 0], np.arange(5.0))
    np.testing.assert_allclose(out[1, :, 0], np.linspace(0.0, 2.0, 5))


def test_the_record_and_the_parameters_refuse_what_is_wrong():
    pts = np.zeros((6, 3))
    with pytest.raises(ValueError, match="points has shape"):
        Strands(pts[:5], [3, 3], np.zeros((2, 4)), np.zeros((2, 4)), [0, 0], [0, 0])
    with pytest.raises(ValueError, match="guide_indices"):
        Strands(pts, [3, 3], np.zeros((2, 4)), np.zeros((2, 3)), [0, 0], [0, 0])
    s = Strands(pts, [3, 3], np.zeros((2, 4)), np.full((2, 4), 0.25), [0, 0], [0, 0])
    assert s.k == 4 and s.roots.shape == (2, 3) and s.skinprim.tolist() == [-1, -1] and not s.points.flags.writeable
    for bad, match in (({"clump": 1.5}, "clump"), ({"count": -1}, "count"), ({"point_count": 3}, "point_count"),
                       ({"tip_width": 0.2}, "tip_width"), ({"neighbours": 0}, "neighbours")):
        with pytest.raises(ParamError, match=f"strands.{match}"):
            StrandsParams(**bad)


def test_strands_that_run_into_an_opening_of_the_head_end_before_it(ball):
    """The head open at the bottom (a neck cut: its faces below y = -55 removed), guides
    down the meridians and in through the opening to 30 mm above the cut (a tail run into the
    neck, as a sculpt's may): no strand point but the root is in the opening (the open mesh's
    winding number under a half) or in the closed head (the clearance is kept by the level set,
    whose zero may stray a tenth of a millimetre from the mesh, and the exact mesh moves only
    what the level set puts within half of it), and the strands end at the opening, after
    running down the side."""
    from usdhair.geometry import MeshProximity

    pts, tris, _ = ball
    keep = pts[tris].mean(axis=1)[:, 1] > -55.0
    sdf = head_sdf(pts, tris[keep])
    assert sdf.own_triangles == int(keep.sum()) < len(sdf.triangles)  # the opening was patched
    scalp = Scalp.build(sdf, sdf.points[sdf.triangles[:sdf.own_triangles]].mean(axis=1)[:, 1] > CAP_Y, 4.0)
    ico = trimesh.creation.icosphere(subdivisions=4, radius=HAIR_R)
    surface = SculptSurface(np.asarray(ico.vertices), np.asarray(ico.faces), sdf=sdf)
    curves = []
    for phi in np.linspace(0, 2 * np.pi, 12, endpoint=False):
        down = meridian(phi, 0.2, 2.6)
        # then straight in, under the rim and up into the head through the opening
        end = np.array([0.0, -25.0, 0.0])
        curves.append(np.concatenate([down, down[-1] + np.linspace(0.0, 1.0, 40)[1:, None] * (end - down[-1])]))
    guides = Guides.make(curves, "groove")
    ijk = np.stack(np.meshgrid(*[np.arange(-34, 35)] * 3, indexing="ij"), -1).reshape(-1, 3)
    d = np.tile([0.0, -1.0, 0.0], (len(ijk), 1))
    flow = FlowField(3.0, ijk, d, np.zeros(len(ijk), dtype=bool))
    strands, summary = grow_strands(guides, sdf=sdf, scalp=scalp, flow=flow, surface=surface,
                                    params=StrandsParams(count=800, jitter=1.0), gravity=-np.array([0.0, 1.0, 0.0]))
    assert len(strands) > 700
    body = strands.points.reshape(len(strands), -1, 3)[:, 1:].reshape(-1, 3)
    own = MeshProximity(sdf.points, sdf.triangles[:sdf.own_triangles]).winding(body)
    assert own.max() < 0.5
    d, _ = sdf.exact_distance(body)
    assert d.min() > 0.5 * CLEARANCE - 0.1
    # they ran down the side to about the cut (the opening's rim is at y = -55)
    tips = strands.points.reshape(len(strands), -1, 3)[:, -1]
    assert np.median(tips[:, 1]) < -30.0


def test_points_near_an_openings_patch_are_found_exactly_through_the_cells():
    # a head whose neck is cut off (the hole closed by a fan patch) and one sliver patch
    # triangle: every point the exact distance puts within OPENING_NEAR of a patch is found,
    # and the cells keep few of the points far from the patches
    from usdhair.geometry import MeshProximity
    from usdhair.stages.strands import OPENING_NEAR, _OpeningCells, near_openings

    from ..stagekit import sphere

    pts, tris = sphere(R, 4)
    keep = pts[tris].mean(axis=1)[:, 1] > -60.0
    sdf = head_sdf(pts, tris[keep], voxel_size=1.0)
    patch = sdf.triangles[sdf.own_triangles:]
    rng = np.random.default_rng(8)
    u = rng.normal(size=(60000, 3))
    x = u / np.linalg.norm(u, axis=1, keepdims=True) * rng.uniform(R - 8.0, R + 8.0, size=(60000, 1))
    x = np.vstack([x, rng.uniform(-70, 70, size=(20000, 3)) * [1.0, 0.2, 1.0] + [0, -60.0, 0]])
    _, d, _ = MeshProximity(sdf.points, patch).query(x)
    assert (d < OPENING_NEAR).sum() > 1000
    cells = _OpeningCells(patch, sdf.points)
    kept = cells.may_be_near(x)
    assert kept[d < OPENING_NEAR].all()
    assert kept[d > cells.reach + np.sqrt(3.0) * cells.CELL].sum() == 0 and kept.mean() < 0.5
    # the whole test: exactly the points near a patch and near the closed head
    want = (d < OPENING_NEAR) & ~(sdf.near_distance(x) >= OPENING_NEAR)
    np.testing.assert_array_equal(near_openings(x, sdf), want)
    # a sliver (two long edges, a tiny area): sampled along its longest edge, not by area
    sliver = np.array([[0.0, 0.0, 0.0], [200.0, 0.0, 0.0], [100.0, 0.05, 0.0]])
    line = np.stack([np.linspace(0, 200, 2001), np.full(2001, 3.9), np.zeros(2001)], axis=1)
    assert _OpeningCells(np.array([[0, 1, 2]]), sliver).may_be_near(line).all()
