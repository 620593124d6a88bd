"""§3.1 Connectivity groups of the kept triangles, and the two filters that remove groups
unlikely to be hair strands: too small (oriented bounding box diagonal) or too wide (an
interior vertex farther than a threshold from the group's boundary, measured along the mesh).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from ..params import GroupsParams


@dataclass(frozen=True, eq=False)
class Groups:
    """Groups of triangles.

    Attributes
    ----------
    labels : (M,) int, group of every triangle of the mesh, -1 where not in a kept group.
    count : number of groups (labels 0 .. count-1).
    before : groups found before the filters.
    after_size : groups left after the bounding-box filter.
    boundary_distance : (N,) distance (mm, along mesh edges) of every vertex to the boundary
        of its group, inf for vertices in no group (or farther than 1.5 × the width limit).
    """

    labels: np.ndarray
    count: int
    before: int
    after_size: int
    boundary_distance: np.ndarray | None = None

    def submeshes(self, triangles: np.ndarray):
        """Yield ``(group, vertices, local_triangles)`` for every group in label order:
        ``vertices`` (V,) indices into the mesh's points, ``local_triangles`` (T, 3) into them."""
        tris = np.asarray(triangles, dtype=np.int64)
        order = np.argsort(self.labels, kind="stable")
        order = order[self.labels[order] >= 0]
        if len(order) == 0:
            return
        for chunk in np.split(order, np.flatnonzero(np.diff(self.labels[order])) + 1):
            gtris = tris[chunk]
            verts = np.unique(gtris.ravel())
            yield int(self.labels[chunk[0]]), verts, np.searchsorted(verts, gtris)


def triangle_components(triangles: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(M,) label of the edge-connected component of each masked triangle, -1 elsewhere."""
    tris = np.asarray(triangles, dtype=np.int64)
    idx = np.flatnonzero(mask)
    labels = np.full(len(tris), -1, dtype=np.int64)
    if len(idx) == 0:
        return labels
    t = tris[idx]
    edges = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    owner = np.tile(np.arange(len(idx)), 3)
    order = np.lexsort((edges[:, 1], edges[:, 0]))
    e, o = edges[order], owner[order]
    same = np.all(e[1:] == e[:-1], axis=1)
    a, b = o[:-1][same], o[1:][same]
    adj = sparse.coo_matrix((np.ones(len(a)), (a, b)), shape=(len(idx), len(idx)))
    _, lab = csgraph.connected_components(adj, directed=False)
    labels[idx] = _relabel_by_first(lab)
    return labels


def _relabel_by_first(lab: np.ndarray) -> np.ndarray:
    """Renumber labels in order of first appearance (deterministic, independent of scipy)."""
    _, first = np.unique(lab, return_index=True)
    order = np.argsort(first)
    remap = np.empty(len(order), dtype=np.int64)
    remap[order] = np.arange(len(order))
    return remap[np.searchsorted(np.unique(lab), lab)]


def obb(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Oriented bounding box from the principal axes of the points.

    A PCA box rather than the minimum-volume box: it is what the diagonal filter and the
    corner-nearest extremities need, costs O(n), and is deterministic.

    Returns
    -------
    centre : (3,), axes : (3, 3) rows are unit axes, half : (3,) half extents.
    """
    pts = np.asarray(points, dtype=np.float64)
    c = pts.mean(axis=0)
    d = pts - c
    if len(pts) < 3:
        axes = np.eye(3)
    else:
        _, _, vt = np.linalg.svd(d, full_matrices=False)
        axes = vt if len(vt) == 3 else np.eye(3)
        # Fix signs so the result does not depend on LAPACK's choice.
        flip = np.sign(axes[np.arange(3), np.argmax(np.abs(axes), axis=1)])
        axes = axes * flip[:, None]
        if np.linalg.det(axes) < 0:
            axes[2] *= -1
    proj = d @ axes.T
    lo, hi = proj.min(axis=0), proj.max(axis=0)
    centre = c + ((lo + hi) / 2) @ axes
    return centre, axes, (hi - lo) / 2


def obb_corners(centre: np.ndarray, axes: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(8, 3) corners of a box from :func:`obb`."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    return centre + (signs * half) @ axes


def _edge_keys(triangles: np.ndarray, n: int) -> np.ndarray:
    """Each triangle edge as one int64 key lo * n + hi (1-D keys sort far faster than rows)."""
    tris = np.asarray(triangles, dtype=np.int64)
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    e.sort(axis=1)
    return e[:, 0] * n + e[:, 1]


def edge_graph(points: np.ndarray, triangles: np.ndarray) -> sparse.csr_matrix:
    """Symmetric (N, N) sparse graph of the triangles' edges weighted by length (mm)."""
    n = len(points)
    keys = np.unique(_edge_keys(triangles, n))
    e = np.stack([keys // n, keys % n], axis=1)
    w = np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1)
    w = np.maximum(w, 1e-9)  # csgraph treats explicit zeros as missing edges
    g = sparse.coo_matrix((np.concatenate([w, w]), (np.concatenate([e[:, 0], e[:, 1]]),
                                                     np.concatenate([e[:, 1], e[:, 0]]))), shape=(n, n))
    return g.tocsr()


def boundary_vertices(triangles: np.ndarray) -> np.ndarray:
    """Vertex indices on edges used by exactly one of the given triangles."""
    tris = np.asarray(triangles, dtype=np.int64)
    n = int(tris.max()) + 1
    uniq, counts = np.unique(_edge_keys(tris, n), return_counts=True)
    once = uniq[counts == 1]
    return np.unique(np.concatenate([once // n, once % n]))


def strand_groups(points: np.ndarray, triangles: np.ndarray, kept: np.ndarray, params: GroupsParams) -> Groups:
    """Groups of kept triangles that may be hair strands.

    Parameters
    ----------
    points : (N, 3) mm.
    triangles : (M, 3).
    kept : (M,) bool, triangles that passed the curvature test.
    params : ``min_obb_diagonal`` (drop groups whose oriented bounding box diagonal is
        smaller, mm) and ``max_boundary_distance`` (drop groups with an interior vertex farther
        from the group's boundary than this, along the mesh edges, mm).
    """
    min_obb_diagonal, max_boundary_distance = params.min_obb_diagonal, params.max_boundary_distance
    pts = np.asarray(points, dtype=np.float64)
    tris = np.asarray(triangles, dtype=np.int64)
    labels = triangle_components(tris, kept)
    before = int(labels.max() + 1)
    if before == 0:
        return Groups(labels, 0, 0, 0, np.full(len(pts), np.inf))
    # Size filter.
    order = np.argsort(labels, kind="stable")
    order = order[labels[order] >= 0]
    splits = np.flatnonzero(np.diff(labels[order])) + 1
    keep_size = np.zeros(before, dtype=bool)
    for chunk in np.split(order, splits):
        g = labels[chunk[0]]
        verts = np.unique(tris[chunk].ravel())
        _, _, half = obb(pts[verts])
        keep_size[g] = 2 * np.linalg.norm(half) >= min_obb_diagonal
    labels = np.where((labels >= 0) & keep_size[np.maximum(labels, 0)], labels, -1)
    after_size = int(keep_size.sum())
    # Width filter: one multi-source Dijkstra from every group boundary at once.
    sel = labels >= 0
    dist = np.full(len(pts), np.inf)
    if sel.any():
        gtris = tris[sel]
        graph = edge_graph(pts, gtris)
        sources = boundary_vertices(gtris)
        dist = csgraph.dijkstra(graph, directed=False, indices=sources, min_only=True,
                                limit=max_boundary_distance * 1.5)
        vert_group = np.full(len(pts), -1, dtype=np.int64)
        vert_group[gtris.ravel()] = np.repeat(labels[sel], 3)
        far = np.zeros(before, dtype=bool)
        used = np.unique(gtris.ravel())
        too_far = used[~(dist[used] < max_boundary_distance)]
        far[np.unique(vert_group[too_far])] = True
        labels = np.where((labels >= 0) & ~far[np.maximum(labels, 0)], labels, -1)
    # Renumber the survivors 0..count-1 in order of first triangle.
    surv = labels >= 0
    count = 0
    if surv.any():
        labels[surv] = _relabel_by_first(labels[surv])
        count = int(labels.max() + 1)
    return Groups(labels, count, before, after_size, dist)
