"""Heads for the sculpt zoo, all in one canonical frame, with the scalp from one rule.

Canonical frame: millimetres, +Y up, the face towards +Z, the origin at the *cranium centre*
(the least-squares sphere through the head's vertices more than 40 mm above the eye line).

Real size: every head is scaled so that the crown lies ``EYE_TO_CROWN`` = 120 mm above the eye
line (an adult's, within a few mm); the eye line of each source mesh is a landmark read off it
once (``eye_y`` below, in the file's units).

Scalp rule (the same for every head): a face is scalp when its centroid lies above the
hairline, ``hairline_height(azimuth)`` mm above the eye line, and more than 0.6 of the cranium
radius from the cranium centre. The azimuth is measured about the vertical axis through the
cranium centre from the face (+Z, 0°) towards +X. The hairline is 70 mm above the eye line at
the forehead, 55 mm at the temples (±35°), 30 mm above the ears (±90°), −15 mm behind them
(±125°) and −50 mm at the nape (180°), interpolated periodically and smoothly.

Sculpts are modelled on a *smoothed* head: the radial distance from the cranium centre to the
head, dilated by the largest value within 8° and averaged over 8° (so it stays outside the
head, ears included); the stage gets the original head.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage
from scipy.interpolate import CubicSpline
from scipy.spatial import cKDTree

EYE_TO_CROWN = 120.0   # mm
CRANIUM_FIT_ABOVE_EYES = 40.0  # mm

#: name: (OBJ under ../shared/data, mm per file unit, eye line y in file units, licence note)
REAL_HEADS = {
    "makehuman": ("makehuman/head_crop.obj", 100.0, 7.28, "MakeHuman base mesh, CC0"),
    "ict": ("ict/head_face_and_neck.obj", 10.0, 0.0, "ICT-FaceKit, MIT"),
    "valid_white_f1": ("valid/White_F_1_head_crop.obj", 1000.0, 1.595, "VALID avatars, MIT"),
    "valid_black_f2": ("valid/Black_F_2_head_crop.obj", 1000.0, 1.595, "VALID avatars, MIT"),
    "leeperrysmith": ("leeperrysmith/head.obj", 1.0, 1.62, "Lee Perry-Smith head scan, CC BY 3.0"),
}
HEAD_NAMES = ("procedural",) + tuple(REAL_HEADS)

_HAIRLINE_DEG = np.array([0.0, 35.0, 90.0, 115.0, 140.0, 180.0])
_HAIRLINE_MM = np.array([70.0, 55.0, 35.0, 25.0, -15.0, -50.0])


def hairline_height(azimuth: np.ndarray) -> np.ndarray:
    """Height of the hairline above the eye line (mm) at ``azimuth`` (radians, any range)."""
    a = np.degrees(np.abs(np.angle(np.exp(1j * np.asarray(azimuth, dtype=np.float64)))))
    # symmetric, periodic: a clamped cubic on [0, 180] with zero slope at both ends
    spline = CubicSpline(_HAIRLINE_DEG, _HAIRLINE_MM, bc_type=((1, 0.0), (1, 0.0)))
    return spline(a)


def read_obj(path: Path) -> tuple[np.ndarray, list[list[int]]]:
    """Vertices and polygons (0-based) of an OBJ file; groups, normals and UVs are ignored."""
    verts, faces = [], []
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.startswith("v "):
                verts.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f "):
                idx = [int(tok.split("/")[0]) for tok in line.split()[1:]]
                faces.append([i - 1 if i > 0 else len(verts) + i for i in idx])
    return np.array(verts, dtype=np.float64), faces


def fan_triangles(faces: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    """Fan triangulation of polygons: (M, 3) triangles and (M,) source polygon of each."""
    tris, owner = [], []
    for k, f in enumerate(faces):
        for j in range(1, len(f) - 1):
            tris.append((f[0], f[j], f[j + 1]))
            owner.append(k)
    return np.array(tris, dtype=np.int64), np.array(owner, dtype=np.int64)


@dataclass(eq=False)
class Head:
    """A head in the canonical frame.

    Attributes
    ----------
    name : key of :data:`HEAD_NAMES`.
    points : (N, 3) mm, canonical frame.
    faces : polygons as given by the source (lists of vertex indices).
    triangles, tri_face : fan triangulation and the polygon of each triangle.
    scalp : (len(faces),) bool, from the scalp rule.
    eye_y : height of the eye line in the canonical frame (mm).
    radius : radius of the fitted cranium sphere (mm).
    radial : the smoothed radial function the sculpts are modelled on.
    """

    name: str
    points: np.ndarray
    faces: list[list[int]]
    triangles: np.ndarray
    tri_face: np.ndarray
    scalp: np.ndarray
    eye_y: float
    radius: float
    radial: "RadialField"

    def face_centroids(self) -> np.ndarray:
        return np.array([self.points[f].mean(axis=0) for f in self.faces])


def _fit_sphere(p: np.ndarray) -> tuple[np.ndarray, float]:
    # |p|² = 2 c·p + (r² − |c|²): linear least squares in (c, k)
    A = np.column_stack([2 * p, np.ones(len(p))])
    b = (p * p).sum(axis=1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    c = sol[:3]
    return c, float(math.sqrt(sol[3] + c @ c))


def procedural_source() -> tuple[np.ndarray, list[list[int]], float]:
    """A closed procedural head (mm, and the eye line's y): an ellipsoid cranium (76 × 95 × 98
    mm semi-axes) whose lower half lengthens into a face and jaw that narrow towards the chin,
    as a subdivided icosahedron."""
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=5, radius=1.0)
    d = np.asarray(s.vertices)
    below = np.clip(-d[:, 1], 0.0, 1.0)
    x = d[:, 0] * 76.0 * (1.0 - 0.22 * below ** 2)
    y = d[:, 1] * 95.0 * (1.0 + 0.4 * below)
    z = d[:, 2] * 98.0 * (1.0 - 0.15 * below ** 2) + 12.0 * below
    return np.stack([x, y, z], axis=1), [list(map(int, f)) for f in s.faces], -25.0


def load_head(name: str, data_dir: Path | None) -> Head:
    """The head ``name`` in the canonical frame (real heads are read from ``data_dir``)."""
    if name == "procedural":
        src, faces, eye = procedural_source()
        mm = 1.0
    else:
        if data_dir is None:
            raise FileNotFoundError("real heads need the shared data directory (../shared/data)")
        rel, mm, eye, _ = REAL_HEADS[name]
        src, faces = read_obj(Path(data_dir) / rel)
    p = src * mm
    eye_mm = eye * mm
    scale = EYE_TO_CROWN / (p[:, 1].max() - eye_mm)
    p = np.stack([p[:, 0] - 0.5 * (p[:, 0].max() + p[:, 0].min()), p[:, 1] - eye_mm, p[:, 2]], axis=1) * scale
    centre, radius = _fit_sphere(p[p[:, 1] > CRANIUM_FIT_ABOVE_EYES])
    centre[0] = 0.0  # the heads are symmetric: keep the mid-plane at x = 0
    p = p - centre
    eye_y = -float(centre[1])
    tris, tri_face = fan_triangles(faces)
    head = Head(name, p, faces, tris, tri_face, np.zeros(len(faces), dtype=bool), eye_y, radius,
                RadialField.from_mesh(p, tris))
    head.scalp = scalp_rule(head)
    return head


def scalp_rule(head: Head) -> np.ndarray:
    """(len(faces),) bool: the scalp by the module's rule."""
    c = head.face_centroids()
    az = np.arctan2(c[:, 0], c[:, 2])
    above = c[:, 1] - head.eye_y >= hairline_height(az)
    far = np.linalg.norm(c, axis=1) > 0.6 * head.radius
    return above & far


# --------------------------------------------------------------------------- radial function
def directions(psi: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Unit vectors at polar angle ``psi`` from +Y and azimuth ``phi`` from +Z towards +X."""
    s = np.sin(psi)
    return np.stack([s * np.sin(phi), np.cos(psi), s * np.cos(phi)], axis=-1)


class RadialField:
    """Smooth radial distance from the cranium centre to the smoothed head, for any direction.

    Stored on two grids, each evaluated by cubic B-splines so that the base surfaces built on
    it are smooth to second order: a polar cap chart (the x and z of the direction) over the
    top, and a (polar angle, azimuth) grid below; they are blended between 50° and 60° from
    the top.
    """

    STEP_DEG = 1.5
    CAP = 0.9  # |x|, |z| extent of the cap chart (sin 64°)
    CAP_STEP = 0.015

    def __init__(self, dirs: np.ndarray, r: np.ndarray) -> None:
        tree = cKDTree(dirs)
        self._tree, self._dirs, self._r = tree, dirs, r
        self._dilated = self._kernel(dirs, math.radians(8.0), "max")
        # the (psi, phi) grid and the cap grid, smoothed from the dilated samples
        step = math.radians(self.STEP_DEG)
        self._psi = np.arange(0.0, math.pi + 1e-9, step)
        self._phi = np.arange(-math.pi, math.pi, step)
        P, F = np.meshgrid(self._psi, self._phi, indexing="ij")
        self._grid = self._smooth(directions(P, F).reshape(-1, 3)).reshape(P.shape)
        self._u = np.arange(-self.CAP, self.CAP + 1e-9, self.CAP_STEP)
        U, W = np.meshgrid(self._u, self._u, indexing="ij")
        y = np.sqrt(np.clip(1.0 - U ** 2 - W ** 2, 0.0, 1.0))
        self._cap = self._smooth(np.stack([U, y, W], axis=-1).reshape(-1, 3)).reshape(U.shape)
        self._grid_c = ndimage.spline_filter(self._grid, order=3, mode="grid-wrap")
        self._cap_c = ndimage.spline_filter(self._cap, order=3, mode="nearest")

    @classmethod
    def from_mesh(cls, points: np.ndarray, triangles: np.ndarray) -> "RadialField":
        """Cast rays from the origin over a 1.5° Fibonacci set of directions; rays that leave
        through a hole (neck, eyes) take the value of their neighbours."""
        import igl

        n = 18000
        k = np.arange(n) + 0.5
        psi = np.arccos(1 - 2 * k / n)
        phi = math.pi * (1 + 5 ** 0.5) * k
        d = directions(psi, phi)
        tree = igl.AABB()
        V = np.ascontiguousarray(points, dtype=np.float64)
        F = np.ascontiguousarray(triangles, dtype=np.int64)
        tree.init(V, F)
        _, t, _ = tree.intersect_ray_first(V, F, np.zeros_like(d), d * 1000.0)
        r = np.asarray(t, dtype=np.float64) * 1000.0
        hit = np.isfinite(r) & (r > 1.0) & (r < 1000.0)
        if not hit.all():
            near = cKDTree(d[hit]).query(d[~hit], k=6)[1]
            r[~hit] = r[hit][near].max(axis=1)
        return cls(d, r)

    def _kernel(self, q: np.ndarray, angle: float, how: str, values: np.ndarray | None = None) -> np.ndarray:
        vals = self._r if values is None else values
        chord = 2 * math.sin(angle / 2)
        pairs = cKDTree(q).sparse_distance_matrix(self._tree, chord, output_type="coo_matrix")
        i, j = pairs.row, pairs.col
        if how == "max":
            out = np.full(len(q), -np.inf)
            np.maximum.at(out, i, vals[j])
            return out
        cos = 1.0 - 0.5 * pairs.data ** 2
        w = np.exp(-(1.0 - cos) / (1.0 - math.cos(angle / 2)))
        return np.bincount(i, weights=w * vals[j], minlength=len(q)) / np.bincount(i, weights=w, minlength=len(q))

    def _smooth(self, q: np.ndarray) -> np.ndarray:
        return self._kernel(q, math.radians(16.0), "mean", self._dilated)

    def __call__(self, d: np.ndarray) -> np.ndarray:
        """(P,) smoothed radius (mm) along unit directions (P, 3)."""
        d = np.atleast_2d(d)
        psi = np.arccos(np.clip(d[:, 1], -1.0, 1.0))
        phi = np.arctan2(d[:, 0], d[:, 2])
        step = math.radians(self.STEP_DEG)
        gi = np.stack([psi / step, (phi + math.pi) / step])
        low = ndimage.map_coordinates(self._grid_c, gi, order=3, mode="grid-wrap", prefilter=False)
        ci = np.stack([(d[:, 0] + self.CAP) / self.CAP_STEP, (d[:, 2] + self.CAP) / self.CAP_STEP])
        cap = ndimage.map_coordinates(self._cap_c, ci, order=3, mode="nearest", prefilter=False)
        t = np.clip((np.degrees(psi) - 50.0) / 10.0, 0.0, 1.0)
        w = t * t * (3 - 2 * t)  # 0 on the cap, 1 below 60°
        return (1 - w) * cap + w * low
