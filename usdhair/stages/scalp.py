"""§3.8 Scalp connection: grow every guide backwards from its root until it reaches the scalp.

The scalp polygons are subdivided until every piece is smaller than ``max_triangle_area``
mm²; S(p) is the unit direction from p to the nearest of their vertices (computed exactly at
p with a KD-tree, which is the paper's field S on an arbitrarily fine grid, so it extends
wherever growth goes), H(p) the hair-flow field. From the root p_1, with d_1 the reversed
growing direction there:

    d_{i+1} = t [S(p_i) − ½ H(p_i)] + (1 − t) d_i,   p_{i+1} = p_i + δ d_{i+1} / ‖d_{i+1}‖

(the direction is normalised so every step is δ long). Growth stops when a point enters the
head (SDF < 0); the crossing is found by bisection and the root placed exactly on the head
surface. Beyond the paper (whose long-hair roots land on cheeks and ears), a root must land
**on the scalp**: a guide whose growth enters the head off the scalp, or does not reach it
within ``max_growth`` mm, is grown again following S alone (t = 1), sliding over the head
wherever a step would enter it off the scalp; if that still misses, its root is the centre of
the nearest scalp triangle, reached by a straight segment pushed out of the head. Such guides
are flagged ``steered``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..curves import resample
from ..geometry import MeshProximity, sample_triangles
from .flowfield import FlowField
from .headsdf import HeadSDF
from .repulsion import push_out


@dataclass(frozen=True, eq=False)
class ScalpConnection:
    """Result of :func:`connect_to_scalp`.

    Attributes
    ----------
    guides : (K_i, 3) polylines, the root on the head surface first.
    on_scalp : (n,) bool, roots on a scalp triangle.
    steered : (n,) bool, guides that needed the steering beyond the paper.
    grown_length : (n,) mm added at the root end.
    root_distance : (n,) mm from each root to the scalp surface.
    scalp_points : number of points of the subdivided scalp.
    """

    guides: list[np.ndarray]
    on_scalp: np.ndarray
    steered: np.ndarray
    grown_length: np.ndarray
    root_distance: np.ndarray
    scalp_points: int


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _grow(starts: np.ndarray, d0: np.ndarray, *, sdf: HeadSDF, flow: FlowField | None, scalp_tree: cKDTree,
          scalp_pts: np.ndarray, rate: float, step: float, max_steps: int, scalp_triangle: np.ndarray | None = None,
          offset: float = 0.2, barrier: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
          ) -> tuple[list[list[np.ndarray]], np.ndarray]:
    """Grow all guides at once; returns each path (outside points) and the entry index flags.

    With ``scalp_triangle`` (steering), a step that enters the head off the scalp is pushed
    back onto the surface and growth goes on, so the guide slides over the head to the scalp.
    With ``barrier`` = (point, unit normal, (n,) side ±1) a guide may not cross that plane (the
    parting): a step that would is put back 0.5 mm on its side and loses its crossing component.

    Returns
    -------
    paths : per guide, the points added (first = the old root's successor), the last one the
        surface crossing when the growth entered the head.
    entered : (n,) bool.
    """
    n = len(starts)
    p = starts.copy()
    d = _unit(d0)
    paths: list[list[np.ndarray]] = [[] for _ in range(n)]
    active = np.ones(n, dtype=bool)
    entered = np.zeros(n, dtype=bool)
    for _ in range(max_steps):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        pa = p[idx]
        _, near = scalp_tree.query(pa)
        S = _unit(scalp_pts[near] - pa)
        target = S - 0.5 * flow.sample(pa) if (flow is not None and rate < 1.0) else S
        d[idx] = _unit(rate * target + (1.0 - rate) * d[idx])
        q = pa + step * d[idx]
        if barrier is not None:
            c0, nrm, side = barrier
            h = (q - c0) @ nrm
            cross = np.sign(h) != side[idx]
            if cross.any():
                q[cross] -= (h[cross] - 0.5 * side[idx][cross])[:, None] * nrm
                dd = d[idx][cross]
                d[idx[cross]] = _unit(dd - np.outer(dd @ nrm, nrm))
        f = sdf.distance(q)
        hit = f < 0
        for j, i in enumerate(idx):
            if hit[j]:
                x = _crossing(sdf, pa[j], q[j])
                if scalp_triangle is not None and not _on_scalp(sdf, x, scalp_triangle):
                    q[j], _ = push_out(q[j][None], sdf, offset=offset)
                    q[j] = q[j]
                    paths[i].append(q[j].copy())
                    continue
                paths[i].append(x)
                entered[i] = True
                active[i] = False
            else:
                paths[i].append(q[j])
        p[idx] = q
    return paths, entered


def _crossing(sdf: HeadSDF, outside: np.ndarray, inside: np.ndarray, iters: int = 20) -> np.ndarray:
    """Point on the segment where the distance changes sign, by bisection, snapped to the mesh."""
    a, b = outside.copy(), inside.copy()
    for _ in range(iters):
        m = 0.5 * (a + b)
        if sdf.distance(m[None])[0] < 0:
            b = m
        else:
            a = m
    c, _, _ = sdf.proximity.query(0.5 * (a + b))
    return c[0]


def connect_to_scalp(guides: list[np.ndarray], *, sdf: HeadSDF, flow: FlowField | None,
                     scalp_points: np.ndarray, scalp_triangle: np.ndarray, rate: float = 0.15, step: float = 2.0,
                     max_growth: float = 200.0, segment_length: float = 2.0, push_offset: float = 0.2,
                     attach_distance: float = 1.0,
                     parting_plane: tuple[np.ndarray, np.ndarray] | None = None) -> ScalpConnection:
    """Grow guides backwards to the scalp.

    Parameters
    ----------
    guides : (K_i, 3) polylines in mm, root first.
    sdf : head distance field (its closed mesh decides which triangle a root lies on).
    flow : hair-flow field H, or None to follow S alone.
    scalp_points : (Q, 3) vertices of the subdivided scalp (:func:`scalp_point_cloud`).
    scalp_triangle : (M',) bool over ``sdf.triangles``, the scalp triangles.
    rate, step : t and δ of Eq. 6–7.
    max_growth : longest growth before steering (mm).
    attach_distance : a root already this close to the scalp is attached where it is (mm).
    parting_plane : (point, unit normal) of the part; beyond the paper, growth keeps each guide
        on the side of it where the guide lies (the paper's growth carries roots across it).
    """
    n = len(guides)
    tree = cKDTree(scalp_points)
    roots = np.array([g[0] for g in guides]) if n else np.zeros((0, 3))
    d0 = np.array([g[0] - g[min(2, len(g) - 1)] for g in guides]) if n else np.zeros((0, 3))
    max_steps = int(np.ceil(max_growth / step))
    grown: list[np.ndarray] = [np.zeros((0, 3))] * n
    on_scalp = np.zeros(n, dtype=bool)
    steered = np.zeros(n, dtype=bool)
    # Roots already on the scalp (a sculpt that touches it) stay.
    # "On the scalp" means within attach_distance of a scalp triangle (a root on the scalp's
    # border may lie nearer the triangle beside it).
    scalp_prox = MeshProximity(sdf.points, sdf.triangles[scalp_triangle])
    _, dist, _ = scalp_prox.query(roots)
    attached = dist <= attach_distance
    on_scalp[attached] = True
    todo = np.flatnonzero(~attached)
    sides = None
    if parting_plane is not None and n:
        c0, nrm = parting_plane
        centroids = np.array([np.asarray(g).mean(axis=0) for g in guides])
        sides = np.where((centroids - c0) @ nrm >= 0, 1.0, -1.0)

    def barrier(sel: np.ndarray):
        return None if sides is None else (parting_plane[0], parting_plane[1], sides[sel])
    if len(todo):
        paths, entered = _grow(roots[todo], d0[todo], sdf=sdf, flow=flow, scalp_tree=tree, scalp_pts=scalp_points,
                               rate=rate, step=step, max_steps=max_steps, barrier=barrier(todo))
        retry = []
        for k, i in enumerate(todo):
            if entered[k] and _on_scalp(sdf, paths[k][-1], scalp_triangle):
                grown[i] = np.array(paths[k])
                on_scalp[i] = True
            else:
                retry.append(i)
        if retry:
            retry = np.array(retry)
            steered[retry] = True
            paths, entered = _grow(roots[retry], d0[retry], sdf=sdf, flow=None, scalp_tree=tree,
                                   scalp_pts=scalp_points, rate=1.0, step=step, max_steps=2 * max_steps,
                                   scalp_triangle=scalp_triangle, offset=push_offset, barrier=barrier(retry))
            for k, i in enumerate(retry):
                if entered[k] and _on_scalp(sdf, paths[k][-1], scalp_triangle):
                    grown[i] = np.array(paths[k])
                    on_scalp[i] = True
                else:
                    grown[i] = _straight_to_scalp(roots[i], sdf, scalp_triangle, step, push_offset)
    out, lengths = [], np.zeros(n)
    for i, g in enumerate(guides):
        extra = grown[i]
        if len(extra):
            full = np.concatenate([extra[::-1], g])
            lengths[i] = float(np.linalg.norm(np.diff(np.concatenate([g[:1], extra]), axis=0), axis=1).sum())
        else:
            full = np.array(g, dtype=np.float64)
        root = full[0].copy()
        full = resample(full, segment_length)
        full[0] = root  # resampling keeps the ends, but be exact about the root
        out.append(full)
    final_roots = np.array([g[0] for g in out]) if n else np.zeros((0, 3))
    _, rdist, _ = scalp_prox.query(final_roots)
    root_on = rdist <= attach_distance
    return ScalpConnection(out, root_on, steered, lengths, rdist, len(scalp_points))


def _on_scalp(sdf: HeadSDF, point: np.ndarray, scalp_triangle: np.ndarray) -> bool:
    _, _, tri = sdf.proximity.query(point[None])
    return bool(scalp_triangle[tri[0]])


def _straight_to_scalp(root: np.ndarray, sdf: HeadSDF, scalp_triangle: np.ndarray, step: float,
                       offset: float) -> np.ndarray:
    """Points from just after ``root`` to the centre of the nearest scalp triangle, pushed out
    of the head (the last resort; the centre, not a vertex, so the root is on that triangle)."""
    centres = sdf.points[sdf.triangles[scalp_triangle]].mean(axis=1)
    _, j = cKDTree(centres).query(root)
    target = centres[j]
    length = float(np.linalg.norm(target - root))
    n = max(1, int(np.ceil(length / step)))
    seg = root + np.linspace(0, 1, n + 1)[1:, None] * (target - root)
    body, _ = push_out(seg[:-1], sdf, offset=offset)
    return np.concatenate([body, target[None]])


def scalp_point_cloud(points: np.ndarray, triangles: np.ndarray, scalp_triangle: np.ndarray, *,
                      max_triangle_area: float = 8.0) -> np.ndarray:
    """Vertices of the scalp triangles subdivided below ``max_triangle_area`` mm²."""
    return sample_triangles(points, np.asarray(triangles)[scalp_triangle], max_area=max_triangle_area)
