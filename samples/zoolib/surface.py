"""The base surface a sculpt is built on, and its meshing.

A sculpt's main piece lies over a region of the smoothed head. Points of that region are
addressed by a *chart* c = (cx, cz) = ψ (sin φ, cos φ), ψ the polar angle from the crown
axis (+Y) and φ the azimuth from the face (+Z) towards +X: smooth at the crown, where a whorl
sits. The outer *base* (the shell's outer surface before its grooves) at c is

* on the head: (R(d) + H(c)) d, d the direction (ψ, φ), R the smoothed head's radius and H the
  height of the outer base above it (the gap under the hair plus its thickness);
* for hanging styles, below the line where the head is widest at that azimuth (ψ_w(φ)): a
  curtain that falls vertically from there, continuing the on-head surface with a continuous
  tangent, ψ − ψ_w(φ) radians of chart mapping to that many times |∂P/∂ψ| mm of drop.

The region is ψ ≤ ψ_end(φ) (a periodic function sampled per degree). It is meshed as a polar
grid, remeshed isotropically by pymeshlab in 3-D at a coarse edge length, and refined by
midpoint subdivision in the chart, every new vertex evaluated on the analytic surface, so the
mesh resolution changes nothing but how finely the same surface is sampled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .heads import Head, directions


def periodic(values_deg: np.ndarray):
    """Periodic linear interpolation of per-degree samples: f(φ radians)."""
    v = np.asarray(values_deg, dtype=np.float64)
    n = len(v)

    def f(phi: np.ndarray) -> np.ndarray:
        x = (np.degrees(np.asarray(phi)) + 180.0) % 360.0 * (n / 360.0)
        i = np.floor(x).astype(np.int64) % n
        t = x - np.floor(x)
        return (1 - t) * v[i] + t * v[(i + 1) % n]
    return f


def smooth_periodic(values: np.ndarray, sigma_deg: float) -> np.ndarray:
    """Gaussian smoothing of per-degree periodic samples."""
    from scipy.ndimage import gaussian_filter1d

    return gaussian_filter1d(np.asarray(values, dtype=np.float64), sigma_deg, mode="wrap")


PHI_DEG = np.arange(360) - 180.0  # the azimuths of per-degree samples
PHI = np.radians(PHI_DEG)


def chart_polar(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = np.atleast_2d(c)
    return np.hypot(c[:, 0], c[:, 1]), np.arctan2(c[:, 0], c[:, 1])


def chart_point(psi: np.ndarray, phi: np.ndarray) -> np.ndarray:
    return np.stack([psi * np.sin(phi), psi * np.cos(phi)], axis=-1)


@dataclass(eq=False)
class BaseSurface:
    """The outer base of a sculpt's main piece (see the module docstring).

    Attributes
    ----------
    head : the head it is modelled on.
    height : callable c -> (n,) H in mm (gap + thickness, less any parting crease).
    psi_end : (360,) the region's boundary per degree of azimuth.
    hang : whether the back and sides hang as a curtain below the widest line.
    curtain_floor : (360,) lowest y (mm) the curtain may reach per azimuth (shoulders).
    """

    head: Head
    height: object
    psi_end: np.ndarray
    hang: bool = False
    curtain_floor: np.ndarray | None = None
    _psi_w: np.ndarray = field(init=False, repr=False)
    _k_w: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.end = periodic(self.psi_end)
        # the widest line: per azimuth, the polar angle of the largest horizontal radius of
        # the on-head base (computed with the height at the crown: H varies slowly)
        psi = np.linspace(0.6, 2.4, 361)
        P, F = np.meshgrid(psi, PHI, indexing="ij")
        d = directions(P, F).reshape(-1, 3)
        c = chart_point(P.ravel(), F.ravel())
        r = (self.head.radial(d) + self.height(c)).reshape(P.shape)
        rho = r * np.sin(P)
        j = np.argmax(rho, axis=0)
        psi_w = smooth_periodic(psi[j], 6.0)
        self._psi_w = psi_w
        self.widest = periodic(psi_w)
        dp = 1e-4
        cw = chart_point(psi_w, PHI)
        a = self._on_head(chart_point(psi_w - dp, PHI))
        b = self._on_head(cw)
        self._k_w = np.linalg.norm(b - a, axis=1) / dp
        self._top = b

    # ------------------------------------------------------------------ evaluation
    def _on_head(self, c: np.ndarray) -> np.ndarray:
        psi, phi = chart_polar(c)
        d = directions(psi, phi)
        return (self.head.radial(d) + self.height(c))[:, None] * d

    def drop(self, c: np.ndarray) -> np.ndarray:
        """(n,) mm below the widest line (0 on the head)."""
        if not self.hang:
            return np.zeros(len(np.atleast_2d(c)))
        psi, phi = chart_polar(c)
        k = periodic(self._k_w)(phi)
        return np.maximum(psi - self.widest(phi), 0.0) * k

    def __call__(self, c: np.ndarray) -> np.ndarray:
        """(n, 3) base points (mm, canonical frame) at chart points (n, 2)."""
        c = np.atleast_2d(np.asarray(c, dtype=np.float64))
        out = self._on_head(c)
        if not self.hang:
            return out
        psi, phi = chart_polar(c)
        below = psi > self.widest(phi)
        if below.any():
            pw = self.widest(phi[below])
            top = self._on_head(chart_point(pw, phi[below]))
            # the height is read at the hanging point itself (a hem thickens there)
            h_top = self.height(chart_point(pw, phi[below]))
            h_here = self.height(c[below])
            horiz = np.stack([np.sin(phi[below]), np.zeros(below.sum()), np.cos(phi[below])], axis=1)
            drop = self.drop(c[below])
            p = top + (h_here - h_top)[:, None] * horiz
            p[:, 1] -= drop
            out[below] = p
        return out

    def frame(self, c: np.ndarray, eps: float = 2e-4) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Points, unit normals (away from the head) and the chart derivatives ∂P/∂cx, ∂P/∂cz."""
        c = np.atleast_2d(np.asarray(c, dtype=np.float64))
        ex, ez = np.array([eps, 0.0]), np.array([0.0, eps])
        p = self(c)
        dx = (self(c + ex) - self(c - ex)) / (2 * eps)
        dz = (self(c + ez) - self(c - ez)) / (2 * eps)
        n = np.cross(dz, dx)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        # away from the head: the same side as the radial direction (or horizontal outward)
        out_dir = p.copy()
        out_dir[:, 1] *= 0.3
        flip = (n * out_dir).sum(axis=1) < 0
        n[flip] *= -1
        return p, n, dx, dz

    def outward_tangent(self, c: np.ndarray, n: np.ndarray) -> np.ndarray:
        """(n, 3) unit tangents pointing out of the region (for boundary points): the chart
        gradient of :meth:`region_value` carried to the surface."""
        c = np.atleast_2d(c)
        e = 1e-4
        gx = (self.region_value(c + [e, 0.0]) - self.region_value(c - [e, 0.0])) / (2 * e)
        gz = (self.region_value(c + [0.0, e]) - self.region_value(c - [0.0, e])) / (2 * e)
        g = np.stack([gx, gz], axis=1)
        g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)
        step = 1e-3
        t = self(c + step * g) - self(c - step * g)
        t -= (t * n).sum(axis=1, keepdims=True) * n
        return t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)

    def region_value(self, c: np.ndarray) -> np.ndarray:
        """(n,) chart distance-like value, negative inside the region, 0 on its boundary."""
        psi, phi = chart_polar(c)
        return psi - self.end(phi)

    def inside(self, c: np.ndarray) -> np.ndarray:
        return self.region_value(c) <= 0.0

    def initial_mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """A first chart mesh of the region, any shape of triangle (it is remeshed)."""
        return polar_grid(self.psi_end)


@dataclass(eq=False)
class BandSurface(BaseSurface):
    """A base surface over a band of the chart: φ from ``phi_a`` to ``phi_b`` (either order),
    ψ between ``psi_lo(φ)`` and ``psi_hi(φ)`` (callables); a lobe lying on the head or on
    the main piece (a fringe)."""

    phi_a: float = 0.0
    phi_b: float = 1.0
    psi_lo: object = None
    psi_hi: object = None

    def _tau(self, phi: np.ndarray) -> np.ndarray:
        """0 at ``phi_a`` to 1 at ``phi_b`` (the band's length coordinate)."""
        d = np.angle(np.exp(1j * (phi - self.phi_a)))
        return d / (self.phi_b - self.phi_a)

    def region_value(self, c: np.ndarray) -> np.ndarray:
        psi, phi = chart_polar(c)
        tau = self._tau(phi)
        span = abs(self.phi_b - self.phi_a)
        return np.max(np.stack([self.psi_lo(phi) - psi, psi - self.psi_hi(phi), -tau * span,
                                (tau - 1.0) * span]), axis=0)

    def initial_mesh(self) -> tuple[np.ndarray, np.ndarray]:
        n_t, n_p = 120, 40
        tau = np.linspace(0.0, 1.0, n_t)
        phi = self.phi_a + tau * (self.phi_b - self.phi_a)
        lo, hi = self.psi_lo(phi), self.psi_hi(phi)
        P = lo[None, :] + np.linspace(0.0, 1.0, n_p)[:, None] * (hi - lo)[None, :]
        c = chart_point(P.ravel(), np.broadcast_to(phi, P.shape).ravel())
        g = np.arange(n_p * n_t).reshape(n_p, n_t)
        a, b, d, e = g[:-1, :-1].ravel(), g[:-1, 1:].ravel(), g[1:, 1:].ravel(), g[1:, :-1].ravel()
        tris = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, e], 1)])
        p = self(c)
        n = np.cross(p[tris[:, 1]] - p[tris[:, 0]], p[tris[:, 2]] - p[tris[:, 0]]).sum(axis=0)
        if n @ p.mean(axis=0) < 0:
            tris = tris[:, ::-1].copy()
        return c, tris


# --------------------------------------------------------------------------- meshing
def polar_grid(psi_end: np.ndarray, rings: int = 90) -> tuple[np.ndarray, np.ndarray]:
    """An initial chart mesh of ψ ≤ ψ_end(φ): rings at fractions of ψ_end, 360 azimuths, a
    fan at the crown. Returns chart points (V, 2) and triangles (T, 3), counter-clockwise
    seen from outside."""
    end = periodic(psi_end)
    tau = np.linspace(0.0, 1.0, rings + 1)[1:]
    nphi = 360
    phi = np.radians(np.arange(nphi) - 180.0 + 0.5)
    T, F = np.meshgrid(tau, phi, indexing="ij")
    pts = chart_point((T * end(F)).ravel(), F.ravel())
    pts = np.concatenate([[[0.0, 0.0]], pts])
    idx = 1 + np.arange(rings * nphi).reshape(rings, nphi)
    tris = []
    nxt = np.roll(idx, -1, axis=1)
    tris.append(np.stack([np.zeros(nphi, dtype=np.int64), idx[0], nxt[0]], axis=1))
    a, b, c, d = idx[:-1], nxt[:-1], nxt[1:], idx[1:]
    tris.append(np.stack([a.ravel(), d.ravel(), c.ravel()], axis=1))
    tris.append(np.stack([a.ravel(), c.ravel(), b.ravel()], axis=1))
    return pts, np.concatenate(tris)


def remesh(points3d: np.ndarray, triangles: np.ndarray, chart: np.ndarray, edge: float,
           iterations: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Isotropic remeshing in 3-D (pymeshlab) at ``edge`` mm; returns the new mesh's chart
    points (from the closest point on the input mesh) and triangles."""
    import igl
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(np.ascontiguousarray(points3d), np.ascontiguousarray(triangles, dtype=np.int32)))
    ms.meshing_isotropic_explicit_remeshing(targetlen=pymeshlab.PureValue(edge), iterations=iterations,
                                            featuredeg=180.0, checksurfdist=False)
    m = ms.current_mesh()
    v = np.asarray(m.vertex_matrix(), dtype=np.float64)
    f = np.asarray(m.face_matrix(), dtype=np.int64)
    tree = igl.AABB()
    V = np.ascontiguousarray(points3d, dtype=np.float64)
    F = np.ascontiguousarray(triangles, dtype=np.int64)
    tree.init(V, F)
    _, tri, closest = tree.squared_distance(V, F, v)
    bary = igl.barycentric_coordinates(closest, V[F[tri, 0]], V[F[tri, 1]], V[F[tri, 2]])
    new_chart = (bary[:, :, None] * chart[F[tri]]).sum(axis=1)
    return new_chart, _orient_like(f, v, points3d, triangles)


def _orient_like(f: np.ndarray, v: np.ndarray, ref_v: np.ndarray, ref_f: np.ndarray) -> np.ndarray:
    """Keep pymeshlab's winding consistent with the input's (it normally is)."""
    def area_vec(pts, tris):
        p = pts[tris]
        return np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]).sum(axis=0)
    return f if area_vec(v, f) @ area_vec(ref_v, ref_f) >= 0 else f[:, ::-1].copy()


def _edge_midpoints(chart: np.ndarray, tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The midpoints of the unique edges, and (3, T) the index each triangle's edges (0,1),
    (1,2), (2,0) get when the midpoints are appended after the ``chart`` points."""
    n = len(chart)
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    key = np.sort(e, axis=1)
    uniq, inv = np.unique(key[:, 0] * n + key[:, 1], return_inverse=True)
    return 0.5 * (chart[uniq // n] + chart[uniq % n]), n + inv.reshape(3, -1)


def subdivide(chart: np.ndarray, tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One midpoint subdivision (1 → 4) in chart coordinates."""
    mids, m = _edge_midpoints(chart, tris)
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    m01, m12, m20 = m[0], m[1], m[2]
    new = np.concatenate([np.stack([a, m01, m20], 1), np.stack([m01, b, m12], 1),
                          np.stack([m20, m12, c], 1), np.stack([m01, m12, m20], 1)])
    return np.concatenate([chart, mids]), new


def split_to_quads(chart: np.ndarray, tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every triangle into three quads (edge midpoints and centroid): an all-quad mesh, as a
    sculpting tool's subdivision makes."""
    mids, m = _edge_midpoints(chart, tris)
    cent = chart[tris].mean(axis=1)
    g = len(chart) + len(mids) + np.arange(len(tris))
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    m01, m12, m20 = m[0], m[1], m[2]
    quads = np.concatenate([np.stack([a, m01, g, m20], 1), np.stack([b, m12, g, m01], 1),
                            np.stack([c, m20, g, m12], 1)])
    return np.concatenate([chart, mids, cent]), quads


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """Boundary loops of a polygon mesh (rows of equal size), vertex order as the faces
    traverse their boundary edges."""
    k = faces.shape[1]
    e = np.concatenate([faces[:, [i, (i + 1) % k]] for i in range(k)])
    n = int(faces.max()) + 1
    key = np.minimum(e[:, 0], e[:, 1]) * n + np.maximum(e[:, 0], e[:, 1])
    uniq, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    b = e[cnt[inv] == 1]
    nxt = dict(zip(b[:, 0].tolist(), b[:, 1].tolist()))
    loops, seen = [], set()
    for start in sorted(nxt):
        if start in seen:
            continue
        loop = [start]
        seen.add(start)
        cur = nxt[start]
        while cur != start and cur not in seen:
            loop.append(cur)
            seen.add(cur)
            cur = nxt.get(cur, start)
        loops.append(np.array(loop, dtype=np.int64))
    return loops


def mean_edge(points: np.ndarray, faces: np.ndarray) -> float:
    k = faces.shape[1]
    e = np.concatenate([faces[:, [i, (i + 1) % k]] for i in range(k)])
    return float(np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1).mean())


def jitter_tangential(chart: np.ndarray, faces: np.ndarray, fixed: np.ndarray, amount: float,
                      rng: np.random.Generator) -> np.ndarray:
    """Move every vertex but the ``fixed`` ones by up to ``amount`` of its mean incident edge
    (in the chart), making the triangulation uneven without changing the surface."""
    k = faces.shape[1]
    e = np.concatenate([faces[:, [i, (i + 1) % k]] for i in range(k)])
    length = np.linalg.norm(chart[e[:, 0]] - chart[e[:, 1]], axis=1)
    s = np.bincount(e[:, 0], weights=length, minlength=len(chart)) / np.maximum(
        np.bincount(e[:, 0], minlength=len(chart)), 1)
    out = chart + rng.uniform(-amount, amount, size=chart.shape) * s[:, None]
    out[fixed] = chart[fixed]
    return out


def mesh_chart(surface: BaseSurface, target_edge: float, *, coarse_edge: float = 3.0,
               rng: np.random.Generator, uneven: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Chart points and triangles of the region at about ``target_edge`` mm."""
    chart0, tris0 = surface.initial_mesh()
    levels = max(0, int(round(math.log2(max(coarse_edge / target_edge, 1.0)))))
    start_edge = target_edge * 2 ** levels
    chart, tris = remesh(surface(chart0), tris0, chart0, start_edge)
    for _ in range(levels):
        chart, tris = subdivide(chart, tris)
    if uneven:
        fixed = np.zeros(len(chart), dtype=bool)
        for loop in boundary_loops(tris):
            fixed[loop] = True
        chart = jitter_tangential(chart, tris, fixed, 0.3, rng)
    return chart, tris
