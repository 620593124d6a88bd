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
