"""Compiled loops (Numba) for the hot paths that NumPy cannot vectorise without large
temporaries.

Each kernel is a plain loop compiled once per machine (``cache=True``: the compiled code is
kept beside this module, or in the user's cache when that is read-only) and run without the
GIL (``nogil=True``), so that the callers share rows between the cores with their own
threads. Numba's own ``prange`` is not used: its default threading layer aborts on calls
from two Python threads at once, which a Dask worker with several threads would make.

No kernel reorders a floating-point sum (no ``fastmath``): each row's result is the same on
any machine and with any number of threads.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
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
