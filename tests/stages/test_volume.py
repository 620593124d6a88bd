"""The hair volume's signed distance: a closed sculpt's side inherited along a move that
cannot cross its surface, and asked of the winding number everywhere else."""

from __future__ import annotations

import numpy as np

from usdhair.stages.volume import HairVolume

from ..stagekit import sphere

HAIR = 100.0


def test_inherited_side_is_the_winding_numbers_and_spares_it_deep_in_the_hair(ball, monkeypatch):
    _, _, sdf = ball
    hp, ht = sphere(HAIR, 4)
    vol = HairVolume(hp, ht, closed=True, head=sdf)
    rng = np.random.default_rng(7)
    # points in a shell round the surface, each moved 0.5 to 4 mm in a random direction: some
    # moves cross the surface, most stay deep on one side
    u = rng.normal(size=(4000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    a = u * rng.uniform(HAIR - 8.0, HAIR + 8.0, (len(u), 1))
    step = rng.normal(size=a.shape)
    step *= rng.uniform(0.5, 4.0, (len(a), 1)) / np.linalg.norm(step, axis=1, keepdims=True)
    b = a + step
    d_a, _, _ = vol.signed_distance(a)
    truth, c_t, n_t = vol.signed_distance(b)
    asked = []
    winding = vol.sculpt.winding
    monkeypatch.setattr(vol.sculpt, "winding", lambda p: (asked.append(len(p)), winding(p))[1])
    got, c_g, n_g = vol.signed_distance(b, came_from=a, came_from_distance=d_a)
    np.testing.assert_array_equal(got, truth)
    np.testing.assert_array_equal(c_g, c_t)
    np.testing.assert_array_equal(n_g, n_t)
    crossed = np.sign(d_a) != np.sign(truth)
    assert crossed.sum() > 100  # the case is not vacuous: many moves change side
    # the winding number was asked only where the two ends' distances do not add up to more
    # than the move, which every crossing move is among
    must = np.abs(d_a) + np.abs(truth) <= np.linalg.norm(step, axis=1)
    assert asked == [int(must.sum())]
    assert must[crossed].all()
    assert must.mean() < 0.5


def test_along_polylines_the_side_is_the_winding_numbers_asked_once_per_run(ball, monkeypatch):
    _, _, sdf = ball
    hp, ht = sphere(HAIR, 4)
    vol = HairVolume(hp, ht, closed=True, head=sdf)
    rng = np.random.default_rng(11)
    # random walks of 2 mm steps through the shell round the surface, crossing it now and then
    lines = []
    for _ in range(60):
        u = rng.normal(size=3)
        x = u / np.linalg.norm(u) * rng.uniform(HAIR - 6.0, HAIR + 6.0)
        pts = [x]
        for _ in range(rng.integers(2, 40)):
            s = rng.normal(size=3)
            pts.append(pts[-1] + 2.0 * s / np.linalg.norm(s))
        lines.append(np.array(pts))
    p = np.concatenate(lines)
    starts = np.zeros(len(p), dtype=bool)
    starts[np.cumsum([0] + [len(c) for c in lines[:-1]])] = True
    truth = vol.signed_distance(p)
    asked = []
    winding = vol.sculpt.winding
    monkeypatch.setattr(vol.sculpt, "winding", lambda q: (asked.append(len(q)), winding(q))[1])
    got = vol.signed_distance_along(p, starts)
    for a, b in zip(got, truth):
        np.testing.assert_array_equal(a, b)
    d = np.abs(truth[0])
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    breaks = starts.copy()
    breaks[1:] |= d[:-1] + d[1:] <= seg
    assert asked == [int(breaks.sum())]
    # not vacuous: some walks cross the surface, and most of their points are spared
    assert np.any(np.diff(np.sign(truth[0]))[~starts[1:]] != 0)
    assert breaks.sum() < 0.5 * len(p)
