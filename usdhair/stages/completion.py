"""Coverage completion (beyond the paper, after its Fig. 21c): guides grown from the bare scalp
through the hair-flow field.

Roots are seeded on the scalp with blue-noise spacing where no guide root lies within
``radius`` mm; each rises into the hair and follows H inside the hair volume
(:mod:`usdhair.stages.volume`) along the sculpt's own strand lines where it shows them, kept
outside the head with the SDF, and ends where the hair does (see :func:`trace_from_scalp`).
When curvature analysis found no guide at all, H is the *combing* field: gravity
projected on the sculpt's surface (``rising`` reverses it), so that this works on smooth
shells too. Traced guides get the same clearance as grown ones; a seed the 1 mm field cannot
resolve (an ear's thin rim) can leave a stub inside, and such guides are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..curves import arc_length, length, resample
from ..geometry import MeshProximity, blue_noise
from ..guides import Guides
from ..params import CompletionParams
from .flowfield import FlowField, SculptLines, along_nearest_face, along_sculpt, hair_voxels
from .headsdf import HeadSDF
from .repulsion import push_out
from .scalp import Scalp
from .volume import HairVolume


def combing_field(hair_points: np.ndarray, hair_triangles: np.ndarray, gravity: np.ndarray, *, closed: bool,
                  voxel_size: float, flow: str) -> FlowField:
    """The field hair would follow with no guide to go by: gravity projected on the tangent
    plane of the nearest sculpt surface (reversed for ``rising`` hair)."""
    vox = hair_voxels(hair_points, hair_triangles, voxel_size=voxel_size, closed=closed)
    g = np.asarray(gravity, dtype=np.float64) * (-1.0 if flow == "rising" else 1.0)
    d, n = along_nearest_face(vox * voxel_size, g, MeshProximity(hair_points, hair_triangles))
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    # where the surface faces straight up or down, comb away from the sculpt's centre
    flat = norm[:, 0] < 0.2
    if flat.any():
        c = hair_points.mean(axis=0)
        r = vox[flat] * voxel_size - c
        r = r - (r * n[flat]).sum(axis=1)[:, None] * n[flat]
        d[flat] = r
        norm[flat] = np.linalg.norm(r, axis=1, keepdims=True)
    d = d / np.maximum(norm, 1e-12)
    return FlowField(voxel_size, vox, d, np.zeros(len(vox), dtype=bool))


@dataclass(frozen=True, eq=False)
class Traces:
    """Guides traced from the scalp: polylines root first, and the seed each came from."""

    guides: list[np.ndarray]
    seeds: np.ndarray
    dropped_short: int
    cut_at_loops: int = 0


def trace_from_scalp(roots: np.ndarray, *, flow: FlowField, sdf: HeadSDF, volume: HairVolume, step: float,
                     max_length: float, min_length: float, min_cut_length: float, push_offset: float,
                     segment_length: float, exit_angle: float, max_outward_angle: float, overhang: float,
                     loop_radius: float = 0.0, lines: SculptLines | None = None,
                     down: np.ndarray | None = None, hang_angle: float = 0.0) -> Traces:
    """Trace every root through ``flow`` inside the hair volume (all at once, ``step`` mm a
    step).

    A trace first rises from the scalp (along the flow, at about 20°) until it is in
    the hair, then follows the flow :data:`DEPTH` mm inside the nearest sculpt surface (each
    step half-corrects its depth). In a closed sculpt it is in the hair only under the top
    side: where the sculpt's underside (its faces turned to the head) is nearer it keeps
    climbing at the same slope. In the hair the flow is turned onto the sculpt's own strand
    lines near the trace (``lines``; see :func:`usdhair.stages.flowfield.along_sculpt` and
    the ``LINE_*`` constants), which carry the waves and curls the interpolated field smooths
    away. Near the volume's boundary the flow's outward part is
    removed, so the trace slides along the sculpt's surface instead of leaving it. The trace
    ends where the flow leaves the hair at more than ``exit_angle`` degrees to its surface
    (the strands end there), where a step in the hair turns away from the head by more than
    ``max_outward_angle`` degrees (unless it lies within ``hang_angle`` of ``down``, the (3,)
    unit direction hair hangs along, and the sculpt reaches :data:`HANG_DEPTH` mm below it, or
    did at such a step before and still reaches :data:`HANG_END` mm below: long hair falls away
    from the head below it, where a hem folds under), where the nearest sculpt surface faces
    the head from more than ``overhang`` mm farther off it than the sculpt lies over the scalp
    at the roots (the median: under a curl or a hem's fold, where the sculpted strands run
    back), in a closed sculpt where the nearest surface is a side (neither top nor underside:
    a hem's rim, where the strands that show turn under or end), or where a step would leave
    the volume. It never jumps: every point is one step from the last. A trace that comes
    back within ``loop_radius`` mm of its own path, more than :data:`LOOP_ARC` mm of it
    later, is cut where it began the loop (see :func:`first_loop`; 0: never). Traces
    shorter than ``min_length`` are dropped, and those that an overhang ended (*cut*; in a
    closed sculpt also while climbing) shorter than ``min_cut_length``, or a rim within
    :data:`RIM_STUB` mm of their getting under the top side, where the rim lies farther off
    the head than the overhang bound: such a stub rose from the scalp under a curl or into a
    hem's fold and runs against the strands there.
    """
    roots = np.atleast_2d(np.asarray(roots, dtype=np.float64))
    n = len(roots)
    steps = int(np.ceil(max_length / step))
    track = np.zeros((n, steps + 1, 3))
    track[:, 0] = roots
    used = np.ones(n, dtype=np.int64)
    p = roots.copy()
    active = np.ones(n, dtype=bool)
    entered = np.zeros(n, dtype=bool)
    # in a closed sculpt, whether a trace has been inside it (*entered*: and under its top side)
    reached = np.zeros(n, dtype=bool)
    cut = np.zeros(n, dtype=bool)
    in_hair = np.zeros(n)  # mm each trace has run in the hair
    hanging = np.zeros(n, dtype=bool)  # found falling off the head with hair below (``hang_angle``)
    below = None
    # the sculpt's signed distance, closest point and normal at each trace's point: the
    # end-of-step test computes them for the next step
    here_d, here_c, here_n = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3))
    if n:
        here_d, here_c, here_n = volume.signed_distance(roots)
    # A sculpt may float over the scalp: an overhang is measured from how far it lies off the
    # head over the roots (the median, not each root's own: a root under a curl sees the
    # curl's underside nearest, and its trace enters the hair there).
    off_head = overhang + (float(np.median(sdf.proximity.query(here_c)[1])) if n else 0.0)
    exit_cos, outward_sin = np.cos(np.radians(exit_angle)), np.sin(np.radians(max_outward_angle))
    hang_cos = np.cos(np.radians(hang_angle)) if (down is not None and hang_angle > 0) else None
    if hang_cos is not None:
        down = np.asarray(down, dtype=np.float64) / np.linalg.norm(down)
    for s_i in range(steps):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        pa = p[idx]
        ds, nu = here_d[idx], here_n[idx]
        # the head's outward direction at each trace: the rise, the turn-away test and the
        # closed sculpt's sides all read it (an exact closest-point query: asked once a step)
        away = sdf.outward(pa)
        if volume.closed:
            # in a closed sculpt a trace is in the hair under its top side: nearer to the
            # underside (the sculpt's faces turned to the head) it is still below the strands
            # that show (on the zoo's closed shells, 74-100 % of traced points ran there, 6-10
            # mm under them, against the strands where those curl under at the hem)
            reached[idx] |= ds < -0.5 * DEPTH
            entered[idx] |= (ds < -0.5 * DEPTH) & (_facing(nu, away) > -FACING_HEAD)
        else:
            entered[idx] |= ds > -1.5 * DEPTH
            reached[idx] |= entered[idx]
        rise = ~entered[idx]
        h = flow.sample(pa)
        if lines is not None and (~rise).any():
            # the field is interpolated from guides and smooths waves and curls away; the
            # sculpt's own strand lines near the trace carry them (the field gives the sign)
            h[~rise] = along_sculpt(pa[~rise], h[~rise], lines, reach=LINE_REACH, max_angle=LINE_ANGLE,
                                    min_strength=LINE_STRENGTH, neighbours=LINE_NEIGHBOURS, min_count=LINE_MIN)
        d, ends, falling = _trace_direction(h, rise, ds, nu, away, exit_cos=exit_cos, outward_sin=outward_sin,
                                            down=down, hang_cos=hang_cos)
        if falling.any():
            # hair hanging off the head goes on far below, where a hem that folds under or a
            # curl's roll ends within a few cm; a trace found hanging hangs on to the hair's
            # end. (A straight look ahead is no test: the layer of an open shell is thin and
            # curved, and 40 mm on along the step only 29 % of valid_white_f1's falling steps
            # were in it.)
            f = np.flatnonzero(falling)
            if below is None:
                below = HairBelow(volume.sculpt.points, down)
            ask = f[~hanging[idx[f]]]
            if len(ask):
                hanging[idx[ask]] = below.reaches(pa[ask], depth=HANG_DEPTH, radius=HANG_RADIUS)
            # ... and the last HANG_END mm above where the sculpt ends below it are held to the
            # rule again: a hem there folds under, turning the strands
            ends[f] = ~(hanging[idx[f]] & below.reaches(pa[f], depth=HANG_END, radius=HANG_RADIUS))
        q = pa + step * d
        # keep the depth: a trace runs DEPTH mm inside the nearest sculpt surface, so traces
        # neither pile up against the surface nor sag to the scalp
        inside_now = entered[idx] & ~rise
        at_rim = np.zeros(len(idx), dtype=bool)
        if inside_now.any():  # (a rising trace keeps no depth: its distance is not needed)
            dq, _, nq = volume.signed_distance(q[inside_now], came_from=pa[inside_now],
                                               came_from_distance=ds[inside_now])
            corr = (0.5 * (-DEPTH - dq))[:, None] * nq
            if volume.closed:
                away_q = sdf.outward(q[inside_now])
                facing = _facing(nq, away_q)
                # the underside nearest: climb towards the top side instead of keeping depth
                # under the underside
                under = facing <= -FACING_HEAD
                corr[under] = RISE * step * away_q[under]
                # a side nearest (neither top nor underside: the rim of a hem, a fold's
                # turn): the strands that show turn under there or end
                at_rim[np.flatnonzero(inside_now)[np.abs(facing) < FACING_HEAD]] = True
            q[inside_now] += corr
        q, _ = push_out(q, sdf, offset=push_offset)
        at_q = volume.signed_distance(q, came_from=pa, came_from_distance=ds)
        stop = ends | ~volume.contains(q, margin=1.0, sculpt=at_q) | at_rim
        # a trace that ran into a rim soon after it got under the top side rose into a hem's
        # fold or curl from under it (tuning shot zoo006: 23 of 709 traces ran against the
        # strands curling under there; none of 650 with this and the overhang test below)
        stub = at_rim & (in_hair[idx] < RIM_STUB)
        if stub.any():
            # (a fold's rim close to the head is a hem's bottom: short hair ends there)
            stub[np.flatnonzero(stub)[sdf.proximity.query(at_q[1][stub])[1] <= off_head]] = False
        cut[idx[stub]] = True
        # a trace climbing inside a closed sculpt meets overhangs as one under its top side does
        held = inside_now | reached[idx]
        if held.any():
            under = _under_overhang(at_q[1][held], at_q[2][held], sdf, off_head)
            stop[held] |= under
            cut[idx[held][under]] = True
        keep = idx[~stop]
        in_hair[idx[inside_now & ~stop]] += step
        here_d[keep], here_c[keep], here_n[keep] = at_q[0][~stop], at_q[1][~stop], at_q[2][~stop]
        track[keep, s_i + 1] = q[~stop]
        used[keep] += 1
        active[idx[stop]] = False
        p[keep] = q[~stop]
    guides, seeds, short = [], [], 0
    loops = (first_loops([track[i, :used[i]] for i in range(n)], loop_radius, LOOP_ARC) if loop_radius > 0
             else np.full(n, -1))
    for i in range(n):
        g = track[i, :used[i]] if loops[i] < 0 else track[i, :loops[i] + 1]
        if len(g) < 2 or length(g) < (min_cut_length if cut[i] else min_length) or not reached[i]:
            short += 1
            continue
        guides.append(resample(g, segment_length))
        seeds.append(i)
    return Traces(guides, np.array(seeds, dtype=np.int64), short, int(np.sum(loops >= 0)))


def first_loop(points: np.ndarray, radius: float, min_arc: float) -> int | None:
    """Where a polyline (N, 3) begins its first loop: the earliest point within ``radius`` mm of
    the first point that comes back to it from more than ``min_arc`` mm farther along the line;
    None when it never comes back (see :func:`first_loops`)."""
    j = int(first_loops([points], radius, min_arc)[0])
    return None if j < 0 else j


def first_loops(lines: list[np.ndarray], radius: float, min_arc: float) -> np.ndarray:
    """:func:`first_loop` of every polyline at once: (L,) int, -1 where a line never comes back.

    Sculpted hair does not come back to where it was (a curl advances along its axis); a trace
    that does went round a vortex of the interpolated field, where guides converge from all
    sides (a crown, a tie). On the zoo such loops and all that followed them ran a median
    58–109° off the strands, against 19–26° before them.
    """
    out = np.full(len(lines), -1, dtype=np.int64)
    sizes = np.array([len(g) for g in lines], dtype=np.int64)
    if not len(lines) or sizes.max() < 3:
        return out
    lines = [np.asarray(g, dtype=np.float64).reshape(-1, 3) for g in lines]
    p = np.concatenate(lines)
    owner = np.repeat(np.arange(len(lines)), sizes)
    s = np.concatenate([arc_length(g) for g in lines if len(g)])  # each line's own, from 0
    # one tree for all lines, each in its own slice of a fourth axis: no pair across lines
    gap = 4.0 * radius + 1.0
    pairs = cKDTree(np.column_stack([p, owner * gap])).query_pairs(radius, output_type="ndarray")
    if not len(pairs):
        return out
    pairs = np.sort(pairs, axis=1)
    back = pairs[s[pairs[:, 1]] - s[pairs[:, 0]] > min_arc]
    if not len(back):
        return out
    # per line, the first point that comes back (least k), then the earliest point it reaches
    order = np.lexsort((back[:, 0], back[:, 1], owner[back[:, 1]]))
    back = back[order]
    first = np.concatenate([[True], owner[back[1:, 1]] != owner[back[:-1, 1]]])
    hit = back[first]
    start = np.cumsum(sizes) - sizes
    out[owner[hit[:, 1]]] = hit[:, 0] - start[owner[hit[:, 1]]]
    return out


def _trace_direction(h: np.ndarray, rise: np.ndarray, ds: np.ndarray, nu: np.ndarray, away: np.ndarray, *,
                     exit_cos: float, outward_sin: float, down: np.ndarray | None = None,
                     hang_cos: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(P, 3) unit step directions of the traces (flow ``h``; ``ds``, ``nu``: signed distance to
    and normal of the nearest sculpt surface; ``away``: the head's outward direction there) and
    (P,) whether each trace ends:
    rising traces leave the scalp at a shallow angle along the flow; traces in the hair lose
    the outward part of the flow near the boundary, and end where less than ``exit_cos`` of it
    is left (the flow points out of the hair: the strands end there) or where the step's
    part away from the head exceeds ``outward_sin``; and (P,) which of those last ends fall
    (``hang_cos``: their part along ``down`` is at least that; none without it), for the
    caller to judge."""
    d = h.copy()
    if rise.any():
        d[rise] = RISE * away[rise] + h[rise]
    near = ~rise & (ds > -1.0)
    out_part = np.maximum(np.einsum("ij,ij->i", d, nu), 0.0)
    d[near] -= out_part[near, None] * nu[near]
    size = np.linalg.norm(d, axis=1)
    ends = ~rise & (size < exit_cos)
    unit = d / np.maximum(size, 1e-12)[:, None]
    # Hair lies along the head. Where the flow turns away from it (out of a hem, at a flicked
    # tip, into a curl's roll) it is interpolated from guides that stop short of there, and the
    # sculpted strands turn back or end: on the zoo, such steps were where traced guides ran
    # against the sculpt.
    going = np.flatnonzero(~rise & ~ends)
    falling = np.zeros(len(d), dtype=bool)
    if len(going):
        turned = np.einsum("ij,ij->i", unit[going], away[going]) > outward_sin
        ends[going] = turned
        if hang_cos is not None:
            falling[going[turned]] = unit[going[turned]] @ np.asarray(down, dtype=np.float64) >= hang_cos
    return unit, ends, falling


def _facing(normals: np.ndarray, away: np.ndarray) -> np.ndarray:
    """(P,) cosine between the sculpt's outward ``normals`` nearest some points and the head's
    outward direction ``away`` there: 1 on a sculpt's top side, -1 on its underside."""
    return np.einsum("ij,ij->i", normals, away)


def _under_overhang(closest: np.ndarray, normals: np.ndarray, sdf: HeadSDF, off_head: float) -> np.ndarray:
    """(P,) whether the sculpt surface nearest each trace point (its ``closest`` point and
    outward ``normals``) faces the head from more than ``off_head`` mm off it."""
    c, d, _ = sdf.proximity.query(closest)
    away = (closest - c) / np.maximum(d, 1e-9)[:, None]
    return (np.einsum("ij,ij->i", normals, away) < -FACING_HEAD) & (d > off_head)


#: a sculpt surface whose normal points at the head by more than this cosine faces it
FACING_HEAD = 0.3
#: traced guides run this deep (mm) inside the nearest sculpt surface
DEPTH = 2.5
#: a trace leaves the scalp along the flow, rising by this much of a step per step
RISE = 0.35
#: a trace in the hair follows the mean strand line of this many sculpt points near it, those
#: within LINE_REACH mm that show a line (LINE_STRENGTH, mm⁻¹) within LINE_ANGLE degrees of
#: the field, where there are at least LINE_MIN (as ``blend`` does for the field's voxels)
LINE_NEIGHBOURS, LINE_MIN = 8, 2
LINE_REACH, LINE_ANGLE, LINE_STRENGTH = 6.0, 45.0, 0.02
#: mm: a trace that a closed sculpt's rim ends this soon after it is under the top side is a stub
RIM_STUB = 10.0
#: mm: a falling step that turns away from the head goes on where the sculpt reaches this far
#: below it (along ``down``), within HANG_RADIUS of the line down through it: long hair hangs
#: on below the occiput; a hem that folds under or a curl's roll ends within a few cm
HANG_DEPTH, HANG_RADIUS = 40.0, 20.0
#: mm: ... until the sculpt reaches less than this far below it
HANG_END = 10.0
#: a trace that comes back near its own path from this far along it (mm) has looped
LOOP_ARC = 30.0


class HairBelow:
    """How far down a sculpt reaches below points: its vertices (V, 3) mm seen along ``down``
    (3,) unit, as the lowest of them in each ``cell`` mm square of a plane across it."""

    def __init__(self, points: np.ndarray, down: np.ndarray, *, cell: float = 5.0) -> None:
        g = np.asarray(down, dtype=np.float64)
        g = g / np.linalg.norm(g)
        a = np.eye(3)[int(np.argmin(np.abs(g)))]
        u = np.cross(g, a)
        u /= np.linalg.norm(u)
        self._basis = np.stack([u, np.cross(g, u)], axis=1)
        self._down = g
        self._cell = float(cell)
        pts = np.asarray(points, dtype=np.float64)
        self._flat = pts @ self._basis
        self._depth = pts @ g
        self._grids: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def _grid(self, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """The lowest vertex depth of the cells whose centres lie within ``radius`` of each
        cell's centre (a grid padded by that reach), and the grid's corner on the plane."""
        from scipy.ndimage import maximum_filter

        if radius not in self._grids:
            k = int(np.ceil(radius / self._cell))
            lo = self._flat.min(axis=0) - k * self._cell
            ij = np.floor((self._flat - lo) / self._cell).astype(np.int64)
            lowest = np.full(ij.max(axis=0) + k + 1, -np.inf)
            np.maximum.at(lowest, (ij[:, 0], ij[:, 1]), self._depth)
            off = np.arange(-k, k + 1) * self._cell
            disc = np.hypot(off[:, None], off[None, :]) <= radius + 1e-9
            self._grids[radius] = (maximum_filter(lowest, footprint=disc, mode="constant", cval=-np.inf), lo)
        return self._grids[radius]

    def reaches(self, points: np.ndarray, *, depth: float, radius: float) -> np.ndarray:
        """(P,) bool: a sculpt vertex lies ``depth`` mm or more below each point, in a cell
        whose centre is within ``radius`` mm of that of the point's cell (so up to a cell's
        diagonal farther from the line down through the point)."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        if not len(self._depth):
            return np.zeros(len(p), dtype=bool)
        low, lo = self._grid(float(radius))
        ij = np.floor((p @ self._basis - lo) / self._cell).astype(np.int64)
        inside = np.all((ij >= 0) & (ij < np.array(low.shape)), axis=1)
        out = np.zeros(len(p), dtype=bool)
        out[inside] = low[ij[inside, 0], ij[inside, 1]] >= p[inside] @ self._down + depth
        return out


def bare_seeds(scalp_points: np.ndarray, roots: np.ndarray, *, spacing: float, radius: float) -> np.ndarray:
    """Blue-noise scalp points (``spacing`` mm apart) with no root within ``radius`` mm."""
    seeds = scalp_points[blue_noise(scalp_points, spacing)]
    if len(roots) == 0:
        return seeds
    d, _ = cKDTree(np.atleast_2d(roots)).query(seeds)
    return seeds[d > radius]


def complete_coverage(guides: Guides, *, flow: FlowField, sdf: HeadSDF, volume: HairVolume, scalp: Scalp,
                      params: CompletionParams,
                      step: float, segment_length: float, push_offset: float, attach_distance: float,
                      clear, lines: SculptLines | None = None, down: np.ndarray | None = None) -> tuple[Guides, dict]:
    """``guides`` followed by guides traced from the bare scalp (kind ``field``).

    step, segment_length, push_offset : the tracing step, the resampling step and the distance
        kept from the head (mm); attach_distance : a root this close to the scalp is on it.
    clear : callable Guides -> Guides, the clearance every guide gets (roots kept).
    lines : the sculpt's strand lines, which the traces follow in the hair (None: the field
        alone).
    down : (3,) the unit direction hair hangs along (gravity), for ``params.hang_angle`` (None:
        every step is held to ``params.max_outward_angle``; the pipeline gives None for
        ``rising`` hair, whose falling steps run against it).
    """
    if not params.enabled:
        return guides, {"bare_seeds": 0, "traced": 0, "dropped_short": 0, "dropped_inside": 0, "cut_at_loops": 0}
    seeds = bare_seeds(scalp.points, guides.roots, spacing=params.spacing, radius=params.radius)
    traced = trace_from_scalp(seeds, flow=flow, sdf=sdf, volume=volume, step=step, max_length=params.max_length,
                              min_length=params.min_length, min_cut_length=params.min_cut_length,
                              push_offset=push_offset, segment_length=segment_length,
                              exit_angle=params.exit_angle, max_outward_angle=params.max_outward_angle,
                              overhang=params.overhang, loop_radius=params.loop_radius, lines=lines,
                              down=down, hang_angle=params.hang_angle)
    new = Guides.make(traced.guides, "field")
    dropped_inside = 0
    if len(new):
        new = clear(new)
        body = [g[1:] for g in new.curves]
        inside = sdf.distance(np.concatenate(body)) < 0
        bounds = np.cumsum([0] + [len(b) for b in body])
        ok = np.array([not inside[bounds[k]:bounds[k + 1]].any() for k in range(len(body))])
        dropped_inside = int((~ok).sum())
        new = new.select(ok)
        rd = scalp.distance(new.roots)
        new = new.replace(rootOnScalp=(rd <= attach_distance).astype(np.int64), rootDistance=rd)
    summary = {"bare_seeds": int(len(seeds)), "traced": len(new), "dropped_short": traced.dropped_short,
               "dropped_inside": dropped_inside, "cut_at_loops": traced.cut_at_loops}
    return Guides.concat([guides, new]), summary
