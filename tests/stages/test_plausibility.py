"""§3.3 resampling and splitting at height extrema."""

from __future__ import annotations

import numpy as np

from usdhair.curves import length
from usdhair.stages.plausibility import height_extrema, plausible_guides, split_guide

G = np.array([0.0, -1.0, 0.0])


def arch(radius=60.0, n=400):
    """A ∩ over the top (like a guide across the parting): one maximum in the middle."""
    a = np.linspace(0.2, np.pi - 0.2, n)
    return np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros(n)], 1)


def test_u_shape_splits_in_two_at_its_extremum():
    pieces, source, splits = plausible_guides([arch()], G)
    assert splits == 1 and len(pieces) == 2 and source == [0, 0]
    for p in pieces:
        h = p @ -G
        assert np.all(np.diff(h) >= -1e-9) or np.all(np.diff(h) <= 1e-9)  # monotonic height
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        assert seg.max() <= 2.0 + 1e-9
    tops = [p[np.argmax(p @ -G)] for p in pieces]
    np.testing.assert_allclose(tops[0], tops[1], atol=1e-9)
    np.testing.assert_allclose(tops[0], [0, 60, 0], atol=1.0)


def test_small_wiggles_do_not_split():
    y = np.linspace(100, 0, 300)
    wavy = np.stack([0.5 * np.sin(y / 1.5), y, np.zeros_like(y)], 1)
    wavy[:, 1] += 1.5 * np.sin(y)  # the height goes back and forth, extrema < 10 mm apart
    assert len(height_extrema(wavy, G)) > 10
    pieces, _, splits = plausible_guides([wavy], G)
    assert splits == 0 and len(pieces) == 1


def test_w_shape_splits_in_three():
    x = np.linspace(0, 120, 600)
    # height: max at x=0, min at 40, max at 80, min at 120: two interior extrema
    w = np.stack([x, 30 * np.cos(2 * np.pi * x / 80), np.zeros_like(x)], 1)
    parts = split_guide(w, G, min_extrema_distance=10.0)
    assert len(height_extrema(w, G)) == 2 and len(parts) == 3
    np.testing.assert_allclose([p[-1][0] for p in parts], [40, 80, 120], atol=0.3)


def test_short_pieces_are_dropped():
    tiny = np.array([[0, 10, 0], [0, 5, 0], [0, 2, 0]], dtype=float)
    pieces, _, _ = plausible_guides([tiny, arch()], G, min_guide_length=10.0)
    assert all(length(p) >= 10.0 for p in pieces) and len(pieces) == 2
