"""§3.5 Connection of guides (after Luo et al. 2013, with the paper's greedy choice).

Candidates: a guide's tip and another guide's root closer than ``max_end_distance``. The
``end_points`` points nearest each of the two ends (20 in all) get a least-squares plane; on
it, a least-squares circle; a candidate whose RMS error is below ``max_rms`` may connect.
Candidates are taken by increasing error, connecting when neither end is connected yet and
no loop would form; each chain of connected guides is refitted with one spline and resampled.
A straight continuation fits a circle of infinite radius: the error is then that of the line.
With the ``flow`` test (beyond the paper, the default) a chain keeps its pieces' own points,
joined by the straight gap or the walk that found the join, and is resampled.

Beyond the paper, :func:`graft_roots` carries a root that lies off the scalp beside another
guide's middle back along that guide to its root, or, walking back against the flow of the
other guides, along the guide whose tip that walk reaches.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..curves import chord_tangents, fit_spline, resample
from ..guides import Guides
from ..params import ConnectionParams


def circle_fit_rms(points: np.ndarray) -> float:
    """RMS distance (mm) of 3-D points from their best plane-then-circle (or line) fit."""
    p = np.asarray(points, dtype=np.float64)
    c = p.mean(axis=0)
    d = p - c
    _, sv, vt = np.linalg.svd(d, full_matrices=False)
    off_plane = d @ vt[2] if len(vt) == 3 else np.zeros(len(p))
    xy = np.stack([d @ vt[0], d @ vt[1]], axis=1)
    # Algebraic (Kåsa) circle fit: x² + y² + D x + E y + F = 0.
    A = np.column_stack([xy, np.ones(len(xy))])
    b = -(xy ** 2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    centre = -sol[:2] / 2
    r2 = centre @ centre - sol[2]
    line_res = xy[:, 1]  # distance from the principal line in the plane
    line_rms = float(np.sqrt(np.mean(line_res ** 2 + off_plane ** 2)))
    if not np.isfinite(r2) or r2 <= 0:
        return line_rms
    circ_res = np.linalg.norm(xy - centre, axis=1) - np.sqrt(r2)
    circ_rms = float(np.sqrt(np.mean(circ_res ** 2 + off_plane ** 2)))
    return min(circ_rms, line_rms)


def connect_guides(guides: Guides, params: ConnectionParams, *, segment_length: float, order: int,
                   smoothing: float, flow_direction=None, lines=None) -> tuple[Guides, dict]:
    """Join guides whose tip and root continue each other.

    Parameters
    ----------
    guides : polylines (mm), root first, about ``segment_length`` apart.
    params : the candidates' reach and test (see :class:`~usdhair.params.ConnectionParams`).
    segment_length, order, smoothing : the resampling step, and the spline refitted through
        guides joined by the paper's ``circle`` test (a chain the ``flow`` test joined keeps
        its pieces' points).
    flow_direction : callable (P, 3) -> (P, 3) unit (line) directions of the hair flow, for
        the ``flow`` test (ignored without it).
    lines : :class:`~usdhair.stages.flowfield.SculptLines`, the sculpt's own strand lines, for
        ``params.trace`` (ignored without it): a tip and a root the straight test refuses join
        where a walk along those lines from the tip reaches the root (see :func:`trace_joins`).

    Returns
    -------
    The joined guides (each keeps its first member's kind and attributes, ``connected`` set)
    and the stage's counts.
    """
    polylines = list(guides.curves)
    n = len(polylines)
    if n < 2:
        return guides, {"candidates": 0, "connections": 0}
    pairs = end_pairs(polylines, params.max_end_distance)
    cands = _candidates(polylines, params, flow_direction, pairs)
    bridges: dict[tuple[int, int], np.ndarray] = {}
    traced = 0
    if params.method == "flow" and params.trace > 0 and lines is not None and len(lines.points):
        straight = {(a, b) for _, a, b in cands}
        extra, bridges = trace_joins(polylines, lines, params, segment_length=segment_length, pairs=pairs,
                                     skip=straight)
        traced = len(extra)
        cands = sorted(cands + extra)
    chains, links = _chains(n, cands)
    curves, first, connected = [], [], []
    for chain in chains:
        if len(chain) == 1:
            curves.append(np.array(polylines[chain[0]], dtype=np.float64))
        else:
            parts = [polylines[chain[0]]]
            for a, b in zip(chain[:-1], chain[1:]):
                if (a, b) in bridges:
                    parts.append(bridges[a, b])
                parts.append(polylines[b])
            joined = np.concatenate(parts)
            if params.method == "circle":
                curves.append(fit_spline(joined, order=order, smoothing=smoothing).to_polyline(segment_length))
            else:
                # the pieces' own points, which lie in their grooves: one spline through a
                # chain rounded each join off its groove (up to the 60° the flow test allows;
                # on the tuning seeds coverage better on 16 of 22 without it, worse on 4)
                curves.append(resample(joined, segment_length))
        first.append(chain[0])
        connected.append(len(chain) > 1)
    out = guides.select(np.array(first, dtype=np.int64)).replace(curves=curves,
                                                                 connected=np.array(connected, dtype=np.int64))
    return out, {"candidates": len(cands), "traced_candidates": traced, "connections": links}


def end_pairs(polylines: list[np.ndarray], reach: float) -> list[list[int]]:
    """Per guide a, the guides b whose root lies within ``reach`` mm of a's tip (a itself
    included when it is that short)."""
    roots = np.array([p[0] for p in polylines])
    tips = np.array([p[-1] for p in polylines])
    return cKDTree(tips).query_ball_tree(cKDTree(roots), r=reach)


def _candidates(polylines: list[np.ndarray], params: ConnectionParams, flow_direction,
                pairs: list[list[int]]) -> list[tuple[float, int, int]]:
    """(cost, a, b): guide a's tip may join guide b's root (``pairs``: :func:`end_pairs`)."""
    k = params.end_points
    cos_max = np.cos(np.radians(params.max_angle))
    cands = []
    for a, bs in enumerate(pairs):
        for b in bs:
            if a == b:
                continue
            pa, pb = polylines[a], polylines[b]
            ta = _end_tangent(pa, k, tip=True)
            tb = _end_tangent(pb, k, tip=False)
            gap = pb[0] - pa[-1]
            g = float(np.linalg.norm(gap))
            if params.method == "circle":
                # The root must continue the tip: same heading, and not behind it.
                if ta @ tb <= 0 or gap @ ta < -0.5 * g:
                    continue
                rms = circle_fit_rms(np.concatenate([pa[-k:], pb[:k]]))
                if rms < params.max_rms:
                    cands.append((rms, a, b))
                continue
            if ta @ tb < cos_max:
                continue
            if g > 2.0:
                u = gap / g
                if u @ ta < cos_max or u @ tb < cos_max:
                    continue
            offset = float(np.linalg.norm(gap - (gap @ ta) * ta))
            if offset > params.max_offset + 0.1 * g:
                continue
            if flow_direction is not None:
                f = flow_direction(0.5 * (pa[-1] + pb[0])[None])[0]
                if abs(f @ ta) < cos_max:
                    continue
            cands.append((g / params.max_end_distance + np.degrees(np.arccos(np.clip(ta @ tb, -1, 1)))
                          / params.max_angle, a, b))
    cands.sort()
    return cands


def trace_joins(polylines: list[np.ndarray], lines, params: ConnectionParams, *, segment_length: float,
                pairs: list[list[int]], skip=frozenset(), step: float = 1.0,
                min_strength: float = 0.02) -> tuple[list[tuple[float, int, int]], dict]:
    """Beyond the paper: tip–root candidates joined by walking the sculpt's strand lines.

    A groove that curls, waves or fades gives fragments whose straight end tangents disagree
    (on the tuning seeds' curly whorl zoo015, 25 tips have a root of their own strand within
    30 mm downstream and the straight test took 2 of them), so the downstream fragment kept a
    root in the middle of the hair and grew straight through it to the scalp. The groove itself
    still shows where the strand goes: from each tip a walk of ``step`` mm follows the sculpt's
    line field
    (signed to go on the way it came; straight on where the sculpt shows no line), held to the
    surface, for up to 1.5 ``max_end_distance``. A root within ``trace`` mm of the walk, met
    heading within ``max_angle`` of the root's own tangent, may join the tip.

    Parameters
    ----------
    polylines : guides (mm), root first, about ``segment_length`` apart.
    lines : the sculpt's strand lines (points, unit unsigned directions, strength in mm⁻¹).
    params : ``max_end_distance`` (mm between tip and root), ``trace`` (mm from the walk),
        ``max_angle`` (degrees).
    pairs : :func:`end_pairs` of the polylines at ``max_end_distance``.
    skip : (tip guide, root guide) pairs already candidates.
    min_strength : below this (mm⁻¹) a line is not shown and the walk goes straight on.

    Returns
    -------
    (cost, a, b) candidates, their cost (the walk's length over ``max_end_distance`` plus the
    arrival angle over ``max_angle``) on the straight test's scale, and {(a, b): the walk's
    points between tip and root, (M, 3) mm}.
    """
    roots = np.array([p[0] for p in polylines])
    tips = np.array([p[-1] for p in polylines])
    a_of = [a for a, bs in enumerate(pairs) for b in bs if a != b and (a, b) not in skip]
    if not a_of:
        return [], {}
    # tangents over about 4 mm: a 20 mm chord misses where a curl turns
    k = max(2, int(round(4.0 / max(segment_length, 1e-9))) + 1)
    tip_tan = np.array([_end_tangent(p, k, tip=True) for p in polylines])
    root_tan = np.array([_end_tangent(p, k, tip=False) for p in polylines])
    starts = np.unique(a_of)
    steps = int(np.ceil(1.5 * params.max_end_distance / step))
    tree = lines.tree
    x = tips[starts].copy()
    h = tip_tan[starts].copy()
    walk = np.empty((steps + 1, len(starts), 3))
    head = np.empty((steps + 1, len(starts), 3))
    walk[0], head[0] = x, h
    for s in range(1, steps + 1):
        _, near = tree.query(x, k=4)
        d = lines.directions[near]
        w = lines.strength[near]
        # the four nearest lines' mean axis, signed along the walk
        d = d * np.sign(np.einsum("pkc,pc->pk", d, h))[..., None]
        m = np.einsum("pk,pkc->pc", w, d)
        norm = np.linalg.norm(m, axis=1)
        shown = (norm > 1e-12) & (w.mean(axis=1) >= min_strength)
        h = np.where(shown[:, None], m / np.maximum(norm, 1e-12)[:, None], h)
        x = x + step * h
        # held to the surface: moved to the nearest lines' centre but for the part along the
        # heading (the step itself)
        c = lines.points[near].mean(axis=1) - x
        x = x + c - np.einsum("pc,pc->p", c, h)[:, None] * h
        walk[s], head[s] = x, h
    cos_max = np.cos(np.radians(params.max_angle))
    col = {int(a): i for i, a in enumerate(starts)}
    every = max(1, int(round(segment_length / step)))
    cands, bridges = [], {}
    for a, bs in enumerate(pairs):
        for b in bs:
            if a == b or (a, b) in skip:
                continue
            i = col[a]
            dist = np.linalg.norm(walk[:, i] - roots[b], axis=1)
            j = int(np.argmin(dist))
            if dist[j] > params.trace or j == 0 or head[j, i] @ root_tan[b] < cos_max:
                continue
            cands.append((j * step / params.max_end_distance
                          + np.degrees(np.arccos(np.clip(head[j, i] @ root_tan[b], -1, 1))) / params.max_angle, a, b))
            bridges[a, b] = walk[1:j:every, i]
    return cands, bridges


def _chains(n: int, cands: list[tuple[float, int, int]]) -> tuple[list[list[int]], int]:
    """Greedy by cost: connect when neither end is connected yet and no loop would form."""
    nxt = np.full(n, -1)
    prv = np.full(n, -1)
    parent = np.arange(n)

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    links = 0
    for _, a, b in cands:
        if nxt[a] >= 0 or prv[b] >= 0:
            continue
        ra, rb = find(a), find(b)
        if ra == rb:
            continue
        nxt[a], prv[b] = b, a
        parent[rb] = ra
        links += 1
    chains = []
    for start in range(n):
        if prv[start] >= 0:
            continue
        chain = [start]
        while nxt[chain[-1]] >= 0:
            chain.append(int(nxt[chain[-1]]))
        chains.append(chain)
    return chains, links


def _end_tangent(points: np.ndarray, k: int, *, tip: bool) -> np.ndarray:
    seg = points[-k:] if tip else points[:k]
    d = seg[-1] - seg[0]
    n = np.linalg.norm(d)
    return d / n if n > 0 else d


#: mm: the other guides' points within this of a graft walk steer it (weights 1 / d², d at
#: least 0.5 mm): a few neighbouring strands, whose waves run in phase with the walk's own
#: (the zoo's grooves lie some 6-14 mm apart); 1 mm steps follow a wave's turn (a median 50°
#: over an 11 mm gap on zoo104) to well within the 4 mm reach
WALK_RADIUS = 8.0
#: mm: a graft walk is grafted onto another guide only within this of that guide's tip: a
#: fragment's walk that meets a guide's middle came from beside that guide, not from its strand
#: (grafting there too: precision worse on 13 of the 22 tuning shots, zoo014 0.919 -> 0.881)
WALK_TIP = 12.0
#: degrees, mm: ... running within WALK_ANGLE of the walk's way there, within WALK_REACH of the
#: walk (tuning seeds against 3 mm: precision better on 10 of 22, coverage on 8, worse on 3 and
#: 5; 5 mm: coverage better on 11 more, the flow median worse on 10; 45° instead of 30°:
#: within a few thousandths)
WALK_ANGLE, WALK_REACH = 30.0, 4.0
#: the other guides' direction steers a walk only where it lies within acos(0.3), some 73°,
#: of the walk's heading (across a crossing strand it goes straight on)
WALK_AGREE = 0.3
#: a walk ends where the other guides' directions near it, weighted, add up to less than this
#: share of their weights (their weighted mean resultant length): at a ponytail's tie
#: (validation shot zoo134) a walk from the tail's base through the tie took a guide from the
#: head, and the flow field along its walk turned the traced guides arriving at the tie (the
#: flow p90 26.7° -> 81.8°; 29.0° with this); 0.8 did not end that walk; on the tuning seeds
#: 0.8, 0.9 and 0.95 are within a few thousandths of no bound
WALK_COHERENCE = 0.9


def _graft_walks(curves: list[np.ndarray], rest: np.ndarray, pts: np.ndarray, tree: cKDTree, tan: np.ndarray,
                 owner: np.ndarray, k_of: np.ndarray, lengths: np.ndarray, *, length: float, reach: float,
                 segment_length: float, lines=None) -> dict[int, tuple[int, int, np.ndarray]]:
    """Walks back from the roots of ``rest`` (guide indices) against the other guides' flow.

    ``pts`` (P, 3) are all guides' points in order (about ``segment_length`` mm apart), ``tree``
    their k-d tree (the one :func:`graft_roots` asks too), ``tan``
    their unit tangents, ``owner`` their guide, ``k_of`` their index in it; ``lengths`` the
    guides' point counts; ``lines`` the sculpt's strand lines (None: the walk is not held to the
    surface).

    Each walk takes ``ceil(length)`` steps of 1 mm (the surface hold below moves it sideways
    too), starting against its guide's heading over its first 8 mm; each step heads against the
    mean direction of the other guides' points within :data:`WALK_RADIUS` (the 24 nearest
    points, some three guides at 2 mm spacing; straight on where there are none or where that
    direction does not agree with the heading, see :data:`WALK_AGREE`; where those directions
    disagree among themselves, :data:`WALK_COHERENCE`, the walk ends) and is
    held to the sculpt's surface (moved to the centre of the 4 nearest of ``lines``' points but
    for the part along the heading, as :func:`trace_joins` holds its walks). A walk ends at the
    first step within ``reach`` mm of a point of another guide (among the 16 points nearest the
    step), past its root and within :data:`WALK_TIP` of its tip, whose direction lies within
    :data:`WALK_ANGLE` of the way the walk goes (against its heading).

    Returns
    -------
    {guide: (the other guide, the index of its point there, (M, 3) the walk's points from the
    step before the one that met it back to the first step: neither that point, nor the step
    that met it, nor the root)} for the walks that ended so.
    """
    found: dict[int, tuple[int, int, np.ndarray]] = {}
    if not len(rest) or length <= 0:
        return found
    k8 = max(2, int(round(8.0 / max(segment_length, 1e-9))) + 1)
    x = np.array([curves[i][0] for i in rest], dtype=np.float64).reshape(-1, 3)
    h = -np.array([_end_tangent(curves[i], k8, tip=False) for i in rest]).reshape(-1, 3)
    tip_from = lengths - 1 - WALK_TIP / max(segment_length, 1e-9)
    cos_w = np.cos(np.radians(WALK_ANGLE))
    alive = np.ones(len(rest), dtype=bool)
    path = np.empty((int(np.ceil(length)), len(rest), 3))
    k = min(24, len(pts))
    for s in range(len(path)):
        idx = np.flatnonzero(alive)
        if not len(idx):
            break
        d, j = tree.query(x[idx], k=k, distance_upper_bound=WALK_RADIUS)
        d, j = d.reshape(len(idx), k), j.reshape(len(idx), k)
        ok = np.isfinite(d)
        jj = np.where(ok, j, 0)
        ok &= owner[jj] != rest[idx][:, None]
        w = np.where(ok, 1.0 / np.maximum(d, 0.5) ** 2, 0.0)
        v = -np.einsum("pk,pkc->pc", w, tan[jj])
        size = np.linalg.norm(v, axis=1)
        v /= np.maximum(size, 1e-12)[:, None]
        # where the other guides disagree (a tie, a whorl's centre, strands crossing), their
        # flow says nothing of where this hair came from: the walk ends there, ungrafted
        total = w.sum(axis=1)
        lost = (total > 0) & (size < WALK_COHERENCE * total)
        alive[idx[lost]] = False
        steer = ((size > 1e-9) & (np.einsum("pc,pc->p", v, h[idx]) > WALK_AGREE))[~lost]
        v, idx = v[~lost], idx[~lost]
        if not len(idx):
            break
        me = rest[idx][:, None]
        h[idx[steer]] = v[steer]
        x[idx] += h[idx]
        if lines is not None and len(lines.points):
            _, near = lines.tree.query(x[idx], k=min(4, len(lines.points)))
            c = lines.points[near.reshape(len(idx), -1)].mean(axis=1) - x[idx]
            x[idx] += c - np.einsum("pc,pc->p", c, h[idx])[:, None] * h[idx]
        path[s, idx] = x[idx]
        # the points (nearest first) where the walk meets another guide's tip, running its way
        d, j = tree.query(x[idx], k=min(16, len(pts)), distance_upper_bound=reach)
        d, j = d.reshape(len(idx), -1), j.reshape(len(idx), -1)
        jj = np.where(np.isfinite(d), j, 0)
        hit = (np.isfinite(d) & (owner[jj] != me) & (k_of[jj] > 0) & (k_of[jj] >= tip_from[owner[jj]])
               & (np.einsum("pkc,pc->pk", tan[jj], -h[idx]) >= cos_w))
        for r in np.flatnonzero(hit.any(axis=1)):
            t = jj[r, np.argmax(hit[r])]
            found[int(rest[idx[r]])] = (int(owner[t]), int(k_of[t]), path[:s, idx[r]][::-1].copy())
            alive[idx[r]] = False
    return found


def graft_roots(guides: Guides, params: ConnectionParams, *, scalp_distance, segment_length: float,
                reach: int = 4, lines=None, min_strength: float = 0.02) -> tuple[Guides, dict]:
    """Beyond the paper: a guide whose root lies off the scalp beside another guide, heading
    the way that guide runs there, is carried back along it to its root.

    A groove tracer stops where its valley runs into a valley already traced (grooves that
    merge in a Y, a wave whose trace crossed into its neighbour), so such a root sits in the
    middle of the hair, and growth from it to the scalp cut straight through the hair (95 % of
    those grown points more than 2 mm from any strand on the curly tuning shots). The strand
    there comes from where the other guide comes from: the grafted guide is the other's
    points up to the junction, then its own. Grafts are followed in chains (the other may be
    grafted too); a loop of them (round a whorl) is cut at its first guide.

    A root off the scalp that no such graft takes, a wavy or interrupted groove's fragment whose
    join the connection tests refused, walks back against the other guides' flow for up to
    ``params.graft_walk`` mm (see :func:`_graft_walks`); where the walk meets another guide's
    tip region, running its way, it is grafted there: that guide's points up to there, the
    walk, then its own (on the tuning seeds against straight growth from mid-strand: precision
    better on 15 of 22, the flow median on 12, coverage on 11).

    Parameters
    ----------
    guides : polylines (mm), root first, about ``segment_length`` apart.
    params : ``graft_distance`` (mm; 0 turns grafting off, walks included), ``graft_walk``
        (mm; 0: no walks) and ``graft_angle`` (degrees)
        between the guide's heading at its root and the other guide's at the junction; beyond
        ``graft_line_angle`` a graft also needs ``lines`` to show a strand line at the junction
        within that angle of the other guide (a wide graft follows hair the sculpt shows, not a
        guide that runs across the strands, as at a whorl's centre).
    scalp_distance : callable (P, 3) -> (P,) mm to the scalp; roots within ``graft_distance``
        of it are where hair grows already and are left alone.
    reach : points before and after a point its tangent is taken over.
    lines : the sculpt's strand lines (:class:`~usdhair.stages.flowfield.SculptLines`), for
        grafts wider than ``graft_line_angle``; without them there are none.
    min_strength : below this (mm⁻¹) the sculpt shows no line.

    Returns
    -------
    The guides, grafted ones with ``connected`` set, and the stage's counts (``grafted`` in
    all, ``walked`` of them by a walk).
    """
    n = len(guides)
    if n < 2 or params.graft_distance <= 0:
        return guides, {"grafted": 0, "walked": 0}
    curves = [np.asarray(c, dtype=np.float64) for c in guides.curves]
    lengths = np.array([len(c) for c in curves])
    pts = np.concatenate(curves)
    owner = np.repeat(np.arange(n), lengths)
    start = np.cumsum(lengths) - lengths
    k_of = np.arange(len(pts)) - start[owner]
    tan = np.concatenate([chord_tangents(c, reach) for c in curves])
    heading = tan[start]  # at the root: the chord to ``reach`` points on
    off = np.flatnonzero(np.asarray(scalp_distance(guides.roots)) > params.graft_distance)
    cos_max = np.cos(np.radians(params.graft_angle))
    cos_line = np.cos(np.radians(params.graft_line_angle))
    tip_points = int(np.ceil(params.graft_distance / segment_length))
    tree = cKDTree(pts) if len(off) else None
    hits = tree.query_ball_point(pts[start[off]], params.graft_distance) if len(off) else []
    parent = np.full(n, -1)
    junction = np.zeros(n, dtype=np.int64)
    for i, near in zip(off, hits):
        near = np.asarray(near, dtype=np.int64)
        # another guide's points past its root and short of its tip (a root beside a tip is a
        # join's, see connect_guides), running the same way
        near = near[(owner[near] != i) & (k_of[near] > 0) & (k_of[near] < lengths[owner[near]] - 1 - tip_points)]
        c = tan[near] @ heading[i]
        ok = c >= max(cos_line, cos_max)
        wide = np.flatnonzero(~ok & (c >= cos_max))  # within graft_angle, beyond graft_line_angle
        if len(wide) and lines is not None:
            _, jl = lines.tree.query(pts[near[wide]])
            along = np.abs(np.einsum("ij,ij->i", lines.directions[jl], tan[near[wide]]))
            ok[wide[(lines.strength[jl] >= min_strength) & (along >= cos_line)]] = True
        near = near[ok]
        if len(near):
            j = near[np.argmin(np.linalg.norm(pts[near] - pts[start[i]], axis=1))]
            parent[i], junction[i] = owner[j], k_of[j]
    walks = _graft_walks(curves, off[parent[off] < 0], pts, tree, tan, owner, k_of, lengths,
                         length=params.graft_walk, reach=WALK_REACH, segment_length=segment_length, lines=lines)
    for i, (o, k, _) in walks.items():
        parent[i], junction[i] = o, k
    # a loop of grafts (round a whorl) is cut at the first of its guides; a chain that runs
    # into a loop it is not part of is left for that guide to cut
    for i in range(n):
        seen, j = {i}, parent[i]
        while j >= 0:
            if j == i:
                parent[i] = -1
                break
            if j in seen:
                break
            seen.add(j)
            j = parent[j]
    done: dict[int, np.ndarray] = {}
    for i in range(n):
        # up the chain to a guide already done (or not grafted), then down it again
        chain, j = [], i
        while j >= 0 and j not in done:
            chain.append(j)
            j = parent[j]
        for j in reversed(chain):
            o = parent[j]
            if o < 0:
                done[j] = curves[j]
            else:
                head = done[o][:len(done[o]) - len(curves[o]) + junction[j] + 1]
                done[j] = np.concatenate([head, walks[j][2] if j in walks else np.zeros((0, 3)), curves[j]])
    grafted = parent >= 0
    out = [resample(done[i], segment_length) if grafted[i] else curves[i] for i in range(n)]
    connected = guides.get("connected") | grafted.astype(np.int64)
    walked = int(sum(grafted[i] for i in walks))
    return guides.replace(curves=out, connected=connected), {"grafted": int(grafted.sum()), "walked": walked}
