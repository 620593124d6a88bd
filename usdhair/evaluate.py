"""Quality of guides against reference strands (ground truth or hand-made guides).

All inputs are polylines in mm, root first. Distances are point-to-polyline, measured on
both sides densely resampled at ``step`` mm, so the figures do not depend on the spacing of
either set.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .curves import length, resample


def _dense(curves: list[np.ndarray], step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pts, tan, owner = [], [], []
    for i, c in enumerate(curves):
        if len(c) < 2 or length(c) <= 0:
            continue
        r = resample(np.asarray(c, dtype=np.float64), step)
        t = np.gradient(r, axis=0)
        t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
        pts.append(r)
        tan.append(t)
        owner.append(np.full(len(r), i))
    if not pts:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    return np.concatenate(pts), np.concatenate(tan), np.concatenate(owner)


def guide_quality(guides: list[np.ndarray], truth: list[np.ndarray], *, tolerance: float = 4.0,
                  step: float = 0.5) -> dict[str, float]:
    """Coverage, precision and direction of guides against reference strands.

    Returns
    -------
    dict with
      ``coverage``: share of reference points within ``tolerance`` mm of a guide;
      ``precision``: share of guide points within ``tolerance`` mm of a reference strand;
      ``direction_median_deg``: median angle between guide and reference tangents at the guide
        points that match (0 = same direction, 180 = reversed);
      ``reversed_share``: share of guides most of whose matched points run against the reference;
      ``guides``, ``length_p10/p50/p90`` (mm).
    """
    gp, gt, gown = _dense(guides, step)
    tp, tt, _ = _dense(truth, step)
    out: dict[str, float] = {"guides": float(len(guides))}
    lengths = np.array([length(np.asarray(g)) for g in guides]) if guides else np.zeros(1)
    for q in (10, 50, 90):
        out[f"length_p{q}"] = float(np.percentile(lengths, q))
    if len(gp) == 0 or len(tp) == 0:
        out.update(coverage=0.0, precision=0.0, direction_median_deg=float("nan"), reversed_share=float("nan"))
        return out
    d_t, _ = cKDTree(gp).query(tp)
    out["coverage"] = float(np.mean(d_t <= tolerance))
    d_g, nearest = cKDTree(tp).query(gp)
    match = d_g <= tolerance
    out["precision"] = float(np.mean(match))
    if match.any():
        cos = np.clip(np.einsum("ij,ij->i", gt[match], tt[nearest[match]]), -1, 1)
        out["direction_median_deg"] = float(np.degrees(np.median(np.arccos(cos))))
        votes = np.bincount(gown[match], weights=np.sign(cos), minlength=len(guides))
        counted = np.bincount(gown[match], minlength=len(guides)) > 0
        out["reversed_share"] = float(np.mean(votes[counted] < 0)) if counted.any() else float("nan")
    else:
        out["direction_median_deg"] = float("nan")
        out["reversed_share"] = float("nan")
    return out
