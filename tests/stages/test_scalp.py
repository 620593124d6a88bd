"""§3.8 and beyond on a sphere head: growth to the scalp (roots land on the scalp, checked by
brute-force point-triangle distances), clearance (no point but the root in the head, checked
by the sphere polyhedron's face planes), and coverage completion (traces from the bare scalp
through the hair volume)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from usdhair.curves import length, resample
from usdhair.guides import Guides
from usdhair.params import CompletionParams, ContainmentParams, RepulsionParams, ScalpParams
from usdhair.stages.clearance import clear_head
from usdhair.stages.completion import (HANG_DEPTH, HANG_END, LOOP_ARC, bare_seeds, combing_field, complete_coverage,
                                      first_loop, first_loops, trace_from_scalp)
from usdhair.stages.containment import contain_guides
from usdhair.stages.flowfield import FlowField
from usdhair.stages.scalp import SHEET_KEEP, Scalp, connect_to_scalp
from usdhair.stages.volume import HairVolume

from ..stagekit import hair_cap, polar
from ..test_geometry import brute_force
from .conftest import R, flared_hair, inside_convex

G = np.array([0.0, -1.0, 0.0])
CAP_Y = 50.0  # scalp: the sphere's triangles whose centroid is above this height
HAIR_R, HAIR_RIM = 95.0, 1.2  # the hair: stagekit's cap of this radius, to this polar angle (rad)
#: the default ends of a trace
TRACE_ENDS = {k: getattr(CompletionParams(), k) for k in ("exit_angle", "max_outward_angle", "overhang", "loop_radius")}


@pytest.fixture(scope="module")
def head(ball):
    pts, tris, sdf = ball
    cap = pts[tris].mean(axis=1)[:, 1] > CAP_Y
    scalp = Scalp.build(sdf, cap, ScalpParams().max_triangle_area)
    return sdf, cap, scalp


@pytest.fixture(scope="module")
def hair(head):
    """An open hair shell over the top of the head (oriented away from it), its combing field
    (gravity along the shell) and its volume."""
    sdf, _, _ = head
    hp, quads = hair_cap(HAIR_R, 40)
    ht = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    n = np.cross(hp[ht[:, 1]] - hp[ht[:, 0]], hp[ht[:, 2]] - hp[ht[:, 0]])
    if np.mean(np.einsum("ij,ij->i", n, hp[ht].mean(axis=1)) > 0) < 0.5:
        ht = ht[:, ::-1]
    flow = combing_field(hp, ht, G, closed=False, voxel_size=3.0, flow="falling")
    return hp, ht, flow, HairVolume(hp, ht, closed=False, head=sdf)


def scalp_triangles(sdf, cap):
    return sdf.points, sdf.triangles[cap]


def meridian_guides(offset=12.0, elevations=(1.0, 0.3, -0.5), count=12):
    """Guides ``offset`` mm off the sphere, falling along its meridians, their roots above the
    cap, beside it, and by the "cheeks"."""
    guides = []
    for phi in np.linspace(0, 2 * np.pi, count, endpoint=False):
        for elev in elevations:
            e = np.linspace(elev, elev - 0.6, 31)[:, None]
            guides.append((R + offset) * np.hstack([np.cos(e) * np.cos(phi), np.sin(e), np.cos(e) * np.sin(phi)]))
    return guides


def falling_flow(guides):
    pts = np.concatenate(guides)
    return FlowField(3.0, np.round(pts / 3.0).astype(np.int64), np.tile(G, (len(pts), 1)),
                     np.ones(len(pts), dtype=bool))


# --------------------------------------------------------------------------- scalp
def test_scalp_is_its_triangles_and_their_subdivision(head):
    sdf, cap, scalp = head
    assert scalp.triangle.sum() == cap.sum() and len(scalp.triangle) == len(sdf.triangles)
    # the point cloud lies on the scalp triangles, dense enough for 8 mm² pieces
    _, _, d, _ = brute_force(scalp.points[::7], *scalp_triangles(sdf, cap))
    assert d.max() < 1e-9
    tri = sdf.points[sdf.triangles[cap]]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    assert len(scalp.points) >= area / ScalpParams().max_triangle_area
    # distance to the scalp against brute force, above and beside it
    rng = np.random.default_rng(2)
    q = rng.normal(size=(300, 3))
    q = q / np.linalg.norm(q, axis=1, keepdims=True) * rng.uniform(60, 120, size=(300, 1))
    _, _, d, _ = brute_force(q, *scalp_triangles(sdf, cap))
    assert np.max(np.abs(scalp.distance(q) - d)) <= 1e-6


@pytest.mark.parametrize("rate", [0.15, 1.0])
def test_growth_on_a_sphere_lands_every_root_on_the_cap(head, rate):
    sdf, cap, scalp = head
    guides = meridian_guides()
    before = [g.copy() for g in guides]
    flow = falling_flow(guides)
    params = ScalpParams(rate=rate)
    rec = Guides.make(guides, "groove", group=np.arange(len(guides)))
    out, res = connect_to_scalp(rec, sdf=sdf, flow=flow, scalp=scalp, params=params, segment_length=2.0,
                                push_offset=0.2)
    for g, b in zip(rec.curves, before):
        np.testing.assert_array_equal(g, b)  # the input record is untouched
    assert res.on_scalp.all() and len(out) == len(guides)
    roots = out.roots
    # the roots are on the scalp: exact distance to its triangles (brute force)
    tri, _, d, _ = brute_force(roots, *scalp_triangles(sdf, cap))
    assert np.all(d <= params.attach_distance)
    np.testing.assert_allclose(res.root_distance, d, atol=1e-6)
    np.testing.assert_allclose(out.get("rootDistance"), d, atol=1e-6)
    assert out.get("rootOnScalp").tolist() == [1] * len(guides)
    assert out.get("group").tolist() == list(range(len(guides)))  # attributes kept in order
    # each guide kept its own path: its old root is still on it (growth was put before it)
    for g, old in zip(out.curves, guides):
        assert np.linalg.norm(g - old[0], axis=1).min() < 1.0
        np.testing.assert_allclose(g[-1], old[-1], atol=1e-9)
    cheeks = [i for i in range(len(guides)) if i % 3 == 2]
    assert res.steered[cheeks].any()  # cheek roots were steered
    np.testing.assert_array_equal(out.get("steered"), res.steered.astype(np.int64))
    assert np.all(res.grown_length[[i for i in range(len(guides)) if i % 3 == 0]] >= 12.0 - 1.0)
    for g in out.curves:
        assert np.linalg.norm(np.diff(g, axis=0), axis=1).max() <= 2.0 + 1e-6
        assert sdf.distance(g[1:]).min() > -0.5  # growth stays outside (the clearance pass does the rest)
    assert res.summary()["roots_on_scalp"] == len(guides)


def test_growth_along_s_alone_lands_on_the_closest_scalp_point_and_moves_with_the_root(head):
    """S points to the closest point of the scalp surface (the paper's grid made infinitely
    fine): grown along S alone, a root lands where a perpendicular from it meets the scalp, and
    roots 0.1 mm apart land about 0.1 mm apart. Towards the nearest of the scalp's subdivided
    vertices instead, roots landed on those vertices (up to about 2 mm off) and jumped between
    them, which the last bit of rounding could decide for a root equally far from two."""
    sdf, cap, scalp = head
    t = np.linspace(0.0, 6.0, 61)  # 0.1 mm apart, over more than one vertex spacing
    starts = np.stack([t - 3.0, np.full_like(t, R + 12.0), np.full_like(t, 7.0)], 1)
    starts *= (R + 12.0) / np.linalg.norm(starts, axis=1, keepdims=True)
    guides = [np.stack([p, p * 1.05, p * 1.1]) for p in starts]  # pointing away from the head
    out, res = connect_to_scalp(Guides.make(guides, "groove"), sdf=sdf, flow=None, scalp=scalp,
                                params=ScalpParams(rate=1.0), segment_length=0.5, push_offset=0.2)
    assert res.on_scalp.all() and not res.steered.any()
    _, foot, _, _ = brute_force(starts, *scalp_triangles(sdf, cap))
    np.testing.assert_allclose(out.roots, foot, atol=1e-3)
    gaps = np.linalg.norm(np.diff(out.roots, axis=0), axis=1)
    assert gaps.max() < 0.15, gaps.max()


def test_roots_already_on_the_scalp_stay_where_they_are(head):
    sdf, cap, scalp = head
    e = np.linspace(1.2, 0.6, 40)[:, None]
    on = (R + 0.0) * np.hstack([np.cos(e), np.sin(e), np.zeros_like(e)])
    on[1:] *= (R + 8.0) / R  # its root on the sphere, the rest of it 8 mm off
    on = resample(on, 2.0)
    out, res = connect_to_scalp(Guides.make([on], "groove"), sdf=sdf, flow=None, scalp=scalp, params=ScalpParams(),
                                segment_length=2.0, push_offset=0.2)
    np.testing.assert_array_equal(out.curves[0][0], on[0])
    assert res.grown_length[0] == 0.0 and not res.steered[0] and res.on_scalp[0]


def test_growth_keeps_each_guide_on_its_side_of_the_parting(head):
    sdf, cap, scalp = head
    # guides just either side of a part along the crown (the plane x = 0), their roots falling
    # away from it: the nearest scalp may be across the part, growth must not cross it
    guides = []
    for side in (-1.0, 1.0):
        for z in np.linspace(-30, 30, 5):
            a = np.linspace(0.0, 0.5, 20)
            x = side * (3.0 + 40.0 * a)
            y = np.sqrt(np.maximum((R + 10.0) ** 2 - x ** 2 - z ** 2, 0))
            guides.append(np.stack([x, y, np.full_like(x, z)], 1))
    plane = (np.zeros(3), np.array([1.0, 0.0, 0.0]))
    params = ScalpParams(rate=0.15)  # the paper's blend: growth carries on the way it came

    def worst(pp):
        out, res = connect_to_scalp(Guides.make(guides, "groove"), sdf=sdf, flow=None, scalp=scalp, params=params,
                                    segment_length=2.0, push_offset=0.2, parting_plane=pp)
        assert res.on_scalp.all()
        return min((np.sign(old[:, 0].mean()) * g[:, 0]).min() for g, old in zip(out.curves, guides))
    assert worst(None) < -5.0   # the paper's growth carries roots across the part
    assert worst(plane) > 0.0   # a step that would cross is put back 0.5 mm on its side


def hanging_tail(radius: float = 8.0, sides: int = 24):
    """A closed tube like a ponytail: out of the back of the crown (5 mm inside the head, along
    the head's normal at 35° behind the top) for 30 mm, round a 20 mm quarter circle, then
    hanging straight down for 90 mm, ``radius`` mm thick, its ends capped; its axis (1 mm
    samples, from the tie) and the points and outward triangles of the tube."""
    u0 = np.array([0.0, np.cos(np.radians(35.0)), -np.sin(np.radians(35.0))])
    down = np.array([0.0, -1.0, 0.0])
    a = (R - 5.0) * u0 + np.linspace(0.0, 30.0, 31)[:, None] * u0
    # the bend: from along u0 to along -y, round a centre 20 mm to its back-and-down side
    side = down - (down @ u0) * u0
    side /= np.linalg.norm(side)
    phi = np.arccos(np.clip(u0 @ down, -1.0, 1.0))
    t = np.linspace(0.0, phi, 32)[1:, None]
    centre = a[-1] + 20.0 * side
    bend = centre - 20.0 * (np.cos(t) * side - np.sin(t) * u0)
    drop = bend[-1] + np.linspace(1.0, 90.0, 90)[:, None] * down
    axis = resample(np.concatenate([a, bend, drop]), 1.0)
    tan = np.gradient(axis, axis=0)
    tan /= np.linalg.norm(tan, axis=1, keepdims=True)
    ref = np.array([1.0, 0.0, 0.0])
    e1 = np.cross(tan, ref)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(tan, e1)
    ang = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    rings = axis[:, None] + radius * (np.cos(ang)[None, :, None] * e1[:, None] + np.sin(ang)[None, :, None] * e2[:, None])
    k, m = len(axis), sides
    pts = np.concatenate([rings.reshape(-1, 3), axis[[0, -1]]])
    i, j = np.meshgrid(np.arange(k - 1), np.arange(m), indexing="ij")
    a0, a1 = (i * m + j).ravel(), (i * m + (j + 1) % m).ravel()
    b0, b1 = a0 + m, a1 + m
    tris = np.concatenate([np.stack([a0, a1, b1], 1), np.stack([a0, b1, b0], 1),
                           np.stack([np.full(m, k * m), (np.arange(m) + 1) % m, np.arange(m)], 1),
                           np.stack([np.full(m, k * m + 1), (k - 1) * m + np.arange(m), (k - 1) * m + (np.arange(m) + 1) % m], 1)])
    v = pts[tris]
    if np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() < 0:
        tris = tris[:, ::-1]
    return axis, pts, tris


def test_a_guide_whose_growth_would_leave_the_hair_grows_again_inside_it(head):
    """A guide on a tail's hanging part, rooted at its top: straight for the nearest scalp
    point its growth crosses the air between the tail and the head, and containment drops it.
    Given the hair volume, it grows again up the tail and into the tie, and containment keeps
    all of it; a guide on the tail's first part, whose straight growth stays in the hair, is
    grown as before."""
    sdf, cap, scalp = head
    axis, tp, tt = hanging_tail()
    volume = HairVolume(tp, tt, closed=True, head=sdf)
    # the flow: along the tail from the tie, in every voxel of it (3 mm)
    grid = np.unique(np.round(axis / 3.0).astype(np.int64)[:, None] + np.stack(np.meshgrid(*[np.arange(-4, 5)] * 3,
                                                                                         indexing="ij"), -1).reshape(-1, 3),
                     axis=0).reshape(-1, 3)
    d, j = cKDTree(axis).query(grid * 3.0)
    keep = d < 12.0
    tan = np.gradient(axis, axis=0)
    tan /= np.linalg.norm(tan, axis=1, keepdims=True)
    flow = FlowField(3.0, grid[keep], tan[j[keep]], np.ones(int(keep.sum()), dtype=bool))
    hanging = axis[-70:]                      # the hanging part's lower 70 mm, root at its top
    first = axis[8:30]                        # out of the tie, 3-25 mm off the head
    guides = Guides.make([hanging, first], "groove")
    kw = dict(sdf=sdf, flow=flow, scalp=scalp, params=ScalpParams(), segment_length=2.0, push_offset=0.2)
    margin = ContainmentParams().margin
    straight, res0 = connect_to_scalp(guides, **kw)
    held, res = connect_to_scalp(guides, **kw, volume=volume, margin=margin)
    assert res0.on_scalp.all() and res.on_scalp.all()
    # straight for the scalp, the hanging guide leaves the tail: containment drops it
    kept, counts = contain_guides(straight, volume, ContainmentParams())
    assert counts["dropped"] + counts["cut"] >= 1 and not np.allclose(kept.curves[0][-1], hanging[-1])
    # grown again, inside the hair: containment keeps both guides whole
    assert res.regrown.tolist() == [True, False] and res.summary()["regrown_in_hair"] == 1
    kept, counts = contain_guides(held, volume, ContainmentParams())
    assert counts == {"cut": 0, "dropped": 0, "points_removed": 0}
    # up the tail: the growth passes the bend and the tie (within the tail's radius of its axis)
    grown = held.curves[0][cKDTree(hanging).query(held.curves[0])[0] > 1.0]
    near = cKDTree(grown).query(axis[[20, 45]])[0]
    assert near.max() < 8.0, near
    # the guide that stayed in the hair is grown exactly as before
    np.testing.assert_array_equal(held.curves[1], straight.curves[1])
    assert not res.steered[0]
    # asked to (``in_hair``: containment would cut it once resampled and cleared), that one
    # too grows inside the hair; the other's growth is the one above
    both, res2 = connect_to_scalp(guides, **kw, volume=volume, margin=margin, in_hair=True)
    assert res2.regrown.tolist() == [True, True] and res2.on_scalp.all()
    np.testing.assert_array_equal(both.curves[0], held.curves[0])
    assert not np.array_equal(both.curves[1], straight.curves[1])
    np.testing.assert_array_equal(both.curves[1][-1], first[-1])      # the guide itself is kept
    along = resample(first, 0.02)
    on_guide = cKDTree(along).query(both.curves[1])[0]
    assert on_guide[-int(length(first) / 2.0):].max() < 0.01
    kept, counts = contain_guides(both, volume, ContainmentParams())
    assert counts == {"cut": 0, "dropped": 0, "points_removed": 0}


# --------------------------------------------------------------------------- clearance
def test_clearance_keeps_roots_and_clears_the_rest(head):
    sdf, cap, scalp = head
    out, _ = connect_to_scalp(Guides.make(meridian_guides(offset=3.0), "groove"), sdf=sdf, flow=None, scalp=scalp,
                              params=ScalpParams(), segment_length=2.0, push_offset=0.2)
    # sag every guide's middle into the head, as a coarse head's growth may
    sagged = []
    for g in out.curves:
        t = np.linspace(0.0, 1.0, len(g))[:, None]
        sagged.append(g * (1.0 - 0.12 * np.sin(np.pi * t)))
    rec = out.replace(curves=sagged)
    assert inside_convex(np.concatenate([g[1:] for g in sagged]), sdf).any()
    cleared, summary = clear_head(rec, sdf, RepulsionParams(), segment_length=2.0, order=6)
    assert summary["points_inside_after"] == 0 and summary["guides_moved"] > 0
    body = np.concatenate([g[1:] for g in cleared.curves])
    assert not inside_convex(body, sdf).any()                  # exactly outside the polyhedron
    assert np.linalg.norm(body, axis=1).min() >= R - 0.05       # (inscribed in the sphere)
    for g, before in zip(cleared.curves, sagged):
        np.testing.assert_array_equal(g[0], before[0])          # roots stay on the scalp
    np.testing.assert_array_equal(cleared.get("rootOnScalp"), rec.get("rootOnScalp"))
    assert cleared.get("repelled").sum() == summary["guides_moved"]


# --------------------------------------------------------------------------- completion
def test_traces_rise_into_the_hair_and_follow_it_to_its_edge(head, hair):
    sdf, cap, scalp = head
    _, _, flow, volume = hair
    seeds = bare_seeds(scalp.points, np.zeros((0, 3)), spacing=10.0, radius=10.0)
    tr = trace_from_scalp(seeds, flow=flow, sdf=sdf, volume=volume, step=2.0, max_length=400.0, min_length=20.0,
                          min_cut_length=20.0, push_offset=0.2, segment_length=2.0, **TRACE_ENDS)
    assert len(tr.guides) > 40 and len(tr.guides) + tr.dropped_short == len(seeds)
    rim = np.degrees(HAIR_RIM)
    for g, s in zip(tr.guides, tr.seeds):
        np.testing.assert_allclose(g[0], seeds[s], atol=1e-9)   # rooted at its seed, on the scalp
        assert length(g) >= 20.0 and np.linalg.norm(np.diff(g, axis=0), axis=1).max() <= 2.0 + 1e-9
        assert g[-1, 1] < g[0, 1] - 10.0                        # the combing field falls
        tip = np.degrees(np.arccos(g[-1, 1] / np.linalg.norm(g[-1])))
        assert rim - 5.0 < tip < rim + 5.0                      # it ends where the hair does
    body = np.concatenate([g[1:] for g in tr.guides])
    assert not inside_convex(body, sdf).any()
    assert volume.contains(body, margin=1.0).all()              # and stays in the hair
    assert np.linalg.norm(body, axis=1).max() <= HAIR_R + 1.0
    # a trace rises about 30 mm before it is in the hair: a shorter one is dropped
    short = trace_from_scalp(seeds[tr.seeds[:5]], flow=flow, sdf=sdf, volume=volume, step=2.0, max_length=50.0,
                             min_length=5.0, min_cut_length=5.0, push_offset=0.2, segment_length=2.0, **TRACE_ENDS)
    # 25 steps of 2 mm (each step's depth correction adds a few hundredths of a mm)
    lengths = [length(g) for g in short.guides]
    assert len(short.guides) == 5 and max(lengths) <= 50.0 * 1.01 and min(lengths) > 40.0
    for g, full in zip(short.guides, tr.guides[:5]):
        assert np.linalg.norm(full - g[-1], axis=1).min() < 1.0  # the same path, cut short


def test_traces_under_a_noisy_fine_shell_run_as_under_a_smooth_one(head, hair, monkeypatch):
    """The hair cap at 80k triangles, each vertex jittered 0.3 mm (a noisy sculpt at a million
    triangles has such triangles): its triangles' normals are noise, so every test of which way
    the shell faces read them wrong, and 104 of its 106 traces were dropped. The
    shell's normals over 2 mm of it (:meth:`MeshProximity.smooth_normals`) give the smooth
    cap's traces: as many, on the same paths."""
    from usdhair.stages import volume as volume_mod

    sdf, _, scalp = head
    _, _, flow, smooth_volume = hair
    hp, quads = hair_cap(HAIR_R, 200)
    ht = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    n = np.cross(hp[ht[:, 1]] - hp[ht[:, 0]], hp[ht[:, 2]] - hp[ht[:, 0]])
    if np.mean(np.einsum("ij,ij->i", n, hp[ht].mean(axis=1)) > 0) < 0.5:
        ht = ht[:, ::-1]
    hp = hp + np.random.default_rng(3).normal(scale=0.3, size=hp.shape)
    noisy = HairVolume(hp, ht, closed=False, head=sdf)
    seeds = bare_seeds(scalp.points, np.zeros((0, 3)), spacing=10.0, radius=10.0)

    def trace(volume):
        return trace_from_scalp(seeds, flow=flow, sdf=sdf, volume=volume, step=2.0, max_length=400.0,
                                min_length=20.0, min_cut_length=20.0, push_offset=0.2, segment_length=2.0,
                                **TRACE_ENDS)
    ref, got = trace(smooth_volume), trace(noisy)
    assert len(ref.guides) > 80 and len(got.guides) >= len(ref.guides) - 2
    by_seed = dict(zip(ref.seeds.tolist(), ref.guides))
    shared = [(by_seed[s], g) for s, g in zip(got.seeds.tolist(), got.guides) if s in by_seed]
    assert len(shared) >= len(ref.guides) - 2
    far = [cKDTree(r).query(g)[0].max() for r, g in shared]
    assert np.median(far) < 0.5 and max(far) < 3.0
    # with the triangles' own normals (the sculpt's normals over no surface at all) they left
    monkeypatch.setattr(volume_mod, "NORMAL_RADIUS", 0.0)
    assert len(trace(HairVolume(hp, ht, closed=False, head=sdf)).guides) < 10


def test_a_trace_in_the_hair_follows_the_sculpts_strand_lines_not_only_the_field(head, hair):
    """The field falls along the meridians, but the sculpt's strand lines run 30° off them
    (a wave the interpolated field smoothed away): in the hair, traces run along the lines,
    signed like the field; lines 60° off the field are another groove's, and ignored."""
    from usdhair.stages.flowfield import SculptLines

    sdf, _, scalp = head
    _, _, flow, volume = hair
    # the lines at points about 1 mm apart over the shell (as the prepared sculpt's vertices)
    u = np.random.default_rng(3).random((40000, 2))
    polar, azimuth = np.arccos(1.0 - u[:, 0] * (1.0 - np.cos(HAIR_RIM))), 2 * np.pi * u[:, 1]
    out = np.stack([np.sin(polar) * np.cos(azimuth), np.cos(polar), np.sin(polar) * np.sin(azimuth)], 1)
    hp = HAIR_R * out
    down = G - (out @ G)[:, None] * out
    down /= np.maximum(np.linalg.norm(down, axis=1, keepdims=True), 1e-12)
    east = np.cross(out, down)
    seeds = bare_seeds(scalp.points, np.zeros((0, 3)), spacing=10.0, radius=10.0)
    kw = dict(flow=flow, sdf=sdf, volume=volume, step=1.0, max_length=400.0, min_length=20.0, min_cut_length=20.0,
              push_offset=0.2, segment_length=1.0, **TRACE_ENDS)

    def turn_off_field(angle):
        a = np.radians(angle)
        lines = SculptLines(hp, np.cos(a) * down - np.sin(a) * east, np.full(len(hp), 0.1))
        tr = trace_from_scalp(seeds, lines=lines, **kw)
        tangents, fields = [], []
        for g in tr.guides:
            r = np.linalg.norm(g, axis=1)
            inner = (r > HAIR_R - 4.0)[1:-1]                     # in the hair, past the rise
            t = np.diff(g, axis=0)[1:][inner]
            tangents.append(t / np.linalg.norm(t, axis=1, keepdims=True))
            fields.append(flow.sample(g[1:-1][inner]))
        t, f = np.concatenate(tangents), np.concatenate(fields)
        return len(tr.guides), np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", t, f), -1.0, 1.0)))
    n30, off30 = turn_off_field(30.0)
    n60, off60 = turn_off_field(60.0)
    assert n30 > 40 and n60 > 40
    assert 28.0 < np.median(off30) < 33.0                  # along the lines
    assert np.median(off60) < 2.0                          # along the field


def shell_voxels() -> np.ndarray:
    """(V, 3) int indices of the 3 mm voxels between the head and the hair shell."""
    ax = np.arange(-34, 35)
    ijk = np.stack(np.meshgrid(ax, np.arange(0, 35), ax, indexing="ij"), -1).reshape(-1, 3)
    r = np.linalg.norm(ijk * 3.0, axis=1)
    return ijk[(r > R - 3.0) & (r < HAIR_R + 6.0)]


def tilted_flow(angle: float) -> FlowField:
    """Hair falling along the meridians but turned ``angle`` degrees away from the head, on
    :func:`shell_voxels`."""
    ijk = shell_voxels()
    c = ijk * 3.0
    out = c / np.linalg.norm(c, axis=1, keepdims=True)
    down = G - (out @ G)[:, None] * out
    down /= np.maximum(np.linalg.norm(down, axis=1, keepdims=True), 1e-12)
    a = np.radians(angle)
    return FlowField(3.0, ijk, np.cos(a) * down + np.sin(a) * out, np.zeros(len(ijk), dtype=bool))


def swirl_flow(polar: float = 35.0) -> FlowField:
    """Hair running round the vertical axis and drawn onto the circle of latitude at ``polar``
    degrees (a vortex of the flow, as Shepard's sum makes where guides meet from all sides):
    a trace comes back onto its own path. On :func:`shell_voxels`."""
    ijk = shell_voxels()
    c = ijk * 3.0
    theta = np.arccos(c[:, 1] / np.linalg.norm(c, axis=1))
    phi = np.arctan2(c[:, 2], c[:, 0])
    round_ = np.stack([-np.sin(phi), np.zeros_like(phi), np.cos(phi)], 1)
    e_theta = np.stack([np.cos(theta) * np.cos(phi), -np.sin(theta), np.cos(theta) * np.sin(phi)], 1)
    pull = -np.clip((theta - np.radians(polar)) / np.radians(10.0), -1.0, 1.0)
    d = round_ + 0.3 * pull[:, None] * e_theta
    return FlowField(3.0, ijk, d / np.linalg.norm(d, axis=1, keepdims=True), np.zeros(len(ijk), dtype=bool))


def test_first_loop_is_where_a_line_begins_to_come_back_to_itself():
    t = np.radians(np.arange(0.0, 540.0, 5.0))              # a circle of 10 mm, 1.5 times round
    circle = 10.0 * np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], 1)
    # the first point within 2 mm of an earlier one 30 mm before it is at 350° (2 mm short of
    # 360°: chord 2 sin(5°) 10 = 1.74 mm); the earliest point it comes back to is the start
    assert first_loop(circle, 2.0, 30.0) == 0
    helix = np.column_stack([circle[:, :2], 5.0 * t / (2 * np.pi)])   # a curl: 5 mm a turn
    assert first_loop(helix, 2.0, 30.0) is None
    assert first_loop(helix, 6.0, 30.0) is not None                  # (within 6 mm it comes back)
    line = np.column_stack([np.arange(100.0), np.zeros(100), np.zeros(100)])
    assert first_loop(line, 2.0, 30.0) is None
    # a hairpin whose legs run 1.5 mm apart comes back along itself: its first loop begins on
    # the first leg where the return leg, 30 mm of arc on, first passes within 2 mm
    leg = np.arange(0.0, 40.0, 1.0)
    pin = np.concatenate([np.column_stack([leg, np.zeros_like(leg), np.zeros_like(leg)]),
                          np.column_stack([leg[::-1], np.full_like(leg, 1.5), np.zeros_like(leg)])])
    j = first_loop(pin, 2.0, 30.0)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pin, axis=0), axis=1))])
    # the return point k has arc s_k > s_j + 30 and |p_k - p_j| <= 2, and nothing earlier does
    d = np.linalg.norm(pin[:, None] - pin[None], axis=2)
    ok = (d <= 2.0) & (s[None, :] - s[:, None] > 30.0)
    k = np.flatnonzero(ok.any(axis=0)).min()
    assert j == np.flatnonzero(ok[:, k]).min()


def test_first_loops_of_many_lines_at_once_are_each_lines_own_by_brute_force():
    """One tree for all lines (each in its own slice of a fourth axis): no pair across lines,
    every line's answer that of all its point pairs compared, lines of 0 to 3 points too."""
    rng = np.random.default_rng(7)
    lines = [np.cumsum(rng.normal(size=(int(n), 3)), axis=0) * 0.7 for n in rng.integers(0, 120, 150)]
    lines = [np.zeros((0, 3)), np.zeros((1, 3)), np.zeros((3, 3))] + lines + [np.zeros((0, 3))]
    lines.insert(3, lines[5] + 0.1)          # a line beside another: their pairs do not count

    def brute(g):
        if len(g) < 3:
            return -1
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(g, axis=0), axis=1))])
        ok = (np.linalg.norm(g[:, None] - g[None], axis=2) <= 2.0) & (s[None, :] - s[:, None] > 30.0)
        back = np.flatnonzero(ok.any(axis=0))
        return -1 if not len(back) else int(np.flatnonzero(ok[:, back.min()]).min())
    expected = np.array([brute(g) for g in lines])
    assert (expected >= 0).sum() > 30 and (expected < 0).sum() > 30
    np.testing.assert_array_equal(first_loops(lines, 2.0, 30.0), expected)
    assert len(first_loops([], 2.0, 30.0)) == 0


def test_a_trace_round_a_vortex_of_the_flow_ends_where_its_loop_began(head, hair):
    """Round the vertical axis every trace comes back to its path after one turn: without the
    loop test it runs on to max_length; with it, it ends where the loop began, a prefix of the
    unrestricted trace that comes back within loop_radius of its last point."""
    sdf, _, scalp = head
    _, _, _, volume = hair
    seeds = bare_seeds(scalp.points, np.zeros((0, 3)), spacing=15.0, radius=15.0)
    polar = np.degrees(np.arccos(seeds[:, 1] / np.linalg.norm(seeds, axis=1)))
    seeds = seeds[(polar > 20.0) & (polar < 45.0)]         # one turn is 220-510 mm long
    flow = swirl_flow()

    def traced(loop_radius):
        return trace_from_scalp(seeds, flow=flow, sdf=sdf, volume=volume, step=2.0, max_length=800.0,
                                min_length=5.0, min_cut_length=5.0, push_offset=0.2, segment_length=2.0,
                                **{**TRACE_ENDS, "loop_radius": loop_radius})
    free, cut = traced(0.0), traced(2.0)
    assert len(seeds) > 5 and len(free.guides) == len(seeds) and free.cut_at_loops == 0
    assert all(first_loop(g, 2.0, LOOP_ARC) is not None for g in free.guides)   # round and back
    assert cut.cut_at_loops == len(seeds)
    by_seed = dict(zip(free.seeds.tolist(), free.guides))
    for g, s in zip(cut.guides, cut.seeds):
        assert first_loop(g, 2.0, LOOP_ARC) is None
        full = by_seed[int(s)]
        assert length(g) < length(full) - LOOP_ARC
        # the same path (both resampled to 2 mm from the same steps: within half a segment) ...
        near = np.linalg.norm(g[:, None] - full[None], axis=2)
        assert near.min(axis=1).max() <= 1.0
        assert near[0].argmin() == 0 and near[-1].argmin() < len(g) + 1
        # ... up to where it began the loop: the full trace comes back there a turn later
        along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(full, axis=0), axis=1))])
        assert ((near[-1] <= 2.0 + 1.0) & (along > length(g) + LOOP_ARC)).any()


def _polar_angles(head, hair, flow, **angles):
    sdf, _, scalp = head
    _, _, _, volume = hair
    seeds = bare_seeds(scalp.points, np.zeros((0, 3)), spacing=10.0, radius=10.0)
    # away from the pole, where "down the meridian" is defined
    seeds = seeds[np.degrees(np.arccos(seeds[:, 1] / np.linalg.norm(seeds, axis=1))) > 15.0]
    tr = trace_from_scalp(seeds, flow=flow, sdf=sdf, volume=volume, step=2.0, max_length=400.0, min_length=5.0,
                          min_cut_length=5.0, push_offset=0.2, segment_length=2.0, **{**TRACE_ENDS, **angles})
    assert len(tr.guides) == len(seeds)
    polar = [np.degrees(np.arccos(g[[0, -1], 1] / np.linalg.norm(g[[0, -1]], axis=1))) for g in tr.guides]
    return np.array(polar).T  # (2, n): the roots' and the tips' polar angles


def test_a_trace_ends_where_the_flow_leaves_the_hair_steeply(head, hair):
    """The flow turned 60° out of the shell: at exit_angle 45° a trace ends on reaching the
    shell; at 75° it slides along the shell down to its rim."""
    flow = tilted_flow(60.0)
    rim = np.degrees(HAIR_RIM)
    root, steep = _polar_angles(head, hair, flow, exit_angle=45.0, max_outward_angle=90.0)
    _, slide = _polar_angles(head, hair, flow, exit_angle=75.0, max_outward_angle=90.0)
    assert (np.abs(slide - rim) < 5.0).all()
    assert (steep - root < 8.0).all()       # the rise to the shell, about 5°


def test_a_trace_ends_where_its_step_turns_away_from_the_head(head, hair):
    """The flow turned 40° away from the head, no exit test: at max_outward_angle 30° a trace
    ends at its first step in the hair; at 50° it goes on to the shell and along it to its
    rim (there the shell takes the step's outward part)."""
    flow = tilted_flow(40.0)
    rim = np.degrees(HAIR_RIM)
    root, stopped = _polar_angles(head, hair, flow, exit_angle=90.0, max_outward_angle=30.0)
    _, along = _polar_angles(head, hair, flow, exit_angle=90.0, max_outward_angle=50.0)
    assert (np.abs(along - rim) < 5.0).all()
    assert (stopped - root < 8.0).all()


@pytest.mark.parametrize("offset", [0.0, 10.0])
def test_in_a_closed_sculpt_a_trace_climbs_under_its_top_side_and_ends_at_its_rim(head, offset):
    """Traces from the scalp into a closed hair volume 13 mm thick, flaring away from the head
    from 40° on (also when the whole sculpt floats 10 mm higher). With no overhang test
    (``overhang`` 60 mm) each climbs under the top side (the strands that show) rather than
    running along the underside, follows it to the rim at 70° and ends there; having run in the
    hair, it is no stub (``min_cut_length`` does not hold it). With the default ``overhang``, a
    trace still climbing where the flared underside lies more than that farther off the head
    than over the roots (from 40° + overhang / 0.6 on) is cut there, and held to
    ``min_cut_length``: on the floating sculpt, every one."""
    sdf, _, scalp = head
    hp, ht = flared_hair(offset)
    volume = HairVolume(hp, ht, closed=True, head=sdf)
    flow = combing_field(hp, ht, G, closed=True, voxel_size=3.0, flow="falling")
    seeds = bare_seeds(scalp.points, np.zeros((0, 3)), spacing=8.0, radius=8.0)
    polar = np.degrees(np.arccos(seeds[:, 1] / np.linalg.norm(seeds, axis=1)))
    seeds = seeds[(polar > 15.0) & (polar < 35.0)]

    def traced(overhang, min_cut_length):
        return trace_from_scalp(seeds, flow=flow, sdf=sdf, volume=volume, step=2.0, max_length=400.0, min_length=5.0,
                                min_cut_length=min_cut_length, push_offset=0.2, segment_length=2.0,
                                **{**TRACE_ENDS, "overhang": overhang})

    def tips(tr):
        return np.array([np.degrees(np.arccos(g[-1, 1] / np.linalg.norm(g[-1]))) for g in tr.guides])
    through = traced(60.0, 5.0)
    assert len(through.guides) == len(seeds)
    assert ((tips(through) > 65.0) & (tips(through) < 70.0)).all()   # it ends at the rim
    for g in through.guides:
        r = np.linalg.norm(g, axis=1)
        th = np.degrees(np.arccos(g[:, 1] / r))
        flare = 0.6 * np.clip(th - 40.0, 0.0, None)
        top = R + 15.0 + offset + flare                                  # the top side's radius
        middle = R + 8.5 + offset + flare                                # the volume's middle
        up = np.flatnonzero(r > middle)
        # it reaches the top half (an underside-hugging trace never does) and stays there
        assert len(up) and (r[up[0]:] > middle[up[0]:]).all()
        assert (r < top - 1.0).all()
    bound = max(length(g) for g in through.guides) + 1.0
    assert len(traced(60.0, bound).guides) == len(seeds)
    overhang = TRACE_ENDS["overhang"]
    stopped = traced(overhang, 5.0)
    assert len(stopped.guides) == len(seeds)
    at = tips(stopped)
    assert (at > 40.0 + overhang / 0.6 - 3.0).all() and (at < 70.0).all()
    if offset > 0:
        assert (at < 62.0).all() and len(traced(overhang, bound).guides) == 0


def test_seeds_are_blue_noise_on_the_bare_scalp(head):
    _, _, scalp = head
    roots = scalp.points[:: max(1, len(scalp.points) // 5)]
    seeds = bare_seeds(scalp.points, roots, spacing=6.0, radius=10.0)
    assert len(seeds) > 10
    d = np.linalg.norm(seeds[:, None, :] - seeds[None, :, :], axis=2) + np.eye(len(seeds)) * 1e9
    assert d.min() >= 6.0
    assert np.linalg.norm(seeds[:, None, :] - roots[None, :, :], axis=2).min() > 10.0
    assert np.all(np.isin(seeds.view([("", seeds.dtype)] * 3), scalp.points.view([("", seeds.dtype)] * 3)))


def test_completion_adds_field_guides_where_no_root_is(head, hair):
    sdf, cap, scalp = head
    _, _, flow, volume = hair
    # two guides already rooted on the crown
    crown = np.array([[0.0, R, 0.0], [10.0, np.sqrt(R ** 2 - 100.0), 0.0]])
    existing = Guides.make([resample(np.array([c, c * 1.1 + [0, -20, 0]]), 2.0) for c in crown], "groove",
                           group=[4, 5], rootOnScalp=[1, 1])
    params = CompletionParams()
    clear = lambda g: clear_head(g, sdf, RepulsionParams(), segment_length=2.0, order=6)[0]  # noqa: E731
    out, summary = complete_coverage(existing, flow=flow, sdf=sdf, volume=volume, scalp=scalp, params=params,
                                     step=2.0, segment_length=2.0, push_offset=0.2, attach_distance=1.0, clear=clear)
    n = len(existing)
    assert summary["traced"] == len(out) - n > 20
    for a, b in zip(out.curves[:n], existing.curves):
        np.testing.assert_array_equal(a, b)                     # the guides it had come first, as they were
    assert out.kind[:n].tolist() == ["groove", "groove"] and set(out.kind[n:].tolist()) == {"field"}
    assert out.get("group")[:n].tolist() == [4, 5] and np.all(out.get("group")[n:] == -1)
    new = out.select(np.arange(n, len(out)))
    # new roots on the bare scalp only, every one attached (brute-force distance to the scalp)
    assert np.linalg.norm(new.roots[:, None, :] - crown[None, :, :], axis=2).min() > params.radius
    _, _, d, _ = brute_force(new.roots, *scalp_triangles(sdf, cap))
    assert np.all(d <= 1.0) and new.get("rootOnScalp").tolist() == [1] * len(new)
    np.testing.assert_allclose(new.get("rootDistance"), d, atol=1e-6)
    assert not inside_convex(np.concatenate([g[1:] for g in new.curves]), sdf).any()
    assert all(length(g) >= params.min_length for g in new.curves)
    off, summary = complete_coverage(existing, flow=flow, sdf=sdf, volume=volume, scalp=scalp,
                                     params=CompletionParams(enabled=False), step=2.0, segment_length=2.0,
                                     push_offset=0.2, attach_distance=1.0, clear=clear)
    assert off is existing and summary["traced"] == 0


def _hanging_hair(bottom: float = -150.0) -> tuple[np.ndarray, np.ndarray]:
    """An open shell: :func:`hair_cap`'s cap (radius ``HAIR_R``, to its rim at ``HAIR_RIM``)
    and, from its rim down to ``bottom`` (mm), a vertical cylinder of the rim's radius: long
    hair hanging past the sphere head, below it. Faces away from the head."""
    hp, quads = hair_cap(HAIR_R, 40)
    rim_r, rim_y = HAIR_R * np.sin(HAIR_RIM), HAIR_R * np.cos(HAIR_RIM)
    ph = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    ys = np.linspace(rim_y, bottom, 60)[1:]
    Y, P = np.meshgrid(ys, ph, indexing="ij")
    cyl = np.stack([rim_r * np.cos(P), Y, rim_r * np.sin(P)], -1).reshape(-1, 3)
    pts = np.concatenate([hp, cyl])
    g = np.concatenate([np.arange(len(hp) - 40, len(hp))[None], len(hp) + np.arange(len(cyl)).reshape(len(ys), 40)])
    nxt = list(range(1, 40)) + [0]
    skirt = np.stack([g[:-1].ravel(), g[:-1][:, nxt].ravel(), g[1:][:, nxt].ravel(), g[1:].ravel()], axis=1)
    quads = np.concatenate([quads, skirt])
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    c = pts[tris].mean(axis=1)
    out = c - np.array([0.0, 1.0, 0.0]) * np.minimum(c[:, 1], 0.0)[:, None]
    n = np.cross(pts[tris[:, 1]] - pts[tris[:, 0]], pts[tris[:, 2]] - pts[tris[:, 0]])
    flip = np.einsum("ij,ij->i", n, out) < 0
    tris[flip] = tris[flip][:, ::-1]
    return pts, tris


def test_a_trace_goes_on_down_hair_that_hangs_off_the_head(head, hair):
    """Hair combed down a cap and a skirt hanging 70 mm below the sphere head. Below the head's
    widest part the hair falls away from it: held to ``max_outward_angle`` (30°) alone, every
    trace ends where the head's outward direction turns 30° below the horizontal (at the
    skirt, 2.5 mm inside it, a height of -86 / √3 mm). With ``hang_angle`` 45° a step within
    45° of straight down goes on where the sculpt reaches ``HANG_DEPTH`` (40 mm) below it, and
    every trace runs down to the skirt's hem. A skirt ending 30 mm below that height (a hem)
    holds them as before; so does a flow turned 40° away from the head on the cap (no step
    within 45° of down)."""
    sdf, _, scalp = head
    hp, ht = _hanging_hair(-150.0)
    flow = combing_field(hp, ht, G, closed=False, voxel_size=3.0, flow="falling")
    volume = HairVolume(hp, ht, closed=False, head=sdf)
    seeds = bare_seeds(scalp.points, np.zeros((0, 3)), spacing=15.0, radius=10.0)
    seeds = seeds[np.degrees(np.arccos(seeds[:, 1] / np.linalg.norm(seeds, axis=1))) > 15.0]
    kw = dict(flow=flow, sdf=sdf, volume=volume, step=2.0, max_length=600.0, min_length=5.0, min_cut_length=5.0,
              push_offset=0.2, segment_length=2.0, **TRACE_ENDS)
    held = trace_from_scalp(seeds, **kw)
    hung = trace_from_scalp(seeds, **kw, down=G, hang_angle=45.0)
    assert len(seeds) >= 20 and len(held.guides) == len(hung.guides) == len(seeds)
    depth_r = HAIR_R * np.sin(HAIR_RIM) - 2.5
    tips_held = np.array([g[-1, 1] for g in held.guides])
    tips_hung = np.array([g[-1, 1] for g in hung.guides])
    assert np.all(np.abs(tips_held + depth_r / np.sqrt(3.0)) < 4.0)
    # ... to HANG_END above the hem (where less than that of the sculpt lies below a trace)
    assert np.all((tips_hung < -150.0 + HANG_END + 3.0) & (tips_hung > -150.0 + HANG_END - 3.0))
    # the same path down to where the held trace ended (both resampled to 2 mm from the same
    # steps: within half a segment)
    for a, b in zip(held.guides, hung.guides):
        assert cKDTree(b).query(a)[0].max() <= 1.0
    hp, ht = _hanging_hair(-80.0)
    short = dict(kw, flow=combing_field(hp, ht, G, closed=False, voxel_size=3.0, flow="falling"),
                 volume=HairVolume(hp, ht, closed=False, head=sdf))
    hem = trace_from_scalp(seeds, **short, down=G, hang_angle=45.0)
    assert HANG_DEPTH > 80.0 - depth_r / np.sqrt(3.0)
    np.testing.assert_array_equal(np.concatenate(hem.guides), np.concatenate(trace_from_scalp(seeds, **short).guides))
    assert np.all(np.abs(np.array([g[-1, 1] for g in hem.guides]) + depth_r / np.sqrt(3.0)) < 4.0)
    _, _, _, cap = hair
    across = trace_from_scalp(seeds, **{**kw, "flow": tilted_flow(40.0), "volume": cap, "exit_angle": 90.0},
                              down=G, hang_angle=45.0)
    polar = [np.degrees(np.arccos(g[[0, -1], 1] / np.linalg.norm(g[[0, -1]], axis=1))) for g in across.guides]
    assert all(tip - root < 8.0 for root, tip in polar)


def test_hair_below_is_the_lowest_vertex_near_the_line_down_through_a_point():
    """A wall of vertices from y = 0 down to y = -100 (x = 0), gravity along -y: from a point
    1 mm beside it at -30 it reaches 70 mm down, from -70 only 30; from 15 mm beside it (the
    cell centres 15 mm apart, within the 20 mm radius) as far; from 30 mm beside it (beyond
    the radius) not at all; and with gravity along +z none of it lies below a point past it."""
    from usdhair.stages.completion import HairBelow

    y, z = np.meshgrid(np.linspace(0.0, -100.0, 101), np.linspace(-50.0, 50.0, 51), indexing="ij")
    wall = np.stack([np.zeros(y.size), y.ravel(), z.ravel()], 1)
    q = np.array([[1.0, -30.0, 0.0], [1.0, -70.0, 0.0], [15.0, -30.0, 0.0], [30.0, -30.0, 0.0]])
    below = HairBelow(wall, G)
    assert below._cell == 5.0
    for depth, want in [(40.0, [1, 0, 1, 0]), (30.0, [1, 1, 1, 0]), (69.5, [1, 0, 1, 0]), (70.5, [0, 0, 0, 0])]:
        np.testing.assert_array_equal(below.reaches(q, depth=depth, radius=20.0), np.array(want, dtype=bool))
    assert not HairBelow(wall, np.array([0.0, 0.0, 1.0])).reaches(np.array([[1.0, -30.0, 60.0]]), depth=1.0,
                                                                  radius=20.0).any()
    np.testing.assert_array_equal(HairBelow(np.zeros((0, 3)), G).reaches(q, depth=1.0, radius=20.0), [False] * 4)


def _polar(theta, radius):
    return polar(theta, radius, 0.4)    # the sheet's guides run down this meridian


def test_beyond_the_scalp_an_open_sheets_hair_reaches_its_sheet_depth_under_it(head, hair):
    # the cap (radius 95) over the sphere head (80), the scalp above 0.896 rad from the top:
    # beyond the scalp a point deeper than the sheet depth under the cap is outside (air under
    # hanging hair); over the scalp the whole layer is hair; without a sheet depth, as before
    from usdhair.stages.volume import sheet_depth
    sdf, _, scalp = head
    hp, ht, _, plain = hair
    vol = HairVolume(hp, ht, closed=False, head=sdf, sheet_depth=5.0, scalp=scalp)
    beyond = _polar(1.05, [92.0, 88.0, 84.0])        # 3, 7 and 11 mm under the sheet
    over = _polar(0.5, [92.0, 88.0, 84.0])
    assert vol.contains(beyond).tolist() == [True, False, False]
    assert vol.contains(beyond, margin=3.0).tolist() == [True, True, False]
    assert vol.contains(over).all() and plain.contains(beyond).all()
    assert vol.beyond_scalp(beyond).all() and not vol.beyond_scalp(over).any()
    # the sheet stands 15 mm over the scalp (to the head's and the cap's facets)
    assert sheet_depth(hp, sdf, scalp, 1.5) == pytest.approx(22.5, abs=0.3)
    assert sheet_depth(hp, sdf, scalp, 0.0) is None
    assert HairVolume(hp, ht, closed=True, head=sdf, sheet_depth=5.0, scalp=scalp).sheet_depth is None


def test_growth_from_a_hanging_sheet_beyond_the_scalp_climbs_the_sheet(head, hair):
    """A groove guide on the sheet beyond the scalp, running down it: straight for the nearest
    scalp point its growth crosses 8 mm under the sheet (the fans through the air behind the
    ears of a long shell), which the layer between head and shell lets through. With the
    hair held to the sheet (5 mm under it) beyond the scalp, it grows again back up the sheet,
    never deeper than that there, and lands on the scalp; containment keeps all of it."""
    sdf, _, scalp = head
    hp, ht, flow, plain = hair
    sheet = HairVolume(hp, ht, closed=False, head=sdf, sheet_depth=5.0, scalp=scalp)
    guide = _polar(np.linspace(1.05, 1.18, 14), HAIR_R - SHEET_KEEP)
    guides = Guides.make([guide], "groove")
    kw = dict(sdf=sdf, flow=flow, scalp=scalp, params=ScalpParams(), segment_length=2.0, push_offset=0.2)
    margin = ContainmentParams().margin

    def under_sheet_beyond_scalp(curve):
        c = np.asarray(curve)[1:]          # (the root, on the scalp, is not judged)
        depth = HAIR_R - np.linalg.norm(c, axis=1)
        return depth[sheet.beyond_scalp(c) & (sdf.proximity.query(c)[1] > 1.0)]
    straight, res0 = connect_to_scalp(guides, **kw, volume=plain, margin=margin)
    assert res0.on_scalp.all() and not res0.regrown.any()
    assert under_sheet_beyond_scalp(straight.curves[0]).max() > 7.0       # the case: through the air
    held, res = connect_to_scalp(guides, **kw, volume=sheet, margin=margin)
    assert res.on_scalp.all() and res.regrown.tolist() == [True] and not res.steered.any()
    assert under_sheet_beyond_scalp(held.curves[0]).max() <= 5.0
    # ... held SHEET_KEEP under it, as traced guides run, not sliding along the depth's bound
    grown = held.curves[0][cKDTree(resample(guide, 0.05)).query(held.curves[0])[0] > 0.5]
    depth = under_sheet_beyond_scalp(np.concatenate([grown[:1], grown]))
    assert len(depth) >= 5 and abs(np.median(depth) - SHEET_KEEP) < 0.5, depth
    np.testing.assert_array_equal(held.curves[0][-1], guide[-1])          # the guide itself is kept
    kept, counts = contain_guides(held, sheet, ContainmentParams())
    assert counts == {"cut": 0, "dropped": 0, "points_removed": 0}
    # a guide 4 mm under the sheet: its climb rises towards SHEET_KEEP on its way up
    deeper = _polar(np.linspace(1.05, 1.18, 14), HAIR_R - 4.0)
    held2, res2 = connect_to_scalp(Guides.make([deeper], "groove"), **kw, volume=sheet, margin=margin)
    assert res2.regrown.tolist() == [True] and res2.on_scalp.all()
    up = held2.curves[0][cKDTree(resample(deeper, 0.05)).query(held2.curves[0])[0] > 0.5]
    d2 = under_sheet_beyond_scalp(np.concatenate([up[:1], up]))[::-1]   # from the guide upwards
    assert len(d2) >= 5 and d2.max() <= 4.05 and d2[-1] < d2[0] - 0.3, d2
    # up the sheet: the growth reaches the scalp's edge along the guide's own meridian
    theta = np.arccos(grown[:, 1] / np.linalg.norm(grown, axis=1))
    assert theta.min() < np.arccos(CAP_Y / R) and np.abs(grown[:, 2] / grown[:, 0] - np.tan(0.4)).max() < 0.05


def test_the_sheet_climb_keeps_its_heading_through_a_noisy_flow(head, hair):
    """The flow interpolated from guides on a curly sheet turns from voxel to voxel: here the
    combing field's directions are turned 40° one way and the other on alternate voxels. The
    climb keeps SHEET_MOMENTUM of its last direction, so its steps turn by some 20° at most
    (60° and more without it) and it still reaches the scalp."""
    sdf, _, scalp = head
    hp, ht, flow, _ = hair
    radial = flow.centres / np.linalg.norm(flow.centres, axis=1, keepdims=True)
    turn = np.radians(40.0) * np.where(flow.index.sum(axis=1) % 2 == 0, 1.0, -1.0)
    side = np.cross(radial, flow.directions)
    dirs = np.cos(turn)[:, None] * flow.directions + np.sin(turn)[:, None] * side
    noisy = FlowField(flow.voxel_size, flow.index, dirs / np.linalg.norm(dirs, axis=1, keepdims=True), flow.known)
    sheet = HairVolume(hp, ht, closed=False, head=sdf, sheet_depth=5.0, scalp=scalp)
    guide = _polar(np.linspace(1.05, 1.18, 14), HAIR_R - SHEET_KEEP)
    held, res = connect_to_scalp(Guides.make([guide], "groove"), sdf=sdf, flow=noisy, scalp=scalp,
                                 params=ScalpParams(), segment_length=2.0, push_offset=0.2, volume=sheet,
                                 margin=ContainmentParams().margin)
    assert res.regrown.tolist() == [True] and res.on_scalp.all()
    c = held.curves[0]
    up = c[cKDTree(resample(guide, 0.05)).query(c)[0] > 0.5]
    up = up[sheet.beyond_scalp(up) & (sdf.proximity.query(up)[1] > 1.0)]
    steps = np.diff(up, axis=0)
    steps /= np.linalg.norm(steps, axis=1, keepdims=True)
    turns = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", steps[1:], steps[:-1]), -1.0, 1.0)))
    assert len(turns) >= 3 and turns.max() < 30.0, turns
