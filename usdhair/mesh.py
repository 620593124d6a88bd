"""Triangle meshes as the stages see them: validated arrays in millimetres, world space.

A :class:`TriangleMesh` keeps the map from each triangle to the polygon of the source mesh it
came from, so per-face data (GeomSubsets, uniform primvars) and results (the head face a root
lies on) can be translated both ways.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import MeshError


@dataclass(frozen=True, eq=False)
class TriangleMesh:
    """A triangle mesh.

    Attributes
    ----------
    points : (N, 3) float64, millimetres, world space.
    triangles : (M, 3) int64 indices into ``points``, counter-clockwise seen from outside
        (right-handed), whatever the source's orientation or transform.
    tri_face : (M,) int64, index of the source polygon of each triangle.
    face_count : number of source polygons.
    name : where the mesh came from (a prim path), for messages.
    face_counts, face_indices : the source ``faceVertexCounts`` / ``faceVertexIndices`` (for
        parametric coordinates on the source polygons), when known.
    """

    points: np.ndarray
    triangles: np.ndarray
    tri_face: np.ndarray
    face_count: int
    name: str = "mesh"
    face_counts: np.ndarray | None = None
    face_indices: np.ndarray | None = None

    def __post_init__(self) -> None:
        pts = self.points
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
            raise MeshError(f"{self.name}: points must be a non-empty (N, 3) array, got shape {pts.shape}")
        if not np.all(np.isfinite(pts)):
            bad = int(np.count_nonzero(~np.isfinite(pts).all(axis=1)))
            raise MeshError(f"{self.name}: {bad} point(s) are NaN or infinite; fix the points attribute")
        tris = self.triangles
        if tris.ndim != 2 or tris.shape[1] != 3 or len(tris) == 0:
            raise MeshError(f"{self.name}: the mesh has no faces")
        if tris.min() < 0 or tris.max() >= len(pts):
            raise MeshError(f"{self.name}: face vertex indices out of range 0..{len(pts) - 1}")
        for arr in (pts, tris, self.tri_face):
            arr.setflags(write=False)

    @property
    def vertex_count(self) -> int:
        return len(self.points)

    def bounds(self) -> np.ndarray:
        """(2, 3) min and max corner in mm."""
        return np.stack([self.points.min(axis=0), self.points.max(axis=0)])

    def triangle_areas(self) -> np.ndarray:
        """(M,) triangle areas in mm²."""
        p = self.points[self.triangles]
        return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)

    def face_mask_to_triangles(self, face_mask: np.ndarray) -> np.ndarray:
        """(M,) bool from a (face_count,) per-polygon mask."""
        return np.asarray(face_mask, dtype=bool)[self.tri_face]


def referenced_points(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """The rows of ``points`` (N, 3) that ``triangles`` (M, 3) use, in their order (a stray
    vertex no face uses must not size a grid or a bound)."""
    used = np.zeros(len(points), dtype=bool)
    used[np.asarray(triangles).ravel()] = True
    return points[used]


def triangulate(counts: np.ndarray, indices: np.ndarray, point_count: int, *,
                left_handed: bool = False, name: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """Fan-triangulate polygons given as USD ``faceVertexCounts`` / ``faceVertexIndices``.

    Parameters
    ----------
    counts : (F,) vertices per polygon, each >= 3.
    indices : (sum(counts),) vertex indices.
    point_count : number of points, for the range check.
    left_handed : reverse the winding so that triangles come out right-handed.

    Returns
    -------
    triangles : (M, 3) int64.
    tri_face : (M,) int64 source polygon of each triangle.
    """
    counts = np.asarray(counts, dtype=np.int64).ravel()
    indices = np.asarray(indices, dtype=np.int64).ravel()
    if len(counts) == 0:
        raise MeshError(f"{name}: the mesh has no faces (faceVertexCounts is empty)")
    if counts.min() < 3:
        bad = int(np.argmax(counts < 3))
        raise MeshError(f"{name}: face {bad} has {counts[bad]} vertices; every face needs at least 3")
    if counts.sum() != len(indices):
        raise MeshError(f"{name}: faceVertexCounts sums to {counts.sum()} but faceVertexIndices has "
                        f"{len(indices)} entries; the topology is inconsistent")
    if len(indices) and (indices.min() < 0 or indices.max() >= point_count):
        raise MeshError(f"{name}: faceVertexIndices reference vertex {indices.max() if indices.max() >= point_count else indices.min()} "
                        f"but the mesh has {point_count} points")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    ntri = counts - 2
    tri_face = np.repeat(np.arange(len(counts), dtype=np.int64), ntri)
    # k-th triangle of a face: (v0, v(k+1), v(k+2)) in the face's own vertex order.
    k = np.arange(int(ntri.sum()), dtype=np.int64) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    base = starts[tri_face]
    tris = np.stack([indices[base], indices[base + k + 1], indices[base + k + 2]], axis=1)
    if left_handed:
        tris = tris[:, ::-1].copy()
    return tris, tri_face


def vertex_normals(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(N, 3) unit area-weighted vertex normals (zero vectors on isolated vertices)."""
    p = points[triangles]
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    corners = np.asarray(triangles).T.ravel()
    vn = np.stack([np.bincount(corners, weights=np.tile(fn[:, i], 3), minlength=len(points)) for i in range(3)],
                  axis=1)
    norm = np.linalg.norm(vn, axis=1, keepdims=True)
    return np.divide(vn, norm, out=np.zeros_like(vn), where=norm > 0)
