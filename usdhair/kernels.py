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


@_compiled("UniTuple(f8, 3)(f8, f8, f8, f8, f8, f8, f8, f8, f8, f8, f8, f8)")
def closest_on_triangle(px: float, py: float, pz: float, ax: float, ay: float, az: float, bx: float, by: float,
                        bz: float, cx: float, cy: float, cz: float) -> tuple:  # pragma: no cover - compiled
    """The point of triangle (a, b, c) closest to p (Ericson, Real-Time Collision Detection,
    5.1.5, by its Voronoi regions); a zero-area triangle no edge's region takes gives a. No
    division by zero on any triangle."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az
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
        return bx, by, bz
    if d6 >= 0.0 and d5 <= d6:
        return cx, cy, cz
    # (an edge of zero length meets these tests with 0 / 0: its one point, the end)
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3) if d1 != d3 else 0.0
        return ax + v * abx, ay + v * aby, az + v * abz
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6) if d2 != d6 else 0.0
        return ax + w * acx, ay + w * acy, az + w * acz
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        e = (d4 - d3) + (d5 - d6)
        w = (d4 - d3) / e if e != 0.0 else 0.0
        return bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz)
    den = va + vb + vc
    if den <= 0.0:
        return ax, ay, az
    v = vb / den
    w = vc / den
    return ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w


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
        for i in range(i0, i1 + 1):
            px = lo[0] + cell * i
            for j in range(j0, j1 + 1):
                py = lo[1] + cell * j
                for k in range(k0, k1 + 1):
                    flat = (i * ny + j) * nz + k
                    if mask[flat]:
                        continue
                    pz = lo[2] + cell * k
                    qx, qy, qz = closest_on_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz)
                    dx, dy, dz = px - qx, py - qy, pz - qz
                    if dx * dx + dy * dy + dz * dz < near2:
                        mask[flat] = True


@_compiled("f8(f8[::1], f8[::1], i8, f8, f8, f8, f8[::1])")
def valley_offset(s: np.ndarray, z: np.ndarray, window: int, tilt_depth: float, move: float, sharp: float,
                  level: np.ndarray) -> float:  # pragma: no cover - compiled
    """The offset (mm) to the bottom of the valley on one profile across a groove.

    s : (S,) sample positions along the segment across (mm, ascending, evenly spaced);
    z : (S,) the surface's height there; window : how many samples either side of the lowest
    the parabola is fitted through; level : (S,) scratch. The lowest sample, where that is an
    end of the segment and taking the line through the two ends out leaves a dip deeper than
    ``tilt_depth`` the lowest of what is left; then the vertex of the least-squares parabola
    through the ``2 window + 1`` samples about it (indices clamped at the ends, as
    :func:`numpy.clip` gives them), at most ``window`` samples' spacing from it. The whole
    move is at most ``move * min(1, 2 a / sharp)``, 2 a being the parabola's curvature (mm⁻¹;
    no move where it does not open upwards): a flat bottom's lowest point is the noise's, a
    sharp one's the valley's. See :meth:`usdhair.stages.grooves.SurfaceQuery.steps`.
    """
    m = s.shape[0]
    v = z
    i = 0
    for c in range(1, m):
        if v[c] < v[i]:
            i = c
    if i == 0 or i == m - 1:
        lowest = np.inf
        for c in range(m):
            u = (s[c] - s[0]) / (s[m - 1] - s[0])
            level[c] = z[c] - (z[0] + (z[m - 1] - z[0]) * u)
            lowest = min(lowest, level[c])
        if lowest < -tilt_depth:
            v = level
            i = 0
            for c in range(1, m):
                if v[c] < v[i]:
                    i = c
    # z = a s² + b s + c about the lowest sample, by the normal equations (a 3 x 3 solve
    # with partial pivoting)
    a00 = a01 = a02 = a11 = a12 = a22 = 0.0
    r0 = r1 = r2 = 0.0
    for c in range(-window, window + 1):
        kk = min(max(i + c, 0), m - 1)
        ss = s[kk] - s[i]
        s2 = ss * ss
        zz = v[kk]
        a00 += s2 * s2
        a01 += s2 * ss
        a02 += s2
        a11 += ss * ss
        a12 += ss
        a22 += 1.0
        r0 += s2 * zz
        r1 += ss * zz
        r2 += zz
    A = np.empty((3, 4))
    A[0, 0], A[0, 1], A[0, 2], A[0, 3] = a00 + 1e-9, a01, a02, r0
    A[1, 0], A[1, 1], A[1, 2], A[1, 3] = a01, a11 + 1e-9, a12, r1
    A[2, 0], A[2, 1], A[2, 2], A[2, 3] = a02, a12, a22 + 1e-9, r2
    for col in range(3):
        piv = col
        for r in range(col + 1, 3):
            if abs(A[r, col]) > abs(A[piv, col]):
                piv = r
        if piv != col:
            for c in range(4):
                A[col, c], A[piv, c] = A[piv, c], A[col, c]
        for r in range(col + 1, 3):
            f = A[r, col] / A[col, col]
            for c in range(col, 4):
                A[r, c] -= f * A[col, c]
    cc = A[2, 3] / A[2, 2]
    bb = (A[1, 3] - A[1, 2] * cc) / A[1, 1]
    aa = (A[0, 3] - A[0, 1] * bb - A[0, 2] * cc) / A[0, 0]
    vertex = -bb / (2.0 * max(aa, 1e-6)) if aa > 1e-6 else 0.0
    span = window * (s[1] - s[0])
    off = s[i] + min(max(vertex, -span), span)
    most = move * min(1.0, max(2.0 * aa, 0.0) / sharp)
    return min(max(off, -most), most)


#: the arguments that describe a sculpt to the groove tracer's compiled step (see
#: :func:`groove_steps`), in order, as one signature fragment
_SURFACE = ("f8[:, ::1], i8[::1], i8[::1], f8[::1], f8, i8[::1], "
            "f8[:, ::1], i8[::1], i8[::1], f8[::1], f8, i8[::1], f8[:, ::1], i8, "
            "f8[:, ::1], f8[:, ::1], f8[::1], f8[:, ::1], f8[::1], b1[::1], f8[::1], i8, f8[::1]")
#: the step's scratch: one point (1, 3), neighbours' distances and indices (1, K), K at least
#: 8 and the base's count, the profile and its level (S,)
_SCRATCH = "f8[:, ::1], f8[:, ::1], i8[:, ::1], f8[::1], f8[::1]"


@_compiled("Tuple((f8[:, ::1], f8[:, ::1], i8[:, ::1], f8[::1], f8[::1]))(i8, i8)")
def step_scratch(kb: int, samples: int) -> tuple:  # pragma: no cover - compiled
    """:func:`groove_step`'s scratch (``_SCRATCH``) for ``kb`` base neighbours and ``samples``
    samples across."""
    k = max(kb, 8)
    return (np.empty((1, 3)), np.empty((1, k)), np.empty((1, k), dtype=np.int64), np.empty(samples),
            np.empty(samples))


@_compiled("UniTuple(b1, 2)(" + _SURFACE + ", f8[:, ::1], f8[:, ::1], f8[::1], i8, f8[:, ::1], f8[:, ::1], "
           + _SCRATCH + ")")
def groove_step(vs: np.ndarray, vorder: np.ndarray, vstart: np.ndarray, vlo: np.ndarray, vcell: float,
                vdims: np.ndarray, bs: np.ndarray, border: np.ndarray, bstart: np.ndarray, blo: np.ndarray,
                bcell: float, bdims: np.ndarray, bnormals: np.ndarray, kb: int, p: np.ndarray, normals: np.ndarray,
                kmin: np.ndarray, along: np.ndarray, trust: np.ndarray, usable: np.ndarray, s: np.ndarray,
                window: int, prm: np.ndarray,
                x: np.ndarray, t: np.ndarray, gap: np.ndarray, r: int, y: np.ndarray, new_t: np.ndarray,
                one: np.ndarray, dk: np.ndarray, jk: np.ndarray, z: np.ndarray,
                level: np.ndarray) -> tuple:  # pragma: no cover - compiled
    """One step of the groove trace in row ``r`` of ``x``, ``t``, ``gap``: writes row ``r`` of
    ``y`` and ``new_t``, updates ``gap[r]``, and returns whether the point is in a valley and
    whether the trace ends there (projected farther than ``prm[4]``, on a vertex that may not
    be traced, bridged farther than ``prm[2]``, or turned by more than ``acos(prm[3])``). See
    :meth:`usdhair.stages.grooves.SurfaceQuery.steps`.

    vs .. vdims : :class:`~usdhair.geometry.GridNeighbours` of the surface's vertices ``p``;
    bs .. bdims : of the base normals' subsample, ``bnormals`` its normals, ``kb`` how many
    are summed; trust : (N,) per vertex, the share in [0, 1] of ``prm[9]`` the sculpt's strand
    direction there gets; s, window : the samples across and the parabola's half-width in samples;
    prm : step, threshold, max_gap, the least cosine of a turn, the farthest projection, the
    snap's tilt depth and largest move, the merge radius, the merge's neighbours, the weight of
    the sculpt's strand direction in a valley's new direction, the bottom's curvature that
    allows the largest move.
    """
    n = p.shape[0]
    step, threshold, tilt, move = prm[0], prm[1], prm[5], prm[6]
    m = s.shape[0]
    tx, ty, tz = t[r, 0], t[r, 1], t[r, 2]
    one[0, 0] = x[r, 0] + step * tx
    one[0, 1] = x[r, 1] + step * ty
    one[0, 2] = x[r, 2] + step * tz
    # onto the tangent plane of the nearest vertex
    grid_knn(vs, vorder, vstart, vlo, vcell, vdims, one, 1, dk, jk)
    j = jk[0, 0]
    moved = dk[0, 0]
    nx, ny, nz = normals[j, 0], normals[j, 1], normals[j, 2]
    h = (one[0, 0] - p[j, 0]) * nx + (one[0, 1] - p[j, 1]) * ny + (one[0, 2] - p[j, 2]) * nz
    px = one[0, 0] - h * nx
    py = one[0, 1] - h * ny
    pz = one[0, 2] - h * nz
    # the base normal: the subsample's normals summed over a groove's width
    one[0, 0], one[0, 1], one[0, 2] = px, py, pz
    grid_knn(bs, border, bstart, blo, bcell, bdims, one, kb, dk, jk)
    sx = sy = sz = 0.0
    for c in range(kb):
        i = jk[0, c]
        if i < bnormals.shape[0]:
            sx += bnormals[i, 0]
            sy += bnormals[i, 1]
            sz += bnormals[i, 2]
    ln = max(np.sqrt(sx * sx + sy * sy + sz * sz), 1e-12)
    mx, my, mz = sx / ln, sy / ln, sz / ln
    # the direction in the base plane, and across it
    dt = tx * mx + ty * my + tz * mz
    ux, uy, uz = tx - dt * mx, ty - dt * my, tz - dt * mz
    ln = max(np.sqrt(ux * ux + uy * uy + uz * uz), 1e-12)
    ux, uy, uz = ux / ln, uy / ln, uz / ln
    bx = my * uz - mz * uy
    by = mz * ux - mx * uz
    bz = mx * uy - my * ux
    # the curvature across, inverse-distance weighted over the 4 nearest vertices
    grid_knn(vs, vorder, vstart, vlo, vcell, vdims, one, 4, dk, jk)
    ws = wk = 0.0
    for c in range(4):
        if jk[0, c] < n:
            w = 1.0 / max(dk[0, c], 1e-3)
            ws += w
            wk += w * kmin[jk[0, c]]
    valley = wk / ws < threshold
    off = 0.0
    if valley:
        # the height over the base plane along the segment across
        for c in range(m):
            one[0, 0] = px + s[c] * bx
            one[0, 1] = py + s[c] * by
            one[0, 2] = pz + s[c] * bz
            grid_knn(vs, vorder, vstart, vlo, vcell, vdims, one, 8, dk, jk)
            ws = wz = 0.0
            for e in range(8):
                i = jk[0, e]
                if i < n:
                    w = 1.0 / max(dk[0, e], 1e-3)
                    ws += w
                    wz += w * ((p[i, 0] - px) * mx + (p[i, 1] - py) * my + (p[i, 2] - pz) * mz)
            z[c] = wz / ws
        off = valley_offset(s, z, window, tilt, move, prm[10], level)
    qx, qy, qz = px + off * bx, py + off * by, pz + off * bz
    y[r, 0], y[r, 1], y[r, 2] = qx, qy, qz
    # the sculpt's strand direction, turned the way the trace goes
    ax, ay, az = along[j, 0], along[j, 1], along[j, 2]
    sg = ax * ux + ay * uy + az * uz
    sg = 1.0 if sg > 0.0 else (-1.0 if sg < 0.0 else 0.0)
    ax, ay, az = ax * sg, ay * sg, az * sg
    if valley:
        wa = prm[9] * trust[j]
        fx = (1.0 - wa) * ux + wa * ax
        fy = (1.0 - wa) * uy + wa * ay
        fz = (1.0 - wa) * uz + wa * az
    else:
        fx, fy, fz = ux, uy, uz
    ln = max(np.sqrt(fx * fx + fy * fy + fz * fz), 1e-12)
    new_t[r, 0], new_t[r, 1], new_t[r, 2] = fx / ln, fy / ln, fz / ln
    gap[r] = 0.0 if valley else gap[r] + step
    turn = new_t[r, 0] * tx + new_t[r, 1] * ty + new_t[r, 2] * tz
    return valley, moved > prm[4] or not usable[j] or gap[r] > prm[2] or turn < prm[3]


@_compiled("void(" + _SURFACE + ", f8[:, ::1], f8[:, ::1], f8[::1], f8[:, ::1], f8[:, ::1], b1[::1], b1[::1])")
def groove_steps(vs: np.ndarray, vorder: np.ndarray, vstart: np.ndarray, vlo: np.ndarray, vcell: float,
                 vdims: np.ndarray, bs: np.ndarray, border: np.ndarray, bstart: np.ndarray, blo: np.ndarray,
                 bcell: float, bdims: np.ndarray, bnormals: np.ndarray, kb: int, p: np.ndarray, normals: np.ndarray,
                 kmin: np.ndarray, along: np.ndarray, trust: np.ndarray, usable: np.ndarray, s: np.ndarray,
                 window: int, prm: np.ndarray,
                 x: np.ndarray, t: np.ndarray, gap: np.ndarray, y: np.ndarray, new_t: np.ndarray,
                 in_valley: np.ndarray, stop: np.ndarray) -> None:  # pragma: no cover - compiled
    """:func:`groove_step` for every row of ``x``, ``t``, ``gap``
    (``gap`` updated in place; ``y``, ``new_t``, ``in_valley``, ``stop`` written)."""
    one, dk, jk, z, level = step_scratch(kb, s.shape[0])
    for r in range(x.shape[0]):
        in_valley[r], stop[r] = groove_step(vs, vorder, vstart, vlo, vcell, vdims, bs, border, bstart, blo, bcell,
                                            bdims, bnormals, kb, p, normals, kmin, along, trust, usable, s, window,
                                            prm, x, t, gap, r, y, new_t, one, dk, jk, z, level)


@_compiled("void(f8[:, ::1], i8[::1], f8[:, ::1], f8[:, ::1], i8, f8[:, ::1], f8[:, ::1], f8[::1], i8[::1])")
def bvh_closest(corners: np.ndarray, leaves: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray, leaf_size: int,
                queries: np.ndarray, closest: np.ndarray, dist2: np.ndarray,
                tri: np.ndarray) -> None:  # pragma: no cover - compiled
    """The nearest triangle of a mesh to each query, exactly, through a bounding-box tree.

    The tree is complete and implicit: node 1 the root, node ``i``'s children ``2i`` and
    ``2i + 1``; its ``L`` leaves (a power of two) are nodes ``L .. 2L - 1``, leaf ``k`` holding
    the slots ``k * leaf_size .. (k + 1) * leaf_size - 1``; slot ``e`` is triangle ``leaves[e]``
    (-1: none), its corners ``corners[e]`` (a x, y, z, b x, y, z, c x, y, z: a leaf's triangles
    are read from one run of memory); box_lo, box_hi : (2L, 3) each node's box (empty: +inf,
    -inf). queries : (Q, 3). closest : (Q, 3), dist2 : (Q,) squared distance (the squared sum
    over x, y, z of the query less Ericson's closest point), tri : (Q,), written; among equal
    distances the lowest triangle index (a box is passed over only when it lies strictly
    farther than the best). Nearer children are searched first, so the best distance falls
    fast and most boxes are passed over.
    """
    n_leaves = box_lo.shape[0] // 2
    stack = np.empty(128, dtype=np.int64)
    stack_d = np.empty(128)
    for q in range(queries.shape[0]):
        x = queries[q, 0]
        y = queries[q, 1]
        z = queries[q, 2]
        best = np.inf
        bt = -1
        bx = by = bz = 0.0
        sp = 0
        stack[0] = 1
        stack_d[0] = 0.0
        sp = 1
        while sp > 0:
            sp -= 1
            node = stack[sp]
            if stack_d[sp] > best:
                continue
            if node >= n_leaves:
                first = (node - n_leaves) * leaf_size
                for e in range(first, first + leaf_size):
                    f = leaves[e]
                    if f < 0:
                        break
                    cx, cy, cz = closest_on_triangle(x, y, z, corners[e, 0], corners[e, 1], corners[e, 2],
                                                     corners[e, 3], corners[e, 4], corners[e, 5], corners[e, 6],
                                                     corners[e, 7], corners[e, 8])
                    dx, dy, dz = x - cx, y - cy, z - cz
                    d = dx * dx + dy * dy + dz * dz
                    if d < best or (d == best and f < bt):
                        best, bt, bx, by, bz = d, f, cx, cy, cz
                continue
            # the children's squared distances to their boxes; the nearer is pushed last
            dl = 0.0
            dr = 0.0
            for ax in range(3):
                v = queries[q, ax]
                u = max(max(box_lo[2 * node, ax] - v, v - box_hi[2 * node, ax]), 0.0)
                dl += u * u
                u = max(max(box_lo[2 * node + 1, ax] - v, v - box_hi[2 * node + 1, ax]), 0.0)
                dr += u * u
            near, far, dn, df = (2 * node, 2 * node + 1, dl, dr) if dl <= dr else (2 * node + 1, 2 * node, dr, dl)
            if df <= best and df < np.inf:
                stack[sp] = far
                stack_d[sp] = df
                sp += 1
            if dn <= best and dn < np.inf:
                stack[sp] = near
                stack_d[sp] = dn
                sp += 1
        closest[q, 0], closest[q, 1], closest[q, 2] = bx, by, bz
        dist2[q] = best
        tri[q] = bt


@_compiled("void(f8[:, ::1], i8, i8, i8[::1])")
def bvh_order(centres: np.ndarray, leaf_slots: int, leaf: int, order: np.ndarray) -> None:  # pragma: no cover - compiled
    """Order triangles for :func:`bvh_closest`'s complete tree: top-down, each node's range of
    slots split at its middle, the triangles of its first half those of the lower centres
    along the longest axis of the range's centres (a median split, by selection).

    centres : (M, 3) the triangles' box centres; leaf_slots : the leaves' slots in all (a
    power of two times ``leaf``, at least M); leaf : the slots of a leaf; order : (M,) the triangles,
    permuted in place (slot ``e`` < M holds ``order[e]``; slots from M on are empty).
    """
    m = order.shape[0]
    stack_lo = np.empty(128, dtype=np.int64)
    stack_hi = np.empty(128, dtype=np.int64)
    stack_lo[0] = 0
    stack_hi[0] = leaf_slots
    sp = 1
    while sp > 0:
        sp -= 1
        s0 = stack_lo[sp]
        s1 = stack_hi[sp]
        e1 = min(s1, m)
        if e1 - s0 <= 1 or s1 - s0 <= leaf:
            continue
        mid = s0 + (s1 - s0) // 2
        if mid < e1:
            # the longest axis of the range's centres
            lo0 = lo1 = lo2 = np.inf
            hi0 = hi1 = hi2 = -np.inf
            for e in range(s0, e1):
                c = order[e]
                lo0 = min(lo0, centres[c, 0])
                hi0 = max(hi0, centres[c, 0])
                lo1 = min(lo1, centres[c, 1])
                hi1 = max(hi1, centres[c, 1])
                lo2 = min(lo2, centres[c, 2])
                hi2 = max(hi2, centres[c, 2])
            ax = 0
            if hi1 - lo1 > hi0 - lo0:
                ax = 1
            if hi2 - lo2 > max(hi0 - lo0, hi1 - lo1):
                ax = 2
            # select: order[s0:mid] the lowest along ax (Hoare partitions, median of three)
            a = s0
            b = e1 - 1
            while a < b:
                x0 = centres[order[a], ax]
                x1 = centres[order[(a + b) // 2], ax]
                x2 = centres[order[b], ax]
                piv = max(min(x0, x1), min(max(x0, x1), x2))
                i = a
                j = b
                while i <= j:
                    while centres[order[i], ax] < piv:
                        i += 1
                    while centres[order[j], ax] > piv:
                        j -= 1
                    if i <= j:
                        order[i], order[j] = order[j], order[i]
                        i += 1
                        j -= 1
                if mid <= j:
                    b = j
                elif mid >= i:
                    a = i
                else:
                    break
        stack_lo[sp] = s0
        stack_hi[sp] = mid
        sp += 1
        stack_lo[sp] = mid
        stack_hi[sp] = s1
        sp += 1


# --------------------------------------------------------------------------- point hashes
# Points in cubic cells of a fixed edge, the occupied cells in an open-addressing table
# (linear probing): ``keys`` (H,) the cells' packed coordinates (-1: a free slot), ``head``
# (H,) each cell's last point, ``nxt`` (P,) the point before it in its cell (-1: none). A cell
# is found in about one probe, however large the box the points span.

@_compiled("i8(f8, f8, f8, f8)")
def cell_key(x: float, y: float, z: float, cell: float) -> int:  # pragma: no cover - compiled
    """The packed coordinates of the cell holding (x, y, z) (21 bits an axis, about ±1e6
    cells from the origin)."""
    i = int(np.floor(x / cell)) + 1048576
    j = int(np.floor(y / cell)) + 1048576
    k = int(np.floor(z / cell)) + 1048576
    return (i << 42) | (j << 21) | k


@_compiled("i8(i8[::1], i8)")
def cell_slot(keys: np.ndarray, key: int) -> int:  # pragma: no cover - compiled
    """The slot of ``key`` in ``keys`` (a power of two long), or the free slot where it would go."""
    mask = keys.shape[0] - 1
    h = key ^ (key >> 29)
    h = h * 0x7FEB352D
    h = (h ^ (h >> 32)) & mask
    while keys[h] != -1 and keys[h] != key:
        h = (h + 1) & mask
    return h


@_compiled("void(f8[:, ::1], f8, i8[::1], i8[::1], i8[::1], i8, i8)")
def hash_points(points: np.ndarray, cell: float, keys: np.ndarray, head: np.ndarray, nxt: np.ndarray, first: int,
                last: int) -> None:  # pragma: no cover - compiled
    """Enter points ``first .. last - 1`` of ``points`` into a point hash of edge ``cell``
    (``keys`` at most half full after it)."""
    for e in range(first, last):
        key = cell_key(points[e, 0], points[e, 1], points[e, 2], cell)
        h = cell_slot(keys, key)
        if keys[h] == -1:
            keys[h] = key
            head[h] = -1
        nxt[e] = head[h]
        head[h] = e


@_compiled("void(f8[:, ::1], f8, i8[::1], i8[::1], i8[::1], f8, f8, f8, f8, f8[::1], i8[::1])")
def hash_nearest(points: np.ndarray, cell: float, keys: np.ndarray, head: np.ndarray, nxt: np.ndarray, x: float,
                 y: float, z: float, radius: float, dist2: np.ndarray,
                 index: np.ndarray) -> None:  # pragma: no cover - compiled
    """The k (``len(dist2)``) points of a point hash nearest to (x, y, z) and nearer than
    ``radius`` (at most ``cell``): ``dist2`` their squared distances ascending (+inf past the
    last found), ``index`` their rows of ``points`` (-1 there); equal distances in the order
    met."""
    k = dist2.shape[0]
    for c in range(k):
        dist2[c] = np.inf
        index[c] = -1
    r2 = radius * radius
    ci = int(np.floor(x / cell))
    cj = int(np.floor(y / cell))
    ck = int(np.floor(z / cell))
    for i in range(ci - 1, ci + 2):
        for j in range(cj - 1, cj + 2):
            for l in range(ck - 1, ck + 2):
                key = ((i + 1048576) << 42) | ((j + 1048576) << 21) | (l + 1048576)
                h = cell_slot(keys, key)
                if keys[h] == -1:
                    continue
                e = head[h]
                while e >= 0:
                    dx = x - points[e, 0]
                    dy = y - points[e, 1]
                    dz = z - points[e, 2]
                    d = dx * dx + dy * dy + dz * dz
                    if d < r2 and d < dist2[k - 1]:
                        c = k - 1
                        while c > 0 and dist2[c - 1] > d:
                            dist2[c] = dist2[c - 1]
                            index[c] = index[c - 1]
                            c -= 1
                        dist2[c] = d
                        index[c] = e
                    e = nxt[e]


@_compiled("Tuple((f8[:, ::1], i8[::1], f8[::1]))(" + _SURFACE + ", f8[:, ::1], f8[:, ::1], i8[::1], i8, "
           "f8[:, ::1], i8[::1], i8[::1], i8[::1])")
def trace_round(vs: np.ndarray, vorder: np.ndarray, vstart: np.ndarray, vlo: np.ndarray, vcell: float,
                vdims: np.ndarray, bs: np.ndarray, border: np.ndarray, bstart: np.ndarray, blo: np.ndarray,
                bcell: float, bdims: np.ndarray, bnormals: np.ndarray, kb: int, p: np.ndarray, normals: np.ndarray,
                kmin: np.ndarray, along: np.ndarray, trust: np.ndarray, usable: np.ndarray, s: np.ndarray,
                window: int, prm: np.ndarray,
                seeds: np.ndarray, t0: np.ndarray, ids: np.ndarray, max_steps: int, taken: np.ndarray,
                tkeys: np.ndarray, thead: np.ndarray, tnxt: np.ndarray) -> tuple:  # pragma: no cover - compiled
    """One round of groove traces, all at once, step by step (see
    :func:`usdhair.stages.grooves.trace_valleys`, which documents it; the arguments to ``prm``
    are :func:`groove_step`'s, ``prm[7]`` the merge radius, ``prm[8]`` how many of the round's
    nearest points a merge looks at).

    seeds, t0 : (n, 3) starts and unit directions; ids : (n,) each trace's seed (the two
    halves of one seed share it); taken, tkeys, thead, tnxt : the traces of the rounds before,
    a point hash of edge ``prm[7]``. Returns every trace's kept points one after the other
    (P, 3), their counts (n,), and the length each ran in a valley (n,) mm.
    """
    n = seeds.shape[0]
    step, merge = prm[0], prm[7]
    near_k = int(prm[8])
    x = seeds.copy()
    t = t0.copy()
    gap = np.zeros(n)
    cap = 64
    paths = np.zeros((n, cap, 3))
    L = np.ones(n, dtype=np.int64)
    last_good = np.ones(n, dtype=np.int64)
    valley_steps = np.zeros(n, dtype=np.int64)
    active = np.ones(n, dtype=np.bool_)
    for r in range(n):
        paths[r, 0, 0], paths[r, 0, 1], paths[r, 0, 2] = seeds[r, 0], seeds[r, 1], seeds[r, 2]
    # the round's points so far (in a point hash) and whose they are
    pcap = max(1024, 8 * n)
    rpts = np.empty((pcap, 3))
    rown = np.empty(pcap, dtype=np.int64)
    rnxt = np.empty(pcap, dtype=np.int64)
    H = 1
    while H < 2 * pcap:
        H *= 2
    rkeys = np.full(H, -1, dtype=np.int64)
    rhead = np.full(H, -1, dtype=np.int64)
    count = 0
    for r in range(n):
        rpts[count] = seeds[r]
        rown[count] = r
        count += 1
    hash_points(rpts, merge, rkeys, rhead, rnxt, 0, count)
    y = np.empty((n, 3))
    new_t = np.empty((n, 3))
    in_valley = np.zeros(n, dtype=np.bool_)
    stop = np.zeros(n, dtype=np.bool_)
    one, dk, jk, z, level = step_scratch(kb, s.shape[0])
    bd = np.empty(near_k)
    be = np.empty(near_k, dtype=np.int64)
    b1d = np.empty(1)
    b1e = np.empty(1, dtype=np.int64)
    for it in range(max_steps):
        any_active = False
        for r in range(n):
            if not active[r]:
                continue
            any_active = True
            in_valley[r], stop[r] = groove_step(vs, vorder, vstart, vlo, vcell, vdims, bs, border, bstart, blo,
                                                bcell, bdims, bnormals, kb, p, normals, kmin, along, trust, usable, s,
                                                window, prm, x, t, gap, r, y, new_t, one, dk, jk, z, level)
        if not any_active:
            break
        # merges, against the points before this step's: a valley of the rounds before, or
        # among the round's nearest points one of another seed's traces (grooves meet in a Y)
        grown = 0
        for r in range(n):
            if not active[r]:
                continue
            merged = False
            if not stop[r]:
                hash_nearest(taken, merge, tkeys, thead, tnxt, y[r, 0], y[r, 1], y[r, 2], merge, b1d, b1e)
                merged = b1e[0] >= 0
                if not merged and it > 3:
                    hash_nearest(rpts, merge, rkeys, rhead, rnxt, y[r, 0], y[r, 1], y[r, 2], merge, bd, be)
                    for c in range(near_k):
                        o = rown[be[c]] if be[c] >= 0 else -1
                        if o >= 0 and o != r and ids[o] != ids[r]:
                            merged = True
                            break
            if merged:
                stop[r] = True
            # the traces going on, and those that reach another valley, take this step's point
            if not stop[r] or merged:
                if L[r] >= cap:
                    grown_paths = np.zeros((n, 2 * cap, 3))
                    grown_paths[:, :cap] = paths
                    paths = grown_paths
                    cap *= 2
                paths[r, L[r]] = y[r]
                L[r] += 1
                if count == pcap:
                    pcap *= 2
                    a = np.empty((pcap, 3))
                    a[:count] = rpts[:count]
                    rpts = a
                    b = np.empty(pcap, dtype=np.int64)
                    b[:count] = rown[:count]
                    rown = b
                    rnxt = np.empty(pcap, dtype=np.int64)
                    while H < 2 * pcap:
                        H *= 2
                    rkeys = np.full(H, -1, dtype=np.int64)
                    rhead = np.full(H, -1, dtype=np.int64)
                    # the points before this step's (these are entered after the step)
                    hash_points(rpts, merge, rkeys, rhead, rnxt, 0, count - grown)
                rpts[count] = y[r]
                rown[count] = r
                count += 1
                grown += 1
            if (not stop[r] and in_valley[r]) or merged:
                last_good[r] = L[r]
            if not stop[r]:
                if in_valley[r]:
                    valley_steps[r] += 1
                x[r] = y[r]
                t[r] = new_t[r]
        # this step's points join the round's (after every trace has been tested)
        hash_points(rpts, merge, rkeys, rhead, rnxt, count - grown, count)
        for r in range(n):
            if active[r] and stop[r]:
                active[r] = False
    total = 0
    for r in range(n):
        total += max(last_good[r], 1)
    out = np.empty((total, 3))
    counts = np.empty(n, dtype=np.int64)
    e = 0
    for r in range(n):
        c = max(last_good[r], 1)
        counts[r] = c
        for q in range(c):
            out[e] = paths[r, q]
            e += 1
    return out, counts, valley_steps * step


@_compiled("void(f8[:, ::1], i8[:, ::1], f8[:, ::1])")
def triangle_centres(points: np.ndarray, tris: np.ndarray, centres: np.ndarray) -> None:  # pragma: no cover - compiled
    """centres : (M, 3), written: the centre of each triangle's bounding box."""
    for f in range(tris.shape[0]):
        for ax in range(3):
            a = points[tris[f, 0], ax]
            b = points[tris[f, 1], ax]
            c = points[tris[f, 2], ax]
            centres[f, ax] = 0.5 * (min(a, b, c) + max(a, b, c))


@_compiled("void(f8[:, ::1], i8[:, ::1], i8[::1], i8, f8[:, ::1], f8[:, ::1], f8[:, ::1])")
def bvh_boxes(points: np.ndarray, tris: np.ndarray, slots: np.ndarray, leaf: int, corners: np.ndarray,
              box_lo: np.ndarray, box_hi: np.ndarray) -> None:  # pragma: no cover - compiled
    """The rest of :func:`bvh_closest`'s tree once :func:`bvh_order` has filled ``slots``: each
    slot's corners (zeros where empty), the leaves' boxes, then every parent's (box_lo, box_hi
    (2L, 3) all +inf / -inf on entry: empty boxes stay so)."""
    leaves = box_lo.shape[0] // 2
    for e in range(slots.shape[0]):
        f = slots[e]
        node = leaves + e // leaf
        for c in range(3):
            for ax in range(3):
                v = points[tris[f, c], ax] if f >= 0 else 0.0
                corners[e, 3 * c + ax] = v
                if f >= 0:
                    box_lo[node, ax] = min(box_lo[node, ax], v)
                    box_hi[node, ax] = max(box_hi[node, ax], v)
    for node in range(leaves - 1, 0, -1):
        for ax in range(3):
            box_lo[node, ax] = min(box_lo[2 * node, ax], box_lo[2 * node + 1, ax])
            box_hi[node, ax] = max(box_hi[2 * node, ax], box_hi[2 * node + 1, ax])
