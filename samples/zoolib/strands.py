"""Flow layouts and the strands (groove centre lines) that follow them.

A layout is a unit vector field in the chart of :mod:`zoolib.surface`, pointing from root to
tip: away from a crown whorl (with a twist), away from a parting line, or towards a tie point.
Strands are its streamlines, evenly spaced in 3-D (Jobard & Lefer 1997): seeded at the source
(around the whorl, along both sides of the parting, along the hairline for a tie), traced with
steps of ``step`` mm on the surface, ended where they leave the region, come within half a
spacing of another strand (they converge), reach the tie, or turn back (traced back into
a source); then strands are started in
every gap wider than the spacing and traced both ways (hair emerging from under the outer
layer where the flow diverges). Tracing advances all strands of a round at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .surface import BaseSurface, chart_point, chart_polar


@dataclass
class Layout:
    """Where the hair flows from and to, in chart coordinates.

    kind : ``whorl`` (source point ``origin``, ``twist`` radians of spiral at the whorl),
        ``part`` (source segment ``origin`` → ``end``), ``tie`` (sink point ``origin``),
        ``field`` (any chart field ``fn``, e.g. a fringe swept across the forehead).
    """

    kind: str
    origin: np.ndarray
    end: np.ndarray | None = None
    twist: float = 0.0
    sink_radius: float = 0.12  # chart units around a tie where strands end
    fn: object = None
    source_radius: float = 0.0  # chart units around a whorl no strand enters

    def flow(self, c: np.ndarray) -> np.ndarray:
        c = np.atleast_2d(c)
        if self.kind == "field":
            v = self.fn(c)
        elif self.kind == "tie":
            v = self.origin - c
        elif self.kind == "part":
            q = _closest_on_segment(c, self.origin, self.end)
            v = c - q
            # exactly on the line: away to the side the point lies
            tiny = np.linalg.norm(v, axis=1) < 1e-9
            if tiny.any():
                seg = self.end - self.origin
                v[tiny] = np.array([seg[1], -seg[0]])
        else:
            v = c - self.origin
            r = np.linalg.norm(v, axis=1)
            ang = self.twist * np.exp(-r / 0.35)
            cs, sn = np.cos(ang), np.sin(ang)
            v = np.stack([cs * v[:, 0] - sn * v[:, 1], sn * v[:, 0] + cs * v[:, 1]], axis=1)
        n = np.linalg.norm(v, axis=1, keepdims=True)
        return v / np.maximum(n, 1e-12)

    def source_distance(self, c: np.ndarray) -> np.ndarray:
        """Chart distance from the source (0 for a tie: strands start on the hairline)."""
        c = np.atleast_2d(c)
        if self.kind == "part":
            return np.linalg.norm(c - _closest_on_segment(c, self.origin, self.end), axis=1)
        if self.kind == "whorl":
            return np.linalg.norm(c - self.origin, axis=1)
        return np.zeros(len(c))


def _closest_on_segment(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((c - a) @ ab) / max(ab @ ab, 1e-12), 0.0, 1.0)
    return a + t[:, None] * ab


@dataclass
class Strand:
    """A groove centre line on the base surface.

    chart : (K, 2) chart points, root end first, about ``step`` mm apart in 3-D.
    start, stop : why it starts (``source``, ``hairline``, ``emerge``) and stops (``hem``,
        ``tie``, ``converge``, ``length``).
    layer : 0 for the main piece; higher layers lie over lower ones.
    """

    chart: np.ndarray
    start: str
    stop: str
    layer: int = 0
    piece: str = "main"
    sigma0: float = 0.0  # distance along the flow from the source at the first point, mm
    extra: dict = field(default_factory=dict)


def _chart_step(surface: BaseSurface, c: np.ndarray, v: np.ndarray, step: float) -> np.ndarray:
    """Chart displacement of ``step`` mm along chart direction v."""
    eps = 1e-4
    speed = np.linalg.norm(surface(c + eps * v) - surface(c), axis=1) / eps
    return v * (step / np.maximum(speed, 1e-6))[:, None]


class _Occupancy:
    """3-D points of accepted strands, for the separation tests (rebuilt lazily)."""

    def __init__(self) -> None:
        self.points: list[np.ndarray] = []
        self.owner: list[np.ndarray] = []
        self._tree: cKDTree | None = None
        self._owner = np.zeros(0, dtype=np.int64)
        self._dirty = False

    def add(self, pts: np.ndarray, owner: int) -> None:
        if len(pts):
            self.points.append(pts)
            self.owner.append(np.full(len(pts), owner, dtype=np.int64))
            self._dirty = True

    def drop_owners_from(self, first: int) -> None:
        """Forget the points of owners ``first`` and above (a round's provisional paths)."""
        keep = [i for i, o in enumerate(self.owner) if len(o) == 0 or o[0] < first]
        self.points = [self.points[i] for i in keep]
        self.owner = [self.owner[i] for i in keep]
        self._dirty = True

    def near(self, q: np.ndarray, radius: float, exclude: np.ndarray) -> np.ndarray:
        """(len(q),) bool: within ``radius`` of a point owned by another strand than ``exclude``."""
        if not self.points:
            return np.zeros(len(q), dtype=bool)
        if self._dirty or self._tree is None:
            self._tree = cKDTree(np.concatenate(self.points))
            self._owner = np.concatenate(self.owner)
            self._dirty = False
        hits = self._tree.query_ball_point(q, radius)
        return np.array([bool(np.any(self._owner[h] != e)) if h else False for h, e in zip(hits, exclude)])


def trace_batch(surface: BaseSurface, layout: Layout, seeds: np.ndarray, directions_sign: np.ndarray, *,
                occupancy: _Occupancy, first_id: int, spacing: float, step: float, max_length: float,
                inside) -> list[tuple[np.ndarray, str]]:
    """Trace every seed (chart points) along ±flow at once. Returns chart polylines (seed first)
    and why each stopped.

    A strand stops within half a spacing of an accepted strand (``occupancy``) or of any point
    another strand of this batch has reached; of two that meet, the one with the lower id goes
    on. The batch's own points are kept in a tree rebuilt every ``REBUILD`` steps plus the
    points of the steps since.
    """
    n = len(seeds)
    c = seeds.copy()
    paths = [[s.copy()] for s in seeds]
    why = np.array(["length"] * n, dtype=object)
    active = np.ones(n, dtype=bool)
    ids = first_id + np.arange(n)
    d_test = 0.5 * spacing
    old_pts, old_own = [surface(c)], [np.arange(n)]
    recent_pts: list[np.ndarray] = []
    recent_own: list[np.ndarray] = []
    tree, tree_own = cKDTree(old_pts[0]), old_own[0]
    last_dir = np.zeros((n, 2))
    for it in range(int(max_length / step)):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        ca = c[idx]
        sgn = directions_sign[idx][:, None]
        v1 = layout.flow(ca) * sgn
        mid = ca + 0.5 * _chart_step(surface, ca, v1, step)
        v2 = layout.flow(mid) * sgn
        nxt = ca + _chart_step(surface, ca, v2, step)
        p3 = surface(nxt)
        out = ~inside(nxt)
        stop = out.copy()
        if it > 0:
            # A streamline turns back only at a singular point of its field: traced back into
            # a source (a parting's crown end, a fringe's origin) it would swing across it
            # for the rest of its length (600 mm of strand in a few millimetres, as truth and
            # as grooves carved over one another, on 8 of the 44 validation shots).
            back = np.einsum("ij,ij->i", v2, last_dir[idx]) < 0.0
            why[idx[back & ~stop]] = "source"
            stop |= back
        if layout.kind == "tie":
            at_tie = np.linalg.norm(nxt - layout.origin, axis=1) < layout.sink_radius
            why[idx[at_tie & ~stop]] = "tie"
            stop |= at_tie
        if layout.source_radius > 0:
            # traced back into a whorl, a strand would spiral round its centre for ever
            at_source = np.linalg.norm(nxt - layout.origin, axis=1) < layout.source_radius
            why[idx[at_source & ~stop]] = "source"
            stop |= at_source
        crowded = occupancy.near(p3, d_test, ids[idx])
        crowded |= _batch_crowded(p3, idx, tree, tree_own, d_test)
        if recent_pts:
            crowded |= _batch_crowded(p3, idx, cKDTree(np.concatenate(recent_pts)), np.concatenate(recent_own), d_test)
        # strands of this step that meet: the lower index goes on
        here = cKDTree(p3)
        for j, hit in enumerate(here.query_ball_point(p3, d_test)):
            if any(idx[k] < idx[j] for k in hit if k != j):
                crowded[j] = True
        why[idx[out]] = "hem"
        why[idx[crowded & ~stop]] = "converge"
        stop |= crowded
        keep = ~stop
        c[idx[keep]] = nxt[keep]
        last_dir[idx[keep]] = v2[keep]
        for j in np.flatnonzero(keep):
            paths[idx[j]].append(nxt[j].copy())
        recent_pts.append(p3[keep])
        recent_own.append(idx[keep])
        active[idx[stop]] = False
        if len(recent_pts) >= _REBUILD:
            old_pts += recent_pts
            old_own += recent_own
            recent_pts, recent_own = [], []
            tree, tree_own = cKDTree(np.concatenate(old_pts)), np.concatenate(old_own)
    return [(np.array(p), str(w)) for p, w in zip(paths, why)]


_REBUILD = 8
#: a strand ignores its own last points within this many steps (they are always near)
_SELF_STEPS = 2


def _batch_crowded(p3: np.ndarray, idx: np.ndarray, tree: cKDTree, own: np.ndarray, radius: float) -> np.ndarray:
    """Points within ``radius`` of a point that another strand of the batch reached."""
    out = np.zeros(len(p3), dtype=bool)
    for j, hit in enumerate(tree.query_ball_point(p3, radius)):
        if hit:
            out[j] = bool(np.any(own[hit] != idx[j]))
    return out


def even_strands(surface: BaseSurface, layout: Layout, *, spacing: float, step: float = 1.0,
                 max_length: float = 600.0, rounds: int = 40, rng: np.random.Generator,
                 hairline_seeds: np.ndarray | None = None) -> list[Strand]:
    """Evenly spaced strands of ``layout`` on ``surface`` (see the module docstring)."""
    occ = _Occupancy()
    strands: list[Strand] = []

    def accept(results, start_kind, seeds_sigma):
        for (path, why), sig in zip(results, seeds_sigma):
            if len(path) < 4:
                continue
            strands.append(Strand(path, start_kind, why, sigma0=sig))
            occ.add(surface(path), len(strands) - 1)

    seeds = source_seeds(surface, layout, spacing) if hairline_seeds is None else hairline_seeds
    if len(seeds):
        res = trace_batch(surface, layout, seeds, np.ones(len(seeds)), occupancy=occ, first_id=0,
                          spacing=spacing, step=step, max_length=max_length, inside=surface.inside)
        kind = "hairline" if layout.kind == "tie" else "source"
        accept(res, kind, _sigma(surface, layout, seeds))
    for _ in range(rounds):
        gaps = gap_seeds(surface, occ, spacing, rng)
        if len(gaps) == 0:
            break
        base_id = len(strands) + 100000
        fwd = trace_batch(surface, layout, gaps, np.ones(len(gaps)), occupancy=occ, first_id=base_id,
                          spacing=spacing, step=step, max_length=max_length, inside=surface.inside)
        for k, (pf, _) in enumerate(fwd):
            occ.add(surface(pf), base_id + k)
        back = trace_batch(surface, layout, gaps, -np.ones(len(gaps)), occupancy=occ, first_id=base_id,
                           spacing=spacing, step=step, max_length=max_length, inside=surface.inside)
        occ.drop_owners_from(base_id)
        joined, sig, kinds = [], [], []
        for (pf, wf), (pb, wb) in zip(fwd, back):
            path = np.concatenate([pb[::-1], pf[1:]])
            # traced back to the hairline, the strand grows from it; else it emerges from under
            # the outer layer where the flow diverges
            kinds.append({"hem": "hairline", "source": "source"}.get(wb, "emerge"))
            joined.append((path, wf))
            sig.append(0.0)
        sig = _sigma(surface, layout, np.array([p[0] for p, _ in joined]))
        for (path, why), s, k in zip(joined, sig, kinds):
            if len(path) < 4:
                continue
            strands.append(Strand(path, k, why, sigma0=s))
            occ.add(surface(path), len(strands) - 1)
    return strands


def _sigma(surface: BaseSurface, layout: Layout, c: np.ndarray) -> np.ndarray:
    # chart distance from the source times the local scale (about the head radius)
    return layout.source_distance(c) * 95.0


def source_seeds(surface: BaseSurface, layout: Layout, spacing: float) -> np.ndarray:
    """Seeds at the source, ``spacing`` mm apart in 3-D."""
    if layout.kind == "whorl":
        r = 1.4 * spacing / 95.0
        n = max(3, int(round(2 * math.pi * r * 95.0 / spacing)))
        a = np.arange(n) * 2 * math.pi / n
        return layout.origin + r * np.stack([np.cos(a), np.sin(a)], axis=1)
    if layout.kind == "part":
        a, b = layout.origin, layout.end
        seg = b - a
        L3 = np.linalg.norm(surface(b[None]) - surface(a[None]))
        n = max(2, int(L3 / spacing))
        t = (np.arange(n) + 0.5) / n
        line = a + t[:, None] * seg
        nrm = np.array([seg[1], -seg[0]]) / np.linalg.norm(seg)
        off = 0.6 * spacing / 95.0
        pts = np.concatenate([line + off * nrm, line - off * nrm])
        return pts[surface.inside(pts)]
    return np.zeros((0, 2))


def hairline_seeds(surface: BaseSurface, spacing: float, inset: float = 0.02) -> np.ndarray:
    """Seeds along the region's boundary, ``spacing`` mm apart (for ties)."""
    phi = np.radians(np.arange(0.0, 360.0, 0.25) - 180.0)
    psi = surface.end(phi) - inset
    c = chart_point(psi, phi)
    p = surface(c)
    seg = np.linalg.norm(np.diff(np.concatenate([p, p[:1]]), axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])[:-1]
    marks = np.arange(0.0, s[-1] + seg[-1], spacing)
    j = np.searchsorted(s, marks).clip(0, len(c) - 1)
    return c[j]


def gap_seeds(surface: BaseSurface, occ: _Occupancy, spacing: float, rng: np.random.Generator) -> np.ndarray:
    """Chart points of the region farther than ``spacing`` mm from every strand, widest gaps
    first, five spacings apart."""
    h = 0.5 * spacing / 95.0
    g = np.arange(-3.2, 3.2 + 1e-9, h)
    X, Z = np.meshgrid(g, g, indexing="ij")
    c = np.stack([X.ravel(), Z.ravel()], axis=1)
    c = c[surface.region_value(c) < -0.03]
    if not occ.points or len(c) == 0:
        return np.zeros((0, 2))
    p = surface(c)
    d, _ = cKDTree(np.concatenate(occ.points)).query(p)
    far = d > spacing
    c, p, d = c[far], p[far], d[far]
    order = np.argsort(-d, kind="stable")  # widest gaps first
    chosen: list[int] = []
    pts_taken: list[np.ndarray] = []
    # seeds of one round far apart: two close seeds often lie on one streamline of the gap, and
    # traced at once each would stop at the other's path
    for i in order:
        if pts_taken and np.min(np.linalg.norm(np.array(pts_taken) - p[i], axis=1)) < 5.0 * spacing:
            continue
        pts_taken.append(p[i])
        chosen.append(i)
    return c[np.array(chosen, dtype=np.int64)] if chosen else np.zeros((0, 2))
