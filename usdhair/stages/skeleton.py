"""§3.2 Skeleton strategy: guides along the curve skeleton of each strand group.

Contraction in the manner of Au et al. 2008 ("Skeleton extraction by mesh contraction"): the
vertices are moved by solving, in the least-squares sense,

    [W_L L; W_H] V' = [0; W_H V]

with L the cotangent Laplacian, W_L growing by ``s_l`` each iteration and W_H_i growing as the
one-ring area around vertex i shrinks, until the group is thin (see :func:`contract`). The
method is for closed meshes; a strand group is an open strip, which contracts along its length
as fast as across it, so each group is first thickened into a closed thin shell (the strip
offset both ways along its normals, walls along its boundary). ``skeletor`` was not used: it
expects closed meshes through trimesh and does its surgery in Python loops; here a group of a
few thousand vertices takes a handful of sparse solves.

The contracted points are clustered (``cluster_size`` mm apart) into skeleton nodes, joined
into their Euclidean minimum spanning tree (one-node spurs pruned), every joint joining more
than two bones is removed (the paper's rule) and an order-6 B-spline is fitted to the nodes of
each remaining bone.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph
from scipy.sparse.linalg import splu
from scipy.spatial import cKDTree

from ..curves import length
from ..geometry import blue_noise, boundary_loops
from ..mesh import vertex_normals
from ..params import GuidesParams
from .groups import Groups
from .guides import GuideCurve, fitted_guide


def cotangent_laplacian(points: np.ndarray, triangles: np.ndarray) -> sparse.csr_matrix:
    """(N, N) cotangent Laplacian (rows sum to zero, positive diagonal); cotangents are
    clamped to [0, 1e3] so that obtuse and collapsed triangles cannot flip it."""
    n = len(points)
    rows, cols, vals = [], [], []
    for k in range(3):
        i, j, o = triangles[:, (k + 1) % 3], triangles[:, (k + 2) % 3], triangles[:, k]
        a = points[i] - points[o]
        b = points[j] - points[o]
        cross = np.linalg.norm(np.cross(a, b), axis=1)
        cot = np.clip((a * b).sum(1) / np.maximum(cross, 1e-12), 0.0, 1e3)
        rows += [i, j]
        cols += [j, i]
        vals += [cot / 2, cot / 2]
    W = sparse.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()
    return (sparse.diags(np.asarray(W.sum(axis=1)).ravel()) - W).tocsr()


def _one_ring_area(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    p = points[triangles]
    a = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    return np.bincount(triangles.ravel(), weights=np.repeat(a, 3), minlength=len(points))


def _extent(x: np.ndarray) -> float:
    d = x - x.mean(axis=0)
    _, _, vt = np.linalg.svd(d, full_matrices=False)
    return float(np.ptp(d @ vt[0]))


def contract(points: np.ndarray, triangles: np.ndarray, *, iterations: int = 20, s_l: float = 2.0,
             w_l_scale: float = 0.2, keep_length: float = 0.85, area_ratio: float = 0.1) -> np.ndarray:
    """Contracted copy of the points of a closed mesh (mm); the inputs are not changed.

    A strand group thins long before it shortens, then both collapse at once, and a curved
    group straightens the longer it goes: contraction stops once the area has fallen below
    ``area_ratio`` of the original (the group is a tenth as wide: thin enough to cluster), or
    at the last iterate whose longest extent is still within ``keep_length`` (and at most
    1/``keep_length``) of the original.
    """
    v = np.array(points, dtype=np.float64)
    tris = np.asarray(triangles, dtype=np.int64)
    a0 = np.maximum(_one_ring_area(v, tris), 1e-12)
    total0 = a0.sum() / 3.0
    length0 = _extent(v)
    w_l = w_l_scale * np.sqrt(total0 / max(len(tris), 1))
    w_h = np.ones(len(v))
    for _ in range(iterations):
        L = cotangent_laplacian(v, tris)
        A = (w_l ** 2) * (L.T @ L) + sparse.diags(w_h ** 2)
        nxt = splu(A.tocsc()).solve((w_h ** 2)[:, None] * v)
        ext = _extent(nxt)
        if not np.all(np.isfinite(nxt)) or not keep_length * length0 <= ext <= length0 / keep_length:
            break
        v = nxt
        area = np.maximum(_one_ring_area(v, tris), 1e-12)
        if area.sum() / 3.0 < area_ratio * total0:
            break
        w_l *= s_l
        w_h = np.sqrt(a0 / area)
    return v


def thicken(points: np.ndarray, triangles: np.ndarray, *, half_thickness: float) -> tuple[np.ndarray, np.ndarray]:
    """A closed thin shell around an open surface: the surface offset by ±half_thickness along
    its vertex normals, joined by walls along its boundary loops. Vertex i and i + N are the
    two offsets of input vertex i."""
    pts = np.asarray(points, dtype=np.float64)
    tris = np.asarray(triangles, dtype=np.int64)
    n = vertex_normals(pts, tris)
    N = len(pts)
    out_pts = np.concatenate([pts + half_thickness * n, pts - half_thickness * n])
    faces = [tris, tris[:, ::-1] + N]
    for loop in boundary_loops(tris):
        a, b = loop, np.roll(loop, -1)
        faces.append(np.stack([b, a, a + N], axis=1))
        faces.append(np.stack([b, a + N, b + N], axis=1))
    return out_pts, np.concatenate(faces)


def skeleton_bones(contracted: np.ndarray, *, cluster_size: float = 2.0) -> list[np.ndarray]:
    """Bones of the curve skeleton of contracted points: (K, 3) polylines of skeleton nodes,
    with every joint of degree > 2 removed."""
    # Nodes: a blue-noise subset of the points (spacing ``cluster_size``), each point assigned
    # to its nearest; a grid would split a line lying on a cell boundary into parallel nodes.
    seeds = contracted[blue_noise(contracted, cluster_size)]
    _, node = cKDTree(seeds).query(contracted)
    m = len(seeds)
    centre = np.stack([np.bincount(node, weights=contracted[:, c], minlength=m) for c in range(3)], 1)
    centre /= np.maximum(np.bincount(node, minlength=m), 1)[:, None]
    # Nodes join their neighbours within 2.5 spacings; the Euclidean minimum spanning tree of a
    # line of nodes is a path, of a Y a Y.
    pairs = cKDTree(centre).sparse_distance_matrix(cKDTree(centre), 2.5 * cluster_size, output_type="coo_matrix")
    keep = pairs.row != pairs.col
    if not keep.any():
        return []
    g = sparse.coo_matrix((np.maximum(pairs.data[keep], 1e-9), (pairs.row[keep], pairs.col[keep])),
                          shape=(m, m)).tocsr()
    tree = csgraph.minimum_spanning_tree(g)
    tree = ((tree + tree.T) > 0).astype(np.int8).tolil()
    # prune one-node spurs (noise beside the skeleton) so they do not make false joints
    for _ in range(2):
        for leaf in range(m):
            nb = list(tree.rows[leaf])
            if len(nb) == 1 and len(tree.rows[nb[0]]) > 2:
                tree[leaf, nb[0]] = 0
                tree[nb[0], leaf] = 0
    tree = tree.tocsr()
    tree.eliminate_zeros()
    degree = np.asarray(tree.sum(axis=1)).ravel()
    keep_nodes = np.flatnonzero(degree <= 2)
    sub = tree[keep_nodes][:, keep_nodes]
    ncomp, lab = csgraph.connected_components(sub, directed=False)
    sub_deg = np.asarray(sub.sum(axis=1)).ravel()
    bones = []
    for c in range(ncomp):
        members = np.flatnonzero(lab == c)
        if len(members) < 3:
            continue
        ends = members[sub_deg[members] <= 1]
        start = int(ends[0]) if len(ends) else int(members[0])
        order, _ = csgraph.depth_first_order(sub, start, directed=False)
        bones.append(centre[keep_nodes[order]])
    return bones


#: skeleton nodes are clustered this far apart (mm); groups are thickened by this half-shell
CLUSTER_SIZE = 2.0
HALF_THICKNESS = 1.0
MIN_BONE_LENGTH = 15.0


def skeleton_guides(points: np.ndarray, triangles: np.ndarray, groups: Groups, params: GuidesParams,
                    ) -> list[GuideCurve]:
    """Guides along the bones of each group's skeleton (the signature every strategy shares;
    ``centring`` and ``branches`` do not apply: bones are branches already)."""
    order, smoothing = params.spline_order, params.smoothing
    cluster_size, half_thickness, min_bone_length = CLUSTER_SIZE, HALF_THICKNESS, MIN_BONE_LENGTH
    pts = np.asarray(points, dtype=np.float64)
    out: list[GuideCurve] = []
    for g, verts, local in groups.submeshes(triangles):
        shell_pts, shell_tris = thicken(pts[verts], local, half_thickness=half_thickness)
        contracted = contract(shell_pts, shell_tris)
        for bone in skeleton_bones(contracted, cluster_size=cluster_size):
            guide = fitted_guide(bone, g, "skeleton", order=order, smoothing=smoothing) \
                if length(bone) >= min_bone_length else None
            if guide is not None:
                out.append(guide)
    return out
