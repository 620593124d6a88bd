"""Mesh geometry the head stages need: closest points on a triangle mesh, hole closing,
uniform sampling of a surface region.

``trimesh.proximity.closest_point`` does the first but needs ``rtree`` and loops in Python per
query batch; here a KD-tree over triangle centroids picks candidate triangles and the exact
point-triangle distance (Ericson, *Real-Time Collision Detection*, 5.1.5) is evaluated for all
candidates at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


def closest_point_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(P, 3) closest points of (P, 3) points on (P, 3, 3)-paired triangles a, b, c."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = (ab * ap).sum(1), (ac * ap).sum(1)
    bp = p - b
    d3, d4 = (ab * bp).sum(1), (ac * bp).sum(1)
    cp = p - c
    d5, d6 = (ab * cp).sum(1), (ac * cp).sum(1)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    out = np.empty_like(p)
    done = np.zeros(len(p), dtype=bool)

    def put(mask: np.ndarray, value: np.ndarray) -> None:
        m = mask & ~done
        out[m] = value[m]
        done[m] = True

    with np.errstate(divide="ignore", invalid="ignore"):
        put((d1 <= 0) & (d2 <= 0), a)                                            # vertex a
        put((d3 >= 0) & (d4 <= d3), b)                                           # vertex b
        v = d1 / (d1 - d3)
        put((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + v[:, None] * ab)             # edge ab
        put((d6 >= 0) & (d5 <= d6), c)                                           # vertex c
        w = d2 / (d2 - d6)
        put((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + w[:, None] * ac)             # edge ac
        w2 = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        put((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), b + w2[:, None] * (c - b))  # edge bc
        denom = va + vb + vc
        v2 = vb / denom
        w3 = vc / denom
        inside = a + v2[:, None] * ab + w3[:, None] * ac
    inside = np.where(np.isfinite(inside), inside, a)  # degenerate triangles fall back to a vertex
    put(np.ones(len(p), dtype=bool), inside)
    return out


@dataclass(eq=False)
class MeshProximity:
    """Closest-point queries on a triangle mesh (solver object: build once, query often).

    Parameters
    ----------
    points : (N, 3) mm.
    triangles : (M, 3).
    candidates : triangles examined per query, nearest by centroid.
    """

    points: np.ndarray
    triangles: np.ndarray
    candidates: int = 16

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, dtype=np.float64)
        self.triangles = np.asarray(self.triangles, dtype=np.int64)
        tri = self.points[self.triangles]
        self._centroids = tri.mean(axis=1)
        # A triangle's points lie within its circumradius-ish of the centroid: querying by
        # centroid then adding the largest such radius bounds the search.
        self._radius = float(np.max(np.linalg.norm(tri - self._centroids[:, None, :], axis=2)))
        self._tree = cKDTree(self._centroids)
        e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        n = np.cross(e1, e2)
        self.face_normals = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)

    def query(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Closest points, their distances and the triangle they lie on.

        Returns
        -------
        closest : (P, 3) mm; distance : (P,) mm; triangle : (P,) int.
        """
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        if len(p) == 0:
            return np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=np.int64)
        k = min(self.candidates, len(self.triangles))
        _, cand = self._tree.query(p, k=k)
        cand = cand.reshape(len(p), k)
        best = np.full(len(p), np.inf)
        best_pt = np.zeros_like(p)
        best_tri = np.zeros(len(p), dtype=np.int64)
        for j in range(k):
            t = cand[:, j]
            tri = self.points[self.triangles[t]]
            q = closest_point_on_triangles(p, tri[:, 0], tri[:, 1], tri[:, 2])
            d = np.linalg.norm(q - p, axis=1)
            better = d < best
            best[better], best_pt[better], best_tri[better] = d[better], q[better], t[better]
        return best_pt, best, best_tri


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
    out = []
    for n in np.unique(levels):
        sel = tri[levels == n]
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = (i + j) <= n
        bi, bj = i[keep] / n, j[keep] / n
        bk = 1.0 - bi - bj
        out.append((bk[None, :, None] * sel[:, None, 0] + bi[None, :, None] * sel[:, None, 1]
                    + bj[None, :, None] * sel[:, None, 2]).reshape(-1, 3))
    allp = np.concatenate(out)
    _, first = np.unique(np.round(allp, 6), axis=0, return_index=True)
    return allp[np.sort(first)]
