"""§3.2 shortest-path guides, branches, and the spline fit."""

from __future__ import annotations

import numpy as np
import pytest

from usdhair.curves import fit_spline, length, resample
from usdhair.guides import Guides
from usdhair.params import GroupsParams, GuidesParams
from usdhair.stages.groups import strand_groups
from usdhair.stages.guides import STRATEGIES, SAMPLES_PER_MM, generate_guides, shortest_path_guides

from .test_groups import plane

#: the paper's strategy, one guide per group
SHORTEST = GuidesParams(strategy="shortest", branches=False)


def groups_of(p, t):
    return strand_groups(p, t, np.ones(len(t), dtype=bool), GroupsParams())


def test_guide_joins_the_ends_of_a_strip():
    p, t = plane(6.0, 120.0, step=1.0)
    groups = groups_of(p, t)
    # The paper's plain shortest path: corner to corner, within the strip, its full length.
    # The path runs along the grid's edges; 0.5 mm of smoothing irons out their staircase (the
    # default 0.2 follows it: 124.8 mm on this strip, 3.9 % over the diagonal).
    (plain,) = shortest_path_guides(p, t, groups, GuidesParams(strategy="shortest", branches=False, centring=0.0,
                                                               smoothing=0.5))
    ends = plain.spline.evaluate(np.array([0.0, 1.0]))
    assert sorted(ends[:, 1]) == pytest.approx([0.0, 120.0], abs=0.5)
    dense = plain.spline.evaluate(np.linspace(0, 1, 400))
    assert np.all((dense[:, 0] > -1.0) & (dense[:, 0] < 7.0))
    assert length(dense) == pytest.approx(np.hypot(120.0, 6.0), rel=0.03)
    # With centring it follows the middle line (x = 3) and keeps most of the length.
    (g,) = shortest_path_guides(p, t, groups, SHORTEST)
    assert g.strategy == "shortest" and g.group == 0
    dense = g.spline.evaluate(np.linspace(0, 1, 400))
    assert np.percentile(np.abs(dense[:, 0] - 3.0), 90) < 0.5
    assert np.abs(np.abs(dense[:, 0] - 3.0)).mean() < np.abs(plain.spline.evaluate(np.linspace(0, 1, 400))[:, 0] - 3.0).mean()
    assert length(dense) > 0.8 * 120.0
    # generate_guides gives the record: the dense polyline, its kind and its group
    rec = generate_guides(p, t, groups, SHORTEST)
    assert isinstance(rec, Guides) and len(rec) == 1
    assert rec.kind.tolist() == ["shortest"] and rec.get("group").tolist() == [0]
    np.testing.assert_allclose(rec.curves[0], g.dense())
    assert len(rec.curves[0]) >= SAMPLES_PER_MM * 0.8 * 120.0


def test_one_guide_per_group():
    a_p, a_t = plane(6.0, 80.0)
    b_p, b_t = plane(6.0, 60.0, origin=(30.0, 0.0))
    p = np.concatenate([a_p, b_p])
    t = np.concatenate([a_t, b_t + len(a_p)])
    groups = groups_of(p, t)
    for params in (SHORTEST, GuidesParams(strategy="shortest")):  # with and without branches
        guides = generate_guides(p, t, groups, params)
        assert sorted(guides.get("group").tolist()) == [0, 1]
        for c, grp in zip(guides.curves, guides.get("group")):
            x0 = 0.0 if grp == 0 else 30.0
            assert np.all((c[:, 0] > x0 - 0.5) & (c[:, 0] < x0 + 6.5))  # each within its own strip
    assert "shortest" in STRATEGIES and "skeleton" in STRATEGIES


def test_branches_give_a_guide_per_arm_of_a_y():
    from .test_skeleton import ARMS, y_strip

    p, t = y_strip()
    groups = groups_of(p, t)
    assert groups.count == 1
    tips = np.array([np.append(50.0 * a, 0.0) for a in ARMS])  # 50 mm out along each arm

    def reach(guides):
        pts = np.concatenate([g.dense() for g in guides])
        return np.linalg.norm(tips[:, None, :] - pts[None, :, :], axis=2).min(axis=1)
    one = shortest_path_guides(p, t, groups, SHORTEST)
    assert len(one) == 1 and reach(one).max() > 20.0  # the paper's one path misses an arm
    many = shortest_path_guides(p, t, groups, GuidesParams(strategy="shortest", branches=True))
    assert len(many) >= 2 and reach(many).max() < 5.0  # every arm has its guide
    assert all(length(g.dense()) >= GuidesParams().min_branch_length for g in many)
    # no two guides run along the same arm: their points stay apart except at the junction
    for i in range(len(many)):
        for j in range(i + 1, len(many)):
            a, b = many[i].dense(), many[j].dense()
            d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2).min(axis=1)
            assert np.mean(d < 2.0) < 0.2


def test_a_strip_along_a_meridian_gives_its_great_circle():
    from ..stagekit import grid_quads

    # a strip 6 mm wide along a meridian of a sphere (polar angle 0.3 to 1.5 rad, 1 mm steps)
    r = 80.0
    th, be = np.arange(0.3, 1.5 + 1e-9, 1.0 / r), np.linspace(-3.0 / r, 3.0 / r, 7)
    T, B = np.meshgrid(th, be, indexing="ij")
    p = np.stack([r * np.sin(T) * np.cos(B), r * np.cos(T) * np.cos(B), r * np.sin(B)], -1).reshape(-1, 3)
    q = grid_quads(*T.shape)
    t = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    groups = groups_of(p, t)
    (g,) = shortest_path_guides(p, t, groups, SHORTEST)
    dense = g.dense()

    def geodesic(a, b):
        return r * np.arccos(np.clip(a @ b / r ** 2, -1.0, 1.0))
    # the middle of the strip is a great circle: the guide follows it (in the meridian plane,
    # on the sphere) and is as long as the geodesic between its ends, most of the strip's length
    assert np.abs(dense[:, 2]).max() < 1.0
    np.testing.assert_allclose(np.linalg.norm(dense, axis=1), r, atol=0.2)
    assert length(dense) == pytest.approx(geodesic(dense[0], dense[-1]), rel=0.01)
    assert length(dense) > 0.9 * r * (th[-1] - th[0])
    # the paper's plain path runs between two corners; along the mesh it is longer than their
    # geodesic (a grid's edge paths), the spline through it shorter than the path
    (plain,) = shortest_path_guides(p, t, groups, GuidesParams(strategy="shortest", branches=False, centring=0.0))
    ends = geodesic(plain.path[0], plain.path[-1])
    assert ends <= length(plain.dense()) <= length(plain.path) <= 1.08 * ends


def test_spline_fit_smooths_noise_within_tolerance():
    rng = np.random.default_rng(1)
    s = np.linspace(0, np.pi, 200)
    clean = np.stack([50 * np.cos(s), 50 * np.sin(s), np.zeros_like(s)], 1)
    noisy = clean + rng.normal(scale=0.3, size=clean.shape)
    sp = fit_spline(noisy, order=6, smoothing=0.5)
    assert sp.degree == 5
    fitted = sp.evaluate(np.linspace(0, 1, 200))
    r = np.linalg.norm(fitted[:, :2], axis=1)
    assert np.max(np.abs(r - 50)) < 0.5  # closer to the true arc than the noise
    exact = fit_spline(clean, order=6, smoothing=0.0)
    np.testing.assert_allclose(exact.evaluate(np.array([0.0, 1.0])), clean[[0, -1]], atol=1e-9)


def test_resample_keeps_ends_and_spacing():
    poly = np.array([[0, 0, 0], [10, 0, 0], [10, 7, 0]], dtype=float)
    r = resample(poly, 2.0)
    np.testing.assert_allclose(r[[0, -1]], poly[[0, -1]])
    assert len(r) == 10  # 17 mm in 9 equal arc-length steps of 1.89 mm
    seg = np.linalg.norm(np.diff(r, axis=0), axis=1)
    assert seg.max() <= 2.0 + 1e-9
    straight = np.delete(seg, 5)  # the step across the corner is a shorter chord
    np.testing.assert_allclose(straight, 17.0 / 9.0)
