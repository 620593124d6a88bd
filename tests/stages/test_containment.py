"""Containment: a guide is cut at its first point more than ``margin`` mm outside the hair
volume, and dropped when what is left is too short. The hair here is a closed sphere of
radius 95 mm around the sphere head (radius R = 80 mm): the volume is the shell between,
and a point's distance outside it is exactly its radius less 95 mm."""

from __future__ import annotations

import numpy as np
import pytest

from usdhair.guides import Guides
from usdhair.params import ContainmentParams
from usdhair.stages.containment import contain_guides, first_outside
from usdhair.stages.volume import HairVolume

from ..stagekit import polar, sphere
from .conftest import R

HAIR = 95.0


@pytest.fixture(scope="module")
def volume(ball):
    _, _, sdf = ball
    hp, ht = sphere(HAIR, 5)
    return HairVolume(hp, ht, closed=True, head=sdf), sdf


def radial(r0: float, r1: float, n: int, direction=(0.0, 1.0, 0.0)) -> np.ndarray:
    d = np.asarray(direction) / np.linalg.norm(direction)
    return np.linspace(r0, r1, n)[:, None] * d


def arc(radius: float, n: int = 40) -> np.ndarray:
    """A guide from the scalp (radius R) up to ``radius``, then along it over 60°."""
    rise = radial(R, radius, 8)
    t = np.linspace(0, np.pi / 3, n)
    along = radius * np.stack([np.sin(t), np.cos(t), np.zeros_like(t)], axis=1)
    return np.concatenate([rise, along[1:]])


def test_guides_inside_are_kept_exactly(volume):
    vol, sdf = volume
    guides = Guides.make([arc(90.0), arc(94.0)], "groove", group=np.arange(2))
    out, counts = contain_guides(guides, vol, ContainmentParams())
    assert counts == {"cut": 0, "dropped": 0, "points_removed": 0}
    for a, b in zip(out.curves, guides.curves):
        np.testing.assert_array_equal(a, b)


def test_a_guide_is_cut_at_its_first_point_past_the_margin(volume):
    vol, sdf = volume
    # runs along r = 90 mm, then rises out through the sculpt to r = 130 mm
    inside = arc(90.0)
    end = inside[-1] / np.linalg.norm(inside[-1])
    out_part = radial(91.5, 130.5, 40, end)  # half-mm radii: none on the margin
    guide = np.concatenate([inside, out_part])
    guides = Guides.make([guide], "groove", group=np.array([7]))
    margin = 2.0
    out, counts = contain_guides(guides, vol, ContainmentParams(margin=margin))
    radius = np.linalg.norm(guide, axis=1)
    first_out = int(np.argmax(radius > HAIR + margin + 0.05))  # the sphere mesh is within 0.05 mm of 95
    assert counts["cut"] == 1 and counts["dropped"] == 0
    kept = out.curves[0]
    np.testing.assert_array_equal(kept, guide[:first_out])
    assert np.linalg.norm(kept, axis=1).max() <= HAIR + margin + 0.05
    assert out.get("group").tolist() == [7]  # attributes carried with the guide
    assert counts["points_removed"] == len(guide) - first_out


def test_first_outside_is_where_containment_cuts(volume):
    vol, sdf = volume
    inside = arc(90.0)
    end = inside[-1] / np.linalg.norm(inside[-1])
    leaving = np.concatenate([inside, radial(91.5, 130.5, 40, end)])
    # the root itself out of the volume (on the scalp, where the test is not defined) counts in
    root_out = np.concatenate([radial(R - 3.0, R, 2)[:1], inside])
    margin = 2.0
    at = first_outside([inside, leaving, root_out, np.zeros((0, 3))], vol, margin)
    radius = np.linalg.norm(leaving, axis=1)
    assert at.tolist() == [-1, int(np.argmax(radius > HAIR + margin + 0.05)), -1, -1]
    guides = Guides.make([inside, leaving], "groove")
    out, counts = contain_guides(guides, vol, ContainmentParams(margin=margin))
    assert len(out.curves[1]) == at[1] and counts["cut"] == 1
    # given the cuts already found, containment cuts there
    again, counts2 = contain_guides(guides, vol, ContainmentParams(margin=margin), cuts=at[:2])
    assert counts2 == counts and all(np.array_equal(a, b) for a, b in zip(again.curves, out.curves))


def test_a_guide_left_too_short_is_dropped(volume):
    vol, sdf = volume
    # leaves the hair 15 mm from its root (under min_length = 20 mm)
    short = radial(R, 140.0, 31)
    keep = arc(90.0)
    guides = Guides.make([short, keep], "field", group=np.arange(2))
    out, counts = contain_guides(guides, vol, ContainmentParams(min_length=20.0))
    assert counts["dropped"] == 1 and len(out) == 1
    np.testing.assert_array_equal(out.curves[0], keep)
    off, counts = contain_guides(guides, vol, ContainmentParams(enabled=False))
    assert len(off) == 2 and counts["dropped"] == 0



def test_containment_agrees_with_the_stray_metric_round_an_open_hem(ball):
    # an open cap of radius 95 over the sphere head, to 1.2 rad from the top: on a grid of
    # points round its hem (under it, in the gap beside it, past it, above it), the volume
    # test containment uses says inside wherever the zoo's stray metric does, and outside
    # wherever the metric puts a point more than the margin out
    from usdhair.evaluate import stray_distances

    from ..stagekit import hair_cap
    _, _, sdf = ball
    hp, quads = hair_cap(95.0, 40)
    ht = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    n = np.cross(hp[ht[:, 1]] - hp[ht[:, 0]], hp[ht[:, 2]] - hp[ht[:, 0]])
    if np.mean(np.einsum("ij,ij->i", n, hp[ht].mean(axis=1)) > 0) < 0.5:
        ht = ht[:, ::-1]
    vol = HairVolume(hp, ht, closed=False, head=sdf)
    r, t, phi = np.meshgrid(np.arange(82.0, 121.0, 3.0), np.linspace(0.9, 1.7, 17), [0.0, 2.0])
    q = polar(t, r, phi).reshape(-1, 3)
    stray = stray_distances(q, hp, ht, sdf.points, sdf.triangles)
    margin = 4.5
    inside = vol.contains(q, margin=margin, beside_edge=True)
    assert np.all(inside[stray == 0.0])
    assert not np.any(inside[stray > margin + 0.5])
    assert (stray == 0.0).sum() > 20 and (stray > margin + 0.5).sum() > 20   # both kinds on the grid


def test_a_tip_sliding_down_the_head_below_the_hair_is_cut(ball):
    # a closed lump of hair (radius 30) on top of the sphere head, and a guide from the scalp
    # under it that runs down the side of the head 0.3 mm off it to the equator: on the head
    # the volume test is judged 1 mm off it, as the stray metric judges it, so the part of
    # the guide the metric puts past the margin is cut (the old rule counted every point
    # within 0.5 mm of the head as inside, and kept the whole guide)
    from usdhair.evaluate import stray_distances

    from ..stagekit import sphere
    _, _, sdf = ball
    hp, ht = sphere(30.0, 4, centre=(0.0, 95.0, 0.0))
    vol = HairVolume(hp, ht, closed=True, head=sdf)
    t = np.linspace(0.0, np.pi / 2, 60)
    guide = (R + 0.3) * np.stack([np.sin(t), np.cos(t), np.zeros_like(t)], axis=1)
    guide[0] = [0.0, R, 0.0]
    margin = 4.5
    stray = stray_distances(guide, hp, ht, sdf.points, sdf.triangles)
    assert stray[-1] > 40.0 and np.all(stray[:5] == 0.0)  # the case: in under the lump, far out at the end
    np.testing.assert_array_equal(vol.contains(guide[1:], margin=margin, beside_edge=True), stray[1:] <= margin)
    out, counts = contain_guides(Guides.make([guide], "groove"), vol, ContainmentParams(margin=margin,
                                                                                         min_length=5.0))
    first_out = int(np.argmax(stray > margin))
    assert counts["cut"] == 1
    np.testing.assert_array_equal(out.curves[0], guide[:first_out])


@pytest.mark.parametrize("flip", [False, True])
def test_points_on_the_head_under_the_hair_are_inside_whichever_way_the_head_faces(flip):
    # a guide lying on the scalp under an open hair cap (r = 95) is in the gap between head
    # and hair, 0.3 mm off the head or on it, whether the head mesh faces out or in: its
    # point is judged 1 mm away from the head, never 1 mm into it (where it would not be
    # between the head and the hair)
    from ..stagekit import hair_cap, sphere
    from .conftest import head_sdf

    pts, tris = sphere(R, 5)
    if flip:
        tris = tris[:, ::-1].copy()
    sdf = head_sdf(pts, tris)
    hp, quads = hair_cap(HAIR, 40)
    ht = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    n = np.cross(hp[ht[:, 1]] - hp[ht[:, 0]], hp[ht[:, 2]] - hp[ht[:, 0]])
    if np.mean(np.einsum("ij,ij->i", n, hp[ht].mean(axis=1)) > 0) < 0.5:
        ht = ht[:, ::-1]
    vol = HairVolume(hp, ht, closed=False, head=sdf)
    t = np.linspace(0.1, 1.0, 12)
    dirs = np.stack([np.sin(t), np.cos(t), np.zeros_like(t)], axis=1)
    off_head = (R + 0.3) * dirs
    on_mesh = sdf.proximity.query(R * dirs)[0]
    assert vol.contains(off_head, margin=4.5, beside_edge=True).all()
    assert vol.contains(on_mesh, margin=4.5, beside_edge=True).all()
    # and beyond the margin above the hair, outside
    assert not vol.contains((HAIR + 6.0) * dirs, margin=4.5, beside_edge=True).any()


def _round_a_lump(sdf, polar_max: float, polars: int, azimuths: int, margin: float):
    """A closed lump of hair (radius 30) on top of the head of ``sdf``, and points 0.2 mm off
    the head all round it, on a grid of ``polars`` polar angles to ``polar_max`` (rad) by
    ``azimuths``: (the volume's test of them beside the edge with ``margin``, the stray
    metric's distances)."""
    from usdhair.evaluate import stray_distances

    from ..stagekit import sphere
    hp, ht = sphere(30.0, 4, centre=(0.0, 95.0, 0.0))
    vol = HairVolume(hp, ht, closed=True, head=sdf)
    t, phi = np.meshgrid(np.linspace(0.05, polar_max, polars), np.linspace(0.0, 2 * np.pi, azimuths, endpoint=False))
    dirs = polar(t, 1.0, phi).reshape(-1, 3)
    q = sdf.authored.query(R * dirs)[0] + 0.2 * dirs
    return vol.contains(q, margin=margin, beside_edge=True), stray_distances(q, hp, ht, sdf.points, sdf.triangles)


def test_points_on_the_head_round_a_lump_are_judged_as_the_stray_metric_judges_them(ball):
    # points 0.2 mm off the sphere head all round a closed lump of hair on top of it (radius
    # 30): inside the volume exactly where the stray metric puts them inside, outside where
    # it puts them past the margin. Each point is judged 1 mm off the head but by the nearest
    # head and hair points of the point itself (judged from the point re-placed 1 mm off the
    # head, a hem's nearest sculpt point can move round its edge: a tip on the skin 10 mm
    # beside a validation shot's hem counted as inside)
    _, _, sdf = ball
    margin = 4.5
    inside, stray = _round_a_lump(sdf, 1.2, 47, 24, margin)
    assert (stray == 0.0).sum() > 100 and (stray > margin).sum() > 100   # both kinds
    clear = (stray == 0.0) | (stray > margin)
    np.testing.assert_array_equal(inside[clear], stray[clear] == 0.0)


def test_points_on_a_coarse_head_are_kept_only_where_every_face_under_them_sees_the_hair():
    # an icosahedral head of 80 faces (about 50 mm edges) under a closed lump of hair on top
    # (radius 30), and points 0.2 mm off the head all round the lump. Near the mesh's edges
    # and corners the way off the head is one direction per face there, and beside the hem
    # the hair is seen at a grazing angle: judged only along the line from the nearest head
    # point, 38 of these points were kept that the stray metric (judging by one face there)
    # puts up to 23 mm out. None may be kept past the margin, and nearly every point the
    # metric puts inside is kept.
    from ..stagekit import sphere
    from .conftest import head_sdf
    pts, tris = sphere(R, 1)
    margin = 4.5
    inside, stray = _round_a_lump(head_sdf(pts, tris), 1.4, 120, 90, margin)
    assert (stray == 0.0).sum() > 3000 and (stray > margin).sum() > 3000   # both kinds
    assert not np.any(inside & (stray > margin))
    assert np.mean(inside[stray == 0.0]) > 0.98
