"""§3.3 resampling and splitting at height extrema."""

from __future__ import annotations

import numpy as np

from usdhair.curves import length
from usdhair.guides import Guides
from usdhair.params import PlausibilityParams
from usdhair.stages.plausibility import height_extrema, plausible_guides, split_guide

G = np.array([0.0, -1.0, 0.0])


def arch(radius=60.0, n=400):
    """A ∩ over the top (like a guide across the parting): one maximum in the middle."""
    a = np.linspace(0.2, np.pi - 0.2, n)
    return np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros(n)], 1)


def record(*curves, kind="shortest"):
    """Guides whose ``group`` attribute names their source, to follow them through the stage."""
    return Guides.make(list(curves), kind, group=np.arange(len(curves)))


def test_u_shape_splits_in_two_at_its_extremum():
    out, summary = plausible_guides(record(arch()), G, PlausibilityParams())
    pieces = out.curves
    assert summary == {"splits": 1, "pieces": 2} and len(pieces) == 2
    assert out.get("group").tolist() == [0, 0] and out.kind.tolist() == ["shortest", "shortest"]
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
    out, summary = plausible_guides(record(wavy), G, PlausibilityParams())
    assert summary["splits"] == 0 and len(out) == 1


def test_w_shape_splits_in_three():
    x = np.linspace(0, 120, 600)
    # height: max at x=0, min at 40, max at 80, min at 120: two interior extrema
    w = np.stack([x, 30 * np.cos(2 * np.pi * x / 80), np.zeros_like(x)], 1)
    parts = split_guide(w, G, min_extrema_distance=10.0)
    assert len(height_extrema(w, G)) == 2 and len(parts) == 3
    np.testing.assert_allclose([p[-1][0] for p in parts], [40, 80, 120], atol=0.3)


def test_short_pieces_are_dropped():
    tiny = np.array([[0, 10, 0], [0, 5, 0], [0, 2, 0]], dtype=float)
    out, _ = plausible_guides(record(tiny, arch()), G, PlausibilityParams(min_guide_length=10.0))
    assert all(length(p) >= 10.0 for p in out.curves) and len(out) == 2
    assert out.get("group").tolist() == [1, 1]  # both pieces come from the arch, none from tiny
    # a longer minimum drops the arch's pieces too (each is about 88 mm)
    out, _ = plausible_guides(record(tiny, arch()), G, PlausibilityParams(min_guide_length=100.0))
    assert len(out) == 0


def test_attributes_follow_their_pieces_and_the_input_is_kept():
    straight = np.stack([np.zeros(50), np.linspace(100, 0, 50), np.zeros(50)], 1)
    src = Guides.make([arch(), straight], ["shortest", "groove"], group=[7, 9], connected=[1, 0])
    before = [c.copy() for c in src.curves]
    out, summary = plausible_guides(src, G, PlausibilityParams(segment_length=3.0))
    assert summary["pieces"] == len(out) == 3
    assert out.kind.tolist() == ["shortest", "shortest", "groove"]
    assert out.get("group").tolist() == [7, 7, 9] and out.get("connected").tolist() == [1, 1, 0]
    for c in out.curves:
        assert np.linalg.norm(np.diff(c, axis=0), axis=1).max() <= 3.0 + 1e-9
    for c, b in zip(src.curves, before):
        np.testing.assert_array_equal(c, b)
