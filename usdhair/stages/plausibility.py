"""§3.3 Plausibility of guides: resample as 2 mm polylines and cut U-shaped guides at their
height extrema.

The height (against gravity) of a straight-to-wavy strand changes monotonically or wiggles
slightly; a guide that rises and falls by a large stretch is two strands joined at a turn (a
∩ over the parting, a U under a bun). An extremum of the height is a sign change of its first
derivative; it is a cut point when the arc length to the neighbouring extrema (or to the
curve's ends) exceeds ``min_extrema_distance`` on both sides, so small wiggles do not cut.
"""

from __future__ import annotations

import numpy as np

from ..curves import arc_length, length, resample
from ..guides import Guides
from ..params import PlausibilityParams


def height_extrema(points: np.ndarray, gravity: np.ndarray) -> np.ndarray:
    """Interior indices where the height ``-gravity · p`` changes direction."""
    h = -(np.asarray(points) @ np.asarray(gravity, dtype=np.float64))
    dh = np.diff(h)
    sign = np.sign(dh)
    # Carry the last non-zero sign over flat steps so a plateau is one extremum, not two.
    nz = np.flatnonzero(sign != 0)
    if len(nz) < 2:
        return np.zeros(0, dtype=np.int64)
    s = sign[nz]
    change = np.flatnonzero(s[1:] != s[:-1])
    # Steps nz[c] and nz[c+1] go opposite ways: the extremum is the vertex between them (the
    # middle one when flat steps separate them).
    return (nz[change] + 1 + nz[change + 1]) // 2


def cut_points(points: np.ndarray, gravity: np.ndarray, *, min_extrema_distance: float) -> np.ndarray:
    """Indices at which :func:`split_guide` cuts."""
    ext = height_extrema(points, gravity)
    if len(ext) == 0:
        return ext
    s = arc_length(points)
    marks = np.concatenate([[0.0], s[ext], [s[-1]]])
    gaps = np.diff(marks)
    ok = (gaps[:-1] > min_extrema_distance) & (gaps[1:] > min_extrema_distance)
    return ext[ok]


def split_guide(points: np.ndarray, gravity: np.ndarray, *, min_extrema_distance: float = 10.0) -> list[np.ndarray]:
    """Pieces of a polyline cut at its significant height extrema (each piece keeps the cut point)."""
    cuts = cut_points(points, gravity, min_extrema_distance=min_extrema_distance)
    bounds = np.concatenate([[0], cuts, [len(points) - 1]])
    return [np.asarray(points[a:b + 1]).copy() for a, b in zip(bounds[:-1], bounds[1:])]


def plausible_guides(guides: Guides, gravity: np.ndarray, params: PlausibilityParams) -> tuple[Guides, dict]:
    """Resample, split at extrema, drop short pieces.

    Parameters
    ----------
    guides : polylines of any spacing (dense samples of the fitted splines).
    gravity : (3,) unit vector.
    params : ``segment_length`` (resampling step, mm), ``min_extrema_distance`` (see
        :func:`cut_points`, mm) and ``min_guide_length`` (shorter pieces are dropped, mm).

    Returns
    -------
    The pieces (``segment_length`` steps, each keeping its source's kind and attributes) and
    the stage's counts.
    """
    pieces, source, splits = [], [], 0
    for i, poly in enumerate(guides.curves):
        rs = resample(poly, params.segment_length)
        parts = split_guide(rs, gravity, min_extrema_distance=params.min_extrema_distance)
        splits += len(parts) - 1
        for part in parts:
            if len(part) >= 2 and length(part) >= params.min_guide_length:
                pieces.append(resample(part, params.segment_length))
                source.append(i)
    out = guides.select(np.array(source, dtype=np.int64)).replace(curves=pieces)
    return out, {"splits": splits, "pieces": len(pieces)}
