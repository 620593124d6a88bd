"""Polylines and splines: arc-length resampling and smoothing B-spline (NURBS) fits.

The paper fits "a NURBS of order 6" to the vertices of a path; with unit weights a NURBS is
a B-spline, which is what :func:`fit_spline` fits (``scipy.interpolate.splprep``, degree
``order - 1``, smoothing chosen from an RMS tolerance in mm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import interpolate


@dataclass(frozen=True, eq=False)
class Spline:
    """A parametric B-spline curve.

    Attributes
    ----------
    knots : (n + k + 1,) knot vector (parameter in [0, 1]).
    control_points : (n, 3) control points, mm.
    degree : k (order - 1).
    """

    knots: np.ndarray
    control_points: np.ndarray
    degree: int

    def evaluate(self, u: np.ndarray) -> np.ndarray:
        """(len(u), 3) points at parameters ``u`` in [0, 1]."""
        tck = (self.knots, [self.control_points[:, i] for i in range(3)], self.degree)
        return np.stack(interpolate.splev(np.clip(u, 0.0, 1.0), tck), axis=1)

    def with_control_points(self, control_points: np.ndarray) -> "Spline":
        return Spline(self.knots, np.asarray(control_points, dtype=np.float64), self.degree)

    def to_polyline(self, spacing: float, samples_per_mm: float = 2.0) -> np.ndarray:
        """Resampled polyline with segments of ``spacing`` mm (see :func:`resample`)."""
        dense = self.evaluate(np.linspace(0.0, 1.0, max(16, int(self.length_estimate() * samples_per_mm))))
        return resample(dense, spacing)

    def length_estimate(self) -> float:
        pts = self.evaluate(np.linspace(0.0, 1.0, 64))
        return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def arc_length(points: np.ndarray) -> np.ndarray:
    """(K,) cumulative arc length of a (K, 3) polyline, starting at 0."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def length(points: np.ndarray) -> float:
    return float(arc_length(points)[-1]) if len(points) > 1 else 0.0


def resample(points: np.ndarray, spacing: float) -> np.ndarray:
    """Resample a polyline at equal arc-length steps of about ``spacing`` mm.

    Both ends are kept exactly; the step is adjusted so that all segments are equal and none
    is longer than ``spacing``.

    Parameters
    ----------
    points : (K, 3) polyline, K >= 2.
    spacing : target segment length, mm.

    Returns
    -------
    (J, 3) polyline, J >= 2.
    """
    pts = np.asarray(points, dtype=np.float64)
    s = arc_length(pts)
    total = s[-1]
    if total <= 0:
        return pts[[0, -1]].copy()
    n = max(1, int(np.ceil(total / spacing - 1e-9)))
    t = np.linspace(0.0, total, n + 1)
    keep = np.concatenate([[True], np.diff(s) > 0])
    s, pts = s[keep], pts[keep]
    return np.stack([np.interp(t, s, pts[:, i]) for i in range(3)], axis=1)


def chord_tangents(points: np.ndarray, reach: int = 2) -> np.ndarray:
    """(K, 3) unit directions of a polyline along the chord from ``reach`` points before each
    point to ``reach`` after (fewer at its ends)."""
    g = np.asarray(points, dtype=np.float64)
    k = np.arange(len(g))
    t = g[np.minimum(k + reach, len(g) - 1)] - g[np.maximum(k - reach, 0)]
    return t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)


def resampled_with_tangents(curves, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every curve resampled every ``step`` mm, stacked: (P, 3) points, (P, 3) unit tangents
    and (P,) the index of the curve each point belongs to. Curves of fewer than two points or
    of no length give no points."""
    pts, tan, owner = [], [], []
    for i, c in enumerate(curves):
        c = np.asarray(c, dtype=np.float64)
        if len(c) < 2 or length(c) <= 0:
            continue
        r = resample(c, step)
        t = np.gradient(r, axis=0)
        t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
        pts.append(r)
        tan.append(t)
        owner.append(np.full(len(r), i))
    if not pts:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    return np.concatenate(pts), np.concatenate(tan), np.concatenate(owner)


def fit_spline(points: np.ndarray, *, order: int = 6, smoothing: float = 0.5) -> Spline:
    """Smoothing B-spline of the given order through noisy points (chord-length parameter).

    Parameters
    ----------
    points : (K, 3) ordered points, mm.
    order : spline order (degree + 1); lowered when there are too few points.
    smoothing : allowed RMS distance of the points from the curve, mm (0 interpolates).

    Returns
    -------
    Spline with parameter in [0, 1].
    """
    pts = np.asarray(points, dtype=np.float64)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])
    pts = pts[keep]
    if len(pts) < 2:
        raise ValueError("a spline needs at least two distinct points")
    degree = int(min(order - 1, len(pts) - 1))
    u = arc_length(pts)
    u = u / u[-1]
    if degree < 1:
        degree = 1
    s = len(pts) * smoothing ** 2
    # Heavy weights on the first and last points pin the guide's extremities: a smoothing
    # spline of degree 5 otherwise overshoots its ends by more than the tolerance.
    w = np.ones(len(pts))
    w[[0, -1]] = 100.0
    # FITPACK can report success for a smoothing spline that swings far off between its data
    # (on a real shell, a 19-point, 46 mm groove path fitted at degree 5 reached 386 m away,
    # and the flow field then asked for 684 TiB): a fit that leaves the points' polyline by
    # more than ``OFF_PATH`` mm + 3 smoothing tolerances is made again at degree 3, then 1
    limit = OFF_PATH + 3.0 * smoothing
    for k in dict.fromkeys((degree, min(degree, 3), 1)):
        (knots, coeffs, k), _ = interpolate.splprep([pts[:, 0], pts[:, 1], pts[:, 2]], w=w, u=u, k=k, s=s, quiet=2)
        ctrl = np.stack([np.asarray(c) for c in coeffs], axis=1)
        spline = Spline(np.asarray(knots, dtype=np.float64), ctrl[:len(knots) - k - 1], k)
        if k == 1 or _off_path(spline, pts) <= limit:
            break
    return spline


#: mm a fitted spline may leave the polyline of its points by, beyond 3 smoothing tolerances
OFF_PATH = 3.0


def _off_path(spline: "Spline", pts: np.ndarray) -> float:
    """Largest distance (mm) of the spline, sampled about every 0.5 mm of the points' length,
    from the polyline through the points (the points resampled every 0.5 mm)."""
    from scipy.spatial import cKDTree

    dense = resample(pts, 0.5)
    n = max(8, int(np.ceil(arc_length(pts)[-1] / 0.5)) * 2)
    return float(cKDTree(dense).query(spline.evaluate(np.linspace(0.0, 1.0, n)))[0].max())
