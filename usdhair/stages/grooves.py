"""§3.2, a third strategy beyond the paper's two: ``groove``, guides traced along the sculpt's
groove valleys.

The paper fits one curve per group of concave triangles; a group is only a strand when
the grooves stay apart all along, and on real sculpts they merge at whorls and hems, break
where they fade or wave, and thin to a triangle's width on coarse meshes. Here each guide
follows one valley on the surface itself, the way a groomer's pen follows a groove:

* seeds: the most concave outer vertices (curvature across below the threshold), deepest
  first, a round's seeds 30 mm apart, none within 3 mm of a traced valley;
* a step: ``step`` mm along the current direction, projected onto the (denoised) surface,
  then moved across the groove to the bottom of the valley there (the lowest point of the
  surface's height over the base plane, on a segment across, refined by a parabola; where the
  plane is tilted more than the valley's walls rise, the lowest point once the tilt is taken
  out), and the direction renewed from the move and the sculpt's strand direction;
* a groove that fades (the curvature across no longer concave) is bridged along the current
  direction for up to ``max_gap`` mm and the valley caught again beyond; a valley that never
  comes back ends at its last concave point;
* a trace ends where it meets a valley already traced (grooves that merge meet in a Y), where
  it leaves the surface turned away from the head (a hem's fold, a curl's underside), turns
  back, or has no surface under it.

All tracers of a round step at once (NumPy over the active ones). The guides have kind
``groove``; their root is chosen later (§3.4).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..geometry import GridNeighbours, blue_noise, query_workers
from ..guides import Guides
from ..params import GuidesParams
from .curvature import Curvature

#: across-groove search: half-length (mm) and samples of the segment the valley bottom is
#: looked for on, and the largest move towards it per step (mm)
SNAP_HALF, SNAP_SAMPLES, SNAP_MOVE = 3.0, 25, 0.5
#: a profile across that shows no valley is read again with its tilt taken out where that
#: leaves a valley at least this deep (mm; see :func:`_snap`)
TILT_DEPTH = 0.15
#: seeds of one round are at least this far apart (mm); none within ``TAKEN`` mm of a traced
#: valley, and a trace stops when it comes within ``MERGE`` mm of one
SEED_SPACING, TAKEN, MERGE = 30.0, 3.0, 1.2
#: seed candidates of a round: the deepest vertex per cube of this side (mm)
SEED_CELL = 5.0
#: base normals average the normals of about BASE_NEIGHBOURS points BASE_SPACING mm apart
#: (a disc of about 4.5 mm radius)
BASE_SPACING, BASE_NEIGHBOURS = 1.0, 64
#: no groove is traced this close to a painted parting (mm): its crease is a valley too
PARTING_CLEAR = 5.0
MAX_TURN_COS = np.cos(np.radians(50.0))


class SurfaceQuery:
    """Nearest-vertex queries on a mesh's denoised vertices, with their attributes.

    ``usable`` is False where no groove may be traced: faces turned towards the head, and the
    parting's crease (a valley along the part, which the strands leave across).
    """

    def __init__(self, curv: Curvature, parting_points: np.ndarray | None = None) -> None:
        self.p = curv.points
        self.n = curv.normals
        self.k = curv.k_min
        self.along = curv.along()[0]
        self.outer = curv.outer if curv.outer is not None else np.ones(len(self.p), dtype=bool)
        self.usable = self.outer.copy()
        if parting_points is not None and len(parting_points):
            # bounded: a parting is a thin strip, and a tree of it answers an unbounded
            # nearest query from far away slowly (19 s for the 2M bench's 1M vertices, 0.2 s
            # bounded); beyond the bound the distance is inf, and the test the same
            d, _ = cKDTree(parting_points).query(self.p, distance_upper_bound=2.0 * PARTING_CLEAR)
            self.usable &= d > PARTING_CLEAR
        self.tree = cKDTree(self.p)
        # the 4 or 8 nearest vertices of thousands of points per step, near the surface: a
        # grid's rings find them twice as fast as the k-d tree (the same neighbours but for the
        # order of equal distances), which stays faster for the one nearest
        self.grid = GridNeighbours(self.p, per_cell=3.0)
        # the base's normals: the surface's normals averaged over a groove's width, so that the
        # plane a valley's bottom is looked for against is not tilted by the groove's walls
        sub = blue_noise(self.p, BASE_SPACING)
        # a grid's rings again (cells of about a quarter of the disc's points), and the normals
        # summed as they are found: the k-d tree's 64 neighbours and their (P, 64, 3) gather
        # were a fifth of the tracing on curly sculpts
        self._sub_grid = GridNeighbours(self.p[sub], per_cell=BASE_NEIGHBOURS / 4)
        self._sub_n = self.n[sub]

    def base_normal(self, x: np.ndarray) -> np.ndarray:
        n = self._sub_grid.neighbour_sums(x, min(BASE_NEIGHBOURS, len(self._sub_n)), self._sub_n)
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)

    def project(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Points on the surface near ``x`` (projected on the tangent plane of the nearest
        vertex), that vertex, and the distance moved."""
        d, j = self.tree.query(x, workers=query_workers(len(x)))
        n = self.n[j]
        y = x - np.einsum("ij,ij->i", x - self.p[j], n)[:, None] * n
        return y, j, d

    def height(self, x: np.ndarray, origin: np.ndarray, normal: np.ndarray, k: int = 8) -> np.ndarray:
        """Height of the surface over the plane (``origin``, ``normal``) at points ``x``: the
        inverse-distance average of the nearest vertices' heights."""
        d, j = self.grid.query(x, k=k, workers=query_workers(len(x)))
        w = 1.0 / np.maximum(d, 1e-3)
        z = np.einsum("pkj,pj->pk", self.p[j] - origin[:, None, :], normal)
        return (w * z).sum(axis=1) / w.sum(axis=1)

    def concavity(self, x: np.ndarray, k: int = 4) -> np.ndarray:
        d, j = self.grid.query(x, k=k, workers=query_workers(len(x)))
        w = 1.0 / np.maximum(d, 1e-3)
        return (w * self.k[j]).sum(axis=1) / w.sum(axis=1)


def _snap(q: SurfaceQuery, x: np.ndarray, n: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Offsets (mm along ``b``) to the bottom of the valley across each point: the lowest
    sample of the height on a segment across (of its tilt-free part where the base plane is
    tilted more than the valley's walls rise), refined by a least-squares parabola through
    the samples within ±0.75 mm of it (a noisy sculpt's bottom is rough), at most
    ``SNAP_MOVE`` mm."""
    s = np.linspace(-SNAP_HALF, SNAP_HALF, SNAP_SAMPLES)
    pts = x[:, None, :] + s[None, :, None] * b[:, None, :]
    z = q.height(pts.reshape(-1, 3), np.repeat(x, len(s), axis=0), np.repeat(n, len(s), axis=0)).reshape(len(x), -1)
    # a profile whose lowest sample is an end of the segment shows no valley: the base plane
    # is tilted more than the valley's walls rise (on a curly or narrow groove the base
    # normal's disc takes in more of one wall and crest than of the other: at a quarter of the
    # truth's groove points of two curly zoo sculpts the profile read so, and a trace slid
    # down the tilt, across the crest into the next groove). There the tilt, the line through
    # the two ends, is taken out and the valley looked for in what is left, where that leaves
    # one TILT_DEPTH deep (on a noisy sculpt's flat parts what is left is the noise's). A
    # profile whose lowest sample lies inside is read as it is: taking the line out of a
    # parabola would move its vertex to the middle, and a trace on a wide valley's wall would
    # no longer go down it.
    i = np.argmin(z, axis=1)
    tilted = np.flatnonzero((i == 0) | (i == len(s) - 1))
    if len(tilted):
        u = (s - s[0]) / (s[-1] - s[0])
        zt = z[tilted]
        level = zt - (zt[:, :1] + (zt[:, -1:] - zt[:, :1]) * u[None, :])
        valley = level.min(axis=1) < -TILT_DEPTH
        z[tilted[valley]] = level[valley]
        i[tilted[valley]] = np.argmin(level[valley], axis=1)
    ds = s[1] - s[0]
    w = int(round(0.75 / ds))
    k = np.clip(i[:, None] + np.arange(-w, w + 1)[None, :], 0, len(s) - 1)
    ss = s[k] - s[i][:, None]
    zz = np.take_along_axis(z, k, axis=1)
    # z = a s² + b s + c about the lowest sample; the vertex at -b / 2a when it is a minimum
    S = np.stack([ss ** 2, ss, np.ones_like(ss)], axis=2)
    AtA = np.einsum("pki,pkj->pij", S, S) + 1e-9 * np.eye(3)
    Atz = np.einsum("pki,pk->pi", S, zz)
    abc = np.linalg.solve(AtA, Atz[..., None])[..., 0]
    vertex = np.where(abc[:, 0] > 1e-6, -abc[:, 1] / (2 * np.maximum(abc[:, 0], 1e-6)), 0.0)
    off = s[i] + np.clip(vertex, -0.75, 0.75)
    return np.clip(off, -SNAP_MOVE, SNAP_MOVE)


class _Taken:
    """Points of traced valleys of the rounds before (a tree rebuilt per round)."""

    def __init__(self) -> None:
        self.chunks: list[np.ndarray] = []
        self.owner: list[np.ndarray] = []
        self.tree: cKDTree | None = None
        self.own = np.zeros(0, dtype=np.int64)

    def add(self, pts: np.ndarray, owner: int) -> None:
        self.chunks.append(pts)
        self.owner.append(np.full(len(pts), owner))

    def rebuild(self) -> None:
        if self.chunks:
            self.tree = cKDTree(np.concatenate(self.chunks))
            self.own = np.concatenate(self.owner)

    def near(self, x: np.ndarray, radius: float, exclude: np.ndarray | None = None) -> np.ndarray:
        if self.tree is None:
            return np.zeros(len(x), dtype=bool)
        d, i = self.tree.query(x, distance_upper_bound=radius)
        hit = np.isfinite(d)
        if exclude is not None:
            hit &= self.own[np.minimum(i, len(self.own) - 1)] != exclude
        return hit


class _RoundPoints:
    """The points of one round's traces so far, each with its trace, for nearest queries.

    A k-d tree of all of them rebuilt at every step cost a third of the tracing (its size
    grows with the round); here the points up to the last rebuild sit in one tree and the
    newer ones in a small tree beside it, rebuilt each step, and a query takes the nearest
    of both (the same neighbours as one tree of all the points).
    """

    def __init__(self, pts: np.ndarray, owner: np.ndarray) -> None:
        self._old_p, self._old_o = pts, owner
        self._old = cKDTree(pts)
        self._new_p: list[np.ndarray] = []
        self._new_o: list[np.ndarray] = []
        self._new: tuple[cKDTree, np.ndarray] | None = None

    def add(self, pts: np.ndarray, owner: np.ndarray) -> None:
        self._new_p.append(pts)
        self._new_o.append(owner)
        p, o = np.concatenate(self._new_p), np.concatenate(self._new_o)
        if len(p) > max(1024, len(self._old_p) // 8):  # amortised: O(P log P) in all
            self._old_p, self._old_o = np.concatenate([self._old_p, p]), np.concatenate([self._old_o, o])
            self._old = cKDTree(self._old_p)
            self._new_p, self._new_o, self._new = [], [], None
        elif len(p):
            self._new = (cKDTree(p), o)

    def nearest(self, x: np.ndarray, k: int, bound: float) -> tuple[np.ndarray, np.ndarray]:
        """(len(x), k) distances (inf where fewer than k lie within ``bound``) and traces
        (-1 there) of the k nearest points closer than ``bound``."""
        d, i = self._old.query(x, k=k, distance_upper_bound=bound)
        o = np.where(np.isfinite(d), self._old_o[np.minimum(i, len(self._old_o) - 1)], -1)
        if self._new is not None:
            tree, own = self._new
            d2, i2 = tree.query(x, k=k, distance_upper_bound=bound)
            o2 = np.where(np.isfinite(d2), own[np.minimum(i2, len(own) - 1)], -1)
            d, o = np.hstack([d, d2]), np.hstack([o, o2])
            first = np.argsort(d, axis=1, kind="stable")[:, :k]
            d, o = np.take_along_axis(d, first, axis=1), np.take_along_axis(o, first, axis=1)
        return d, o


def trace_valleys(q: SurfaceQuery, seeds: np.ndarray, t0: np.ndarray, *, threshold: float, step: float,
                  max_gap: float, max_length: float, taken: _Taken, ids: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Trace from each seed along ±``t0`` (all at once); returns each trace's points, seed
    first, and the length of each that ran in a valley (mm)."""
    n = len(seeds)
    x = seeds.copy()
    t = t0 / np.maximum(np.linalg.norm(t0, axis=1, keepdims=True), 1e-12)
    # every trace's points, row k trace k, its first L[k] columns used (grown by doubling)
    paths = np.zeros((n, 64, 3))
    paths[:, 0] = seeds
    L = np.ones(n, dtype=np.int64)
    last_good = np.ones(n, dtype=np.int64)
    valley_steps = np.zeros(n, dtype=np.int64)
    gap = np.zeros(n)
    active = np.ones(n, dtype=bool)
    # the other traces of this round, where they have been
    round_pts = _RoundPoints(seeds, np.arange(n))
    for it in range(int(max_length / step)):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        y, j, moved = q.project(x[idx] + step * t[idx])
        nrm = q.base_normal(y)
        tt = t[idx] - np.einsum("ij,ij->i", t[idx], nrm)[:, None] * nrm
        tt /= np.maximum(np.linalg.norm(tt, axis=1, keepdims=True), 1e-12)
        b = np.cross(nrm, tt)
        in_valley = q.concavity(y) < threshold
        # only a trace in a valley snaps to its bottom (the rest would be thrown away)
        off = np.zeros(len(y))
        if in_valley.any():
            off[in_valley] = _snap(q, y[in_valley], nrm[in_valley], b[in_valley])
        y = y + off[:, None] * b
        a = q.along[j] * np.sign(np.einsum("ij,ij->i", q.along[j], tt))[:, None]
        move = y - x[idx]
        move /= np.maximum(np.linalg.norm(move, axis=1, keepdims=True), 1e-12)
        # the valley's direction: mostly the way the trace went (its bottom is noisy), turned by
        # the sculpt's strand direction and the last move
        new_t = np.where(in_valley[:, None], 0.2 * tt + 0.65 * a + 0.15 * move, tt)
        new_t /= np.maximum(np.linalg.norm(new_t, axis=1, keepdims=True), 1e-12)
        gap[idx] = np.where(in_valley, 0.0, gap[idx] + step)
        stop = (moved > 3.0) | ~q.usable[j] | (gap[idx] > max_gap)
        stop |= np.einsum("ij,ij->i", new_t, t[idx]) < MAX_TURN_COS
        merged = taken.near(y, MERGE) & ~stop
        if it > 3:
            d, own = round_pts.nearest(y, 4, MERGE)
            other = np.isfinite(d) & (own != idx[:, None]) & (ids[own] != ids[idx][:, None])
            merged |= other.any(axis=1) & ~stop
        stop |= merged
        # the traces going on, and those that reach another valley (grooves meet in a Y),
        # take this step's point
        grow = ~stop | merged
        if L.max() >= paths.shape[1]:
            paths = np.concatenate([paths, np.zeros_like(paths)], axis=1)
        g = idx[grow]
        paths[g, L[g]] = y[grow]
        L[g] += 1
        round_pts.add(y[grow], g)
        good = idx[(~stop & in_valley) | merged]
        last_good[good] = L[good]
        valley_steps[idx[~stop & in_valley]] += 1
        x[idx[~stop]] = y[~stop]
        t[idx[~stop]] = new_t[~stop]
        active[idx[stop]] = False
    return [paths[k, :max(last_good[k], 1)].copy() for k in range(n)], valley_steps * step


def _seed_cells(points: np.ndarray) -> np.ndarray:
    """(N,) each point's SEED_CELL voxel as one integer (row-major), computed once: the seed
    rounds pick the deepest candidate per voxel (np.unique over rows, per round, cost minutes
    on a noise-covered sculpt where every vertex is a candidate)."""
    ijk = np.floor(points / SEED_CELL).astype(np.int64)
    ijk -= ijk.min(axis=0)
    dims = ijk.max(axis=0) + 1
    return (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]


def groove_guides(points: np.ndarray, triangles: np.ndarray, curv: Curvature, params: GuidesParams, *,
                  threshold: float, parting_points: np.ndarray | None = None) -> Guides:
    """Guides along the sculpt's groove valleys (see the module docstring).

    points, triangles : the prepared sculpt; curv : its curvature (at a geometric scale, with
    the outer mask); threshold : the curvature across below which the surface is a groove
    (mm⁻¹, negative); parting_points : the
    painted parting (mm), whose crease is not traced.
    """
    q = SurfaceQuery(curv, parting_points)
    # seeds where the groove is clear: twice the threshold's concavity
    cand = np.flatnonzero((curv.k_min < 2.0 * threshold) & q.outer)
    order = cand[np.argsort(curv.k_min[cand], kind="stable")]
    taken = _Taken()
    curves: list[np.ndarray] = []
    step = params.groove_step
    cell = _seed_cells(q.p)
    for _ in range(200):
        if len(order) == 0:
            break
        if taken.tree is not None:
            order = order[~taken.near(q.p[order], TAKEN)]
        # one candidate (the deepest) per SEED_CELL voxel: the pairs within SEED_SPACING of
        # every candidate vertex would take memory growing with the sculpt's resolution
        # squared (8 GB at 1M triangles, measured)
        _, first = np.unique(cell[order], return_index=True)
        cand_r = order[np.sort(first)]
        seeds = blue_noise(q.p[cand_r], SEED_SPACING, priority=np.arange(len(cand_r)))
        if len(seeds) == 0:
            break
        s_idx = cand_r[seeds]
        x0 = q.p[s_idx]
        a = q.along[s_idx]
        both = np.concatenate([x0, x0])
        dirs = np.concatenate([a, -a])
        ids = np.concatenate([np.arange(len(x0)), np.arange(len(x0))])
        halves, in_valley = trace_valleys(q, both, dirs, threshold=threshold, step=step, max_gap=params.groove_gap,
                                          max_length=600.0, taken=taken, ids=ids)
        m = len(x0)
        added = 0
        for k in range(m):
            path = np.concatenate([halves[k + m][::-1], halves[k][1:]])
            # a trace counts when it ran in a valley for ``groove_min_length`` (a seed on a noisy crest
            # runs out of valley at once)
            if len(path) >= 2 and in_valley[k] + in_valley[k + m] >= params.groove_min_length:
                curves.append(path)
                taken.add(path, len(curves) - 1)
                added += 1
            else:
                taken.add(path, -1)
        taken.rebuild()
        order = order[~np.isin(order, s_idx)]
    # the paper's curve through a path: an order-6 smoothing spline (the trace's points carry
    # the sculpt's noise)
    from .guides import fitted_guide

    fitted = [fitted_guide(c, -1, "groove", order=params.spline_order, smoothing=params.smoothing) for c in curves]
    return Guides.make([f.dense() for f in fitted if f is not None], "groove")
