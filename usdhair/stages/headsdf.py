"""§3.6 (first half) Head closure and signed distance field.

Head meshes are rarely closed (neck, eyes, mouth): every boundary loop is closed with a fan
(:func:`usdhair.geometry.close_holes`), then OpenVDB builds a narrow-band level set at 1 mm
(negative inside). Distance and gradient are sampled by trilinear interpolation of the band;
where a point lies deeper than the band (the level set clamps there) the exact distance to
the closed mesh is used instead, so a guide point anywhere inside still gets a true distance
and direction. This costs far less than an interior band through the whole head.
"""

from __future__ import annotations

import logging

import numpy as np

from .. import vdb
from ..geometry import MeshProximity, close_holes
from ..mesh import vertex_normals

log = logging.getLogger(__name__)


class HeadSDF:
    """Signed distance to a head mesh (mm, negative inside).

    Parameters
    ----------
    points : (N, 3) head vertices, mm, world space.
    triangles : (M, 3) head triangles (may be open).
    voxel_size : level-set voxel (mm); the paper uses 1.
    half_width : narrow band half-width, voxels.

    Attributes
    ----------
    grid : the OpenVDB level set (``headSdf``), mm world space.
    holes_closed : number of boundary loops closed before voxelising.
    points, triangles : the closed mesh.
    vertex_normals : (N', 3) of the closed mesh.
    """

    def __init__(self, points: np.ndarray, triangles: np.ndarray, *, voxel_size: float = 1.0,
                 half_width: float = 3.0) -> None:
        self.points, self.triangles, self.holes_closed = close_holes(points, triangles)
        if self.holes_closed:
            log.info("note: the head mesh is open; closed %d hole(s) before building its distance field",
                     self.holes_closed)
        self.voxel_size = float(voxel_size)
        self.grid = vdb.level_set_from_mesh(self.points, self.triangles, voxel_size=voxel_size,
                                            half_width=half_width, name="headSdf")
        self._dense, self._origin = vdb.grid_to_dense(self.grid)
        self._w2i = np.linalg.inv(vdb.grid_index_to_world(self.grid))
        self.band = float(half_width * voxel_size)
        self.proximity = MeshProximity(self.points, self.triangles)
        self.vertex_normals = vertex_normals(self.points, self.triangles)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(P,) signed distance in mm (negative inside)."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        f = vdb.sample_trilinear(self._dense, self._origin, self._w2i, p, outside=np.nan)
        # Trilinear values are exact inside the band; near its edge they blend with the
        # clamped background, and beyond it they are the background itself.
        far = ~np.isfinite(f) | (np.abs(f) > self.band - 1.5 * self.voxel_size)
        if far.any():
            _, d, _ = self.proximity.query(p[far])
            inside = np.isfinite(f[far]) & (f[far] < 0)
            f = f.copy()
            f[far] = np.where(inside, -d, d)
        return f

    def is_inside(self, points: np.ndarray) -> np.ndarray:
        """(P,) bool, cheaply: the sign of the level set (correct deep inside too, where its
        value is clamped), no exact distances."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        f = vdb.sample_trilinear(self._dense, self._origin, self._w2i, p, outside=np.inf)
        return f < 0

    def gradient(self, points: np.ndarray) -> np.ndarray:
        """(P, 3) unit gradient of the distance (pointing outwards), central differences."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        h = 0.5 * self.voxel_size
        g = np.zeros_like(p)
        for axis in range(3):
            e = np.zeros(3)
            e[axis] = h
            g[:, axis] = (self.distance(p + e) - self.distance(p - e)) / (2 * h)
        n = np.linalg.norm(g, axis=1, keepdims=True)
        # Where the field is flat (a medial point), step away from the closest surface point.
        flat = n[:, 0] < 1e-6
        if flat.any():
            c, _, tri = self.proximity.query(p[flat])
            g[flat] = self.proximity.face_normals[tri]
            n[flat] = 1.0
        return g / n

    def surface_normal_near(self, points: np.ndarray) -> np.ndarray:
        """(P, 3) unit normal of the head vertex nearest each point (the paper's push direction)."""
        _, _, tri = self.proximity.query(points)
        corners = self.triangles[tri]
        p = np.atleast_2d(points)
        d = np.linalg.norm(self.points[corners] - p[:, None, :], axis=2)
        nearest = corners[np.arange(len(p)), np.argmin(d, axis=1)]
        return self.vertex_normals[nearest]
