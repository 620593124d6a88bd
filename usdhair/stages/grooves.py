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

from ..geometry import GridNeighbours, blue_noise, kernel_input, query_workers
from ..guides import Guides
from ..params import GuidesParams
from .curvature import Curvature

#: across-groove search: half-length (mm) and samples of the segment the valley bottom is
#: looked for on, the largest move towards it per step (mm), and the half-width (mm) of the
#: parabola fitted about its lowest sample
SNAP_HALF, SNAP_SAMPLES, SNAP_MOVE, SNAP_WINDOW = 3.0, 25, 0.5, 0.75
#: the curvature across (mm⁻¹) of the parabola at the valley's bottom from which the whole
#: SNAP_MOVE is taken; a flatter bottom moves the trace in proportion (see
#: :func:`usdhair.kernels.valley_offset`)
SNAP_SHARP = 0.4
#: in a valley, the new direction is this much the sculpt's strand direction and the rest the
#: way the trace went; the move across is not in it. A wide, shallow groove's bottom read off
#: a noisy profile jumps from step to step, and a trace that took every such move, and turned
#: with it, zig-zagged and cut the curls. On the tuning seeds' sculpts under 250k triangles,
#: the traces alone (0.65 of the strand direction, 0.15 of the move, every move up to 0.5 mm
#: before; these now): median angle to the strands 9.0° -> 6.8°, aligned coverage 0.865 ->
#: 0.890, precision 0.826 -> 0.847
ALONG = 0.95
#: a profile across that shows no valley is read again with its tilt taken out where that
#: leaves a valley at least this deep (mm; see :meth:`SurfaceQuery.steps`)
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
#: a trace ends where one step (``guides.groove_step``, 0.75 mm) turns it by more than this:
#: a groove that turns no tighter than its own half-width (1.5 mm and more) turns at most about
#: 29° in a step, a trace running onto a cap's rim or a sculpt's edge 45-90°. On the tuning
#: seeds 35° against 50°: precision better on 18 of 22 (median 0.840 -> 0.851), the flow p90 on
#: 16, the VDB p90 on 18, coverage lower on 16 (its median the same, 0.943); 30° and 40° less
#: good for the guides' flow (see the README)
MAX_TURN_COS = np.cos(np.radians(35.0))
#: how far a valley's new direction trusts the sculpt's strand direction (``ALONG`` times the
#: trust): fully where the line field's coherence is at least the sculpt's typical one (its
#: ``TRUST_QUANTILE``-th percentile over the clear groove vertices, those a seed may start
#: at) less ``TRUST_SPAN[1]``, not at all below that less ``TRUST_SPAN[0]``, linearly between.
#: Where a groove dies out in a rounded cap, the cap's rim turns the line across the groove
#: (coherence about 0.7 where a straight groove's is 0.99), and a trace that took it veered
#: off its groove, and bridged the interruption beside it. Relative to the sculpt's own
#: coherence: a tight curl lowers it all along (a median 0.72 on the curly test's plane,
#: 0.95 on the zoo's curly sculpts). Chosen on the tuning seeds (against the same rule at
#: the 25th percentile less 0.3 and at the median less 0.3: see the README)
TRUST_QUANTILE, TRUST_SPAN = 25.0, (0.25, 0.125)


class SurfaceQuery:
    """Nearest-vertex queries on a mesh's denoised vertices, with their attributes.

    ``usable`` is False where no groove may be traced: faces turned towards the head, and the
    parting's crease (a valley along the part, which the strands leave across). ``trust``
    (N,) in [0, 1]: how far a trace takes the sculpt's strand direction there (see
    :data:`TRUST_SPAN`); with ``threshold`` (the curvature across a groove, mm⁻¹) relative
    to the coherence of the vertices with twice its concavity, else 1 everywhere.
    """

    def __init__(self, curv: Curvature, parting_points: np.ndarray | None = None, *,
                 threshold: float | None = None) -> None:
        self.p = curv.points
        self.n = curv.normals
        self.k = curv.k_min
        self.along = curv.along()[0]
        self.outer = curv.outer if curv.outer is not None else np.ones(len(self.p), dtype=bool)
        self.trust = np.ones(len(self.p))
        if threshold is not None and curv.flow_coherence is not None:
            self.trust = kernel_input(line_trust(curv.flow_coherence, (self.k < 2.0 * threshold) & self.outer),
                                      np.float64)
        self.usable = self.outer.copy()
        if parting_points is not None and len(parting_points):
            # bounded: a parting is a thin strip, and a tree of it answers an unbounded
            # nearest query from far away slowly (19 s for the 2M bench's 1M vertices, 0.2 s
            # bounded); beyond the bound the distance is inf, and the test the same
            d, _ = cKDTree(parting_points).query(self.p, distance_upper_bound=2.0 * PARTING_CLEAR)
            self.usable &= d > PARTING_CLEAR
        # the 1, 4 or 8 nearest vertices of thousands of points per step, near the surface, in
        # the compiled step: a grid's rings (the k-d tree's neighbours but for the order of
        # equal distances), which a compiled loop can search
        self.grid = GridNeighbours(self.p, per_cell=3.0)
        # the base's normals: the surface's normals averaged over a groove's width, so that the
        # plane a valley's bottom is looked for against is not tilted by the groove's walls
        sub = blue_noise(self.p, BASE_SPACING)
        # a grid's rings again (cells of about a quarter of the disc's points), and the normals
        # summed as they are found: the k-d tree's 64 neighbours and their (P, 64, 3) gather
        # were a fifth of the tracing on curly sculpts
        self._sub_grid = GridNeighbours(self.p[sub], per_cell=BASE_NEIGHBOURS / 4)
        self._sub_n = self.n[sub]

    def project(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Points on the surface near ``x`` (projected on the tangent plane of the nearest
        vertex), that vertex, and the distance moved."""
        d, j = self.grid.query(x, workers=query_workers(len(x)))
        n = self.n[j]
        y = x - np.einsum("ij,ij->i", x - self.p[j], n)[:, None] * n
        return y, j, d

    def steps(self, x: np.ndarray, t: np.ndarray, gap: np.ndarray, *, step: float, threshold: float,
              max_gap: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One step of each trace at ``x`` (A, 3) going along ``t`` (A, 3, unit), ``gap`` (A,)
        mm bridged so far.

        ``step`` mm along ``t``, onto the tangent plane of the nearest vertex; there the base
        normal (the normals of the 1 mm subsample's 64 nearest points summed, so that the
        plane a valley's bottom is looked for against is not tilted by the groove's walls),
        the direction in the base plane, and the curvature across (the 4 nearest vertices'
        ``k_min``, inverse-distance weighted). In a valley (below ``threshold``) the point moves
        across to its bottom: the height over the base plane (the 8 nearest vertices'
        heights, inverse-distance weighted) on ``SNAP_SAMPLES`` points of a segment
        ``±SNAP_HALF`` mm across, read by :func:`usdhair.kernels.valley_offset`. A profile whose
        lowest sample is an end of the segment shows no valley: the base plane is tilted more
        than the valley's walls rise (on a curly or narrow groove the base normal's disc takes
        in more of one wall and crest than of the other: at a quarter of the truth's groove
        points of two curly zoo sculpts the profile read so, and a trace slid down the tilt,
        across the crest into the next groove). There the tilt, the line through the two
        ends, is taken out and the valley looked for in what is left, where that leaves one
        ``TILT_DEPTH`` deep (on a noisy sculpt's flat parts what is left is the noise's). A
        profile whose lowest sample lies inside is read as it is: taking the line out of a
        parabola would move its vertex to the middle, and a trace on a wide valley's wall
        would no longer go down it. The bottom is refined by a least-squares parabola through
        the samples within ±``SNAP_WINDOW`` mm of the lowest (a noisy sculpt's bottom is
        rough); the move is at most ``SNAP_MOVE`` mm, in proportion to the parabola's
        curvature below ``SNAP_SHARP`` (a flat bottom's lowest point is the noise's). The new
        direction: in a valley ``ALONG`` of the sculpt's strand direction and the rest the way
        the trace went (not the move across: its bottom is noisy); elsewhere the way it went.

        Returns
        -------
        y : (A, 3) the new points (mm); new_t : (A, 3) unit directions; in_valley : (A,) bool;
        stop : (A,) bool, the trace ends here (projected more than 3 mm, on a face that may
        not be traced, bridged more than ``max_gap`` mm, or turned more than
        ``MAX_TURN_COS`` allows); gap : (A,) mm bridged after the step.
        """
        from .. import kernels

        x, t = kernel_input(x, np.float64), kernel_input(t, np.float64)
        gap = np.array(gap, dtype=np.float64)
        y, new_t = np.empty_like(x), np.empty_like(x)
        in_valley, stop = np.empty(len(x), dtype=bool), np.empty(len(x), dtype=bool)
        kernels.groove_steps(*self._surface(step, threshold, max_gap), x, t, gap, y, new_t, in_valley, stop)
        return y, new_t, in_valley, stop, gap

    def _surface(self, step: float, threshold: float, max_gap: float) -> tuple:
        """The compiled step's description of the sculpt and its parameters (``kernels._SURFACE``)."""
        v, b = self.grid, self._sub_grid
        prm = np.array([step, threshold, max_gap, MAX_TURN_COS, 3.0, TILT_DEPTH, SNAP_MOVE, MERGE, 4.0, ALONG,
                        SNAP_SHARP])
        return (v._sorted, v.order, v.cell_start, v.lo, v.cell, v.dims, b._sorted, b.order, b.cell_start, b.lo,
                b.cell, b.dims, self._sub_n, min(BASE_NEIGHBOURS, len(self._sub_n)), self.p, self.n, self.k,
                self.along, self.trust, self.usable, _SNAP_S, _SNAP_W, prm)


def line_trust(coherence: np.ndarray, grooves: np.ndarray) -> np.ndarray:
    """(N,) in [0, 1]: the trust in the line field at each vertex from its ``coherence``
    (N,), relative to the ``TRUST_QUANTILE``-th percentile of the coherence at the vertices
    ``grooves`` (N,) bool (see :data:`TRUST_SPAN`); all 1 where no vertex is a groove's."""
    coherence = np.asarray(coherence, dtype=np.float64)
    if not np.any(grooves):
        return np.ones(len(coherence))
    ref = float(np.percentile(coherence[grooves], TRUST_QUANTILE))
    lo, hi = ref - TRUST_SPAN[0], ref - TRUST_SPAN[1]
    return np.clip((coherence - lo) / (hi - lo), 0.0, 1.0)


#: the samples across a groove, and how many either side of the lowest the parabola takes
_SNAP_S = np.linspace(-SNAP_HALF, SNAP_HALF, SNAP_SAMPLES)
_SNAP_W = int(round(SNAP_WINDOW / (_SNAP_S[1] - _SNAP_S[0])))


class _Taken:
    """Points of traced valleys of the rounds before: a k-d tree (for the seeds' clearance) and
    a point hash of MERGE mm cells (for the compiled tracer's merges), rebuilt per round."""

    def __init__(self) -> None:
        self.chunks: list[np.ndarray] = []
        self.tree: cKDTree | None = None
        self.points = np.zeros((0, 3))
        self.hash = (np.full(1, -1, dtype=np.int64), np.full(1, -1, dtype=np.int64), np.zeros(0, dtype=np.int64))

    def add(self, pts: np.ndarray) -> None:
        self.chunks.append(pts)

    def rebuild(self) -> None:
        from .. import kernels

        if self.chunks:
            self.points = np.ascontiguousarray(np.concatenate(self.chunks), dtype=np.float64)
            self.tree = cKDTree(self.points)
            size = 1 << int(np.ceil(np.log2(max(2 * len(self.points), 2))))
            keys, head = np.full(size, -1, dtype=np.int64), np.full(size, -1, dtype=np.int64)
            nxt = np.empty(len(self.points), dtype=np.int64)
            kernels.hash_points(self.points, MERGE, keys, head, nxt, 0, len(self.points))
            self.hash = (keys, head, nxt)

    def near(self, x: np.ndarray, radius: float) -> np.ndarray:
        if self.tree is None:
            return np.zeros(len(x), dtype=bool)
        return np.isfinite(self.tree.query(x, distance_upper_bound=radius)[0])


def trace_valleys(q: SurfaceQuery, seeds: np.ndarray, t0: np.ndarray, *, threshold: float, step: float,
                  max_gap: float, max_length: float, taken: _Taken, ids: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Trace from each seed along ±``t0`` (all at once); returns each trace's points, seed
    first, and the length of each that ran in a valley (mm).

    Each step is :meth:`SurfaceQuery.steps`'. A trace ends where that says so, or where it
    merges: its new point lies within ``MERGE`` mm of a valley traced in a round before
    (``taken``), or, from the fifth step on, one of the 4 nearest points of this round's
    traces within ``MERGE`` mm belongs to another seed's (the tests made before this step's
    points join them); a merging trace takes its point (grooves meet in a Y). A trace keeps
    its points up to the last one in a valley or merged. Compiled as one loop over the steps
    (:func:`usdhair.kernels.trace_round`): per step, NumPy over the active traces and two k-d
    tree queries cost about 0.5 ms, some thousand steps a sculpt.
    """
    from .. import kernels

    seeds = kernel_input(seeds, np.float64)
    t = kernel_input(t0 / np.maximum(np.linalg.norm(t0, axis=1, keepdims=True), 1e-12), np.float64)
    if not len(seeds):
        return [], np.zeros(0)
    pts, counts, valley = kernels.trace_round(*q._surface(step, threshold, max_gap), seeds, t,
                                              kernel_input(ids, np.int64), int(max_length / step), taken.points,
                                              *taken.hash)
    return np.split(pts, np.cumsum(counts)[:-1]), valley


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
    q = SurfaceQuery(curv, parting_points, threshold=threshold)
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
                taken.add(path)
                added += 1
            else:
                taken.add(path)
        taken.rebuild()
        order = order[~np.isin(order, s_idx)]
    # the paper's curve through a path: an order-6 smoothing spline (the trace's points carry
    # the sculpt's noise)
    from .guides import fitted_guide

    fitted = [fitted_guide(c, -1, "groove", order=params.spline_order, smoothing=params.smoothing) for c in curves]
    return Guides.make([f.dense() for f in fitted if f is not None], "groove")
