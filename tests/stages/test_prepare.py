"""Mesh preparation: defects counted exactly, subdivision bounded."""

from __future__ import annotations

import numpy as np
import trimesh

from usdhair.params import PrepareParams
from usdhair.stages import prepare
from usdhair.stages.prepare import defects, mean_edge, prepare_sculpt


def _sphere(radius: float, subdivisions: int):
    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(s.vertices, dtype=np.float64), np.asarray(s.faces, dtype=np.int64)


def _outward(p):
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def test_a_clean_sphere_has_no_defects_and_keeps_its_size():
    pts, tris = _sphere(100.0, 4)
    assert not any(defects(pts, tris, 0.001).values())
    out = prepare_sculpt(pts, tris, PrepareParams(coarse_edge=0.0), outward=_outward)
    assert len(out.triangles) == len(tris) and out.closed
    np.testing.assert_array_equal(out.points, pts)


def test_duplicate_and_null_faces_are_counted():
    pts, tris = _sphere(100.0, 2)
    bad = np.concatenate([tris, tris[:3], [[0, 0, 1]]])
    found = defects(pts, bad, 0.001)
    assert found["duplicate_faces"] == 3 and found["null_faces"] == 1


def test_a_coarse_sculpt_is_subdivided_to_the_target_edge():
    pts, tris = _sphere(100.0, 2)  # edges of about 20 mm
    out = prepare_sculpt(pts, tris, PrepareParams(coarse_edge=6.0), outward=_outward)
    levels = int(np.ceil(np.log2(mean_edge(pts, tris) / 6.0)))
    assert out.summary["subdivision_levels"] == levels and len(out.triangles) == len(tris) * 4 ** levels
    assert mean_edge(out.points, out.triangles) <= 6.0


def test_subdivision_never_grows_past_the_bound(monkeypatch):
    monkeypatch.setattr(prepare, "MAX_SUBDIVIDED", 20_000)
    pts, tris = _sphere(1000.0, 2)  # 320 triangles, 300 mm edges: 7 levels would be wanted
    out = prepare_sculpt(pts, tris, PrepareParams(coarse_edge=2.5), outward=_outward)
    assert out.summary["subdivision_capped"] and len(out.triangles) <= 20_000
    assert len(out.triangles) == 320 * 4 ** 2  # the most levels under the bound (4 ** 3 * 320 > 20k)


def test_distinct_rows_counts_as_numpy_unique_over_rows():
    from usdhair.stages.prepare import distinct_rows

    rng = np.random.default_rng(3)
    a = rng.integers(-50, 50, (5000, 3))
    a[:1000] = a[2000:3000]                       # repeated rows
    assert distinct_rows(a) == len(np.unique(a, axis=0))
    # a column order must matter: (1, 2, 3) and (3, 2, 1) are two rows
    assert distinct_rows(np.array([[1, 2, 3], [3, 2, 1], [1, 2, 3]])) == 2
    # values whose mixed-radix key would overflow int64 take NumPy's path, same count
    huge = np.array([[0, 0, 0], [2 ** 40, -(2 ** 40), 2 ** 40], [0, 0, 0], [2 ** 40, -(2 ** 40), 2 ** 40 - 1]])
    assert distinct_rows(huge) == 3
    assert distinct_rows(np.zeros((0, 3), dtype=np.int64)) == 0


def test_the_prepared_sculpts_proximity_is_built_once_and_exact():
    from usdhair.stages.volume import HairVolume

    pts, tris = _sphere(100.0, 3)
    out = prepare_sculpt(pts, tris, PrepareParams(coarse_edge=0.0), outward=_outward)
    prox = out.proximity
    assert out.proximity is prox                      # cached: one tree for every stage
    q = np.array([[0.0, 0.0, 150.0], [10.0, -5.0, 20.0]])
    _, d, _ = prox.query(q)
    # distances to the inscribed polyhedron: within its sagitta of the sphere's
    assert np.all(np.abs(d - np.abs(np.linalg.norm(q, axis=1) - 100.0)) < 1.0)
    volume = HairVolume(out.points, out.triangles, closed=True, head=None, proximity=prox)
    assert volume.sculpt is prox


def test_pieces_are_turned_away_from_the_head_and_only_open_ones_ask_the_head():
    from usdhair.stages.prepare import orient_outwards

    asked = []

    def outward(p):
        asked.append(len(p))
        return _outward(p)
    # a closed sphere wound inwards (its faces reversed) and an open cap of a larger one, also
    # facing inwards: both must be flipped
    pts, tris = _sphere(100.0, 3)
    cap_pts, cap_tris = _sphere(130.0, 3)
    keep = np.all(cap_pts[cap_tris][:, :, 2] > 60.0, axis=1)
    t_all = np.concatenate([tris[:, ::-1], cap_tris[keep][:, ::-1] + len(pts)])
    p_all = np.concatenate([pts, cap_pts])
    out, flipped = orient_outwards(p_all, t_all, outward)
    assert flipped == 2 and asked == [int(keep.sum())]     # the head asked for the cap's faces alone
    tri = p_all[out]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(np.einsum("ij,ij->i", normal, tri.mean(axis=1)) > 0)   # all face away from the centre
    # a closed sculpt alone never needs the head
    asked.clear()
    out, flipped = orient_outwards(pts, tris[:, ::-1], outward)
    assert flipped == 1 and asked == []
    np.testing.assert_array_equal(out, tris)


def test_a_large_open_piece_votes_with_a_sample_of_its_faces_and_all_of_them_when_unclear(monkeypatch):
    from usdhair.stages.prepare import orient_outwards

    asked = []

    def outward(p):
        asked.append(len(p))
        return _outward(p)
    monkeypatch.setattr(prepare, "VOTE_FACES", 16)
    cap_pts, cap_tris = _sphere(130.0, 3)
    cap = cap_tris[np.all(cap_pts[cap_tris][:, :, 2] > 60.0, axis=1)]
    # facing the head: flipped, from a sample of 16 or so of its faces
    out, flipped = orient_outwards(cap_pts, cap[:, ::-1], outward)
    assert flipped == 1 and len(asked) == 1 and 16 <= asked[0] <= 17 < len(cap)
    np.testing.assert_array_equal(out, cap)
    # its faces wound either way (one piece still: it shares its vertices), by area almost
    # evenly: the sample's vote is not clear, and every face votes, as without a sample
    tri = cap_pts[cap]
    centre = tri.mean(axis=1)
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    by_x = np.argsort(centre[:, 0])
    half = by_x[:int(np.searchsorted(np.cumsum(area[by_x]), 0.52 * area.sum()))]
    mixed = cap.copy()
    mixed[half] = mixed[half][:, ::-1]
    p = cap_pts[mixed]
    exact = np.einsum("ij,ij->", _outward(p.mean(axis=1)), np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]))
    asked.clear()
    out, flipped = orient_outwards(cap_pts, mixed, outward)
    assert asked[-1] == len(cap) and flipped == int(exact < 0)
