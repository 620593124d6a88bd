"""§3.1 Curvature analysis: per-vertex curvature from the Weingarten map, and the triangles
whose vertices all curve less than a threshold (the strand grooves).

The shape operator is estimated per face from the change of the vertex normals along its
edges (Rusinkiewicz, "Estimating curvatures and their derivatives on triangle meshes", 2004),
carried to the vertices as an area-weighted average of ambient 3×3 tensors and projected on
each vertex's tangent plane. Gaussian curvature is the determinant of that 2×2 map; it is not
the angle defect, which is an integrated quantity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..mesh import vertex_normals


@dataclass(frozen=True, eq=False)
class Curvature:
    """Per-vertex curvatures of a mesh (outward normals: convex is positive).

    Attributes
    ----------
    gaussian : (N,) mm⁻².
    mean : (N,) mm⁻¹.
    k_min, k_max : (N,) principal curvatures, mm⁻¹.
    """

    gaussian: np.ndarray
    mean: np.ndarray
    k_min: np.ndarray
    k_max: np.ndarray

    def measure(self, name: str) -> np.ndarray:
        return {"gaussian": self.gaussian, "mean": self.mean, "min_principal": self.k_min}[name]


def vertex_curvature(points: np.ndarray, triangles: np.ndarray, *, normals: np.ndarray | None = None) -> Curvature:
    """Curvatures at every vertex.

    Parameters
    ----------
    points : (N, 3) mm.
    triangles : (M, 3) counter-clockwise seen from outside.
    normals : (N, 3) unit vertex normals; area-weighted face normals by default.
    """
    pts = np.asarray(points, dtype=np.float64)
    tris = np.asarray(triangles, dtype=np.int64)
    nrm = vertex_normals(pts, tris) if normals is None else np.asarray(normals, dtype=np.float64)
    n_pts = len(pts)
    acc = np.zeros((n_pts, 9))
    wsum = np.zeros(n_pts)
    # Faces in chunks: the dozen (M, 3, 3) temporaries of a million-triangle mesh would not
    # stay in cache, and allocating them anew costs more than the arithmetic.
    for lo in range(0, len(tris), _CHUNK):
        t = tris[lo:lo + _CHUNK]
        S, w = _face_tensors(pts[t], nrm[t])
        corners = t.T.ravel()
        ws = S.reshape(len(t), 9) * w[:, None]
        for i in range(9):
            acc[:, i] += np.bincount(corners, weights=np.tile(ws[:, i], 3), minlength=n_pts)
        wsum += np.bincount(corners, weights=np.tile(w, 3), minlength=n_pts)
    acc = acc.reshape(n_pts, 3, 3) / np.maximum(wsum, 1e-30)[:, None, None]
    # Tangent frame at each vertex, and the 2x2 map in it.
    ref = np.where(np.abs(nrm[:, [0]]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    t1 = np.cross(nrm, ref)
    t1 /= np.maximum(np.linalg.norm(t1, axis=1, keepdims=True), 1e-30)
    t2 = np.cross(nrm, t1)
    a1 = np.matmul(acc, t1[:, :, None])[:, :, 0]
    a2 = np.matmul(acc, t2[:, :, None])[:, :, 0]
    m11 = (t1 * a1).sum(1)
    m12 = 0.5 * ((t1 * a2).sum(1) + (t2 * a1).sum(1))
    m22 = (t2 * a2).sum(1)
    K = m11 * m22 - m12 * m12
    H = 0.5 * (m11 + m22)
    disc = np.sqrt(np.maximum(H * H - K, 0.0))
    return Curvature(gaussian=K, mean=H, k_min=H - disc, k_max=H + disc)


_CHUNK = 1 << 16


def _face_tensors(p: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shape operator of each face as an ambient (M, 3, 3) tensor, and the face areas.

    p, n : (M, 3, 3) corner positions and unit vertex normals of M faces.
    """
    e = np.stack([p[:, 2] - p[:, 1], p[:, 0] - p[:, 2], p[:, 1] - p[:, 0]], axis=1)   # (M, 3 edges, 3)
    dn = np.stack([n[:, 2] - n[:, 1], n[:, 0] - n[:, 2], n[:, 1] - n[:, 0]], axis=1)
    fn = np.cross(e[:, 2], -e[:, 1])
    area2 = np.linalg.norm(fn, axis=1)
    ok = area2 > 1e-12
    fn = np.divide(fn, area2[:, None], out=np.zeros_like(fn), where=ok[:, None])
    u = e[:, 2] / np.maximum(np.linalg.norm(e[:, 2], axis=1, keepdims=True), 1e-12)
    v = np.cross(fn, u)
    eu, ev = (e * u[:, None, :]).sum(2), (e * v[:, None, :]).sum(2)
    nu, nv = (dn * u[:, None, :]).sum(2), (dn * v[:, None, :]).sum(2)
    # Least squares for II = [[a, b], [b, c]] with II (eu, ev) = (nu, nv) over the 3 edges;
    # the 3x3 normal equations written out (they are sparse and symmetric).
    suu, suv, svv = (eu * eu).sum(1), (eu * ev).sum(1), (ev * ev).sum(1)
    AtA = np.zeros((len(p), 3, 3))
    AtA[:, 0, 0], AtA[:, 0, 1], AtA[:, 1, 0] = suu, suv, suv
    AtA[:, 1, 1], AtA[:, 1, 2], AtA[:, 2, 1], AtA[:, 2, 2] = suu + svv, suv, suv, svv
    Atb = np.stack([(eu * nu).sum(1), (ev * nu).sum(1) + (eu * nv).sum(1), (ev * nv).sum(1)], axis=1)
    AtA[~ok] = np.eye(3)
    Atb[~ok] = 0.0
    a, b, c = np.linalg.solve(AtA, Atb[..., None])[..., 0].T
    # S = a uu^T + b (uv^T + vu^T) + c vv^T
    uu = u[:, :, None] * u[:, None, :]
    uv = u[:, :, None] * v[:, None, :]
    S = a[:, None, None] * uu + b[:, None, None] * (uv + uv.transpose(0, 2, 1)) + c[:, None, None] * (
        v[:, :, None] * v[:, None, :])
    return S, 0.5 * area2 * ok


def kept_triangles(values: np.ndarray, triangles: np.ndarray, *, threshold: float) -> np.ndarray:
    """(M,) bool: triangles whose three vertices have ``values`` below ``threshold``."""
    return np.all(np.asarray(values)[np.asarray(triangles)] < threshold, axis=1)
