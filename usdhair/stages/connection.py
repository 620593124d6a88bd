"""§3.5 Connection of guides (after Luo et al. 2013, with the paper's greedy choice).

Candidates: a guide's tip and another guide's root closer than ``max_end_distance``. The
``end_points`` points nearest each of the two ends (20 in all) get a least-squares plane; on
it, a least-squares circle; a candidate whose RMS error is below ``max_rms`` may connect.
Candidates are taken by increasing error, connecting when neither end is connected yet and
no loop would form; each chain of connected guides is refitted with one spline and resampled.
A straight continuation fits a circle of infinite radius: the error is then that of the line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..curves import fit_spline


@dataclass(frozen=True, eq=False)
class Connections:
    """Result of :func:`connect_guides`.

    Attributes
    ----------
    guides : (K_i, 3) polylines, root first.
    members : for each output guide, the input guide indices joined into it, root to tip.
    links : number of connections made.
    candidates : number of candidate pairs within reach.
    """

    guides: list[np.ndarray]
    members: list[list[int]]
    links: int
    candidates: int

    @property
    def connected(self) -> np.ndarray:
        return np.array([len(m) > 1 for m in self.members], dtype=bool)


def circle_fit_rms(points: np.ndarray) -> float:
    """RMS distance (mm) of 3-D points from their best plane-then-circle (or line) fit."""
    p = np.asarray(points, dtype=np.float64)
    c = p.mean(axis=0)
    d = p - c
    _, sv, vt = np.linalg.svd(d, full_matrices=False)
    off_plane = d @ vt[2] if len(vt) == 3 else np.zeros(len(p))
    xy = np.stack([d @ vt[0], d @ vt[1]], axis=1)
    # Algebraic (Kåsa) circle fit: x² + y² + D x + E y + F = 0.
    A = np.column_stack([xy, np.ones(len(xy))])
    b = -(xy ** 2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    centre = -sol[:2] / 2
    r2 = centre @ centre - sol[2]
    line_res = xy[:, 1]  # distance from the principal line in the plane
    line_rms = float(np.sqrt(np.mean(line_res ** 2 + off_plane ** 2)))
    if not np.isfinite(r2) or r2 <= 0:
        return line_rms
    circ_res = np.linalg.norm(xy - centre, axis=1) - np.sqrt(r2)
    circ_rms = float(np.sqrt(np.mean(circ_res ** 2 + off_plane ** 2)))
    return min(circ_rms, line_rms)


def connect_guides(polylines: list[np.ndarray], *, max_end_distance: float = 30.0, end_points: int = 10,
                   max_rms: float = 1.0, segment_length: float = 2.0, order: int = 6,
                   smoothing: float = 0.5) -> Connections:
    """Join guides whose tip and root continue each other along a circle.

    Parameters
    ----------
    polylines : (K_i, 3) mm, root first, about ``segment_length`` apart.
    max_end_distance : tip-to-root distance for a candidate (mm).
    end_points : points taken at each end for the fit.
    max_rms : circle-fit RMS error for a connection (mm).
    segment_length : resampling step of the joined guides (mm).
    order, smoothing : the spline refitted through joined guides.
    """
    n = len(polylines)
    if n < 2:
        return Connections([np.array(p, dtype=np.float64) for p in polylines], [[i] for i in range(n)], 0, 0)
    roots = np.array([p[0] for p in polylines])
    tips = np.array([p[-1] for p in polylines])
    pairs = cKDTree(tips).query_ball_tree(cKDTree(roots), r=max_end_distance)
    cands = []
    for a, bs in enumerate(pairs):
        for b in bs:
            if a == b:
                continue
            pa, pb = polylines[a], polylines[b]
            ta = _end_tangent(pa, end_points, tip=True)
            tb = _end_tangent(pb, end_points, tip=False)
            gap = pb[0] - pa[-1]
            # The root must continue the tip: same heading, and not behind it.
            if ta @ tb <= 0 or gap @ ta < -0.5 * np.linalg.norm(gap):
                continue
            q = np.concatenate([pa[-end_points:], pb[:end_points]])
            rms = circle_fit_rms(q)
            if rms < max_rms:
                cands.append((rms, a, b))
    cands.sort()
    nxt = np.full(n, -1)
    prv = np.full(n, -1)
    parent = np.arange(n)

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    links = 0
    for _, a, b in cands:
        if nxt[a] >= 0 or prv[b] >= 0:
            continue
        ra, rb = find(a), find(b)
        if ra == rb:
            continue
        nxt[a], prv[b] = b, a
        parent[rb] = ra
        links += 1
    guides, members = [], []
    for start in range(n):
        if prv[start] >= 0:
            continue
        chain = [start]
        while nxt[chain[-1]] >= 0:
            chain.append(int(nxt[chain[-1]]))
        if len(chain) == 1:
            guides.append(np.array(polylines[start], dtype=np.float64))
        else:
            joined = np.concatenate([polylines[i] for i in chain])
            spline = fit_spline(joined, order=order, smoothing=smoothing)
            guides.append(spline.to_polyline(segment_length))
        members.append(chain)
    return Connections(guides, members, links, len(cands))


def _end_tangent(points: np.ndarray, k: int, *, tip: bool) -> np.ndarray:
    seg = points[-k:] if tip else points[:k]
    d = seg[-1] - seg[0]
    n = np.linalg.norm(d)
    return d / n if n > 0 else d
