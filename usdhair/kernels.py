"""Compiled loops (Numba) for the hot paths that NumPy cannot vectorise without large
temporaries.

Each kernel is a plain loop with one explicit signature, compiled when this module is first
imported on a machine (a few seconds; ``scripts/setup.sh`` imports it) and kept
(``cache=True``: beside this module, or in the user's cache when that is read-only). A call
with other array types is a TypeError, not a silent second compilation. The kernels run
without the GIL (``nogil=True``), so that the callers share rows between the cores with their
own threads (:func:`usdhair.geometry.on_cores`). Numba's own ``prange`` is not used: its
default threading layer aborts on calls from two Python threads at once, which a Dask worker
with several threads would make.

No kernel reorders a floating-point sum (no ``fastmath``): each row's result is the same on
any machine and with any number of threads.
"""

from __future__ import annotations

import logging

import numpy as np
from numba import njit

log = logging.getLogger(__name__)
_uncached: list[str] = []


def _compiled(signature: str):
    """``njit(signature, cache=True, nogil=True)``; where no cache can be written (this
    module's folder read-only and no user cache directory, e.g. a service account without a
    home), compiled in each process instead (a few seconds), with one warning."""
    def wrap(fn):
        try:
            return njit(signature, cache=True, nogil=True)(fn)
        except RuntimeError as exc:
            if "cannot cache" not in str(exc):
                raise
            if not _uncached:
                log.warning("no writable cache for the compiled loops (%s): they are compiled in every process; "
                            "set NUMBA_CACHE_DIR to a writable folder to keep them", exc)
            _uncached.append(fn.__name__)
            return njit(signature, nogil=True)(fn)
    return wrap


@_compiled("void(f8[:, ::1], f8[:, ::1], f8[:, ::1], f8, f8[:, ::1])")
def shepard_rows(targets: np.ndarray, sources: np.ndarray, values: np.ndarray, power: float,
                 out: np.ndarray) -> None:  # pragma: no cover - compiled
    """out[i] = Σ_j w_ij values[j], w_ij = 1 / max(‖targets[i] − sources[j]‖², 1e-18)^(p/2).

    targets : (T, 3) float64; sources : (S, 3) float64; values : (S, 3) float64;
    out : (T, 3) float64, written. The sum over all sources is exact (no cut-off), fused so
    that no (T, S) matrix is formed.
    """
    p4 = power == 4.0
    half = -0.5 * power
    for i in range(targets.shape[0]):
        tx = targets[i, 0]
        ty = targets[i, 1]
        tz = targets[i, 2]
        ax = 0.0
        ay = 0.0
        az = 0.0
        for j in range(sources.shape[0]):
            dx = tx - sources[j, 0]
            dy = ty - sources[j, 1]
            dz = tz - sources[j, 2]
            d2 = dx * dx + dy * dy + dz * dz
            if d2 < 1e-18:
                d2 = 1e-18
            # power 4 (the paper's) without a pow call: the loop is bound by this division
            w = 1.0 / (d2 * d2) if p4 else d2 ** half
            ax += w * values[j, 0]
            ay += w * values[j, 1]
            az += w * values[j, 2]
        out[i, 0] = ax
        out[i, 1] = ay
        out[i, 2] = az


@_compiled("void(f4[:, ::1], b1[::1], i8[::1], i8[::1], f4[:, ::1], f4[:, ::1])")
def ball_argmax(flat_dirs: np.ndarray, present: np.ndarray, base: np.ndarray, offsets: np.ndarray,
                sums: np.ndarray, best: np.ndarray) -> None:  # pragma: no cover - compiled
    """For each row c, the direction among ``flat_dirs[base[c] + offsets]`` (where
    ``present``) most aligned with ``sums[c]``; the first such in ``offsets``' order on ties.

    flat_dirs : (P, 3) float32, a padded dense field, flattened; present : (P,) bool;
    base : (C,) int64 flat index of each row's centre; offsets : (B,) int64 flat offsets of
    the ball; sums : (C, 3) float32; best : (C, 3) float32, overwritten where a neighbour is
    present (left as given otherwise).
    """
    for c in range(base.shape[0]):
        top = -np.inf
        at = -1
        b0 = base[c]
        s0 = sums[c, 0]
        s1 = sums[c, 1]
        s2 = sums[c, 2]
        for k in range(offsets.shape[0]):
            q = b0 + offsets[k]
            if present[q]:
                score = flat_dirs[q, 0] * s0 + flat_dirs[q, 1] * s1 + flat_dirs[q, 2] * s2
                if score > top:
                    top = score
                    at = q
        if at >= 0:
            best[c, 0] = flat_dirs[at, 0]
            best[c, 1] = flat_dirs[at, 1]
            best[c, 2] = flat_dirs[at, 2]


@_compiled("void(f8[:, ::1], i8[::1], i8[::1], f8[::1], f8, i8[::1], f8[:, ::1], i8, f8[:, ::1], i8[:, ::1])")
def grid_knn(sorted_points: np.ndarray, order: np.ndarray, cell_start: np.ndarray, lo: np.ndarray, cell: float,
             dims: np.ndarray, queries: np.ndarray, k: int, dist: np.ndarray,
             index: np.ndarray) -> None:  # pragma: no cover - compiled
    """The k nearest points to each query, by rings of cells of a uniform grid.

    sorted_points : (N, 3) float64, the points sorted by cell (row-major over ``dims``), cell
    ``c``'s rows ``cell_start[c]:cell_start[c + 1]``; order : (N,) each row's index among the
    points as given; lo : (3,) the grid's corner; cell : edge (mm); queries : (Q, 3).
    dist, index : (Q, k), written: distances ascending (ties by index; the square root of the
    squared sum over x, y, z in that order, as scipy's k-d tree computes them: candidates are
    compared squared) and indices; inf and N where fewer than k points exist.

    Rings of cells are searched outwards until the k-th distance found is nearer than any
    point an unsearched cell could hold: the result is exact.
    """
    n = sorted_points.shape[0]
    nx, ny, nz = dims[0], dims[1], dims[2]
    bd = np.empty(k)
    bi = np.empty(k, dtype=np.int64)
    for q in range(queries.shape[0]):
        x = queries[q, 0]
        y = queries[q, 1]
        z = queries[q, 2]
        for m in range(k):
            bd[m] = np.inf
            bi[m] = n
        fx = (x - lo[0]) / cell
        fy = (y - lo[1]) / cell
        fz = (z - lo[2]) / cell
        cx = int(np.floor(fx))
        cy = int(np.floor(fy))
        cz = int(np.floor(fz))
        # the farthest ring that can hold a point: the whole grid seen from this cell
        far = max(0, max(max(cx, nx - 1 - cx), max(max(cy, ny - 1 - cy), max(cz, nz - 1 - cz))))
        # distance from the query to the nearest face of its cell
        wall = min(min(min(fx - cx, cx + 1 - fx), min(fy - cy, cy + 1 - fy)), min(fz - cz, cz + 1 - fz)) * cell
        r = 0
        while True:
            for i in range(max(cx - r, 0), min(cx + r, nx - 1) + 1):
                for j in range(max(cy - r, 0), min(cy + r, ny - 1) + 1):
                    shell_ij = i == cx - r or i == cx + r or j == cy - r or j == cy + r
                    # only the ring's shell: the cells inside it were searched before
                    step = 1 if shell_ij else 2 * r
                    l = cz - r
                    while l <= cz + r:
                        if 0 <= l < nz:
                            c = (i * ny + j) * nz + l
                            for s in range(cell_start[c], cell_start[c + 1]):
                                dx = x - sorted_points[s, 0]
                                dy = y - sorted_points[s, 1]
                                dz = z - sorted_points[s, 2]
                                d = dx * dx + dy * dy + dz * dz
                                last = bd[k - 1]
                                if d < last or (d == last and order[s] < bi[k - 1]):
                                    p = order[s]
                                    m = k - 1
                                    while m > 0 and (bd[m - 1] > d or (bd[m - 1] == d and bi[m - 1] > p)):
                                        bd[m] = bd[m - 1]
                                        bi[m] = bi[m - 1]
                                        m -= 1
                                    bd[m] = d
                                    bi[m] = p
                        l += step if step > 0 else 1
            # any point in ring r + 1 or beyond is at least this far
            reach = r * cell + wall
            if (reach > 0 and bd[k - 1] < reach * reach) or r >= far:
                break
            r += 1
        for m in range(k):
            dist[q, m] = np.sqrt(bd[m])
            index[q, m] = bi[m]


@_compiled("void(f4[::1], i8[::1], f8[:, ::1], f8, f8[::1])")
def trilinear_flat(flat: np.ndarray, shape: np.ndarray, ijk: np.ndarray, outside: float,
                   out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Trilinear interpolation of a dense scalar block at continuous voxel coordinates.

    flat : the (X, Y, Z) block flattened (row-major); shape : (3,) X, Y, Z; ijk : (P, 3)
    coordinates in the block's index space; out : (P,), written (``outside`` where a point's
    8 neighbours are not all in the block). The weights and the sum over the 8 corners are
    formed in the order :func:`usdhair.vdb.sample_trilinear`'s NumPy code forms them.
    """
    sx = shape[1] * shape[2]
    sy = shape[2]
    for p in range(ijk.shape[0]):
        fx = np.floor(ijk[p, 0])
        fy = np.floor(ijk[p, 1])
        fz = np.floor(ijk[p, 2])
        bx = int(fx)
        by = int(fy)
        bz = int(fz)
        if bx < 0 or by < 0 or bz < 0 or bx + 1 >= shape[0] or by + 1 >= shape[1] or bz + 1 >= shape[2]:
            out[p] = outside
            continue
        tx = ijk[p, 0] - fx
        ty = ijk[p, 1] - fy
        tz = ijk[p, 2] - fz
        lin = bx * sx + by * sy + bz
        acc = 0.0
        for dx in range(2):
            wx = tx if dx else 1.0 - tx
            for dy in range(2):
                wxy = wx * (ty if dy else 1.0 - ty)
                for dz in range(2):
                    w = wxy * (tz if dz else 1.0 - tz)
                    acc += w * flat[lin + dx * sx + dy * sy + dz]
        out[p] = acc


@_compiled("void(f8[:, ::1], i8[::1], f8, f8[::1], f8, i8[::1], i8[::1], b1[::1])")
def greedy_spaced(points: np.ndarray, order: np.ndarray, spacing: float, lo: np.ndarray, cell: float,
                  dims: np.ndarray, head: np.ndarray, kept: np.ndarray) -> None:  # pragma: no cover - compiled
    """The greedy subset of points no two within ``spacing``: points taken in ``order``, each
    kept unless a point kept before lies within ``spacing`` (inclusive; the square root of
    the squared sum over x, y, z in that order, as scipy's k-d tree computes distances).

    points : (N, 3); order : (N,) the order points are taken in; lo, cell, dims : a grid
    (cells of edge ``cell`` >= ``spacing`` from the corner ``lo``, ``dims`` cells per axis,
    every point in a cell); head : (dims.prod(),) int64, all -1 (scratch: each cell's last
    kept point); kept : (N,) bool, all False, written.
    """
    n = points.shape[0]
    nxt = np.empty(n, dtype=np.int64)
    nx, ny, nz = dims[0], dims[1], dims[2]
    for t in range(order.shape[0]):
        p = order[t]
        x = points[p, 0]
        y = points[p, 1]
        z = points[p, 2]
        cx = min(int((x - lo[0]) / cell), nx - 1)
        cy = min(int((y - lo[1]) / cell), ny - 1)
        cz = min(int((z - lo[2]) / cell), nz - 1)
        near = False
        for i in range(max(cx - 1, 0), min(cx + 1, nx - 1) + 1):
            for j in range(max(cy - 1, 0), min(cy + 1, ny - 1) + 1):
                for l in range(max(cz - 1, 0), min(cz + 1, nz - 1) + 1):
                    s = head[(i * ny + j) * nz + l]
                    while s >= 0:
                        dx = x - points[s, 0]
                        dy = y - points[s, 1]
                        dz = z - points[s, 2]
                        if np.sqrt(dx * dx + dy * dy + dz * dz) <= spacing:
                            near = True
                            break
                        s = nxt[s]
                    if near:
                        break
                if near:
                    break
            if near:
                break
        if not near:
            kept[p] = True
            c = (cx * ny + cy) * nz + cz
            nxt[p] = head[c]
            head[c] = p


@_compiled("void(f8[:, ::1], i8[::1], i8[::1], f8[::1], f8, i8[::1], f8[:, ::1], i8, f8[:, ::1], f8[:, ::1])")
def grid_knn_sum(sorted_points: np.ndarray, order: np.ndarray, cell_start: np.ndarray, lo: np.ndarray, cell: float,
                 dims: np.ndarray, queries: np.ndarray, k: int, values: np.ndarray,
                 out: np.ndarray) -> None:  # pragma: no cover - compiled
    """The sum of ``values`` (N, 3) over the k nearest points of each query (out (Q, 3),
    written): :func:`grid_knn`'s neighbours, added nearest first, without the (Q, k, 3)
    gather NumPy would need."""
    dist = np.empty((1, k))
    index = np.empty((1, k), dtype=np.int64)
    one = np.empty((1, 3))
    n = values.shape[0]
    for q in range(queries.shape[0]):
        one[0, 0] = queries[q, 0]
        one[0, 1] = queries[q, 1]
        one[0, 2] = queries[q, 2]
        grid_knn(sorted_points, order, cell_start, lo, cell, dims, one, k, dist, index)
        sx = 0.0
        sy = 0.0
        sz = 0.0
        for m in range(k):
            i = index[0, m]
            if i < n:
                sx += values[i, 0]
                sy += values[i, 1]
                sz += values[i, 2]
        out[q, 0] = sx
        out[q, 1] = sy
        out[q, 2] = sz


@_compiled("void(f8[:, ::1], i8[:, ::1], f8[:, ::1], f8[:, ::1], f8[:, ::1], f8[:, :, ::1], f8[:, ::1], f8[::1], b1[::1])")
def face_systems(pts: np.ndarray, tris: np.ndarray, nrm: np.ndarray, u: np.ndarray, v: np.ndarray,
                 ata: np.ndarray, atb: np.ndarray, area2: np.ndarray, ok: np.ndarray) -> None:  # pragma: no cover
    """Per face, the least-squares system of its shape operator (see
    :func:`usdhair.stages.curvature._accumulate`; the NumPy operations it replaced, kept as the
    reference in its test, in the same order): the face frame ``u``, ``v`` (M, 3), the normal
    equations ``ata`` (M, 3, 3) and ``atb`` (M, 3), twice the area ``area2`` and ``ok`` (a
    face of non-zero area), all written. pts, nrm : (N, 3) points and unit vertex normals;
    tris : (M, 3)."""
    e = np.empty((3, 3))
    dn = np.empty((3, 3))
    eu = np.empty(3)
    ev = np.empty(3)
    nu = np.empty(3)
    nv = np.empty(3)
    for f in range(tris.shape[0]):
        i0 = tris[f, 0]
        i1 = tris[f, 1]
        i2 = tris[f, 2]
        for c in range(3):
            e[0, c] = pts[i2, c] - pts[i1, c]
            e[1, c] = pts[i0, c] - pts[i2, c]
            e[2, c] = pts[i1, c] - pts[i0, c]
            dn[0, c] = nrm[i2, c] - nrm[i1, c]
            dn[1, c] = nrm[i0, c] - nrm[i2, c]
            dn[2, c] = nrm[i1, c] - nrm[i0, c]
        # fn = cross(e2, -e1), as np.cross forms it
        a0, a1, a2 = e[2, 0], e[2, 1], e[2, 2]
        b0, b1, b2 = -e[1, 0], -e[1, 1], -e[1, 2]
        f0 = a1 * b2 - a2 * b1
        f1 = a2 * b0 - a0 * b2
        f2 = a0 * b1 - a1 * b0
        ar = np.sqrt((f0 * f0 + f1 * f1) + f2 * f2)
        good = ar > 1e-12
        if good:
            f0 = f0 / ar
            f1 = f1 / ar
            f2 = f2 / ar
        else:
            f0 = 0.0
            f1 = 0.0
            f2 = 0.0
        le = np.sqrt((a0 * a0 + a1 * a1) + a2 * a2)
        le = max(le, 1e-12)
        u0 = a0 / le
        u1 = a1 / le
        u2 = a2 / le
        v0 = f1 * u2 - f2 * u1
        v1 = f2 * u0 - f0 * u2
        v2 = f0 * u1 - f1 * u0
        for k in range(3):
            eu[k] = (e[k, 0] * u0 + e[k, 1] * u1) + e[k, 2] * u2
            ev[k] = (e[k, 0] * v0 + e[k, 1] * v1) + e[k, 2] * v2
            nu[k] = (dn[k, 0] * u0 + dn[k, 1] * u1) + dn[k, 2] * u2
            nv[k] = (dn[k, 0] * v0 + dn[k, 1] * v1) + dn[k, 2] * v2
        # least squares for II = [[a, b], [b, c]] with II (eu, ev) = (nu, nv) over the 3
        # edges: the 3 x 3 normal equations written out (sparse and symmetric)
        suu = (eu[0] * eu[0] + eu[1] * eu[1]) + eu[2] * eu[2]
        suv = (eu[0] * ev[0] + eu[1] * ev[1]) + eu[2] * ev[2]
        svv = (ev[0] * ev[0] + ev[1] * ev[1]) + ev[2] * ev[2]
        for r in range(3):
            for c in range(3):
                ata[f, r, c] = 0.0
        if good:
            ata[f, 0, 0] = suu
            ata[f, 0, 1] = suv
            ata[f, 1, 0] = suv
            ata[f, 1, 1] = suu + svv
            ata[f, 1, 2] = suv
            ata[f, 2, 1] = suv
            ata[f, 2, 2] = svv
            atb[f, 0] = (eu[0] * nu[0] + eu[1] * nu[1]) + eu[2] * nu[2]
            atb[f, 1] = ((ev[0] * nu[0] + ev[1] * nu[1]) + ev[2] * nu[2]) + (
                (eu[0] * nv[0] + eu[1] * nv[1]) + eu[2] * nv[2])
            atb[f, 2] = (ev[0] * nv[0] + ev[1] * nv[1]) + ev[2] * nv[2]
        else:
            ata[f, 0, 0] = 1.0
            ata[f, 1, 1] = 1.0
            ata[f, 2, 2] = 1.0
            atb[f, 0] = 0.0
            atb[f, 1] = 0.0
            atb[f, 2] = 0.0
        u[f, 0] = u0
        u[f, 1] = u1
        u[f, 2] = u2
        v[f, 0] = v0
        v[f, 1] = v1
        v[f, 2] = v2
        area2[f] = ar
        ok[f] = good


@_compiled("void(i8[:, ::1], f8[:, ::1], f8[:, ::1], f8[:, ::1], f8[::1], b1[::1], f8[:, ::1], f8[:, ::1], f8[::1])")
def accumulate_shape(tris: np.ndarray, abc: np.ndarray, u: np.ndarray, v: np.ndarray, area2: np.ndarray,
                     ok: np.ndarray, scratch: np.ndarray, acc: np.ndarray, wsum: np.ndarray) -> None:  # pragma: no cover
    """Add one chunk of faces' area-weighted shape operators S = a uu^T + b (uv^T + vu^T) +
    c vv^T (``abc`` (M, 3) from the solved systems) to each corner's sums ``acc`` (N, 9) and
    ``wsum`` (N,), as ``np.bincount`` over the chunk's corners (all first corners, then the
    second, then the third) and one addition per vertex would. scratch : (N, 10) zeros
    (left zeros)."""
    m = tris.shape[0]
    s = np.empty(9)
    for c in range(3):
        for f in range(m):
            w = (0.5 * area2[f]) * (1.0 if ok[f] else 0.0)
            a = abc[f, 0]
            b = abc[f, 1]
            cc = abc[f, 2]
            for i in range(3):
                for j in range(3):
                    s[3 * i + j] = (a * (u[f, i] * u[f, j]) + b * (u[f, i] * v[f, j] + u[f, j] * v[f, i])) + cc * (
                        v[f, i] * v[f, j])
            x = tris[f, c]
            for q in range(9):
                scratch[x, q] += s[q] * w
            scratch[x, 9] += w
    for c in range(3):
        for f in range(m):
            # a corner met again adds the zeros left: x + 0 is x
            x = tris[f, c]
            for q in range(9):
                acc[x, q] += scratch[x, q]
                scratch[x, q] = 0.0
            wsum[x] += scratch[x, 9]
            scratch[x, 9] = 0.0


@_compiled("void(f8[:, ::1], i8[:, ::1], f8[::1], f8, i8[::1], f8, b1[::1])")
def mark_near_voxels(points: np.ndarray, tris: np.ndarray, lo: np.ndarray, cell: float, dims: np.ndarray,
                     near: float, mask: np.ndarray) -> None:  # pragma: no cover - compiled
    """Mark the voxels of a dense grid whose centre lies within ``near`` of one of ``tris``.

    Voxel (i, j, k) of the grid (``dims`` per axis, flat index (i * dims[1] + j) * dims[2] + k)
    is centred at ``lo + cell * (i, j, k)``; each triangle tests the centres in its bounding
    box grown by ``near``, with the exact point-triangle distance (Ericson's closest point,
    squared, against ``near²``), and skips centres marked already. Threads given other rows
    of ``tris`` may share ``mask``: they only ever write True.
    """
    nx, ny, nz = dims[0], dims[1], dims[2]
    near2 = near * near
    for f in range(tris.shape[0]):
        ax, ay, az = points[tris[f, 0], 0], points[tris[f, 0], 1], points[tris[f, 0], 2]
        bx, by, bz = points[tris[f, 1], 0], points[tris[f, 1], 1], points[tris[f, 1], 2]
        cx, cy, cz = points[tris[f, 2], 0], points[tris[f, 2], 1], points[tris[f, 2], 2]
        i0 = max(int(np.ceil((min(ax, bx, cx) - near - lo[0]) / cell)), 0)
        i1 = min(int(np.floor((max(ax, bx, cx) + near - lo[0]) / cell)), nx - 1)
        j0 = max(int(np.ceil((min(ay, by, cy) - near - lo[1]) / cell)), 0)
        j1 = min(int(np.floor((max(ay, by, cy) + near - lo[1]) / cell)), ny - 1)
        k0 = max(int(np.ceil((min(az, bz, cz) - near - lo[2]) / cell)), 0)
        k1 = min(int(np.floor((max(az, bz, cz) + near - lo[2]) / cell)), nz - 1)
        abx, aby, abz = bx - ax, by - ay, bz - az
        acx, acy, acz = cx - ax, cy - ay, cz - az
        for i in range(i0, i1 + 1):
            px = lo[0] + cell * i
            for j in range(j0, j1 + 1):
                py = lo[1] + cell * j
                for k in range(k0, k1 + 1):
                    flat = (i * ny + j) * nz + k
                    if mask[flat]:
                        continue
                    pz = lo[2] + cell * k
                    # the closest point of the triangle to p (Ericson, Real-Time Collision
                    # Detection, 5.1.5), by its Voronoi regions
                    apx, apy, apz = px - ax, py - ay, pz - az
                    d1 = abx * apx + aby * apy + abz * apz
                    d2 = acx * apx + acy * apy + acz * apz
                    if d1 <= 0.0 and d2 <= 0.0:
                        qx, qy, qz = ax, ay, az
                    else:
                        bpx, bpy, bpz = px - bx, py - by, pz - bz
                        d3 = abx * bpx + aby * bpy + abz * bpz
                        d4 = acx * bpx + acy * bpy + acz * bpz
                        cpx, cpy, cpz = px - cx, py - cy, pz - cz
                        d5 = abx * cpx + aby * cpy + abz * cpz
                        d6 = acx * cpx + acy * cpy + acz * cpz
                        vc = d1 * d4 - d3 * d2
                        vb = d5 * d2 - d1 * d6
                        va = d3 * d6 - d5 * d4
                        if d3 >= 0.0 and d4 <= d3:
                            qx, qy, qz = bx, by, bz
                        elif d6 >= 0.0 and d5 <= d6:
                            qx, qy, qz = cx, cy, cz
                        elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
                            v = d1 / (d1 - d3)
                            qx, qy, qz = ax + v * abx, ay + v * aby, az + v * abz
                        elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
                            w = d2 / (d2 - d6)
                            qx, qy, qz = ax + w * acx, ay + w * acy, az + w * acz
                        elif va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
                            w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
                            qx, qy, qz = bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz)
                        else:
                            den = va + vb + vc
                            if den <= 0.0:  # a zero-area face no edge's region took: a corner
                                qx, qy, qz = ax, ay, az
                            else:
                                v = vb / den
                                w = vc / den
                                qx = ax + abx * v + acx * w
                                qy = ay + aby * v + acy * w
                                qz = az + abz * v + acz * w
                    dx, dy, dz = px - qx, py - qy, pz - qz
                    if dx * dx + dy * dy + dz * dz < near2:
                        mask[flat] = True
