"""From strands to a sculpted mesh: groove profiles, shells, hems, a ponytail tube.

Grooves. Every strand's centre line (after its waves) is sampled every 0.5 mm with a depth D
and a half-width W (both varying along it; D fades where the groove emerges, ends, is
interrupted or reaches a soft hairline). The outer surface is the base plus h(x) along the
base normal, with

    h(x) = −D₁ · cos²(π u / 2) for u < 1, else 0,    u = d₁ / min(W₁, ((d₁ + d₂) / 2) / s₂)

d₁, d₂ the distances to the nearest and second-nearest strands, D₁, W₁ the nearest one's depth
and half-width there and s₂ = min(1, D₂ / 0.5 mm): a groove fills its strand's cell and its
crests lie where two cells meet (they are rounded: the profile has zero slope at u = 1).

Shells. A closed sculpt is the grooved outer surface, an inner surface ``thickness`` mm
under the base (``gap`` mm over the smoothed head) and a hem that joins them along the
boundary: a half-circle of the two surfaces' distance. How the grooves meet the hem is the
``hem`` feature: ``fold`` (they run into the fold at full depth and die out half way round,
no cap), ``curl`` (the hair thickens towards the hem, which curls under with the grooves
going on round its outside) and ``fade`` (the grooves fade out over the last 15–30 mm, a soft
hairline). An open sculpt is the outer surface alone (``curl`` then curls the sheet under
by 220°).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .surface import BaseSurface, boundary_loops, chart_polar

SAMPLE = 0.5  # mm between groove samples


def bump(u: np.ndarray) -> np.ndarray:
    return np.where(u < 1.0, np.cos(0.5 * math.pi * np.clip(u, 0.0, 1.0)) ** 2, 0.0)


def smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3 - 2 * t)


@dataclass
class Groove:
    """One strand's groove: samples on the base surface, 0.5 mm apart, root end first.

    chart : (K, 2) or None (tube grooves have no chart); base : (K, 3) centre line on the base;
    normal : (K, 3); depth, half_width : (K,) mm; s : (K,) arc length (mm).
    """

    base: np.ndarray
    normal: np.ndarray
    depth: np.ndarray
    half_width: np.ndarray
    s: np.ndarray
    chart: np.ndarray | None = None
    piece: str = "main"
    layer: int = 0
    start: str = "source"
    stop: str = "hem"
    hem_tail: np.ndarray | None = None  # (J, 3) continuation round the hem (outer surface)
    hem_depth: np.ndarray | None = None  # (J,) depth there
    hem_normal: np.ndarray | None = None


@dataclass
class GrooveStyle:
    """Per-shot groove parameters (mm)."""

    depth: tuple[float, float] = (1.0, 3.0)
    half_width: tuple[float, float] = (3.0, 6.0)
    along_variation: float = 0.25
    wave_amplitude: float = 0.0
    wave_length: float = 50.0
    interrupted: bool = False
    merge: bool = False
    hem: str = "fold"
    fade_length: float = 20.0


def resample_chart(surface: BaseSurface, chart: np.ndarray, step: float = SAMPLE) -> tuple[np.ndarray, np.ndarray]:
    """Chart polyline resampled at ``step`` mm of 3-D arc length; returns chart and arc length."""
    p = surface(chart)
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    keep = np.concatenate([[True], seg > 1e-9])
    s, chart = s[keep], chart[keep]
    t = np.arange(0.0, s[-1] + 1e-9, step)
    return np.stack([np.interp(t, s, chart[:, 0]), np.interp(t, s, chart[:, 1])], axis=1), t


def wave(surface: BaseSurface, chart: np.ndarray, s: np.ndarray, sigma0: float, amplitude: float,
         wave_length: float, phase: float) -> np.ndarray:
    """Chart points displaced sideways (in the surface) by amplitude·sin(2π σ/λ + phase),
    σ = sigma0 + s (the distance from the source, so neighbours wave in phase)."""
    if amplitude <= 0 or len(chart) < 3:
        return chart
    p, n, dx, dz = surface.frame(chart)
    t = np.gradient(p, axis=0)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    b = np.cross(n, t)
    # the wave starts gently at the root
    o = amplitude * np.sin(2 * math.pi * (sigma0 + s) / wave_length + phase) * smoothstep(s / 10.0)
    delta3 = b * o[:, None]
    J = np.stack([dx, dz], axis=2)  # (K, 3, 2)
    return chart + _solve(J, delta3)


def _solve(J: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Least-squares chart steps: (JᵀJ)⁻¹ Jᵀ d per point."""
    JtJ = np.einsum("kia,kib->kab", J, J)
    Jtd = np.einsum("kia,ki->ka", J, d)
    return np.linalg.solve(JtJ, Jtd[..., None])[..., 0]


def depth_profile(s: np.ndarray, base_depth: float, base_w: float, style: GrooveStyle, start: str, stop: str,
                  rng: np.random.Generator, boundary_dist: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Depth and half-width along a groove (mm)."""
    L = s[-1] if len(s) else 0.0
    ph1, ph2 = rng.uniform(0, 2 * math.pi, 2)
    lam1, lam2 = rng.uniform(40.0, 90.0, 2)
    var = style.along_variation
    D = base_depth * (1.0 + var * np.sin(2 * math.pi * s / lam1 + ph1))
    W = base_w * (1.0 + 0.5 * var * np.sin(2 * math.pi * s / lam2 + ph2))
    rise = {"source": 4.0, "hairline": 4.0, "emerge": rng.uniform(8.0, 15.0)}.get(start, 6.0)
    D = D * smoothstep(s / rise)
    if stop == "converge" and not style.merge:
        D = D * smoothstep((L - s) / 10.0)
    elif stop in ("tie", "length"):
        D = D * smoothstep((L - s) / 6.0)
    if style.interrupted:
        pos = rng.uniform(15.0, 40.0)
        while pos < L - 10.0:
            gap = rng.uniform(6.0, 15.0)
            lo, hi = pos, pos + gap
            # the groove fades out over 4 mm, stays filled for the gap, and comes back
            out = smoothstep((s - lo) / 4.0) * smoothstep((hi + 4.0 - s) / 4.0)
            D = D * (1.0 - out)
            pos = hi + rng.uniform(35.0, 90.0)
    if style.hem == "fade" and boundary_dist is not None:
        D = D * smoothstep(boundary_dist / style.fade_length)
    return D, W


@dataclass
class GrooveSet:
    """All grooves of a sculpt, and a KD-tree over their samples for profile queries."""

    grooves: list[Groove]
    tree: cKDTree = field(init=False)
    owner: np.ndarray = field(init=False)
    depth: np.ndarray = field(init=False)
    half_width: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        pts = [g.base for g in self.grooves]
        self.owner = np.concatenate([np.full(len(g.base), i) for i, g in enumerate(self.grooves)]) if pts else np.zeros(0, int)
        self.depth = np.concatenate([g.depth for g in self.grooves]) if pts else np.zeros(0)
        self.half_width = np.concatenate([g.half_width for g in self.grooves]) if pts else np.zeros(0)
        self.tree = cKDTree(np.concatenate(pts) if pts else np.zeros((0, 3)))
        self.max_w = float(self.half_width.max()) if len(self.half_width) else 0.0

    def profile(self, p: np.ndarray, k: int = 24, pieces: set[str] | None = None) -> np.ndarray:
        """(P,) height h of the grooved surface above the base at base points p (see the module
        docstring)."""
        h = np.zeros(len(p))
        if len(self.owner) == 0:
            return h
        for lo in range(0, len(p), 200000):
            q = p[lo:lo + 200000]
            d, i = self.tree.query(q, k=k, distance_upper_bound=2.2 * self.max_w)
            valid = np.isfinite(d)
            i = np.where(valid, i, 0)
            own = np.where(valid, self.owner[i], -1)
            d1, o1, i1 = d[:, 0], own[:, 0], i[:, 0]
            other = (own != o1[:, None]) & valid
            has2 = other.any(axis=1)
            j2 = np.argmax(other, axis=1)
            d2 = np.where(has2, d[np.arange(len(q)), j2], np.inf)
            D2 = np.where(has2, self.depth[i[np.arange(len(q)), j2]], 0.0)
            D1 = np.where(valid[:, 0], self.depth[i1], 0.0)
            W1 = np.where(valid[:, 0], self.half_width[i1], 1.0)
            s2 = np.clip(D2 / 0.5, 1e-3, 1.0)
            limit = np.minimum(W1, 0.5 * (d1 + d2) / s2)
            u = np.where(valid[:, 0], d1 / np.maximum(limit, 1e-6), 2.0)
            h[lo:lo + 200000] = -D1 * bump(u)
        return h


def build_grooves(surface: BaseSurface, strands, style: GrooveStyle, rng: np.random.Generator,
                  boundary_distance) -> list[Groove]:
    """Grooves of the main piece's strands."""
    out = []
    for st in strands:
        chart, s = resample_chart(surface, st.chart)
        if len(chart) < 4:
            continue
        if style.wave_amplitude > 0:
            chart = wave(surface, chart, s, st.sigma0, style.wave_amplitude, style.wave_length, 0.0)
            chart, s = resample_chart(surface, chart)
            inside = surface.inside(chart)
            if not inside.all():  # a wave that swings out over the boundary is cut there
                cut = int(np.argmin(inside))
                chart, s = chart[:max(cut, 4)], s[:max(cut, 4)]
        p, n, _, _ = surface.frame(chart)
        bd = boundary_distance(chart)
        D, W = depth_profile(s, rng.uniform(*style.depth), rng.uniform(*style.half_width), style,
                             st.start, st.stop, rng, bd)
        D = np.minimum(D, 0.9 * W)
        out.append(Groove(p, n, D, W, s, chart, st.piece, st.layer, st.start, st.stop))
    return out


# --------------------------------------------------------------------------- shells
@dataclass
class Piece:
    """Part of the sculpt mesh: points and faces (an (F, k) array per face size)."""

    name: str
    points: np.ndarray
    faces: list[np.ndarray]
    normals: np.ndarray
    closed: bool
    layer: int = 0


def hem_amplitude(theta: np.ndarray, hem: str) -> np.ndarray:
    """How much of a groove's depth goes on round the hem at angle θ (0 outer side, π inner)."""
    if hem == "curl":
        return 1.0 - smoothstep((theta - 0.7 * math.pi) / (0.25 * math.pi))
    if hem == "fold":
        return 1.0 - smoothstep((theta - 0.1 * math.pi) / (0.45 * math.pi))
    return np.zeros_like(theta)


def fold_points(b: np.ndarray, n: np.ndarray, t: np.ndarray, half: np.ndarray, h_b: np.ndarray,
                theta: np.ndarray, hem: str) -> np.ndarray:
    """(len(theta), B, 3) points of the hem round boundary points b: centre b − half·n, radius
    half, grooves h_b carried round with :func:`hem_amplitude`."""
    a = hem_amplitude(theta, hem)
    centre = b - half[:, None] * n
    r = half[None, :] + a[:, None] * h_b[None, :]
    dirs = np.cos(theta)[:, None, None] * n[None] + np.sin(theta)[:, None, None] * t[None]
    return centre[None] + r[..., None] * dirs


def main_piece(surface: BaseSurface, chart: np.ndarray, tris: np.ndarray, grooves: GrooveSet, *, closed: bool,
               thickness, hem: str, edge: float, quads: bool) -> tuple[Piece, dict]:
    """The main shell from its chart mesh. Returns the piece and hem data for the truth."""
    from .surface import split_to_quads

    if quads:
        chart, faces = split_to_quads(chart, tris)
    else:
        faces = tris
    base, n, _, _ = surface.frame(chart)
    # orient: counter-clockwise seen from outside (the base normal side)
    f3 = faces[:, :3]
    fn = np.cross(base[f3[:, 1]] - base[f3[:, 0]], base[f3[:, 2]] - base[f3[:, 0]])
    if (fn * n[f3[:, 0]]).sum() < 0:
        faces = faces[:, ::-1].copy()
    h = grooves.profile(base)
    outer = base + h[:, None] * n
    loops = boundary_loops(faces)
    V = len(chart)
    pts = [outer]
    nrm = [n]
    all_faces = [faces]
    hem_info = {"loops": loops, "chart": chart, "base": base, "normal": n, "h": h}
    if closed:
        T = thickness(chart)
        inner = base - T[:, None] * n
        pts.append(inner)
        nrm.append(-n)
        all_faces.append(faces[:, ::-1] + V)
        off = 2 * V
    else:
        off = V
    for loop in loops:
        b, nb, cb = base[loop], n[loop], chart[loop]
        t = surface.outward_tangent(cb, nb)
        if closed:
            half = 0.5 * thickness(cb)
            arc = math.pi * float(half.mean())
            rings = max(3, int(math.ceil(arc / edge)))
            theta = np.linspace(0.0, math.pi, rings + 1)[1:-1]
        elif hem == "curl":
            half = np.full(len(loop), 4.0)
            rings = max(3, int(math.ceil(math.radians(220.0) * 4.0 / edge)))
            theta = np.linspace(0.0, math.radians(220.0), rings + 1)[1:]
        else:
            continue
        ring_pts = fold_points(b, nb, t, half, h[loop], theta, hem)
        ring_n = np.cos(theta)[:, None, None] * nb[None] + np.sin(theta)[:, None, None] * t[None]
        idx = [loop]
        for k in range(len(theta)):
            idx.append(off + k * len(loop) + np.arange(len(loop)))
        if closed:
            idx.append(loop + V)
        pts.append(ring_pts.reshape(-1, 3))
        nrm.append(ring_n.reshape(-1, 3))
        off += ring_pts.shape[0] * ring_pts.shape[1]
        for ra, rb in zip(idx[:-1], idx[1:]):
            q = np.stack([np.roll(ra, -1), ra, rb, np.roll(rb, -1)], axis=1)
            all_faces.append(q if quads else np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]))
        hem_info.setdefault("rings", []).append((loop, theta, half, t))
    faces_by_size = _group_faces(all_faces)
    return Piece("main", np.concatenate(pts), faces_by_size, np.concatenate(nrm), closed), hem_info


def _group_faces(face_arrays: list[np.ndarray]) -> list[np.ndarray]:
    by: dict[int, list[np.ndarray]] = {}
    for f in face_arrays:
        if len(f):
            by.setdefault(f.shape[1], []).append(f)
    return [np.concatenate(by[k]) for k in sorted(by)]


def hem_tail(surface: BaseSurface, g: Groove, thickness, closed: bool, hem: str) -> None:
    """Continue a groove that reaches the boundary round the hem (outer side), in place."""
    if g.stop != "hem" or hem == "fade" or (not closed and hem != "curl"):
        return
    c_end = g.chart[-1:]
    b, n, _, _ = surface.frame(c_end)
    t = surface.outward_tangent(c_end, n)
    half = 0.5 * thickness(c_end) if closed else np.array([4.0])
    top = math.pi if closed else math.radians(220.0)
    arc = top * float(half[0])
    theta = np.linspace(0.0, top, max(4, int(arc / SAMPLE)))[1:]
    a = hem_amplitude(theta, hem)
    D = g.depth[-1] * a
    keep = D > 1e-3
    theta, D = theta[keep], D[keep]
    if len(theta) == 0:
        return
    pts = fold_points(b, n, t, half, np.array([-g.depth[-1]]), theta, hem)[:, 0]
    nrm = (np.cos(theta)[:, None] * n + np.sin(theta)[:, None] * t)
    g.hem_tail, g.hem_depth, g.hem_normal = pts, D, nrm


# --------------------------------------------------------------------------- ponytail
@dataclass
class Tube:
    """A ponytail: a closed tube along a centre line, grooved along its length."""

    centre: np.ndarray      # (U, 3) centre line, 1 mm apart
    radius: np.ndarray      # (U,) mm
    e1: np.ndarray          # (U, 3) rotation-minimising frame
    e2: np.ndarray
    groove_theta: np.ndarray
    depth: np.ndarray       # (grooves,) mm
    half_width: np.ndarray  # (grooves,) mm


def ponytail(tie_point: np.ndarray, tie_normal: np.ndarray, *, length: float, r_tie: float, r_max: float,
             r_end: float, spacing: float, depth: tuple[float, float], rng: np.random.Generator,
             bury: float) -> Tube:
    """A tube from ``bury`` mm under the tie point, out along the head's normal, bending down."""
    down = np.array([0.0, -1.0, 0.0])
    start = tie_point - bury * tie_normal
    pts = [start]
    d = tie_normal / np.linalg.norm(tie_normal)
    p = start.copy()
    sway = rng.uniform(-0.15, 0.15)
    side = np.cross(d, down)
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else np.array([1.0, 0.0, 0.0])
    for k in range(int(length)):
        s = k + 1.0
        bend = smoothstep(np.array((s - bury - 8.0) / 45.0))
        want = (1 - bend) * tie_normal + bend * (down + sway * side * math.sin(s / 60.0))
        d = 0.8 * d + 0.2 * want / np.linalg.norm(want)
        d /= np.linalg.norm(d)
        p = p + d
        pts.append(p.copy())
    centre = np.array(pts)
    s = np.arange(len(centre), dtype=np.float64)
    out = bury + 10.0
    rad = np.where(s < out, r_tie, r_tie + (r_max - r_tie) * smoothstep((s - out) / 30.0))
    taper = smoothstep((s - 0.55 * length) / (0.45 * length))
    rad = rad * (1 - taper) + r_end * taper
    t = np.gradient(centre, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    e1 = np.zeros_like(centre)
    e1[0] = np.cross(t[0], [0.0, 1.0, 0.0]) if abs(t[0][1]) < 0.9 else np.cross(t[0], [1.0, 0.0, 0.0])
    e1[0] /= np.linalg.norm(e1[0])
    for k in range(1, len(centre)):  # rotation-minimising (projection) frame
        v = e1[k - 1] - (e1[k - 1] @ t[k]) * t[k]
        e1[k] = v / np.linalg.norm(v)
    e2 = np.cross(t, e1)
    n_g = max(6, int(round(2 * math.pi * r_max / spacing)))
    theta = (np.arange(n_g) + rng.uniform(0, 1)) * 2 * math.pi / n_g
    return Tube(centre, rad, e1, e2, theta, rng.uniform(*depth, n_g), np.full(n_g, 0.5 * spacing))


def tube_profile(tube: Tube, u: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Groove height on the tube at (u index float, θ): grooves of the tube's angles."""
    r = np.interp(u, np.arange(len(tube.radius)), tube.radius)
    dth = np.angle(np.exp(1j * (theta[:, None] - tube.groove_theta[None, :])))
    d = np.abs(dth) * r[:, None]
    k = np.argsort(d, axis=1)
    d1 = np.take_along_axis(d, k[:, :1], axis=1)[:, 0]
    d2 = np.take_along_axis(d, k[:, 1:2], axis=1)[:, 0]
    j = k[:, 0]
    W = np.minimum(tube.half_width[j], 0.5 * (d1 + d2))
    # grooves fade onto the tip
    fade = 1.0 - smoothstep((u - (len(tube.radius) - 1 - 12.0)) / 10.0)
    return -tube.depth[j] * bump(d1 / np.maximum(W, 1e-6)) * fade


def tube_point(tube: Tube, u: np.ndarray, theta: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points and outward normals on the tube at (u, θ) with groove height h."""
    k = np.arange(len(tube.centre))
    c = np.stack([np.interp(u, k, tube.centre[:, i]) for i in range(3)], axis=1)
    e1 = np.stack([np.interp(u, k, tube.e1[:, i]) for i in range(3)], axis=1)
    e2 = np.stack([np.interp(u, k, tube.e2[:, i]) for i in range(3)], axis=1)
    r = np.interp(u, k, tube.radius)
    dirs = np.cos(theta)[:, None] * e1 + np.sin(theta)[:, None] * e2
    return c + (r + h)[:, None] * dirs, dirs


def tube_piece(tube: Tube, edge: float, quads: bool) -> Piece:
    """The tube's closed mesh: a (u, θ) grid, a flat disk at the buried top, a rounded tip."""
    L = len(tube.centre) - 1
    r_end = float(tube.radius[-1])
    nu = max(8, int(L / edge))
    nth = max(12, int(round(2 * math.pi * tube.radius.max() / edge)))
    u = np.linspace(0.0, L, nu + 1)
    th = np.arange(nth) * 2 * math.pi / nth
    U, TH = np.meshgrid(u, th, indexing="ij")
    h = tube_profile(tube, U.ravel(), TH.ravel())
    side, sn = tube_point(tube, U.ravel(), TH.ravel(), h)
    # rounded tip: rings closing over a hemisphere of the end radius
    t_end = tube.centre[-1] - tube.centre[-2]
    t_end /= np.linalg.norm(t_end)
    cap_rings = max(2, int(0.5 * math.pi * r_end / edge))
    cap, capn = [], []
    for k in range(1, cap_rings):
        a = 0.5 * math.pi * k / cap_rings
        dirs = np.cos(th)[:, None] * tube.e1[-1] + np.sin(th)[:, None] * tube.e2[-1]
        ring = tube.centre[-1] + r_end * (math.cos(a) * dirs + math.sin(a) * t_end)
        cap.append(ring)
        capn.append(math.cos(a) * dirs + math.sin(a) * t_end)
    tip = tube.centre[-1] + r_end * t_end
    top = tube.centre[0]
    grid = np.arange((nu + 1) * nth).reshape(nu + 1, nth)
    faces = []
    a, b = grid[:-1], np.roll(grid[:-1], -1, axis=1)
    c, d = np.roll(grid[1:], -1, axis=1), grid[1:]
    q = np.stack([a.ravel(), b.ravel(), c.ravel(), d.ravel()], axis=1)
    faces.append(q)
    base = (nu + 1) * nth
    prev = grid[-1]
    for k in range(len(cap)):
        ring = base + k * nth + np.arange(nth)
        faces.append(np.stack([prev, np.roll(prev, -1), np.roll(ring, -1), ring], axis=1))
        prev = ring
    tip_i = base + len(cap) * nth
    top_i = tip_i + 1
    tri_tip = np.stack([prev, np.roll(prev, -1), np.full(nth, tip_i)], axis=1)
    tri_top = np.stack([np.roll(grid[0], -1), grid[0], np.full(nth, top_i)], axis=1)
    pts = np.concatenate([side] + cap + [tip[None], top[None]])
    nrm = np.concatenate([sn] + capn + [t_end[None], -t_end[None]])
    # orientation: the side quads must face outwards (along sn)
    p0, p1, p2 = pts[q[:, 0]], pts[q[:, 1]], pts[q[:, 2]]
    flip = (np.cross(p1 - p0, p2 - p0) * sn[q[:, 0]]).sum() < 0
    quads_all = np.concatenate(faces)
    tris_all = np.concatenate([tri_tip, tri_top])
    if flip:
        quads_all, tris_all = quads_all[:, ::-1].copy(), tris_all[:, ::-1].copy()
    if not quads:
        tris_all = np.concatenate([tris_all, quads_all[:, [0, 1, 2]], quads_all[:, [0, 2, 3]]])
        return Piece("tube", pts, [tris_all], nrm, True)
    return Piece("tube", pts, [tris_all, quads_all], nrm, True)


def tube_grooves(tube: Tube, start_u: np.ndarray) -> list[Groove]:
    """The tube's groove centre lines from ``start_u`` (per groove, where it leaves the main
    shell) to the tip."""
    out = []
    L = len(tube.centre) - 1
    for j, th in enumerate(tube.groove_theta):
        u = np.arange(float(start_u[j]), L - 2.0, SAMPLE)
        if len(u) < 4:
            continue
        thetas = np.full(len(u), th)
        h0 = np.zeros(len(u))
        base, n = tube_point(tube, u, thetas, h0)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(base, axis=0), axis=1))])
        fade = 1.0 - smoothstep((u - (L - 12.0)) / 10.0)
        D = tube.depth[j] * fade * smoothstep(s / 6.0)
        W = np.full(len(u), tube.half_width[j])
        out.append(Groove(base, n, D, W, s, None, "tube", 0, "tie", "length"))
    return out
