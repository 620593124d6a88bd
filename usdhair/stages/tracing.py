"""Guides grown from the scalp through the hair-flow field (the paper's Fig. 21c), and the
coverage completion that uses them where the curvature guides leave the scalp bare.

Roots are seeded on the scalp with blue-noise spacing; each is traced with a fixed step along
H, pulled towards the hair volume when it strays from it (so a trace that starts on the scalp,
below the sculpt, climbs into it), kept outside the head with the SDF, and stopped when it
leaves the volume or reaches a length bound. When curvature analysis found no guide at all,
H is the *combing* field: gravity projected on the sculpt's surface (``rising`` reverses it),
so that this works on smooth shells too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..curves import length, resample
from ..geometry import MeshProximity
from .flowfield import FlowField, hair_voxels
from .headsdf import HeadSDF
from .repulsion import push_out


def blue_noise(points: np.ndarray, spacing: float, *, seed: int = 0) -> np.ndarray:
    """Indices of a subset of ``points`` no two closer than ``spacing`` (greedy dart throwing in
    a fixed pseudo-random order: deterministic, maximal)."""
    pts = np.asarray(points, dtype=np.float64)
    order = np.random.default_rng(seed).permutation(len(pts))
    cell = spacing / np.sqrt(3.0)
    keys = np.floor(pts / cell).astype(np.int64)
    grid: dict[tuple[int, int, int], int] = {}
    reach = int(np.ceil(spacing / cell))
    offs = [(a, b, c) for a in range(-reach, reach + 1) for b in range(-reach, reach + 1) for c in range(-reach, reach + 1)]
    chosen = []
    s2 = spacing * spacing
    for i in order:
        k = tuple(keys[i])
        ok = True
        for o in offs:
            j = grid.get((k[0] + o[0], k[1] + o[1], k[2] + o[2]))
            if j is not None and ((pts[j] - pts[i]) ** 2).sum() < s2:
                ok = False
                break
        if ok:
            grid[k] = i
            chosen.append(i)
    return np.sort(np.array(chosen, dtype=np.int64))


def combing_field(hair_points: np.ndarray, hair_triangles: np.ndarray, gravity: np.ndarray, *, closed: bool,
                  voxel_size: float = 3.0, flow: str = "falling") -> FlowField:
    """The field hair would follow with no guide to go by: gravity projected on the tangent
    plane of the nearest sculpt surface (reversed for ``rising`` hair)."""
    vox = hair_voxels(hair_points, hair_triangles, voxel_size=voxel_size, closed=closed)
    prox = MeshProximity(hair_points, hair_triangles)
    _, _, tri = prox.query(vox * voxel_size)
    n = prox.face_normals[tri]
    g = np.asarray(gravity, dtype=np.float64) * (-1.0 if flow == "rising" else 1.0)
    d = g[None, :] - (n @ g)[:, None] * n
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    # where the surface faces straight up or down, comb away from the sculpt's centre
    flat = norm[:, 0] < 0.2
    if flat.any():
        c = hair_points.mean(axis=0)
        r = vox[flat] * voxel_size - c
        r = r - (r * n[flat]).sum(axis=1)[:, None] * n[flat]
        d[flat] = r
        norm[flat] = np.linalg.norm(r, axis=1, keepdims=True)
    d = d / np.maximum(norm, 1e-12)
    return FlowField(voxel_size, vox, d, np.zeros(len(vox), dtype=bool))


@dataclass(frozen=True, eq=False)
class Traces:
    """Guides traced from the scalp: polylines root first, and the seed each came from."""

    guides: list[np.ndarray]
    seeds: np.ndarray
    dropped_short: int


def trace_from_scalp(roots: np.ndarray, *, flow: FlowField, sdf: HeadSDF, step: float = 2.0,
                     max_length: float = 400.0, min_length: float = 20.0, push_offset: float = 0.2,
                     segment_length: float = 2.0) -> Traces:
    """Trace every root through ``flow`` (all at once, a fixed ``step`` mm per iteration).

    A trace is pulled (across the flow) towards the nearest voxel of the field when it is more
    than half a voxel from it, stops once it has been inside and then strays more than two
    voxels out, or after
    ``max_length`` mm; traces shorter than ``min_length`` are dropped.
    """
    roots = np.atleast_2d(np.asarray(roots, dtype=np.float64))
    n = len(roots)
    tree = cKDTree(flow.centres)
    vs = flow.voxel_size
    steps = int(np.ceil(max_length / step))
    track = np.zeros((n, steps + 1, 3))
    track[:, 0] = roots
    used = np.ones(n, dtype=np.int64)        # points recorded per trace
    p = roots.copy()
    active = np.ones(n, dtype=bool)
    entered = np.zeros(n, dtype=bool)
    for s_i in range(steps):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        pa = p[idx]
        dist, j = tree.query(pa)
        h = flow.directions[j]
        # pulled towards the volume sideways only: pulled back it would bounce at the end of
        # the hair instead of leaving it
        pull = (flow.centres[j] - pa) / vs
        pull -= (pull * h).sum(axis=1, keepdims=True) * h
        d = h + np.where(dist[:, None] > 0.5 * vs, pull, 0.0)
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        q = pa + step * d
        q, _ = push_out(q, sdf, offset=push_offset)
        dist_q, _ = tree.query(q)
        entered[idx] |= dist_q <= vs
        out = entered[idx] & (dist_q > 2.0 * vs)
        keep = idx[~out]
        track[keep, s_i + 1] = q[~out]
        used[keep] += 1
        active[idx[out]] = False
        p[idx] = q
    paths = [track[i, :used[i]] for i in range(n)]
    guides, seeds, short = [], [], 0
    for i, path in enumerate(paths):
        g = np.array(path)
        if len(g) < 2 or length(g) < min_length or not entered[i]:
            short += 1
            continue
        guides.append(resample(g, segment_length))
        seeds.append(i)
    return Traces(guides, np.array(seeds, dtype=np.int64), short)


def bare_seeds(scalp_points: np.ndarray, roots: np.ndarray, *, spacing: float, radius: float) -> np.ndarray:
    """Blue-noise scalp points (``spacing`` mm apart) with no root within ``radius`` mm."""
    seeds = scalp_points[blue_noise(scalp_points, spacing)]
    if len(roots) == 0:
        return seeds
    d, _ = cKDTree(np.atleast_2d(roots)).query(seeds)
    return seeds[d > radius]
