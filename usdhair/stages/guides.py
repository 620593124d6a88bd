"""§3.2 Guide generation from strand groups.

Strategies share one signature, ``strategy(points, triangles, groups, **params) -> list of
GuideCurve``, and are looked up by name in :data:`STRATEGIES`, so a second strategy (the
skeleton by mesh contraction) plugs in beside shortest paths.

Shortest-path strategy: per group, the group vertex nearest each corner of the group's
oriented bounding box (≤ 8 vertices); the shortest paths along the mesh edges between them;
the longest of those paths joins the group's extremities; an order-6 B-spline is fitted to the
path's vertices (smoothing, not interpolation: the path zig-zags along triangle edges).

Beyond the paper, the path between the two extremities is the shortest for a *centring*
metric: each edge costs its length × c / (c + d), d the edge's distance to the group's
boundary and c = ``centring`` mm. A plain shortest path between two corners of a groove hugs
one of its sides (all paths of equal length on a grid are ties, and the straightest runs along
the boundary), 3–4 mm off the groove's centre line; the centring metric follows the middle.
``centring = 0`` gives the paper's plain shortest path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from ..curves import Spline, fit_spline
from .groups import Groups, edge_graph, obb, obb_corners


@dataclass(frozen=True, eq=False)
class GuideCurve:
    """A guide before resampling.

    Attributes
    ----------
    spline : the fitted curve (mm).
    path : (K, 3) the vertices it was fitted to (mm).
    group : index of the strand group it came from.
    strategy : name of the strategy that made it.
    """

    spline: Spline
    path: np.ndarray
    group: int
    strategy: str


def shortest_path_guides(points: np.ndarray, triangles: np.ndarray, groups: Groups, *,
                         order: int = 6, smoothing: float = 0.5, centring: float = 1.0) -> list[GuideCurve]:
    """One guide per group along the longest of the shortest paths between OBB-corner vertices.

    Parameters
    ----------
    points : (N, 3) mm.
    triangles : (M, 3).
    groups : strand groups (:func:`usdhair.stages.groups.strand_groups`).
    order : B-spline order (paper: 6).
    smoothing : RMS distance (mm) allowed between the path vertices and the spline.
    centring : mm, see the module docstring; 0 for the plain shortest path.
    """
    pts = np.asarray(points, dtype=np.float64)
    out: list[GuideCurve] = []
    for g, verts, local in groups.submeshes(triangles):
        gp = pts[verts]
        graph = edge_graph(gp, local)
        corners = obb_corners(*obb(gp))
        d2 = ((corners[:, None, :] - gp[None, :, :]) ** 2).sum(axis=2)
        cand = np.unique(np.argmin(d2, axis=1))
        if len(cand) < 2:
            continue
        dist, pred = csgraph.dijkstra(graph, directed=False, indices=cand, return_predecessors=True)
        sub = dist[:, cand]
        sub[~np.isfinite(sub)] = -1.0
        a, b = np.unravel_index(int(np.argmax(sub)), sub.shape)
        if sub[a, b] <= 0:
            continue
        if centring > 0 and groups.boundary_distance is not None:
            d = groups.boundary_distance[verts]
            d = np.where(np.isfinite(d), d, 0.0)
            coo = graph.tocoo()
            mid = 0.5 * (d[coo.row] + d[coo.col])
            centred = sparse.csr_matrix((coo.data * centring / (centring + mid), (coo.row, coo.col)),
                                        shape=graph.shape)
            _, pred_c = csgraph.dijkstra(centred, directed=False, indices=int(cand[a]), return_predecessors=True)
            path = _walk(pred_c, int(cand[a]), int(cand[b]))
            path = _trim_to_middle(path, d)
        else:
            path = _walk(pred[a], int(cand[a]), int(cand[b]))
        guide = fitted_guide(gp[path], g, "shortest", order=order, smoothing=smoothing)
        if guide is not None:
            out.append(guide)
    return out


def fitted_guide(path: np.ndarray, group: int, strategy: str, *, order: int, smoothing: float) -> GuideCurve | None:
    """The guide of a (K, 3) vertex path: its order-``order`` smoothing spline, or None when the
    path is too short to fit (fewer than two distinct points)."""
    try:
        spline = fit_spline(path, order=order, smoothing=smoothing)
    except ValueError:
        return None
    return GuideCurve(spline, path, group, strategy)


def _trim_to_middle(path: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Drop the stretches at either end that run from the corner vertex to the middle.

    The extremities are the vertices nearest the box's corners, at the side of the group's
    end; the path's first and last few vertices run across to the middle line. They are the
    ones less than half the path's median distance from the boundary; at most a sixth of the
    path goes from each end.
    """
    dp = d[path]
    inside = np.flatnonzero(dp >= 0.5 * np.median(dp))
    if len(inside) < 2:
        return path
    cap = len(path) // 6
    start = min(int(inside[0]), cap)
    stop = max(int(inside[-1]), len(path) - 1 - cap)
    return path[start:stop + 1]


def _walk(pred: np.ndarray, source: int, target: int) -> np.ndarray:
    """Vertex sequence source → target from a Dijkstra predecessor row."""
    seq = [target]
    while seq[-1] != source:
        p = int(pred[seq[-1]])
        if p < 0:
            break
        seq.append(p)
    return np.array(seq[::-1], dtype=np.int64)


Strategy = Callable[..., list[GuideCurve]]


def _skeleton(*args, **kwargs) -> list[GuideCurve]:
    from .skeleton import skeleton_guides  # imported late: skeleton imports this module

    return skeleton_guides(*args, **kwargs)


#: Guide strategies by the name used in ``guides.strategy``.
STRATEGIES: dict[str, Strategy] = {"shortest": shortest_path_guides, "skeleton": _skeleton}


def generate_guides(points: np.ndarray, triangles: np.ndarray, groups: Groups, *, strategy: str = "shortest",
                    order: int = 6, smoothing: float = 0.5, centring: float = 1.0) -> list[GuideCurve]:
    """Run the named strategy (see :data:`STRATEGIES`); ``auto`` runs them all and keeps the one
    that made the most guides (the paper's rule); on a tie, the one whose guides are longer
    in total (they cover more of the strands)."""
    kw = dict(order=order, smoothing=smoothing, centring=centring)
    if strategy != "auto":
        return STRATEGIES[strategy](points, triangles, groups, **kw)

    def score(guides: list[GuideCurve]) -> tuple[int, float]:
        return len(guides), sum(g.spline.length_estimate() for g in guides)
    results = [STRATEGIES[name](points, triangles, groups, **kw) for name in STRATEGIES]
    return max(results, key=score)
