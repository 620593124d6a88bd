"""§3.8 Scalp connection: grow every guide backwards from its root until it reaches the scalp.

The scalp polygons are subdivided until every piece is smaller than ``max_triangle_area``
mm² (their vertices stand in where the closest point lies across the parting); S(p) is the
unit direction from p to the closest point of the scalp surface (computed exactly at p, which
is the paper's field S on an arbitrarily fine grid, so it extends wherever growth goes), H(p)
the hair-flow field. From the root p_1, with d_1 the reversed growing direction there:

    d_{i+1} = t [S(p_i) − ½ H(p_i)] + (1 − t) d_i,   p_{i+1} = p_i + δ d_{i+1} / ‖d_{i+1}‖

(the direction is normalised so every step is δ long). Growth stops when a point enters the
head; the crossing is found by bisection and the root placed exactly on the head surface.
Beyond the paper (whose long-hair roots land on cheeks and ears), a root must land **on the
scalp** (within ``attach_distance`` of a scalp triangle): a guide whose growth enters the head
off the scalp, or does not reach it within ``max_growth`` mm, is grown again following S alone
(t = 1), sliding over the head wherever a step would enter it off the scalp; if that still
misses, its root is the centre of the nearest scalp triangle, reached by a straight segment
pushed out of the head. Such guides are flagged ``steered``. Every guide of a step is handled
at once (NumPy over the active guides, bisections included).

Where the hair hangs away from the head (a piece of a tail below its tie, a flared hem), the
straight way to the nearest scalp point runs through the air, and containment then cuts the
guide at its root and drops it: given the hair volume, such a guide is grown again from its
root, mostly towards the scalp and partly back along the flow (t = :data:`FLOW_RATE`, held
inside the hair as :func:`grow` does with a ``volume``), and keeps that growth where it lands
on the scalp without leaving the volume.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..curves import resample
from ..geometry import MeshProximity, sample_triangles
from ..guides import Guides
from ..params import ScalpParams
from .containment import points_inside
from .flowfield import FlowField
from .headsdf import HeadSDF
from .repulsion import push_out


@dataclass(eq=False)
class Scalp:
    """The scalp: its triangles on the closed head, the subdivided point cloud, exact queries.

    Attributes
    ----------
    triangle : (M',) bool over ``sdf.triangles``; points : (Q, 3) subdivided vertices;
    proximity : exact closest points on the scalp triangles.
    """

    triangle: np.ndarray
    points: np.ndarray
    proximity: MeshProximity

    @classmethod
    def build(cls, sdf: HeadSDF, scalp_triangles: np.ndarray, max_triangle_area: float) -> "Scalp":
        """``scalp_triangles`` (M,) bool over the head's own triangles; hole patches are never scalp."""
        mask = np.concatenate([np.asarray(scalp_triangles, dtype=bool),
                               np.zeros(len(sdf.triangles) - len(scalp_triangles), dtype=bool)])
        pts = sample_triangles(sdf.points, sdf.triangles[mask], max_area=max_triangle_area)
        return cls(mask, pts, MeshProximity(sdf.points, sdf.triangles[mask]))

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(P,) exact distance (mm) to the scalp surface."""
        return self.proximity.query(points)[1]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


@dataclass(frozen=True, eq=False)
class Growth:
    """Paths grown by :func:`grow`: (n, steps, 3) points after each root, how many each has,
    and whether each entered the head (the last point then being the crossing)."""

    track: np.ndarray
    used: np.ndarray
    entered: np.ndarray

    def path(self, i: int) -> np.ndarray:
        return self.track[i, :self.used[i]]


def grow(starts: np.ndarray, d0: np.ndarray, *, sdf: HeadSDF, flow: FlowField | None, scalp: Scalp, rate: float,
         step: float, max_steps: int, slide: bool = False, offset: float = 0.2,
         barrier: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None, volume=None) -> Growth:
    """Grow all guides at once (Eq. 6–7).

    With ``slide`` (steering), a step that enters the head off the scalp is pushed back onto
    the surface and growth goes on, so the guide slides over the head to the scalp. With
    ``barrier`` = (point, unit normal, (n,) side ±1) a guide may not cross that plane (the
    parting): a step that would is put back 0.5 mm on its side and loses its crossing component.
    With ``volume`` (:class:`~usdhair.stages.volume.HairVolume`), beyond the paper, a step near
    the hair's boundary loses its outward part: growth stays in the hair on its way down. Where
    that volume holds an open shell's hair to its sheet beyond the scalp (its ``sheet_depth``),
    growth there climbs back up the sheet: against the flow, along the sheet, held
    :data:`SHEET_KEEP` mm under it, each step keeping :data:`SHEET_MOMENTUM` of the last one's
    direction; and a step there deeper than the sheet's depth less 1 mm loses its part towards
    the head.
    """
    n = len(starts)
    p = starts.copy()
    d = _unit(d0)
    trees = _side_trees(scalp, barrier)
    track = np.zeros((n, max_steps, 3))
    used = np.zeros(n, dtype=np.int64)
    active = np.ones(n, dtype=bool)
    entered = np.zeros(n, dtype=bool)
    sheet = volume is not None and volume.sheet_depth is not None
    for _ in range(max_steps):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        pa = p[idx]
        S = _toward_scalp(pa, scalp, trees, None if barrier is None else barrier[2][idx], barrier)
        before = d[idx].copy() if sheet else None
        target = S - 0.5 * flow.sample(pa) if (flow is not None and rate < 1.0) else S
        d[idx] = _unit(rate * target + (1.0 - rate) * d[idx])
        if volume is not None:
            ds, _, nu = volume.signed_distance(pa)
            near = ds > -1.0
            out_part = np.maximum(np.einsum("ij,ij->i", d[idx], nu), 0.0) * near
            d[idx] = _unit(d[idx] - out_part[:, None] * nu)
            if sheet:
                beyond = volume.beyond_scalp(pa)
                b = np.flatnonzero(beyond)
                if len(b) and flow is not None:
                    # beyond the scalp the hair is the sheet: straight for the scalp crosses the
                    # air under it (zoo102: 32 groove guides fanned out behind the ears, up to
                    # 37 mm off the sheet); back up the sheet instead, against the flow
                    back = -flow.sample(pa[b])
                    back -= np.einsum("ij,ij->i", back, nu[b])[:, None] * nu[b]
                    back += (SHEET_GAIN * (-SHEET_KEEP - ds[b]) / step)[:, None] * nu[b]
                    d[idx[b]] = _unit((1.0 - SHEET_MOMENTUM) * _unit(back) + SHEET_MOMENTUM * before[b])
                deep = beyond & (ds < -max(volume.sheet_depth - 1.0, 0.0))
                in_part = np.minimum(np.einsum("ij,ij->i", d[idx], nu), 0.0) * deep
                d[idx] = _unit(d[idx] - in_part[:, None] * nu)
        q = pa + step * d[idx]
        if barrier is not None:
            q = _keep_side(q, idx, d, barrier)
        hit = sdf.distance(q) < 0
        if hit.any():
            h = np.flatnonzero(hit)
            x = crossings(sdf, pa[h], q[h])
            if slide:
                off = ~on_scalp(sdf, scalp, x)
                q[h[off]], _ = push_out(q[h[off]], sdf, offset=offset)
                landed = h[~off]
            else:
                landed = h
            q[landed] = x[np.isin(h, landed)]
            entered[idx[landed]] = True
            active[idx[landed]] = False
        track[idx, used[idx]] = q
        used[idx] += 1
        p[idx] = q
    return Growth(track, used, entered)


def _side_trees(scalp: Scalp, barrier) -> dict | None:
    """Scalp points on each side of the part: S points to the scalp on each guide's own side,
    since the nearest scalp point may lie just across the part and growth would then slide
    along it."""
    if barrier is None:
        return None
    c0, nrm, _ = barrier
    h = (scalp.points - c0) @ nrm
    return {sgn: (cKDTree(scalp.points[m]), scalp.points[m]) for sgn, m in ((1.0, h >= 0), (-1.0, h < 0)) if m.any()}


def _toward_scalp(pa: np.ndarray, scalp: Scalp, trees: dict | None, side: np.ndarray | None,
                  barrier=None) -> np.ndarray:
    """(P, 3) unit S of Eq. 6: towards the closest point of the scalp surface (on the guide's
    side of the part).

    The exact closest point is the limit of the paper's ever finer scalp grid, and it moves
    continuously with p. The nearest subdivided vertex does not: from a root equally far from
    two of them (a parting on a symmetric head), the last bit of rounding chose which, and the
    root landed 3.3 mm to one side or the other of where it grows straight down. Where the
    closest point lies across the part, the nearest scalp vertex on the guide's side is used.
    """
    closest, _, _ = scalp.proximity.query(pa)
    S = closest - pa
    if trees:
        c0, nrm, _ = barrier
        wrong = np.sign((closest - c0) @ nrm) != side
        for sgn, (tree, pts) in trees.items():
            m = wrong & (side == sgn)
            if m.any():
                S[m] = pts[tree.query(pa[m])[1]] - pa[m]
    return _unit(S)


def _keep_side(q: np.ndarray, idx: np.ndarray, d: np.ndarray, barrier) -> np.ndarray:
    c0, nrm, side = barrier
    h = (q - c0) @ nrm
    cross = np.sign(h) != side[idx]
    if cross.any():
        q[cross] -= (h[cross] - 0.5 * side[idx][cross])[:, None] * nrm
        dd = d[idx][cross]
        d[idx[cross]] = _unit(dd - np.outer(dd @ nrm, nrm))
    return q


def crossings(sdf: HeadSDF, outside: np.ndarray, inside: np.ndarray, iters: int = 20) -> np.ndarray:
    """(P, 3) points where each segment enters the head, by bisection (all segments at once),
    snapped to the closed mesh."""
    a, b = outside.copy(), inside.copy()
    for _ in range(iters):
        m = 0.5 * (a + b)
        ins = sdf.distance(m) < 0
        b[ins] = m[ins]
        a[~ins] = m[~ins]
    c, _, _ = sdf.proximity.query(0.5 * (a + b))
    return c


def on_scalp(sdf: HeadSDF, scalp: Scalp, points: np.ndarray) -> np.ndarray:
    """(P,) bool: the closed-head triangle nearest each point is a scalp triangle."""
    _, _, tri = sdf.proximity.query(points)
    return scalp.triangle[tri]


@dataclass(frozen=True, eq=False)
class ScalpConnection:
    """What :func:`connect_to_scalp` did: per guide, whether its root is on the scalp, whether
    it was steered, the length grown and the root's distance to the scalp."""

    on_scalp: np.ndarray
    steered: np.ndarray
    grown_length: np.ndarray
    root_distance: np.ndarray
    scalp_points: int
    #: (N,) bool: grown again along the flow, inside the hair (see the module docstring)
    regrown: np.ndarray | None = None

    def summary(self) -> dict:
        n = len(self.on_scalp)
        return {"scalp_points": self.scalp_points, "roots_on_scalp": int(self.on_scalp.sum()),
                "roots_on_scalp_share": round(float(self.on_scalp.mean()) if n else 0.0, 6),
                "steered": int(self.steered.sum()),
                "regrown_in_hair": int(self.regrown.sum()) if self.regrown is not None else 0,
                "growth_p50_mm": round(float(np.median(self.grown_length)) if n else 0.0, 3)}


def connect_to_scalp(guides: Guides, *, sdf: HeadSDF, flow: FlowField | None, scalp: Scalp, params: ScalpParams,
                     segment_length: float, push_offset: float,
                     parting_plane: tuple[np.ndarray, np.ndarray] | None = None,
                     volume=None, margin: float = 0.0, in_hair: bool = False) -> tuple[Guides, ScalpConnection]:
    """Grow guides backwards to the scalp (see the module docstring).

    Parameters
    ----------
    guides : polylines in mm, root first.
    sdf : head distance field (its closed mesh decides which triangle a root lies on).
    flow : hair-flow field H, or None to follow S alone.
    scalp : the scalp (:meth:`Scalp.build`).
    params : t (``rate``) and δ (``step``) of Eq. 6–7, ``max_growth`` before steering (mm) and
        ``attach_distance``: a root already this close to the scalp is attached where it is.
    parting_plane : (point, unit normal) of the part; beyond the paper, growth keeps each guide
        on the side of it where the guide lies (the paper's growth carries roots across it).
    volume, margin : the hair volume (containment's) and how far outside it (mm) a point may
        lie; beyond the paper, a guide whose growth leaves it is grown again inside it (see
        the module docstring). None: growth as the paper's, wherever it goes.
    in_hair : with ``volume``, every guide not on the scalp yet is grown again inside the hair,
        not only those whose growth left it: for guides that containment would cut all the
        same (a point of their growth beyond its margin once resampled and cleared off the
        head, where the growth's own points were not); each keeps the straight growth where
        the one inside the hair misses the scalp or leaves the volume too.
    """
    n = len(guides)
    curves = guides.curves
    roots = guides.roots
    d0 = np.array([g[0] - g[min(2, len(g) - 1)] for g in curves]).reshape(-1, 3)
    max_steps = int(np.ceil(params.max_growth / params.step))
    grown: list[np.ndarray] = [np.zeros((0, 3))] * n
    steered = np.zeros(n, dtype=bool)
    attached = scalp.distance(roots) <= params.attach_distance
    sides = None
    if parting_plane is not None and n:
        centroids = np.array([g.mean(axis=0) for g in curves])
        sides = np.where((centroids - parting_plane[0]) @ parting_plane[1] >= 0, 1.0, -1.0)

    def barrier(sel: np.ndarray):
        return None if sides is None else (parting_plane[0], parting_plane[1], sides[sel])
    todo = np.flatnonzero(~attached)
    if len(todo):
        g1 = grow(roots[todo], d0[todo], sdf=sdf, flow=flow, scalp=scalp, rate=params.rate, step=params.step,
                  max_steps=max_steps, barrier=barrier(todo))
        ok = g1.entered & on_scalp(sdf, scalp, g1.track[np.arange(len(todo)), np.maximum(g1.used - 1, 0)])
        for k in np.flatnonzero(ok):
            grown[todo[k]] = g1.path(k)
        retry = todo[~ok]
        if len(retry):
            steered[retry] = True
            g2 = grow(roots[retry], d0[retry], sdf=sdf, flow=None, scalp=scalp, rate=1.0, step=params.step,
                      max_steps=2 * max_steps, slide=True, offset=push_offset, barrier=barrier(retry))
            last = g2.track[np.arange(len(retry)), np.maximum(g2.used - 1, 0)]
            ok2 = g2.entered & on_scalp(sdf, scalp, last)
            for k, i in enumerate(retry):
                grown[i] = g2.path(k) if ok2[k] else _straight_to_scalp(roots[i], sdf, scalp, params.step, push_offset)
    regrown = np.zeros(n, dtype=bool)
    if volume is not None and flow is not None and len(todo):
        again = todo if in_hair else todo[_leaves(volume, [grown[i] for i in todo], margin)]
        if len(again):
            g3 = grow(roots[again], d0[again], sdf=sdf, flow=flow, scalp=scalp, rate=FLOW_RATE, step=params.step,
                      max_steps=2 * max_steps, barrier=barrier(again), volume=volume)
            last = g3.track[np.arange(len(again)), np.maximum(g3.used - 1, 0)]
            paths = [g3.path(k) for k in range(len(again))]
            ok3 = g3.entered & on_scalp(sdf, scalp, last) & ~_leaves(volume, paths, margin)
            for k in np.flatnonzero(ok3):
                grown[again[k]] = paths[k]
            regrown[again[ok3]] = True
            steered[again[ok3]] = False
    out, lengths = _prepend_growth(curves, grown, segment_length)
    final_roots = np.array([g[0] for g in out]).reshape(-1, 3)
    rdist = scalp.distance(final_roots)
    conn = ScalpConnection(rdist <= params.attach_distance, steered, lengths, rdist, len(scalp.points), regrown)
    new = guides.replace(curves=out, rootOnScalp=conn.on_scalp.astype(np.int64),
                         steered=guides.get("steered") | steered.astype(np.int64), rootDistance=rdist)
    return new, conn


#: t of Eq. 6 for a guide grown again inside the hair: mostly towards the scalp. At the paper's
#: 0.15 the growth followed the flow back from a tail's top through the tie and looped where
#: the flow converges there (tuning shot zoo019); at 0.6 it runs down into the tie and to the
#: scalp under it, and the tuning seeds' coverage gains the same (zoo019 0.885 -> 0.919)
FLOW_RATE = 0.6
#: growth back up an open sheet beyond the scalp runs this deep (mm) under it, as traced guides
#: run (:data:`usdhair.stages.completion.DEPTH`): each step's direction gets SHEET_GAIN of its
#: depth's error (over the step's length) towards that depth, then keeps SHEET_MOMENTUM of the
#: last step's direction (so some 5 % of the error is corrected a step): the flow interpolated
#: from guides on a curly sheet turns from voxel to voxel, and with half the error corrected a
#: step and no momentum the climb zig-zagged (zoo102: the flow median 7.8° -> 11.3°, 9.7° with
#: these)
SHEET_KEEP, SHEET_GAIN, SHEET_MOMENTUM = 2.5, 0.15, 0.7


def _leaves(volume, paths: list[np.ndarray], margin: float) -> np.ndarray:
    """(len(paths),) whether each growth (its points from the guide's old root to the scalp)
    has a point more than ``margin`` mm outside the hair volume, as containment judges it (the
    last point, the new root on the scalp, is not judged: the volume's test is not defined
    there)."""
    paths = [np.asarray(q, dtype=np.float64).reshape(-1, 3)[:-1] for q in paths]
    sizes = np.array([len(q) for q in paths], dtype=np.int64)
    out = np.zeros(len(paths), dtype=bool)
    inside = points_inside(paths, volume, margin)
    out[np.unique(np.repeat(np.arange(len(paths)), sizes)[~inside])] = True
    return out


def _prepend_growth(curves, grown: list[np.ndarray], segment_length: float) -> tuple[list[np.ndarray], np.ndarray]:
    """Each guide with its growth (grown from the root outwards) put before it, resampled;
    and the length grown (mm)."""
    out, lengths = [], np.zeros(len(curves))
    for i, g in enumerate(curves):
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
    return out, lengths


def _straight_to_scalp(root: np.ndarray, sdf: HeadSDF, scalp: Scalp, step: float, offset: float) -> np.ndarray:
    """Points from just after ``root`` to the centre of the nearest scalp triangle, pushed out
    of the head (the last resort; the centre, not a vertex, so the root is on that triangle)."""
    centres = sdf.points[sdf.triangles[scalp.triangle]].mean(axis=1)
    _, j = cKDTree(centres).query(root)
    target = centres[j]
    length = float(np.linalg.norm(target - root))
    n = max(1, int(np.ceil(length / step)))
    seg = root + np.linspace(0, 1, n + 1)[1:, None] * (target - root)
    body, _ = push_out(seg[:-1], sdf, offset=offset)
    return np.concatenate([body, target[None]])
