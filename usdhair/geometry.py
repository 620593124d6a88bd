"""Mesh geometry the stages need: exact closest points and inside tests on triangle meshes,
hole closing, uniform sampling of a surface region.

Closest points are exact point-triangle distances through a bounding-box tree built once per
mesh (compiled, :func:`usdhair.kernels.bvh_closest`); inside tests are generalized winding
numbers (libigl's fast winding number), which are exact for closed meshes and degrade
gracefully on open ones.
"""

from __future__ import annotations

import os
import threading

import numpy as np


#: points from which a k-d tree query is worth every core (below some thousands the threads
#: cost more than they save: 10 points take 0.04 ms on one, 0.3 ms on two)
PARALLEL_QUERY = 8192
#: closest-point queries are shared between the cores from this many points a core
CLOSEST_ROWS_PER_CORE = 256


def query_workers(n: int) -> int:
    """``workers`` for a ``cKDTree.query`` of ``n`` points (the answers do not depend on it)."""
    return -1 if n >= PARALLEL_QUERY else 1


def core_slices(n: int, least: int = 2048) -> list[slice]:
    """``range(n)`` in contiguous slices, one per available core (each at least ``least``
    long, so that a small job is not split)."""
    k = max(1, min(_cores(), n // least))
    edges = np.linspace(0, n, k + 1).astype(int)
    return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def on_cores(job, items, workers: int) -> None:
    """``job(item)`` for every item, on ``workers`` threads (in this thread when one): the
    first item in this thread, the others on a pool of threads kept for the process (a pool
    made and joined per call cost 0.2 ms, and the groove tracer and the closest-point queries
    call this some thousand times a run). A job that itself calls this from a pool thread
    runs its items in that thread: a pool thread never waits on the pool."""
    items = list(items)
    if workers <= 1 or len(items) <= 1 or getattr(_IN_POOL, "flag", False):
        for item in items:
            job(item)
        return
    futures = [_pool().submit(_pooled, job, item) for item in items[1:]]
    try:
        job(items[0])
    finally:
        # every item ends before this returns or raises (the first error then)
        errors = [f.exception() for f in futures]
    for e in errors:
        if e is not None:
            raise e


_IN_POOL = threading.local()
_POOL: list = []
_POOL_LOCK = threading.Lock()


# a child forked from this process has the pool's record but not its threads
if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_POOL.clear)


def _pooled(job, item) -> None:
    _IN_POOL.flag = True
    job(item)


def _pool():
    """The process's pool of threads (one fewer than the cores this process may use)."""
    if not _POOL:
        with _POOL_LOCK:
            if not _POOL:
                from concurrent.futures import ThreadPoolExecutor

                _POOL.append(ThreadPoolExecutor(max_workers=max(1, _cores() - 1), thread_name_prefix="usdhair"))
    return _POOL[0]


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def capped_cell(cell: float, span: np.ndarray, max_cells: float) -> float:
    """The cell edge (mm) of a dense grid over a box of ``span`` (3,): ``cell``, or a little
    more than the edge that gives ``max_cells`` cells where ``cell`` would give more."""
    cells = np.prod(np.floor(span / cell) + 1)
    return cell if cells <= max_cells else cell * float(np.cbrt(cells / max_cells)) * 1.01


def kernel_input(a, dtype) -> np.ndarray:
    """``a`` as a C-contiguous, writable array of ``dtype`` (copied only where needed): the
    compiled loops' signatures take no read-only array, and arrays from USD or a cache may
    be read-only."""
    a = np.ascontiguousarray(a, dtype=dtype)
    return a if a.flags.writeable else a.copy()


class GridNeighbours:
    """Exact k-nearest-neighbour queries on a fixed point set, by a uniform grid of cells
    searched in rings (:func:`usdhair.kernels.grid_knn`): the neighbours and distances of
    scipy's ``cKDTree.query``, bit for bit, but for the order of points at equal distances
    (here by index; the tree has its own; a regular mesh has such ties). Groove tracing asks
    a few neighbours of thousands of points at every step, near the surface the points lie
    on: there the grid's rings take half the k-d tree's time (k = 4 or 8; for k = 1 the tree
    is faster).

    Parameters
    ----------
    points : (N, 3) mm.
    per_cell : about how many points an occupied cell holds (the cell's edge is chosen for
        it): about k / 4 suits queries of k neighbours near the points.
    """

    #: the grid is dense: at most this many cells (its edge grows when the box is large)
    MAX_CELLS = 4_000_000

    def __init__(self, points: np.ndarray, per_cell: float = 3.0) -> None:
        self.points = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        if not np.isfinite(self.points).all():  # the compiled rings would leave the grid
            raise ValueError("GridNeighbours: every point must be finite")
        n = len(self.points)
        self.lo = self.points.min(axis=0) if n else np.zeros(3)
        span = (self.points.max(axis=0) - self.lo) if n else np.zeros(3)
        # a first edge from the box, then scaled by the occupancy it gives: points on a
        # surface fill cells in proportion to the edge squared
        cell = max(float(np.cbrt(np.prod(np.maximum(span, 1e-6)) / max(n, 1))), 1e-6)
        for _ in range(2):
            cell = self._capped(cell, span)
            occupied = len(np.unique(self._cells(cell, span)[0])) if n else 1
            cell *= float(np.sqrt(per_cell / max(n / occupied, 1e-9)))
        self.cell = float(self._capped(cell, span))
        cid, self.dims = self._cells(self.cell, span)
        self.lo = np.ascontiguousarray(self.lo, dtype=np.float64)
        self.order = np.argsort(cid, kind="stable").astype(np.int64)
        # the points in cell order: a cell's points are read from one run of memory
        self._sorted = np.ascontiguousarray(self.points[self.order])
        counts = np.bincount(cid, minlength=int(np.prod(self.dims)))
        self.cell_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)

    def _capped(self, cell: float, span: np.ndarray) -> float:
        return capped_cell(cell, span, self.MAX_CELLS)

    def _cells(self, cell: float, span: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dims = (np.floor(span / cell) + 1).astype(np.int64)
        c = np.minimum(np.floor((self.points - self.lo) / cell).astype(np.int64), dims - 1)
        return (c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2], dims

    def query(self, x: np.ndarray, k: int = 1, workers: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Distances and indices of the ``k`` nearest points to each row of ``x`` (P, 3):
        (P,) arrays for k = 1, (P, k) otherwise; inf and N where fewer than k points exist.
        ``workers`` > 1 (or -1, every core) shares the rows between threads."""
        from . import kernels

        q = kernel_input(np.atleast_2d(x), np.float64)
        d = np.empty((len(q), k))
        j = np.empty((len(q), k), dtype=np.int64)

        def rows(part: slice) -> None:
            kernels.grid_knn(self._sorted, self.order, self.cell_start, self.lo, self.cell, self.dims,
                             q[part], int(k), d[part], j[part])
        parts = core_slices(len(q), least=PARALLEL_QUERY // 2) if workers != 1 else [slice(0, len(q))]
        on_cores(rows, parts, len(parts))
        return (d[:, 0], j[:, 0]) if k == 1 else (d, j)

    def neighbour_sums(self, x: np.ndarray, k: int, values: np.ndarray) -> np.ndarray:
        """(P, 3) the sum of ``values`` (N, 3) over the ``k`` nearest points of each row of
        ``x`` (P, 3), nearest first: ``values[query(x, k)[1]].sum(axis=1)`` bit for bit (but
        for the order of equal distances, as :meth:`query`), without the (P, k, 3) gather."""
        from . import kernels

        q = kernel_input(np.atleast_2d(x), np.float64)
        v = kernel_input(values, np.float64)
        out = np.empty((len(q), 3))
        kernels.grid_knn_sum(self._sorted, self.order, self.cell_start, self.lo, self.cell, self.dims, q, int(k), v,
                             out)
        return out


#: :meth:`MeshProximity.smooth_normals` averages at most this many times (a sculpt whose edges
#: are far shorter than its radius: 1M triangles of 0.1 mm)
SMOOTH_MAX_STEPS = 400


class MeshProximity:
    """Exact closest-point queries on a triangle mesh (solver object: build once, query often).

    The queries run through a bounding-box tree over the triangles (median splits, see
    :meth:`_build`; :func:`usdhair.kernels.bvh_closest`, compiled, the rows shared between the
    cores):
    libigl's AABB tree answered them on one core under the GIL, about 8 µs a point on the
    200k bench's sculpt, and completion, containment and the head's outward directions ask
    hundreds of thousands. The winding number is libigl's.

    Parameters
    ----------
    points : (N, 3) mm.
    triangles : (M, 3).
    """

    #: triangles per leaf of the tree
    LEAF = 4

    def __init__(self, points: np.ndarray, triangles: np.ndarray) -> None:
        self.points = kernel_input(points, np.float64)
        self.triangles = kernel_input(triangles, np.int64)
        p, t = self.points, self.triangles
        n = np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]])
        self.face_normals = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        self._build()
        self._winding = None
        self._vertex_faces: np.ndarray | None = None
        self._smooth: dict[float, np.ndarray] = {}

    def _build(self) -> None:
        """The tree: a complete binary tree over LEAF-triangle leaves, each node's triangles
        split at the median of their boxes' centres along the longest axis
        (:func:`usdhair.kernels.bvh_order`), the boxes bottom-up (:func:`~usdhair.kernels.bvh_boxes`)."""
        from . import kernels

        m = len(self.triangles)
        leaves = max(1, 1 << int(np.ceil(np.log2(max(1.0, m / self.LEAF)))))
        slots = np.full(leaves * self.LEAF, -1, dtype=np.int64)
        if m:
            centres = np.empty((m, 3))
            kernels.triangle_centres(self.points, self.triangles, centres)
            order = np.arange(m, dtype=np.int64)
            kernels.bvh_order(centres, leaves * self.LEAF, self.LEAF, order)
            slots[:m] = order
        self._box_lo, self._box_hi = np.full((2 * leaves, 3), np.inf), np.full((2 * leaves, 3), -np.inf)
        self._corners = np.empty((len(slots), 9))
        kernels.bvh_boxes(self.points, self.triangles, slots, self.LEAF, self._corners, self._box_lo, self._box_hi)
        self._slots = slots

    def query(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Closest points, their distances and the triangle they lie on (the lowest index
        among triangles equally near; see :func:`usdhair.kernels.bvh_closest`).

        Returns
        -------
        closest : (P, 3) mm; distance : (P,) mm; triangle : (P,) int.
        """
        from . import kernels

        p = kernel_input(np.atleast_2d(np.asarray(points, dtype=np.float64)), np.float64)
        if len(p) == 0 or len(self.triangles) == 0:
            return np.zeros((len(p), 3)), np.full(len(p), np.inf), np.zeros(len(p), dtype=np.int64)
        closest, sq, tri = np.empty((len(p), 3)), np.empty(len(p)), np.empty(len(p), dtype=np.int64)

        def rows(part: slice) -> None:
            kernels.bvh_closest(self._corners, self._slots, self._box_lo, self._box_hi, self.LEAF, p[part],
                                closest[part], sq[part], tri[part])
        parts = core_slices(len(p), least=CLOSEST_ROWS_PER_CORE)
        on_cores(rows, parts, len(parts))
        return closest, np.sqrt(sq), tri

    def smooth_normals(self, radius: float) -> np.ndarray:
        """(M, 3) face normals of the surface averaged over about ``radius`` mm of it (unit;
        a face whose corners' averages cancel keeps its own normal, zero for a zero-area face).

        A sculpt's own face normals are those of its triangles: on a fine, noisy sculpt (a
        ZBrush sculpt at a million triangles; the zoo's zoo003, 0.3 mm of jitter on 0.57 mm
        edges) they lie a median 70° off the shell's (the head's outward direction · normal
        0.35 where its traced guides left the hair), so any test of which way the shell faces
        is noise there.
        The area-weighted vertex normals are averaged over the mesh's edges (each step each
        vertex takes the mean of itself and its neighbours) as many times as ``(radius /
        mean edge)²`` (at least once: on a coarse mesh one ring, more than the radius), a
        random walk that far along the surface's edges: never across a gap to another piece,
        nor across a seam where the mesh's vertices are split (an unwelded mesh keeps its
        triangles' normals there); each face takes the mean of its corners'. Computed once
        per radius; 0 gives the faces' own normals.
        """
        if radius <= 0 or not len(self.triangles):
            return self.face_normals
        out = self._smooth.get(radius)
        if out is not None:
            return out
        from scipy import sparse

        p, t = self.points, self.triangles
        area_n = np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]])
        n = len(p)
        vn = np.zeros((n, 3))
        for k in range(3):
            for j in range(3):
                vn[:, j] += np.bincount(t[:, k], weights=area_n[:, j], minlength=n)
        i = np.concatenate([t[:, 0], t[:, 1], t[:, 2], np.arange(n)])
        j = np.concatenate([t[:, 1], t[:, 2], t[:, 0], np.arange(n)])
        a = sparse.coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)).tocsr()
        a = a + a.T
        a.data[:] = 1.0
        w = sparse.diags(1.0 / np.asarray(a.sum(axis=1)).ravel()) @ a
        edge = float(np.linalg.norm(p[t[:, 1]] - p[t[:, 0]], axis=1).mean())
        for _ in range(min(SMOOTH_MAX_STEPS, int(np.ceil((radius / max(edge, 1e-9)) ** 2)))):
            vn = w @ vn
        fn = vn[t].sum(axis=1)
        size = np.linalg.norm(fn, axis=1, keepdims=True)
        out = np.where(size > 1e-30, fn / np.maximum(size, 1e-30), self.face_normals)
        self._smooth[radius] = out
        return out

    def faces_through(self, closest: np.ndarray, triangle: np.ndarray, tolerance: float = 1e-7) -> np.ndarray:
        """(P, K) the triangles each point of the mesh lies on, within ``tolerance`` mm
        (padded with -1): one inside a triangle, two or more on an edge or at a vertex.

        Parameters
        ----------
        closest : (P, 3) mm, points on the mesh (closest points from :meth:`query`).
        triangle : (P,) the triangle :meth:`query` gave each (one of those it lies on).
        """
        x = np.atleast_2d(np.asarray(closest, dtype=np.float64))
        if self._vertex_faces is None:
            t = self.triangles.ravel()
            order = np.argsort(t, kind="stable")
            count = np.bincount(t, minlength=len(self.points))
            start = np.cumsum(count) - count
            table = np.full((len(self.points), max(1, int(count.max(initial=0)))), -1, dtype=np.int64)
            table[t[order], np.arange(len(t)) - start[t[order]]] = order // 3
            self._vertex_faces = table
        # every triangle sharing a corner with the one given: those are all a point of it can
        # lie on as well
        cand = self._vertex_faces[self.triangles[np.asarray(triangle, dtype=np.int64)]].reshape(len(x), -1)
        cand.sort(axis=1)
        cand[:, 1:][cand[:, 1:] == cand[:, :-1]] = -1
        ok = cand >= 0
        c = np.where(ok, cand, 0)
        corners = self.points[self.triangles[c]]                       # (P, C, 3, 3)
        n = self.face_normals[c]
        on = np.abs(np.einsum("pcj,pcj->pc", x[:, None] - corners[:, :, 0], n)) <= tolerance
        for k in range(3):
            a, b = corners[:, :, k], corners[:, :, (k + 1) % 3]
            edge = b - a
            # the point's distance inside the edge's line, in the triangle's plane
            inward = np.einsum("pcj,pcj->pc", np.cross(edge, x[:, None] - a), n)
            on &= inward >= -tolerance * np.linalg.norm(edge, axis=2)
        return np.where(ok & on, cand, -1)

    def winding(self, points: np.ndarray) -> np.ndarray:
        """(P,) generalized winding numbers (about 1 inside a closed mesh, 0 outside)."""
        import igl

        p = np.ascontiguousarray(np.atleast_2d(np.asarray(points, dtype=np.float64)))
        if len(p) == 0:
            return np.zeros(0)
        if self._winding is None:
            self._winding = igl.FastWindingNumberBVH()
            self._winding.init(self.points, self.triangles)
        return np.asarray(self._winding.winding_number(p))

    def is_inside(self, points: np.ndarray) -> np.ndarray:
        """(P,) bool, inside the (closed) mesh: winding number above one half."""
        return self.winding(points) > 0.5


def is_closed(triangles: np.ndarray) -> bool:
    """Whether every edge is used by two triangles or more (no boundary edge)."""
    t = np.asarray(triangles, dtype=np.int64)
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    n = int(t.max()) + 1
    _, counts = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)
    return bool(np.all(counts >= 2))


def boundary_loops(triangles: np.ndarray) -> list[np.ndarray]:
    """Closed loops of boundary edges, each as vertex indices in the order of its edges
    (the direction the adjacent triangles traverse them)."""
    tris = np.asarray(triangles, dtype=np.int64)
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    key = np.sort(e, axis=1)
    n = int(tris.max()) + 1
    k = key[:, 0] * n + key[:, 1]
    uniq, inv, counts = np.unique(k, return_inverse=True, return_counts=True)
    boundary = e[counts[inv] == 1]
    nxt: dict[int, list[int]] = {}
    for a, b in boundary:
        nxt.setdefault(int(a), []).append(int(b))
    loops, used = [], set()
    for start in sorted(nxt):
        for first in list(nxt[start]):
            if (start, first) in used:
                continue
            loop = [start]
            cur, nb = start, first
            while (cur, nb) not in used:
                used.add((cur, nb))
                if nb == start:
                    break
                loop.append(nb)
                options = [x for x in nxt.get(nb, []) if (nb, x) not in used]
                if not options:
                    break
                cur, nb = nb, options[0]
            if len(loop) >= 3:
                loops.append(np.array(loop, dtype=np.int64))
    return loops


def close_holes(points: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Close every boundary loop with a fan around its centroid.

    Head meshes are open at the neck, eyes and mouth; a fan keeps the closure inside the
    opening's convex hull, which is what a signed distance needs (inside/outside is decided
    by the closed surface; the patch itself is far from where hair grows).

    Returns
    -------
    points : (N + holes, 3) with one centroid per hole appended.
    triangles : (M + added, 3), consistently oriented with the mesh.
    holes : number of loops closed.
    """
    pts = np.asarray(points, dtype=np.float64)
    tris = np.asarray(triangles, dtype=np.int64)
    loops = boundary_loops(tris)
    if not loops:
        return pts.copy(), tris.copy(), 0
    new_pts, new_tris = [pts], [tris]
    nxt = len(pts)
    for loop in loops:
        centre = pts[loop].mean(axis=0)
        new_pts.append(centre[None, :])
        # The mesh traverses a boundary edge a->b; the patch must traverse it b->a.
        a, b = loop, np.roll(loop, -1)
        new_tris.append(np.stack([b, a, np.full(len(loop), nxt)], axis=1))
        nxt += 1
    return np.concatenate(new_pts), np.concatenate(new_tris), len(loops)


def triangle_grid(tri: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """(K, 3) the vertices of each triangle of ``tri`` (T, 3, 3) split into n² similar pieces,
    n = ``levels`` (T,) per triangle: the points of its barycentric grid of step 1 / n (those
    on shared edges once per triangle)."""
    out = []
    for n in np.unique(levels):
        sel = tri[levels == n]
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = (i + j) <= n
        bi, bj = i[keep] / n, j[keep] / n
        bk = 1.0 - bi - bj
        out.append((bk[None, :, None] * sel[:, None, 0] + bi[None, :, None] * sel[:, None, 1]
                    + bj[None, :, None] * sel[:, None, 2]).reshape(-1, 3))
    return np.concatenate(out) if out else np.zeros((0, 3))


def sample_triangles(points: np.ndarray, triangles: np.ndarray, *, max_area: float) -> np.ndarray:
    """Vertices of the triangles subdivided until every piece is smaller than ``max_area``.

    Each triangle is split into n² similar pieces (n the smallest integer with area / n² <
    max_area) and the points of that barycentric grid returned; shared edges give duplicate
    points, which are removed.
    """
    pts = np.asarray(points, dtype=np.float64)
    tri = pts[np.asarray(triangles, dtype=np.int64)]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    levels = np.maximum(1, np.ceil(np.sqrt(area / max_area) + 1e-9)).astype(np.int64)
    allp = triangle_grid(tri, levels)
    _, first = np.unique(np.round(allp, 6), axis=0, return_index=True)
    return allp[np.sort(first)]


def area_samples(area: np.ndarray, count: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Points spread evenly by area over triangles: (count,) indices into ``area`` (T,), each
    triangle drawn in proportion to its area, and (count, 3) barycentric weights uniform over
    it (``einsum("nk,nkd->nd", w, corners[pick])`` gives the points)."""
    pick = rng.choice(len(area), size=count, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(count)), rng.random(count)
    return pick, np.stack([1 - r1, r1 * (1 - r2), r1 * r2], axis=1)


def blue_noise(points: np.ndarray, spacing: float, *, seed: int = 0, priority: np.ndarray | None = None) -> np.ndarray:
    """Indices of a maximal subset of ``points`` no two closer than ``spacing``, in a fixed
    pseudo-random priority (deterministic), or in ``priority`` (lower first) when given.

    The subset is the greedy one: points taken in priority order, each kept unless a kept
    point lies within ``spacing`` (inclusive). It is built in one compiled pass
    (:func:`usdhair.kernels.greedy_spaced`) over a grid of cells at least ``spacing`` wide,
    so that each point looks only at the kept points of its 27 cells. (Blocks of priorities
    resolved by Luby's parallel rounds over a k-d tree's pairs gave the same subset in 3 to
    10 times the time: the groove tracer, completion and the strands call it dozens of times
    a run.)
    """
    from . import kernels

    pts = kernel_input(points, np.float64).reshape(-1, 3)
    n = len(pts)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    if not np.isfinite(pts).all():  # the compiled pass would index cells out of its grid
        raise ValueError("blue_noise: every point must be finite")
    prio = np.random.default_rng(seed).permutation(n) if priority is None else np.argsort(np.argsort(
        -np.asarray(priority, dtype=np.float64), kind="stable"), kind="stable")
    # higher ``prio`` first (equal priorities: the later point first, as always)
    order = np.argsort(-prio, kind="stable")
    lo = pts.min(axis=0)
    span = pts.max(axis=0) - lo
    # a coarser grid for a large box: its cells stay at least ``spacing`` wide, one ring
    cell = capped_cell(max(float(spacing), 1e-9), span, BLUE_NOISE_CELLS)
    dims = (np.floor(span / cell) + 1).astype(np.int64)
    head = np.full(int(np.prod(dims)), -1, dtype=np.int64)
    kept = np.zeros(n, dtype=bool)
    kernels.greedy_spaced(pts, order.astype(np.int64), float(spacing), np.ascontiguousarray(lo), cell, dims, head, kept)
    return np.flatnonzero(kept)


#: the most cells :func:`blue_noise`'s grid has (its cells grow beyond ``spacing`` for more)
BLUE_NOISE_CELLS = 4_000_000
