"""What groom tools expect on guide curves, computed from the head and the guides.

* Houdini's skin binding: ``skinprim`` (the head polygon a root lies on, in the head's own
  face numbering) and ``skinprimuv`` (the root's parametric coordinates on it: barycentric
  (u, v) on triangles, bilinear (u, v) on quads; on larger polygons the barycentric coordinates
  within the fan triangle, which is what Houdini reports for them too only when they are
  triangulated the same way).
* Blender's hair curves: ``surface_uv_coordinate`` (the root's ``st`` on the head).
* A parting side (``region``: -1, +1, or 0 without a parting), so that interpolation between
  guides does not cross the part.
* Curve forms: polylines resampled to a fixed count, control points for cubic B-splines and
  Catmull-Rom curves, and order-6 NURBS (the paper's fit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .curves import fit_spline, length, resample
from .geometry import MeshProximity
from .mesh import TriangleMesh


@dataclass(frozen=True, eq=False)
class SkinBinding:
    """Where each root lies on the head (arrays over guides)."""

    face: np.ndarray        # (n,) int, source polygon index
    uv: np.ndarray          # (n, 2) parametric coordinates on that polygon
    st: np.ndarray | None   # (n, 2) texture coordinates, or None without st


def barycentric(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(n, 3) barycentric weights of points p in triangles (a, b, c)."""
    v0, v1, v2 = b - a, c - a, p - a
    d00, d01, d11 = (v0 * v0).sum(1), (v0 * v1).sum(1), (v1 * v1).sum(1)
    d20, d21 = (v2 * v0).sum(1), (v2 * v1).sum(1)
    den = np.where(np.abs(d00 * d11 - d01 * d01) > 1e-30, d00 * d11 - d01 * d01, 1.0)
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    return np.stack([1 - v - w, v, w], axis=1)


def _inverse_bilinear(p: np.ndarray, q: np.ndarray, iters: int = 12) -> np.ndarray:
    """(u, v) with p = (1-u)(1-v) q0 + u(1-v) q1 + u v q2 + (1-u) v q3, by Gauss-Newton."""
    uv = np.full((len(p), 2), 0.5)
    for _ in range(iters):
        u, v = uv[:, :1], uv[:, 1:]
        f = (1 - u) * (1 - v) * q[:, 0] + u * (1 - v) * q[:, 1] + u * v * q[:, 2] + (1 - u) * v * q[:, 3] - p
        du = (1 - v) * (q[:, 1] - q[:, 0]) + v * (q[:, 2] - q[:, 3])
        dv = (1 - u) * (q[:, 3] - q[:, 0]) + u * (q[:, 2] - q[:, 1])
        J = np.stack([du, dv], axis=2)                       # (n, 3, 2)
        JtJ = np.einsum("nki,nkj->nij", J, J) + 1e-12 * np.eye(2)
        step = np.linalg.solve(JtJ, np.einsum("nki,nk->ni", J, f)[..., None])[..., 0]
        uv = uv - step
    return uv


def skin_binding(roots: np.ndarray, head: TriangleMesh, st: tuple[np.ndarray, str] | None = None,
                 proximity: MeshProximity | None = None, triangle: np.ndarray | None = None) -> SkinBinding:
    """Polygon and parametric coordinates of each root on the head as authored (mm, world
    space): every root binds to one of the head's own faces (never to a patch that closes a
    hole), by an exact closest-point query.

    proximity : an exact query on ``head.triangles`` (built when not given).
    triangle : (n,) the triangle of ``head.triangles`` each root lies on, when the roots were
        sampled on the head (strand roots): then no query is made.
    """
    if triangle is None:
        # the coordinates are those of the root's closest point on its face: a root beside the
        # face (over a hole, past the head's edge) must not get coordinates outside it
        prox = proximity or MeshProximity(head.points, head.triangles)
        roots, _, tri = prox.query(np.atleast_2d(roots))
    else:
        roots, tri = np.atleast_2d(np.asarray(roots, dtype=np.float64)), np.asarray(triangle, dtype=np.int64)
    n = len(roots)
    face = head.tri_face[tri]
    uv = np.zeros((n, 2))
    st_out = np.zeros((n, 2)) if st is not None else None
    counts, idx = head.face_counts, head.face_indices
    if counts is None or idx is None or n == 0:
        return SkinBinding(face, uv, st_out)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    pts = head.points
    nc = counts[face]
    wts = np.zeros((n, 4))
    pos = np.zeros((n, 4), dtype=np.int64)
    quad = nc == 4
    if quad.any():
        corners = idx[starts[face[quad]][:, None] + np.arange(4)]
        uv[quad] = _inverse_bilinear(roots[quad], pts[corners])
        u, v = uv[quad, 0], uv[quad, 1]
        wts[quad] = np.stack([(1 - u) * (1 - v), u * (1 - v), u * v, (1 - u) * v], axis=1)
        pos[quad] = np.arange(4)
    other = ~quad
    if other.any():
        t = head.triangles[tri[other]]
        w = barycentric(roots[other], pts[t[:, 0]], pts[t[:, 1]], pts[t[:, 2]])
        # the corners' positions within their polygon: the fan triangle (v0, vk, vk+1)
        f0 = starts[face[other]]
        span = np.minimum(f0[:, None] + np.arange(int(counts.max())), len(idx) - 1)
        k = np.stack([np.argmax(idx[span] == t[:, [c]], axis=1)
                      for c in range(3)], axis=1) if len(t) else np.zeros((0, 3), dtype=np.int64)
        pos[other, :3] = k
        wts[other, :3] = w
        full = np.zeros((int(other.sum()), max(3, int(counts.max()))))
        np.put_along_axis(full, k, w, axis=1)
        # (u, v) weigh the fan triangle's corners k and k + 1 of the polygon (v0, vk, vk+1):
        # corners 1 and 2 on a triangle; whichever the winding the fan was cut with
        kk = np.sort(k, axis=1)
        rows = np.arange(len(kk))
        uv[other] = np.stack([full[rows, kk[:, 1]], full[rows, kk[:, 2]]], axis=1)
    if st is not None:
        values, interp = st
        corner = starts[face][:, None] + pos
        src = idx[np.minimum(corner, len(idx) - 1)] if interp in ("vertex", "varying") else corner
        st_out = (wts[:, :, None] * values[np.minimum(src, len(values) - 1)]).sum(axis=1)
    return SkinBinding(face, uv, st_out)


def parting_plane(parting_points: np.ndarray | None, gravity: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(point, unit normal) of the part: the plane through the parting points that contains
    the up direction and their main horizontal direction; None without a parting."""
    if parting_points is None or len(parting_points) < 2:
        return None
    c = parting_points.mean(axis=0)
    up = -np.asarray(gravity, dtype=np.float64)
    d = parting_points - c
    d = d - np.outer(d @ up, up)
    _, _, vt = np.linalg.svd(d, full_matrices=False)
    normal = np.cross(up, vt[0])
    normal /= np.linalg.norm(normal)
    k = int(np.argmax(np.abs(normal)))  # a deterministic sign: the largest component positive
    return c, (-normal if normal[k] < 0 else normal)


def parting_side(points: np.ndarray, parting_points: np.ndarray | None, gravity: np.ndarray) -> np.ndarray:
    """(n,) -1/+1: the side of the parting each point (e.g. a guide's centroid) is on; 0 for
    all without a parting.

    The part is :func:`parting_plane`.
    """
    n = len(points)
    plane = parting_plane(parting_points, gravity)
    if plane is None:
        return np.zeros(n, dtype=np.int64)
    c, normal = plane
    side = np.sign((np.atleast_2d(points) - c) @ normal).astype(np.int64)
    return np.where(side == 0, 1, side)


def tapered_widths(curves: list[np.ndarray], root_width: float, tip_share: float) -> np.ndarray:
    """Per-point widths falling linearly with arc length from the root to ``tip_share`` of it."""
    counts = np.array([len(c) for c in curves], dtype=np.int64)
    return tapered_widths_flat(np.concatenate(curves), counts, root_width, tip_share)


def tapered_widths_flat(points: np.ndarray, counts: np.ndarray, root_width: float, tip_share: float) -> np.ndarray:
    """:func:`tapered_widths` of curves stored one after the other: (P, 3) points, (n,) counts
    (each >= 1); (P,) widths, all curves at once."""
    counts = np.asarray(counts, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    # arc length from each curve's own root: the jump from one tip to the next root cancels
    s = cum - np.repeat(cum[starts], counts)
    total = np.repeat(s[starts + counts - 1], counts)
    t = np.divide(s, total, out=np.zeros_like(s), where=total > 0)
    return root_width * (1.0 - (1.0 - tip_share) * t)


def with_point_count(curves: list[np.ndarray], count: int) -> list[np.ndarray]:
    """Every curve resampled to exactly ``count`` points, equally spaced along it."""
    out = []
    for c in curves:
        total = length(c)
        out.append(resample(c, total / (count - 1) * (1 + 1e-12)) if total > 0 else np.repeat(c[:1], count, 0))
        if len(out[-1]) != count:  # guard rounding: interpolate directly
            s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
            t = np.linspace(0, s[-1], count)
            out[-1] = np.stack([np.interp(t, s, c[:, i]) for i in range(3)], axis=1)
    return out


@dataclass(frozen=True, eq=False)
class NurbsForm:
    """Order, knots and control points of each guide (all curves share the order)."""

    order: int
    knots: list[np.ndarray]
    points: list[np.ndarray]


def nurbs_form(curves: list[np.ndarray], order: int = 6) -> NurbsForm:
    """Order-``order`` B-splines through each polyline (unit weights: NURBS), clamped ends."""
    knots, pts = [], []
    for c in curves:
        sp = fit_spline(c, order=order, smoothing=0.0)
        if sp.degree + 1 != order:  # too few points for this order: raise by padding with samples
            sp = fit_spline(resample(c, length(c) / (order + 1)), order=order, smoothing=0.0)
        knots.append(sp.knots)
        pts.append(sp.control_points)
    return NurbsForm(order, knots, pts)
