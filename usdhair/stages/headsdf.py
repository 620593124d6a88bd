"""§3.6 (first half) Head closure and signed distance field.

Head meshes are rarely closed (neck, eyes, mouth): every boundary loop is closed with a fan
(:func:`usdhair.geometry.close_holes`), then OpenVDB builds a narrow-band level set at 1 mm
(negative inside), the ``headSdf`` grid of the output. Sampling uses a dense copy of the band
cropped to the region that matters (the hair's bounds plus a margin, never a stray vertex's):
trilinear inside the band, and beyond it or outside the crop the exact distance to the closed
mesh (libigl) signed by its winding number, so a point anywhere gets a true distance.
"""

from __future__ import annotations

import logging

import numpy as np

from .. import cache, vdb
from ..geometry import MeshProximity, close_holes
from ..limits import MemoryBudget
from ..mesh import vertex_normals
from ..params import RepulsionParams

log = logging.getLogger(__name__)

#: bytes per active voxel of an OpenVDB float level set (value, mask and tree overhead)
VDB_BYTES_PER_VOXEL = 12.0
#: the crop reaches this far beyond the hair's bounds (mm): growth and repulsion work there
CROP_MARGIN = 40.0
#: the exact closest points of an array this large or larger are remembered (see
#: :meth:`HeadSDF._closest`); smaller queries are many and cheap, and not worth a key
MEMO_POINTS = 10000


def _level_set(points: np.ndarray, triangles: np.ndarray, voxel_size: float, half_width: float):
    """The head's narrow-band level set (``headSdf``): read from the cache (:mod:`usdhair.cache`)
    when this mesh's was built before at this voxel size and band, else built and cached.
    The key is the exact arrays OpenVDB is given (float32 points, uint32 triangles), the two
    parameters and OpenVDB's version, so a cached grid is the grid the build would give."""
    pts = np.ascontiguousarray(points, dtype=np.float32)
    tris = np.ascontiguousarray(triangles, dtype=np.uint32)
    path = cache.path_for("headsdf", cache.digest(pts, str(pts.shape), tris, str(tris.shape),
                                                  repr(float(voxel_size)), repr(float(half_width)),
                                                  vdb.library_version()), ".vdb")
    if path is not None and path.exists():
        try:
            grid = vdb.read_grid(path, "headSdf")
            if vdb.is_level_set(grid) and grid.activeVoxelCount() > 0:
                cache.touch(path)
                log.debug("the head's distance field read from %s", path)
                return grid
            log.warning("%s is not a head distance field; building it again", path)
        except Exception as exc:  # a damaged cache file is rebuilt, not an error
            log.warning("could not read %s (%s); building the head's distance field again", path, exc)
    grid = vdb.level_set_from_mesh(pts, tris, voxel_size=voxel_size, half_width=half_width, name="headSdf")
    if path is not None:
        cache.store(path, lambda tmp: vdb.write_grids(tmp, [grid]))
    return grid


class HeadSDF:
    """Signed distance to a head mesh (mm, negative inside).

    Parameters
    ----------
    points : (N, 3) head vertices, mm, world space.
    triangles : (M, 3) head triangles (may be open).
    region : (2, 3) mm, the bounds that matter (the hair's); the dense copy covers them plus
        :data:`CROP_MARGIN`.
    params : voxel size and band half-width.
    budget : memory limit, checked before the grid and the crop are allocated.

    Attributes
    ----------
    grid : the OpenVDB level set (``headSdf``), mm world space.
    holes_closed : number of boundary loops closed before voxelising.
    points, triangles : the closed mesh (the head's own triangles first).
    own_triangles : how many of ``triangles`` are the head's own (the rest close holes).
    bounds : (2, 3) the closed mesh's bounding box (mm).
    proximity : exact closest points on the closed mesh.
    """

    def __init__(self, points: np.ndarray, triangles: np.ndarray, *, region: np.ndarray, params: RepulsionParams,
                 budget: MemoryBudget, name: str = "the head") -> None:
        self.own_triangles = len(triangles)
        self.points, self.triangles, self.holes_closed = close_holes(points, triangles)
        self.bounds = np.array([self.points.min(axis=0), self.points.max(axis=0)])
        if self.holes_closed:
            log.info("note: the head mesh is open; closed %d hole(s) before building its distance field",
                     self.holes_closed)
        self.voxel_size = float(params.voxel_size)
        self.band = float(params.half_width * params.voxel_size)
        tri = self.points[self.triangles]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
        band_voxels = area / self.voxel_size ** 2 * (2 * params.half_width + 1)
        budget.check(f"the distance field of {name} ({area / 100.0:.0f} cm² at {self.voxel_size:g} mm)",
                     band_voxels * VDB_BYTES_PER_VOXEL, "check the head's units and size, or raise repulsion.voxel_size")
        self.grid = _level_set(self.points, self.triangles, self.voxel_size, float(params.half_width))
        self._crop(np.asarray(region, dtype=np.float64), budget, name)
        self.proximity = MeshProximity(self.points, self.triangles)
        self.vertex_normals = vertex_normals(self.points, self.triangles)
        self._authored: MeshProximity | None = None
        self._patches: MeshProximity | None = None
        self._memo: tuple | None = None

    @property
    def authored(self) -> MeshProximity:
        """The head as authored, without the patches that close its holes (built once, when
        first asked: its winding number tells a point in an opening; threads that ask at once
        may each build it, to the same effect)."""
        if self._authored is None:
            self._authored = (MeshProximity(self.points, self.triangles[:self.own_triangles]) if self.holes_closed
                              else self.proximity)
        return self._authored

    @property
    def patches(self) -> MeshProximity:
        """The patches alone that close the head's holes for its distance field (built once,
        when first asked)."""
        if self._patches is None:
            self._patches = MeshProximity(self.points, self.triangles[self.own_triangles:])
        return self._patches

    def _crop(self, region: np.ndarray, budget: MemoryBudget, name: str) -> None:
        i2w = vdb.grid_index_to_world(self.grid)
        self._w2i = np.linalg.inv(i2w)
        lo_g, hi_g = (np.array(v, dtype=np.int64) for v in self.grid.evalActiveVoxelBoundingBox())
        lo_r = np.floor((region[0] - CROP_MARGIN) / self.voxel_size).astype(np.int64)
        hi_r = np.ceil((region[1] + CROP_MARGIN) / self.voxel_size).astype(np.int64)
        lo, hi = np.maximum(lo_g, lo_r), np.minimum(hi_g, hi_r)
        shape = np.maximum(hi - lo + 1, 1)
        budget.check(f"the dense copy of {name}'s distance field ({' x '.join(str(int(s)) for s in shape)} voxels)",
                     float(np.prod(shape)) * 4.0, "check the units of the hair and the head")
        self._dense = np.full(tuple(int(s) for s in shape), self.band, dtype=np.float32)
        if np.all(hi >= lo):
            self.grid.copyToArray(self._dense, ijk=tuple(int(v) for v in lo))
        self._origin = lo

    def _trilinear(self, p: np.ndarray) -> np.ndarray:
        return vdb.sample_trilinear(self._dense, self._origin, self._w2i, p, outside=np.nan)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(P,) signed distance in mm (negative inside)."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        f = self._trilinear(p)
        # Trilinear values are exact inside the band; near its edge they blend with the
        # clamped background, and beyond it (or outside the crop) the exact distance is used.
        far = ~np.isfinite(f) | (np.abs(f) > self.near)
        if far.any():
            memo = self._remembered(p)
            d = memo[1][far] if memo is not None else self.proximity.query(p[far])[1]
            # the level set's sign holds beyond its band; only points off the crop need
            # :meth:`is_inside`'s (costly) winding number
            inside = f[far] < 0
            miss = ~np.isfinite(f[far])
            if miss.any():
                inside[miss] = self.is_inside(p[far][miss])
            f = f.copy()
            f[far] = np.where(inside, -d, d)
        return f

    def near_distance(self, points: np.ndarray) -> np.ndarray:
        """(P,) the level set's value, cheaply (no exact query): the signed distance (mm,
        negative inside) within the narrow band (|d| < :attr:`near` mm), beyond it only its
        sign holds; NaN outside the crop. For the many points that only need to know whether
        they are near the head or in it."""
        return self._trilinear(np.atleast_2d(np.asarray(points, dtype=np.float64)))

    @property
    def near(self) -> float:
        """mm: :meth:`near_distance` is a distance below this, and a sign beyond it."""
        return self.band - 1.5 * self.voxel_size

    def exact_distance(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P,) exact signed distance to the closed mesh (negative inside, by winding number)
        and the closest points: the final word on whether a point is in the head (the 1 mm
        field's zero level may stray from the mesh by a tenth of a millimetre)."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        c, d, _ = self.proximity.query(p)
        return np.where(self.proximity.is_inside(p), -d, d), c

    def is_inside(self, points: np.ndarray) -> np.ndarray:
        """(P,) bool, cheaply: the sign of the level set (correct deep inside too, where its
        value is clamped); outside the crop, the winding number."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        f = self._trilinear(p)
        out = f < 0
        # outside the crop: only a point within the head's bounds can be in it
        miss = np.flatnonzero(~np.isfinite(f))
        if len(miss):
            lo, hi = self.bounds
            miss = miss[np.all((p[miss] >= lo) & (p[miss] <= hi), axis=1)]
            out[miss] = self.proximity.is_inside(p[miss])
        return out

    def gradient(self, points: np.ndarray) -> np.ndarray:
        """(P, 3) unit gradient of the distance (pointing outwards), central differences."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        h = 0.5 * self.voxel_size
        offs = np.concatenate([np.eye(3) * h, -np.eye(3) * h])
        f = self.distance((p[:, None, :] + offs[None]).reshape(-1, 3)).reshape(len(p), 6)
        g = (f[:, :3] - f[:, 3:]) / (2 * h)
        n = np.linalg.norm(g, axis=1, keepdims=True)
        # Where the field is flat (a medial point), step away from the closest surface point.
        flat = n[:, 0] < 1e-6
        if flat.any():
            _, _, tri = self.proximity.query(p[flat])
            g[flat] = self.proximity.face_normals[tri]
            n[flat] = 1.0
        return g / n

    def outward(self, points: np.ndarray) -> np.ndarray:
        """(P, 3) unit directions away from the head: from the closest head point to the
        point (the gradient of the exact distance), for points anywhere."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        c, d, tri = self._closest(p)
        v = p - c
        inside = self.is_inside(p)
        v[inside] *= -1.0
        n = np.linalg.norm(v, axis=1, keepdims=True)
        on = n[:, 0] < 1e-9
        v[on] = self.proximity.face_normals[tri[on]]
        n[on] = 1.0
        return v / n

    def _key(self, p: np.ndarray) -> str:
        return cache.digest(p, f"{p.shape} {p.dtype}")

    def _closest(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``proximity.query(p)``, remembered for the last array of :data:`MEMO_POINTS` points or
        more: the curvature stage asks every sculpt vertex's closest head point for the
        outward direction, then (where the sculpt may hang off the head) for the distance, and
        the exact query is most of what both cost (the curvature stage of zoo107, 247k
        triangles: 1.26 → 1.00 s; zoo105 1.12 → 1.03 s; the same values)."""
        if len(p) < MEMO_POINTS:
            return self.proximity.query(p)
        key = self._key(p)
        if self._memo is None or self._memo[0] != key:
            self._memo = (key, self.proximity.query(p))
        return self._memo[1]

    def _remembered(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The remembered ``proximity.query(p)`` when ``p`` is the array last remembered."""
        if self._memo is None or len(p) < MEMO_POINTS or self._memo[0] != self._key(p):
            return None
        return self._memo[1]

    def surface_normal_near(self, points: np.ndarray) -> np.ndarray:
        """(P, 3) unit normal of the head vertex nearest each point (the paper's push direction)."""
        _, _, tri = self.proximity.query(points)
        corners = self.triangles[tri]
        p = np.atleast_2d(points)
        d = np.linalg.norm(self.points[corners] - p[:, None, :], axis=2)
        nearest = corners[np.arange(len(p)), np.argmin(d, axis=1)]
        return self.vertex_normals[nearest]
