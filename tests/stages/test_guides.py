"""§3.2 shortest-path guides and the spline fit."""

from __future__ import annotations

import numpy as np
import pytest

from usdhair.curves import fit_spline, length, resample
from usdhair.stages.groups import strand_groups
from usdhair.stages.guides import STRATEGIES, generate_guides

from .test_groups import plane


def test_guide_joins_the_ends_of_a_strip():
    p, t = plane(6.0, 120.0, step=1.0)
    groups = strand_groups(p, t, np.ones(len(t), dtype=bool))
    # The paper's plain shortest path: corner to corner, within the strip, its full length.
    (plain,) = generate_guides(p, t, groups, centring=0.0)
    ends = plain.spline.evaluate(np.array([0.0, 1.0]))
    assert sorted(ends[:, 1]) == pytest.approx([0.0, 120.0], abs=0.5)
    dense = plain.spline.evaluate(np.linspace(0, 1, 400))
    assert np.all((dense[:, 0] > -1.0) & (dense[:, 0] < 7.0))
    assert length(dense) == pytest.approx(np.hypot(120.0, 6.0), rel=0.03)
    # With centring it follows the middle line (x = 3) and keeps most of the length.
    (g,) = generate_guides(p, t, groups)
    assert g.strategy == "shortest" and g.group == 0
    dense = g.spline.evaluate(np.linspace(0, 1, 400))
    assert np.percentile(np.abs(dense[:, 0] - 3.0), 90) < 0.5
    assert np.abs(np.abs(dense[:, 0] - 3.0)).mean() < np.abs(plain.spline.evaluate(np.linspace(0, 1, 400))[:, 0] - 3.0).mean()
    assert length(dense) > 0.8 * 120.0


def test_one_guide_per_group():
    a_p, a_t = plane(6.0, 80.0)
    b_p, b_t = plane(6.0, 60.0, origin=(30.0, 0.0))
    p = np.concatenate([a_p, b_p])
    t = np.concatenate([a_t, b_t + len(a_p)])
    groups = strand_groups(p, t, np.ones(len(t), dtype=bool))
    guides = generate_guides(p, t, groups)
    assert sorted(g.group for g in guides) == [0, 1]
    assert "shortest" in STRATEGIES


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
