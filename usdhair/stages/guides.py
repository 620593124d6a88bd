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
from scipy.spatial import cKDTree

from ..curves import Spline, fit_spline
from ..guides import Guides
from ..params import GuidesParams
from .groups import Groups, edge_graph, obb, obb_corners

#: samples per mm of the dense polylines strategies return (plausibility resamples them)
SAMPLES_PER_MM = 2.0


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

    def dense(self) -> np.ndarray:
        """(J, 3) the spline sampled :data:`SAMPLES_PER_MM` times per mm."""
        return self.spline.evaluate(np.linspace(0, 1, max(16, int(self.spline.length_estimate() * SAMPLES_PER_MM))))


def as_guides(curves: list[GuideCurve], kind: str) -> Guides:
    """The record of a strategy's guides: dense polylines, their kind and their group."""
    return Guides.make([c.dense() for c in curves], kind, group=np.array([c.group for c in curves], dtype=np.int64))


def shortest_path_guides(points: np.ndarray, triangles: np.ndarray, groups: Groups,
                         params: GuidesParams) -> list[GuideCurve]:
    """One guide per group (or per branch of a group, with ``params.branches``) along the
    longest of the shortest paths between its extremities.

    Parameters
    ----------
    points : (N, 3) mm.
    triangles : (M, 3).
    groups : strand groups (:func:`usdhair.stages.groups.strand_groups`).
    params : ``spline_order``, ``smoothing`` (RMS distance in mm allowed between the path
        vertices and the spline), ``centring`` (mm, see the module docstring; 0 for the plain
        shortest path) and ``branches``.
    """
    pts = np.asarray(points, dtype=np.float64)
    out: list[GuideCurve] = []
    for g, verts, local in groups.submeshes(triangles):
        gp = pts[verts]
        graph = edge_graph(gp, local)
        d = None
        if groups.boundary_distance is not None:
            d = groups.boundary_distance[verts]
            d = np.where(np.isfinite(d), d, 0.0)
        metric = _centred(graph, d, params.centring) if (params.centring > 0 and d is not None) else graph
        if params.branches:
            paths = branch_paths(gp, metric, d if d is not None else np.zeros(len(gp)),
                                 min_length=params.min_branch_length)
        else:
            paths = _corner_path(gp, graph, metric, d, params.centring)
        for path in paths:
            guide = fitted_guide(gp[path], g, "shortest", order=params.spline_order, smoothing=params.smoothing)
            if guide is not None:
                out.append(guide)
    return out


def _centred(graph: sparse.csr_matrix, d: np.ndarray, centring: float) -> sparse.csr_matrix:
    coo = graph.tocoo()
    mid = 0.5 * (d[coo.row] + d[coo.col])
    return sparse.csr_matrix((coo.data * centring / (centring + mid), (coo.row, coo.col)), shape=graph.shape)


def _corner_path(gp: np.ndarray, graph, metric, d, centring: float) -> list[np.ndarray]:
    """The paper's path: between the two of the group's OBB-corner vertices farthest apart
    along the mesh (then centred, when ``centring`` > 0)."""
    corners = obb_corners(*obb(gp))
    d2 = ((corners[:, None, :] - gp[None, :, :]) ** 2).sum(axis=2)
    cand = np.unique(np.argmin(d2, axis=1))
    if len(cand) < 2:
        return []
    dist, pred = csgraph.dijkstra(graph, directed=False, indices=cand, return_predecessors=True)
    sub = dist[:, cand]
    sub[~np.isfinite(sub)] = -1.0
    a, b = np.unravel_index(int(np.argmax(sub)), sub.shape)
    if sub[a, b] <= 0:
        return []
    if centring > 0 and d is not None:
        _, pred_c = csgraph.dijkstra(metric, directed=False, indices=int(cand[a]), return_predecessors=True)
        return [_trim_to_middle(_walk(pred_c, int(cand[a]), int(cand[b])), d)]
    return [_walk(pred[a], int(cand[a]), int(cand[b]))]


def branch_paths(gp: np.ndarray, metric: sparse.csr_matrix, d: np.ndarray, *, min_length: float,
                 max_branches: int = 12) -> list[np.ndarray]:
    """Vertex paths along every branch of a group (beyond the paper, which takes one path
    per group): the longest path by a double sweep (the farthest vertex from the deepest
    one, then the farthest from that), then, while a part of the group farther than its own
    half-width from every path is still longer than ``min_length``, that part's longest path,
    joined to the nearest path already taken (grooves that merge meet in a Y)."""
    n = len(gp)
    if n < 3:
        return []
    covered = np.zeros(n, dtype=bool)
    paths: list[np.ndarray] = []
    for _ in range(max_branches):
        free = np.flatnonzero(~covered)
        if len(free) < 3:
            break
        sub = metric[free][:, free]
        ncomp, lab = csgraph.connected_components(sub, directed=False)
        best = None
        for c in range(ncomp):
            members = free[lab == c]
            if len(members) < 3:
                continue
            ext = np.ptp(gp[members], axis=0).max()
            if ext >= min_length and (best is None or ext > best[0]):
                best = (ext, members)
        if best is None:
            break
        path = _double_sweep(metric, best[1], d)
        if paths:
            path = _join_to_taken(metric, path, np.concatenate(paths), covered)
        if len(path) < 2 or np.linalg.norm(np.diff(gp[path], axis=0), axis=1).sum() < min_length:
            covered[best[1]] = True
            continue
        path = _trim_to_middle(path, d)
        paths.append(path)
        covered |= _near_path(gp, path, d)
    return paths


def _double_sweep(metric: sparse.csr_matrix, members: np.ndarray, d: np.ndarray) -> np.ndarray:
    sub = metric[members][:, members]
    start = int(np.argmax(d[members]))
    dist = csgraph.dijkstra(sub, directed=False, indices=start)
    u = int(np.argmax(np.where(np.isfinite(dist), dist, -1)))
    dist, pred = csgraph.dijkstra(sub, directed=False, indices=u, return_predecessors=True)
    v = int(np.argmax(np.where(np.isfinite(dist), dist, -1)))
    return members[_walk(pred, u, v)]


def _near_path(gp: np.ndarray, path: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Vertices within the band a path runs along: closer to it than 1.3 × its half-width
    there (the boundary distance at the path's vertex) plus 1 mm."""
    tree = cKDTree(gp[path])
    dist, j = tree.query(gp)
    return dist <= 1.3 * d[path][j] + 1.0


def _join_to_taken(metric: sparse.csr_matrix, path: np.ndarray, taken: np.ndarray, covered: np.ndarray) -> np.ndarray:
    """Extend a branch's path at its end nearer the paths already taken, along the mesh, to the
    nearest vertex of one of them."""
    dist, pred = csgraph.dijkstra(metric, directed=False, indices=[int(path[0]), int(path[-1])],
                                  return_predecessors=True)
    reach = dist[:, taken]
    k = np.unravel_index(int(np.argmin(reach)), reach.shape)
    if not np.isfinite(reach[k]):
        return path
    end, target = k[0], int(taken[k[1]])
    link = _walk(pred[end], int(path[0] if end == 0 else path[-1]), target)
    return np.concatenate([link[::-1], path[1:]]) if end == 0 else np.concatenate([path, link[1:]])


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


def generate_guides(points: np.ndarray, triangles: np.ndarray, groups: Groups, params: GuidesParams, *,
                    curvature=None, threshold: float | None = None, parting_points: np.ndarray | None = None) -> Guides:
    """Run the named strategy (see :data:`STRATEGIES`); ``auto`` runs the paper's two and keeps
    the one that made the most guides (the paper's rule); on a tie, the one whose guides are
    longer in total (they cover more of the strands). ``groove`` (beyond the paper) traces the
    valleys themselves and needs the ``curvature`` and its ``threshold``. Returns dense
    polylines (their kind is the strategy, their ``group`` attribute the strand group)."""
    if params.strategy == "groove":
        from .grooves import groove_guides

        return groove_guides(points, triangles, curvature, params, threshold=threshold, parting_points=parting_points)
    if params.strategy != "auto":
        return as_guides(STRATEGIES[params.strategy](points, triangles, groups, params), params.strategy)

    def score(guides: list[GuideCurve]) -> tuple[int, float]:
        return len(guides), sum(g.spline.length_estimate() for g in guides)
    results = {name: STRATEGIES[name](points, triangles, groups, params) for name in STRATEGIES}
    name = max(results, key=lambda k: score(results[k]))
    return as_guides(results[name], name)


def extend_along_grooves(guides: Guides, points: np.ndarray, triangles: np.ndarray, k_min: np.ndarray,
                         along: np.ndarray, *, outer: np.ndarray | None, threshold: float, length: float,
                         step: float = 0.5, max_turn: float = 35.0,
                         parting_points: np.ndarray | None = None, proximity=None) -> tuple[Guides, int]:
    """Each guide carried on at both ends along its groove, on the sculpt, until the groove
    fades (the surface across it is no longer concave, half the curvature ``threshold``), turns
    away from the guide by more than ``max_turn`` degrees (a parting's crease runs across the
    strands), leaves the outer surface or comes near the painted parting (its crease is a
    valley too); at most ``length`` mm at each end.

    Beyond the paper: the curvature test keeps a groove's middle but not where it fades in
    and out (at a parting, a whorl, a soft hairline, in a hem), and the guide's root must be
    where the strand leaves the scalp, not where its groove is deepest.

    ``proximity``: the sculpt's :class:`~usdhair.geometry.MeshProximity`, when one is built
    already. Returns the guides (dense polylines) and the number of millimetres added.
    """
    from ..geometry import MeshProximity

    if length <= 0 or not len(guides):
        return guides, 0
    from .grooves import PARTING_CLEAR

    prox = proximity if proximity is not None else MeshProximity(points, triangles)
    ptree = cKDTree(parting_points) if parting_points is not None and len(parting_points) else None
    curves = [np.asarray(c, dtype=np.float64) for c in guides.curves]
    ends = np.array([[c[0], c[-1]] for c in curves]).reshape(-1, 3)
    back = np.array([[_point_back(c, 4.0), _point_back(c[::-1], 4.0)] for c in curves]).reshape(-1, 3)
    t = ends - back
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    p = ends.copy()
    active = np.ones(len(p), dtype=bool)
    added: list[list[np.ndarray]] = [[] for _ in range(len(p))]
    cos_turn = np.cos(np.radians(max_turn))
    for _ in range(int(length / step)):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        c, _, tri = prox.query(p[idx] + step * t[idx])
        f = triangles[tri]
        concave = k_min[f].mean(axis=1) < 0.15 * threshold
        a_n = _face_line(along, f, t[idx])
        straight = np.einsum("ij,ij->i", a_n, t[idx]) >= cos_turn
        ok = concave & straight
        if outer is not None:
            ok &= np.all(outer[f], axis=1)
        if ptree is not None:
            # bounded, as the grooves' parting test (a strip's tree answers far points slowly)
            ok &= ptree.query(c, distance_upper_bound=2.0 * PARTING_CLEAR)[0] > PARTING_CLEAR
        for j in np.flatnonzero(ok):
            added[idx[j]].append(c[j])
        new_t = 0.7 * t[idx] + 0.3 * a_n
        t[idx] = new_t / np.maximum(np.linalg.norm(new_t, axis=1, keepdims=True), 1e-12)
        p[idx[ok]] = c[ok]
        active[idx[~ok]] = False
    out = [np.concatenate([np.array(added[2 * i][::-1]).reshape(-1, 3), cv, np.array(added[2 * i + 1]).reshape(-1, 3)])
           for i, cv in enumerate(curves)]
    return guides.replace(curves=out), int(sum(len(a) for a in added) * step)


def _face_line(along: np.ndarray, faces: np.ndarray, towards: np.ndarray) -> np.ndarray:
    """(P, 3) unit groove direction of each face, pointing along ``towards``: the mean of its
    corners' line directions, made to agree in sign first (a line field has no sign)."""
    a0 = along[faces[:, 0]]
    a = sum(along[faces[:, k]] * np.sign(np.einsum('ij,ij->i', along[faces[:, k]], a0))[:, None] for k in range(3))
    a_n = a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)
    return a_n * np.sign(np.einsum("ij,ij->i", a_n, towards))[:, None]


def _point_back(c: np.ndarray, distance: float) -> np.ndarray:
    """The point ``distance`` mm along the polyline from its first point (its last if shorter)."""
    seg = np.linalg.norm(np.diff(c, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    j = min(int(np.searchsorted(s, distance)), len(c) - 1)
    return c[j]


def extend_roots_to_parting(guides: Guides, points: np.ndarray, triangles: np.ndarray, parting_points: np.ndarray,
                            *, reach: float, stop: float, step: float = 0.5, max_turn: float = 40.0,
                            proximity=None) -> tuple[Guides, int]:
    """Carry each root within ``reach`` mm of the painted parting on towards it, over the
    sculpt along the guide's own direction, until ``stop`` mm from the parting line (or the
    surface turns by more than ``max_turn`` degrees: the crease's wall).

    Beyond the paper: hair leaves the scalp at the parting, but its groove only starts a few mm
    beside the crease and is shallow there, so curvature finds the guide's root late; the
    growth to the scalp then starts from the wrong place. ``proximity`` as for
    :func:`extend_along_grooves`. Returns the guides and mm added.
    """
    from ..geometry import MeshProximity

    if not len(guides) or parting_points is None or not len(parting_points):
        return guides, 0
    ptree = cKDTree(parting_points)
    curves = [np.asarray(c, dtype=np.float64) for c in guides.curves]
    roots = np.array([c[0] for c in curves])
    d0, _ = ptree.query(roots)
    sel = np.flatnonzero(d0 < reach)
    if len(sel) == 0:
        return guides, 0
    prox = proximity if proximity is not None else MeshProximity(points, triangles)
    p = roots[sel].copy()
    t = p - np.array([_point_back(curves[i], 4.0) for i in sel])
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    _, _, tri0 = prox.query(p)
    n0 = prox.face_normals[tri0]
    added: list[list[np.ndarray]] = [[] for _ in sel]
    active = np.ones(len(sel), dtype=bool)
    cos_turn = np.cos(np.radians(max_turn))
    for _ in range(int(reach / step)):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        c, _, tri = prox.query(p[idx] + step * t[idx])
        d, _ = ptree.query(c, distance_upper_bound=2.0 * stop + 1.0)  # bounded, as in extend_along_grooves
        ok = (d > stop) & (np.einsum("ij,ij->i", prox.face_normals[tri], n0[idx]) >= cos_turn)
        for k in np.flatnonzero(ok):
            added[idx[k]].append(c[k])
        p[idx[ok]] = c[ok]
        active[idx[~ok]] = False
    out = list(curves)
    total = 0
    for k, i in enumerate(sel):
        if added[k]:
            out[i] = np.concatenate([np.array(added[k][::-1]), curves[i]])
            total += len(added[k])
    return guides.replace(curves=out), int(total * step)
