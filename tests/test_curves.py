"""usdhair.curves: the smoothing B-spline stays on its points' path."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from usdhair.curves import OFF_PATH, fit_spline, resample


def zigzag_path(seed: int) -> np.ndarray:
    """A groove-like path, 1.5–3.5 mm steps down z with a 1.5–3 mm zig-zag across: seed 177
    (23 points) is one whose degree-5 smoothing fit FITPACK returned as a success while it
    swung 18.9 m off between the points."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(10, 30))
    z = -np.concatenate([[0], np.cumsum(rng.uniform(1.5, 3.5, n - 1))])
    y = rng.uniform(-1.5, 1.5, n) * (1 if rng.uniform() < 0.5 else 2)
    x = rng.normal(0, 0.2, n)
    return np.column_stack([x, y, z])


def test_a_spline_fit_never_swings_off_its_points():
    for seed in (177, 0, 1, 2):
        pts = zigzag_path(seed)
        sp = fit_spline(pts, order=6, smoothing=0.2)
        curve = sp.evaluate(np.linspace(0.0, 1.0, 4000))
        off = cKDTree(resample(pts, 0.05)).query(curve)[0].max()
        assert off <= OFF_PATH + 3 * 0.2, (seed, off, sp.degree)
        np.testing.assert_allclose(curve[[0, -1]], pts[[0, -1]], atol=0.05)  # the ends stay pinned
    # the well-behaved fits keep the paper's order
    assert fit_spline(zigzag_path(0), order=6, smoothing=0.2).degree == 5
