"""Mesh preparation: a sculpt as the analysis needs it, whatever the tool that made it.

* Repairs with pymeshlab: close vertices merged, duplicate and zero-area faces removed,
  non-manifold edges and vertices repaired, faces oriented coherently. Each repair runs only
  when a linear-time NumPy check finds that defect: on a clean 2M-triangle sculpt the
  unconditional pymeshlab passes cost 8 s, the checks 0.4 s (measured).
* Orientation: every piece's normals point away from the head (a closed piece by its signed
  volume, an open one by the side most of it faces away from the head).
* Resolution: a sculpt much coarser than the analysis needs (mean edge above
  ``coarse_edge``) is Loop-subdivided until it is not; one much finer (below ``fine_edge``,
  when set) is simplified by pymeshlab's quadric edge collapse.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from ..params import PrepareParams

log = logging.getLogger(__name__)

#: subdivision of a coarse sculpt stops before it would make more triangles than this
MAX_SUBDIVIDED = 2_000_000


@dataclass(frozen=True, eq=False)
class PreparedSculpt:
    """The sculpt as analysed.

    points : (N, 3) mm; triangles : (M, 3), counter-clockwise seen from outside the hair.
    closed : whether every edge has two faces.
    summary : what was repaired, flipped or resampled.
    proximity : exact closest points on it (:class:`~usdhair.geometry.MeshProximity`), built
        on first use and shared by the stages that query the sculpt (its tree took 2.4 s per
        build at 2M triangles, and three stages built their own).
    """

    points: np.ndarray
    triangles: np.ndarray
    closed: bool
    summary: dict = field(default_factory=dict)

    @cached_property
    def proximity(self):
        from ..geometry import MeshProximity

        return MeshProximity(self.points, self.triangles)


def _edges(tris: np.ndarray) -> np.ndarray:
    return np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])


def distinct_rows(a: np.ndarray) -> int:
    """The number of distinct rows of an (N, 3) int array.

    One 1-D unique over a mixed-radix key of the three columns wherever it fits in int64
    (NumPy's unique over rows sorts opaque byte strings: 0.8 s for 1M rows, the key 0.1 s);
    the same count as ``len(np.unique(a, axis=0))``, which it falls back to otherwise.
    """
    a = np.asarray(a, dtype=np.int64)
    if not len(a):
        return 0
    lo = a.min(axis=0)
    span = a.max(axis=0) - lo + 1
    if float(np.prod(span.astype(np.float64))) >= 2.0 ** 62:
        return len(np.unique(a, axis=0))
    r = a - lo
    return len(np.unique((r[:, 0] * span[1] + r[:, 1]) * span[2] + r[:, 2]))


def defects(points: np.ndarray, triangles: np.ndarray, merge_distance: float) -> dict[str, int]:
    """Counts of what pymeshlab would repair, by linear-time checks."""
    t = np.asarray(triangles, dtype=np.int64)
    n = len(points)
    out: dict[str, int] = {}
    q = np.floor(points / merge_distance).astype(np.int64)
    out["close_vertices"] = int(n - distinct_rows(q))
    p = points[t]
    area2 = np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    repeated = (t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 2] == t[:, 0])
    out["null_faces"] = int(np.sum(repeated | (area2 <= 1e-12)))
    out["duplicate_faces"] = int(len(t) - distinct_rows(np.sort(t, axis=1)))
    e = _edges(t)
    key = np.minimum(e[:, 0], e[:, 1]) * n + np.maximum(e[:, 0], e[:, 1])
    uniq, counts = np.unique(key, return_counts=True)
    out["non_manifold_edges"] = int(np.sum(counts > 2))
    boundary = uniq[counts == 1]
    b_per_vertex = np.bincount(np.concatenate([boundary // n, boundary % n]), minlength=n)
    out["non_manifold_vertices"] = int(np.sum(b_per_vertex > 2))
    directed = e[:, 0] * n + e[:, 1]
    _, dcounts = np.unique(directed, return_counts=True)
    out["incoherent_edges"] = int(np.sum(dcounts > 1))
    return out


def _repair(points: np.ndarray, triangles: np.ndarray, found: dict[str, int],
            merge_distance: float) -> tuple[np.ndarray, np.ndarray]:
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(np.ascontiguousarray(points), np.ascontiguousarray(triangles, dtype=np.int32)))
    if found["close_vertices"]:
        ms.meshing_merge_close_vertices(threshold=pymeshlab.PureValue(merge_distance))
    if found["duplicate_faces"]:
        ms.meshing_remove_duplicate_faces()
    if found["null_faces"] or found["close_vertices"]:
        ms.meshing_remove_null_faces()
    if found["non_manifold_edges"]:
        ms.meshing_repair_non_manifold_edges(method="Remove Faces")
    if found["non_manifold_vertices"]:
        ms.meshing_repair_non_manifold_vertices()
    if found["incoherent_edges"] or found["non_manifold_edges"]:
        ms.meshing_re_orient_faces_coherently()
    ms.meshing_remove_unreferenced_vertices()
    m = ms.current_mesh()
    return np.asarray(m.vertex_matrix(), dtype=np.float64), np.asarray(m.face_matrix(), dtype=np.int64)


def face_components(triangles: np.ndarray) -> np.ndarray:
    """(M,) label of the edge-connected piece of each triangle."""
    t = np.asarray(triangles, dtype=np.int64)
    n = int(t.max()) + 1
    e = _edges(t)
    key = np.minimum(e[:, 0], e[:, 1]) * n + np.maximum(e[:, 0], e[:, 1])
    owner = np.tile(np.arange(len(t)), 3)
    order = np.argsort(key, kind="stable")
    same = key[order][1:] == key[order][:-1]
    a, b = owner[order][:-1][same], owner[order][1:][same]
    g = sparse.coo_matrix((np.ones(len(a)), (a, b)), shape=(len(t), len(t)))
    return csgraph.connected_components(g, directed=False)[1]


def orient_outwards(points: np.ndarray, triangles: np.ndarray, outward) -> tuple[np.ndarray, int]:
    """Flip the pieces whose normals point towards the head.

    outward : callable (P, 3) -> (P, 3) unit directions away from the head.
    Returns the triangles and the number of pieces flipped.
    """
    t = np.asarray(triangles, dtype=np.int64).copy()
    lab = face_components(t)
    p = points[t]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    centroid = p.mean(axis=1)
    # closed pieces: signed volume; open ones: the area they turn away from the head
    vol = np.bincount(lab, weights=np.einsum("ij,ij->i", centroid, cross))
    e = _edges(t)
    n = int(t.max()) + 1
    key = np.minimum(e[:, 0], e[:, 1]) * n + np.maximum(e[:, 0], e[:, 1])
    uniq, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    open_edge = counts[inv] == 1
    piece_open = np.bincount(np.tile(lab, 3), weights=open_edge.astype(float), minlength=lab.max() + 1) > 0
    # the head's outward direction only where it is used, on the open pieces' faces (an exact
    # head query per face: 3.6 s for a closed 2M-triangle sculpt, which needs none)
    facing = np.zeros(len(vol))
    if piece_open.any():
        facing = _facing_votes(lab, piece_open, centroid, cross, outward, len(vol))
    flip = np.where(piece_open, facing < 0, vol < 0)
    sel = flip[lab]
    t[sel] = t[sel][:, ::-1]
    return t, int(flip.sum())


#: an open piece's facing is voted by at most this many of its faces, evenly spread through its
#: face order (an exact head query per face took 0.43 s of the 200k zoo shot zoo007's 6.8 s) ...
VOTE_FACES = 4096
#: ... and by all its faces where that vote is not clear: where the area facing away from the
#: head and the area facing it differ by less than this share of the area voting
VOTE_CLEAR = 0.2


def _facing_votes(lab: np.ndarray, piece_open: np.ndarray, centroid: np.ndarray, cross: np.ndarray, outward,
                  pieces: int) -> np.ndarray:
    """(pieces,) per open piece, the sum over its faces of the head's outward direction at the
    face's centroid dotted with its doubled-area normal ``cross`` (only its sign is used:
    positive, the piece faces away from the head). A piece votes with a sample of its faces
    (:data:`VOTE_FACES`), and with all of them where the sample's vote is unclear
    (:data:`VOTE_CLEAR`), so the sign is the exact sum's wherever the sample leaves doubt."""
    faces = np.flatnonzero(piece_open[lab])
    owner = lab[faces]
    order = np.argsort(owner, kind="stable")
    faces, owner = faces[order], owner[order]
    size = np.bincount(owner, minlength=pieces)
    first = np.cumsum(size) - size
    rank = np.arange(len(faces)) - first[owner]
    stride = np.maximum(1, -(-size // VOTE_FACES))
    take = rank % stride[owner] == 0

    def votes(sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f = faces[sel]
        dot = np.einsum("ij,ij->i", outward(centroid[f]), cross[f])
        return (np.bincount(owner[sel], weights=dot, minlength=pieces),
                np.bincount(owner[sel], weights=np.abs(dot), minlength=pieces))

    facing, total = votes(take)
    # (only an open piece has faces here, so only an open one has a stride)
    unclear = (stride > 1) & (np.abs(facing) < VOTE_CLEAR * total)
    if unclear.any():
        again = unclear[owner]
        facing[unclear] = votes(again)[0][unclear]
    return facing


def mean_edge(points: np.ndarray, triangles: np.ndarray) -> float:
    e = _edges(np.asarray(triangles, dtype=np.int64))
    return float(np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1).mean())


def prepare_sculpt(points: np.ndarray, triangles: np.ndarray, params: PrepareParams, *,
                   outward) -> PreparedSculpt:
    """The sculpt repaired, oriented away from the head and at a resolution the analysis
    can use (see the module docstring). The inputs are not modified.

    outward : callable (P, 3) mm -> (P, 3) unit directions away from the head.
    """
    pts = np.asarray(points, dtype=np.float64)
    tris = np.asarray(triangles, dtype=np.int64)
    found = defects(pts, tris, params.merge_distance)
    summary: dict = {"defects": found}
    if any(found.values()):
        log.info("sculpt defects %s: repairing with pymeshlab", {k: v for k, v in found.items() if v})
        pts, tris = _repair(pts, tris, found, params.merge_distance)
    tris, flipped = orient_outwards(pts, tris, outward)
    summary["pieces_flipped"] = flipped
    edge = mean_edge(pts, tris)
    summary["mean_edge_mm"] = round(edge, 4)
    levels = 0
    if params.coarse_edge > 0 and edge > params.coarse_edge:
        import igl

        levels = int(np.ceil(np.log2(edge / params.coarse_edge)))
        # each level quadruples the triangles: never beyond MAX_SUBDIVIDED (a sculpt whose
        # edges are long because its points are scrambled would otherwise grow without bound)
        room = int(np.floor(np.log(max(MAX_SUBDIVIDED / max(len(tris), 1), 1.0)) / np.log(4.0)))
        if room < levels:
            log.warning("the sculpt's mean edge is %.1f mm: subdividing %d time(s), not %d, to stay under %d "
                        "triangles", edge, room, levels, MAX_SUBDIVIDED)
            summary["subdivision_capped"] = True
            levels = room
        if levels:
            pts, tris = igl.loop(pts, tris, levels)
        pts, tris = np.asarray(pts, dtype=np.float64), np.asarray(tris, dtype=np.int64)
    elif params.fine_edge > 0 and edge < 0.5 * params.fine_edge:
        pts, tris = _simplify(pts, tris, edge, params.fine_edge)
        summary["simplified_to_mm"] = round(mean_edge(pts, tris), 4)
    summary["subdivision_levels"] = levels
    summary["triangles"] = int(len(tris))
    e = _edges(tris)
    n = len(pts)
    _, counts = np.unique(np.minimum(e[:, 0], e[:, 1]) * n + np.maximum(e[:, 0], e[:, 1]), return_counts=True)
    return PreparedSculpt(pts, tris, bool(np.all(counts == 2)), summary)


def _simplify(points: np.ndarray, triangles: np.ndarray, edge: float, target: float) -> tuple[np.ndarray, np.ndarray]:
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(points, triangles.astype(np.int32)))
    faces = max(1000, int(len(triangles) * (edge / target) ** 2))
    ms.meshing_decimation_quadric_edge_collapse(targetfacenum=faces, preservenormal=True, preservetopology=True)
    m = ms.current_mesh()
    return np.asarray(m.vertex_matrix(), dtype=np.float64), np.asarray(m.face_matrix(), dtype=np.int64)
