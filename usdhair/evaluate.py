"""Quality of written guides against ground truth: the sculpt zoo's metrics.

Everything here measures with exact geometry from libigl (closest points on triangles,
generalized winding numbers), never with the pipeline's own fields, so that a defect of the
pipeline cannot hide itself. All inputs are world millimetres, polylines root first.

Guide kinds come from ``primvars:usdhair:strategy``: **curvature guides** are those whose
path came from curvature analysis of the sculpt (:data:`CURVATURE_KINDS`: the strategies of
:mod:`usdhair.stages.guides` and fragments joined from them); every other kind (``field``, …)
is **traced**.

Metrics of :func:`zoo_metrics` (one shot):

* ``truth_coverage_2mm_aligned``: share of visible-truth points with a guide point of any
  kind within 2 mm whose tangent is within 20° of the truth's (same direction);
  ``truth_coverage_4mm``: within 4 mm, any direction.
* ``curv_precision_2mm``: share of curvature-guide points within 2 mm of a whole strand.
* ``flow_dir_err_deg_median`` / ``_p90``: angle between each written guide's tangent and the
  nearest whole strand's tangent, at guide points within 15 mm of a strand (where strands of
  several layers are within reach, those of the outermost layer); ``dir_reversed_frac``:
  share of guides most of whose such points are more than 120° off.
* ``vdb_flow_dir_err_deg_median`` / ``_p90``: the written flow field sampled (nearest voxel)
  along the visible truth, an inactive or zero voxel counting as 90°;
  ``vdb_flow_defined_share``: share of those points with an active, non-zero voxel.
* ``stray_points_5mm``, ``max_stray_mm``: guide points more than 5 mm outside the hair
  volume: the interior of a closed sculpt, or for an open one the layer between the head and
  the shell (a point whose nearest head point and nearest shell point lie on opposite sides of
  it, tested 1 mm off the head for a point on it); the gap between the scalp and the sculpt
  counts as inside for both.
* ``off_sheet_points_8mm``, ``max_off_sheet_mm`` (an open shell only; 0 for a closed one):
  guide points (as written) beyond the scalp (their nearest head point off it, more than 1 mm
  off the head) that lie more than :data:`OFF_SHEET` mm from the shell, and the largest such
  distance. Beyond the scalp an open shell's hair is the sheet itself (long hair, a bob's
  flare): the stray metric's layer between head and shell also takes in the air under the
  hanging sheet, where growth from the sheet to the scalp crosses it unseen by that metric.
* ``scalp_bare_15mm``: share of the scalp under the hair (its area within :data:`UNDER_HAIR`
  mm of the sculpt, sampled evenly) farther than 15 mm from every guide root on the scalp
  (within 1 mm of it): a groom interpolates its hair from the guides rooted near it, and where
  none is the scalp's hair follows guides from far off (coverage completion seeds a trace
  every 6 mm where no root is within 10 mm: this is the scalp its traces did not reach).
* ``roots_on_scalp``: share of guide roots within 1 mm of a scalp triangle;
  ``points_inside_head``: guide points inside the head (winding number ≥ ½, more than
  0.01 mm from its surface); ``guides_by_kind``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .curves import length, resample, resampled_with_tangents
from .geometry import area_samples, is_closed

#: mm: beyond the scalp, a guide point farther than this from an open shell is off the sheet
#: (the zoo's hair lies a median 8-14 mm over the scalp; hanging hair is thinner than that)
OFF_SHEET = 8.0
#: strategies whose guides come from curvature analysis of the sculpt
CURVATURE_KINDS = frozenset({"shortest", "skeleton", "groove", "joined"})
STEP = 0.5  # mm: guides and truth are compared densely resampled at this spacing
#: mm: the scalp this near the sculpt is under the hair (the zoo's hair lies 8-14 mm over it)
UNDER_HAIR = 25.0


def _dense(curves: list[np.ndarray], step: float = STEP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points, unit tangents and owner index of curves resampled every ``step`` mm."""
    return resampled_with_tangents(curves, step)


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0)))


@dataclass(frozen=True, eq=False)
class Truth:
    """Ground truth of one shot (world mm).

    visible : visible groove polylines; whole : whole strands (root first), one per strand;
    layer : (len(whole),) layer of each strand; head_points, head_triangles : the head as
    authored; scalp_triangles : (M,) bool over ``head_triangles``.
    """

    visible: list[np.ndarray]
    whole: list[np.ndarray]
    layer: np.ndarray
    head_points: np.ndarray
    head_triangles: np.ndarray
    scalp_triangles: np.ndarray


def coverage(guide_pts: np.ndarray, guide_tan: np.ndarray, truth_pts: np.ndarray, truth_tan: np.ndarray, *,
             radius: float, max_angle: float | None) -> float:
    """Share of truth points with a guide point within ``radius`` (and tangent within
    ``max_angle`` degrees, when given)."""
    if len(truth_pts) == 0:
        return float("nan")
    if len(guide_pts) == 0:
        return 0.0
    tree = cKDTree(guide_pts)
    if max_angle is None:
        d, _ = tree.query(truth_pts, distance_upper_bound=radius)
        return float(np.mean(np.isfinite(d)))
    cos = np.cos(np.radians(max_angle))
    hit = np.zeros(len(truth_pts), dtype=bool)
    for i, nb in enumerate(tree.query_ball_point(truth_pts, radius)):
        if nb:
            hit[i] = bool(np.any(guide_tan[nb] @ truth_tan[i] >= cos))
    return float(hit.mean())


def flow_errors(guide_pts: np.ndarray, guide_tan: np.ndarray, strand_pts: np.ndarray, strand_tan: np.ndarray,
                strand_layer: np.ndarray, *, radius: float = 15.0) -> tuple[np.ndarray, np.ndarray]:
    """Per guide point, the angle (degrees) to the nearest strand point of the outermost layer
    within ``radius``; and which guide points had one."""
    tree = cKDTree(strand_pts)
    d, idx = tree.query(guide_pts, k=min(48, len(strand_pts)), distance_upper_bound=radius)
    d, idx = np.atleast_2d(d), np.atleast_2d(idx)
    ok = np.isfinite(d)
    has = ok.any(axis=1)
    lay = np.where(ok, strand_layer[np.minimum(idx, len(strand_pts) - 1)], -1)
    top = lay.max(axis=1)
    # the nearest candidate of the outermost layer (candidates are sorted by distance)
    pick = np.argmax(lay == top[:, None], axis=1)
    j = idx[np.arange(len(idx)), pick]
    ang = np.full(len(guide_pts), np.nan)
    ang[has] = _angles(guide_tan[has], strand_tan[j[has]])
    return ang, has


def _aabb(points: np.ndarray, triangles: np.ndarray):
    import igl

    V = np.ascontiguousarray(points, dtype=np.float64)
    F = np.ascontiguousarray(triangles, dtype=np.int64)
    tree = igl.AABB()
    tree.init(V, F)
    return tree, V, F


def closest(points: np.ndarray, triangles: np.ndarray, queries: np.ndarray, *,
            faces: bool = False) -> tuple[np.ndarray, ...]:
    """Exact distances (mm) and closest points of ``queries`` on a triangle mesh (libigl);
    with ``faces``, the triangle of each closest point too."""
    q = np.ascontiguousarray(np.atleast_2d(queries), dtype=np.float64)
    if len(q) == 0:
        return (np.zeros(0), np.zeros((0, 3))) + ((np.zeros(0, dtype=np.int64),) if faces else ())
    tree, V, F = _aabb(points, triangles)
    sq, tri, c = tree.squared_distance(V, F, q)
    out = (np.sqrt(np.maximum(sq, 0.0)), c)
    return out + (np.asarray(tri),) if faces else out


def winding(points: np.ndarray, triangles: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """Generalized winding numbers of ``queries`` (≈1 inside a closed mesh, 0 outside)."""
    import igl

    q = np.ascontiguousarray(np.atleast_2d(queries), dtype=np.float64)
    if len(q) == 0:
        return np.zeros(0)
    bvh = igl.FastWindingNumberBVH()
    bvh.init(np.ascontiguousarray(points, dtype=np.float64), np.ascontiguousarray(triangles, dtype=np.int64))
    return np.asarray(bvh.winding_number(q))


def stray_distances(points: np.ndarray, hair_points: np.ndarray, hair_triangles: np.ndarray,
                    head_points: np.ndarray, head_triangles: np.ndarray) -> np.ndarray:
    """(P,) mm outside the hair volume (0 inside; see the module docstring)."""
    p = np.atleast_2d(points)
    d_hair, c_hair = closest(hair_points, hair_triangles, p)
    d_head, c_head, tri = closest(head_points, head_triangles, p, faces=True)
    # on the head itself (a root) the nearest head point is the point: test 1 mm off the
    # surface instead
    t = head_points[head_triangles[tri]]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    on = d_head < 1.0
    if on.any():
        # whatever the head's winding, the normal that leaves it
        flip = winding(head_points, head_triangles, c_head[on] + n[on]) > 0.5
        n[np.flatnonzero(on)[flip]] *= -1.0
    q = np.where(on[:, None], c_head + n, p)
    between = np.einsum("ij,ij->i", c_head - q, c_hair - q) < 0
    inside = between
    if is_closed(hair_triangles):
        inside = inside | (winding(hair_points, hair_triangles, p) >= 0.5)
    return np.where(inside, 0.0, d_hair)


def off_sheet_distances(points: np.ndarray, hair_points: np.ndarray, hair_triangles: np.ndarray,
                        head_points: np.ndarray, head_triangles: np.ndarray,
                        scalp_triangles: np.ndarray) -> np.ndarray:
    """(P,) mm from an open shell of the points beyond the scalp (see the module docstring);
    0 over the scalp (the nearest head point on it, within 0.5 mm), within 1 mm of the head,
    and everywhere for a closed sculpt (its inside is the hair: the stray metric judges it).

    ``scalp_triangles``: (M,) bool over ``head_triangles``.
    """
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    out = np.zeros(len(p))
    if not len(p) or is_closed(hair_triangles):
        return out
    d_head, _ = closest(head_points, head_triangles, p)
    scalp = np.asarray(head_triangles)[np.asarray(scalp_triangles, dtype=bool)]
    d_scalp = closest(head_points, scalp, p)[0] if len(scalp) else np.full(len(p), np.inf)
    # (the pipeline's volume has its own test: the metric shares none of its code)
    beyond = np.flatnonzero((d_scalp > d_head + 0.5) & (d_head > 1.0))
    if len(beyond):
        out[beyond] = closest(hair_points, hair_triangles, p[beyond])[0]
    return out


def _field_metrics(flow_sampler, vp: np.ndarray, vt: np.ndarray) -> dict:
    """The flow field's angle to the visible strands' tangents ``vt`` at their points ``vp``
    (degrees; 90 where the field is not defined)."""
    if flow_sampler is None or not len(vp):
        return {"vdb_flow_dir_err_deg_median": float("nan"), "vdb_flow_dir_err_deg_p90": float("nan"),
                "vdb_flow_defined_share": 0.0}
    v, active = flow_sampler(vp)
    n = np.linalg.norm(v, axis=1)
    good = active & (n > 1e-6)
    a = np.full(len(vp), 90.0)
    a[good] = _angles(v[good] / n[good, None], vt[good])
    return {"vdb_flow_dir_err_deg_median": float(np.median(a)), "vdb_flow_dir_err_deg_p90": float(np.percentile(a, 90)),
            "vdb_flow_defined_share": float(good.mean())}


def zoo_metrics(curves: list[np.ndarray], kinds: np.ndarray, truth: Truth, *, hair_points: np.ndarray,
                hair_triangles: np.ndarray, flow_sampler=None) -> dict:
    """The metrics of the module docstring for one shot's written guides.

    Parameters
    ----------
    curves : (K_i, 3) guides as written, world mm, root first.
    kinds : (len(curves),) ``usdhair:strategy`` of each.
    truth : the shot's :class:`Truth`.
    hair_points, hair_triangles : the sculpt (world mm).
    flow_sampler : callable (P, 3) world mm -> ((P, 3) world directions, (P,) bool active), or
        None when there is no flow field.
    """
    kinds = np.asarray(kinds).astype(str)
    gp, gt, gown = _dense(curves)
    vp, vt, _ = _dense(truth.visible)
    wp, wt, wown = _dense(truth.whole)
    out: dict = {"guides": len(curves),
                 "guides_by_kind": {k: int(np.sum(kinds == k)) for k in sorted(set(kinds.tolist()))}}
    out["truth_coverage_2mm_aligned"] = coverage(gp, gt, vp, vt, radius=2.0, max_angle=20.0)
    out["truth_coverage_4mm"] = coverage(gp, gt, vp, vt, radius=4.0, max_angle=None)
    curv = np.isin(kinds, list(CURVATURE_KINDS))
    cmask = curv[gown] if len(gown) else np.zeros(0, dtype=bool)
    if cmask.any():
        d, _ = cKDTree(wp).query(gp[cmask])
        out["curv_precision_2mm"] = float(np.mean(d <= 2.0))
    else:
        out["curv_precision_2mm"] = float("nan")
    out["curvature_guides"] = int(curv.sum())
    ang, has = flow_errors(gp, gt, wp, wt, np.asarray(truth.layer)[wown]) if len(gp) else (np.zeros(0), np.zeros(0, bool))
    if has.any():
        out["flow_dir_err_deg_median"] = float(np.median(ang[has]))
        out["flow_dir_err_deg_p90"] = float(np.percentile(ang[has], 90))
        off = np.bincount(gown[has], weights=(ang[has] > 120.0).astype(float), minlength=len(curves))
        cnt = np.bincount(gown[has], minlength=len(curves))
        matched = cnt > 0
        out["dir_reversed_frac"] = float(np.mean(off[matched] / cnt[matched] > 0.5))
    else:
        out.update(flow_dir_err_deg_median=float("nan"), flow_dir_err_deg_p90=float("nan"),
                   dir_reversed_frac=float("nan"))
    out.update(_field_metrics(flow_sampler, vp, vt))
    written = np.concatenate(curves) if curves else np.zeros((0, 3))
    stray = stray_distances(written, hair_points, hair_triangles, truth.head_points, truth.head_triangles)
    out["stray_points_5mm"] = int(np.sum(stray > 5.0))
    out["max_stray_mm"] = float(stray.max()) if len(stray) else 0.0
    off = off_sheet_distances(written, hair_points, hair_triangles, truth.head_points, truth.head_triangles,
                              truth.scalp_triangles)
    out["off_sheet_points_8mm"] = int(np.sum(off > OFF_SHEET))
    out["max_off_sheet_mm"] = float(off.max()) if len(off) else 0.0
    roots = np.array([c[0] for c in curves]) if curves else np.zeros((0, 3))
    scalp = truth.head_triangles[np.asarray(truth.scalp_triangles, dtype=bool)]
    d_root, _ = closest(truth.head_points, scalp, roots)
    out["roots_on_scalp"] = float(np.mean(d_root <= 1.0)) if len(roots) else float("nan")
    # a root off the scalp (a guide never grown to it) guides no hair growing there
    out["scalp_bare_15mm"] = scalp_bare_share(roots[d_root <= 1.0] if len(roots) else roots, truth.head_points,
                                              scalp, hair_points, hair_triangles, radius=15.0)
    w = winding(truth.head_points, truth.head_triangles, written)
    d_head, _ = closest(truth.head_points, truth.head_triangles, written)
    out["points_inside_head"] = int(np.sum((w >= 0.5) & (d_head > 0.01)))
    return out


def scalp_bare_share(roots: np.ndarray, head_points: np.ndarray, scalp_triangles: np.ndarray,
                     hair_points: np.ndarray, hair_triangles: np.ndarray, *, radius: float,
                     samples: int = 20000, seed: int = 0) -> float:
    """Share of the scalp under the hair farther than ``radius`` mm from every root.

    Parameters
    ----------
    roots : (R, 3) guide roots, mm.
    head_points : (N, 3) mm; scalp_triangles : (S, 3) the scalp's triangles of the head.
    hair_points, hair_triangles : the sculpt, mm.
    samples, seed : the scalp is sampled evenly by area at this many points (seeded: the
        same shot gives the same share); those within :data:`UNDER_HAIR` mm of the sculpt
        count. NaN when none does; 1 when there are no roots.
    """
    P = np.asarray(head_points, dtype=np.float64)
    T = np.asarray(scalp_triangles, dtype=np.int64).reshape(-1, 3)
    area = 0.5 * np.linalg.norm(np.cross(P[T[:, 1]] - P[T[:, 0]], P[T[:, 2]] - P[T[:, 0]]), axis=1)
    if not len(T) or area.sum() <= 0:
        return float("nan")
    k, w = area_samples(area, samples, np.random.default_rng(seed))
    x = np.einsum("nk,nkd->nd", w, P[T[k]])
    d_hair, _ = closest(hair_points, hair_triangles, x)
    x = x[d_hair <= UNDER_HAIR]
    if not len(x):
        return float("nan")
    if not len(roots):
        return 1.0
    d, _ = cKDTree(np.asarray(roots, dtype=np.float64).reshape(-1, 3)).query(x)
    return float(np.mean(d > radius))


def resolution_pair(low: list[np.ndarray], high: list[np.ndarray]) -> dict:
    """Curvature guides of one sculpt at two resolutions: count ratio (high / low) and the
    median Hausdorff distance (mm) between each guide and the guide of the other set nearest
    to it by mean distance (both ways)."""
    out = {"resolution_guide_count_ratio": (len(high) / len(low)) if low else float("nan")}
    if not low or not high:
        out["resolution_hausdorff_mm_median"] = float("nan")
        return out
    dl = [resample(np.asarray(c, dtype=np.float64), STEP) for c in low]
    dh = [resample(np.asarray(c, dtype=np.float64), STEP) for c in high]
    trees_l = [cKDTree(c) for c in dl]
    trees_h = [cKDTree(c) for c in dh]
    cents_l = np.array([c.mean(axis=0) for c in dl])
    cents_h = np.array([c.mean(axis=0) for c in dh])

    def one_way(src, dst, dst_trees, dst_cents):
        near = cKDTree(dst_cents)
        out = []
        for c in src:
            _, cand = near.query(c.mean(axis=0), k=min(8, len(dst)))
            best, best_mean = None, np.inf
            for j in np.atleast_1d(cand):
                m = float(dst_trees[j].query(c)[0].mean())
                if m < best_mean:
                    best, best_mean = j, m
            a = dst_trees[best].query(c)[0].max()
            b = cKDTree(c).query(dst[best])[0].max()
            out.append(max(a, b))
        return out
    h = one_way(dl, dh, trees_h, cents_h) + one_way(dh, dl, trees_l, cents_l)
    out["resolution_hausdorff_mm_median"] = float(np.median(h))
    return out


def guide_quality(guides: list[np.ndarray], truth: list[np.ndarray], *, tolerance: float = 4.0,
                  step: float = 0.5) -> dict[str, float]:
    """Coverage, precision and direction of guides against reference strands (the bundled
    samples' measure).

    Returns
    -------
    dict with
      ``coverage``: share of reference points within ``tolerance`` mm of a guide;
      ``precision``: share of guide points within ``tolerance`` mm of a reference strand;
      ``direction_median_deg``: median angle between guide and reference tangents at the guide
        points that match (0 = same direction, 180 = reversed);
      ``reversed_share``: share of guides most of whose matched points run against the reference;
      ``guides``, ``length_p10/p50/p90`` (mm).
    """
    gp, gt, gown = _dense(guides, step)
    tp, tt, _ = _dense(truth, step)
    out: dict[str, float] = {"guides": float(len(guides))}
    lengths = np.array([length(np.asarray(g)) for g in guides]) if guides else np.zeros(1)
    for q in (10, 50, 90):
        out[f"length_p{q}"] = float(np.percentile(lengths, q))
    if len(gp) == 0 or len(tp) == 0:
        out.update(coverage=0.0, precision=0.0, direction_median_deg=float("nan"), reversed_share=float("nan"))
        return out
    d_t, _ = cKDTree(gp).query(tp)
    out["coverage"] = float(np.mean(d_t <= tolerance))
    d_g, nearest = cKDTree(tp).query(gp)
    match = d_g <= tolerance
    out["precision"] = float(np.mean(match))
    if match.any():
        cos = np.clip(np.einsum("ij,ij->i", gt[match], tt[nearest[match]]), -1, 1)
        out["direction_median_deg"] = float(np.degrees(np.median(np.arccos(cos))))
        votes = np.bincount(gown[match], weights=np.sign(cos), minlength=len(guides))
        counted = np.bincount(gown[match], minlength=len(guides)) > 0
        out["reversed_share"] = float(np.mean(votes[counted] < 0)) if counted.any() else float("nan")
    else:
        out["direction_median_deg"] = float("nan")
        out["reversed_share"] = float("nan")
    return out


def flow_sampler(layer_info: dict):
    """Nearest-voxel sampler of a written flow grid (see :func:`usdhair.usd.writer.read_flow_volume`):
    world mm -> (world unit directions, active)."""
    from . import vdb

    grids, _ = vdb.read_grids(layer_info["vdb"])
    grid = grids[layer_info["field"]]
    # inactive voxels read as the background, a zero vector: "active and non-zero" is non-zero
    dense, lo = vdb.grid_to_dense(grid)
    i2w = vdb.grid_index_to_world(grid)            # index -> prim-local stage units
    to_world = layer_info["parent_to_world"]        # prim-local -> world stage units
    mm = layer_info["mm_per_unit"]
    w2i = np.linalg.inv(i2w @ to_world)             # world stage units -> index
    lin = to_world[:3, :3]

    def sample(points_mm: np.ndarray):
        p = np.atleast_2d(points_mm) / mm
        ijk = np.rint(p @ w2i[:3, :3] + w2i[3, :3]).astype(np.int64) - lo
        ok = np.all((ijk >= 0) & (ijk < np.array(dense.shape[:3])), axis=1)
        v = np.zeros((len(p), 3))
        k = ijk[ok]
        v[ok] = dense[k[:, 0], k[:, 1], k[:, 2]]
        act = np.linalg.norm(v, axis=1) > 1e-6
        return v @ lin, act
    return sample


def score_layer(layer: str, truth: Truth, *, hair_points: np.ndarray, hair_triangles: np.ndarray) -> dict:
    """:func:`zoo_metrics` of a layer written by ``usdhair process`` (guides and flow VDB)."""
    from .usd.writer import read_flow_volume, read_guides

    g = read_guides(layer)
    xf = g["parent_to_world"]
    mm = g["mm_per_unit"]
    curves = [(c @ xf[:3, :3] + xf[3, :3]) * mm for c in g["curves"]]
    kinds = g["primvars"].get("strategy", np.array(["unknown"] * len(curves)))
    vol = read_flow_volume(layer)
    sampler = flow_sampler(vol) if vol is not None else None
    return zoo_metrics(curves, kinds, truth, hair_points=hair_points, hair_triangles=hair_triangles,
                       flow_sampler=sampler)


# ------------------------------------------------------------------------------ strands
def part_crossings(strands: np.ndarray, parting_points: np.ndarray, gravity: np.ndarray, *, radius: float = 10.0,
                   inset: float = 10.0) -> np.ndarray:
    """(n,) bool: the strands (n, m, 3) that cross the part: one of their segments crosses the
    parting plane (:func:`usdhair.interop.parting_plane`) within ``radius`` mm of a painted
    parting point and at least ``inset`` mm inside the line's ends (beyond them hair does
    cross the plane: the zoo's flow radiates from the ends of its parting segment)."""
    from .interop import parting_plane

    c, n = parting_plane(parting_points, gravity)
    along = np.cross(n, -np.asarray(gravity, dtype=np.float64))
    along /= np.linalg.norm(along)
    t_part = (parting_points - c) @ along
    h = (strands - c) @ n                                     # (n, m)
    s_idx, j = np.nonzero(h[:, :-1] * h[:, 1:] < 0)
    hit = np.zeros(len(strands), dtype=bool)
    if len(s_idx):
        a, b = strands[s_idx, j], strands[s_idx, j + 1]
        ha, hb = h[s_idx, j], h[s_idx, j + 1]
        x = a + (ha / (ha - hb))[:, None] * (b - a)
        t = (x - c) @ along
        d, _ = cKDTree(parting_points).query(x)
        zone = (d <= radius) & (t >= t_part.min() + inset) & (t <= t_part.max() - inset)
        hit[s_idx[zone]] = True
    return hit


def outer_surface_samples(hair_points: np.ndarray, hair_triangles: np.ndarray, head_points: np.ndarray,
                          head_triangles: np.ndarray, count: int, seed: int = 0) -> np.ndarray:
    """(≤ count, 3) points spread evenly (by area) over the sculpt's outer surface, mm: for a
    closed sculpt the faces whose outward normal points away from the nearest head point (not
    its inner shell), for an open shell the whole shell."""
    rng = np.random.default_rng(seed)
    tri = hair_points[hair_triangles]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(nrm, axis=1)
    f, w = area_samples(area, count, rng)
    p = np.einsum("nk,nkd->nd", w, tri[f])
    if not is_closed(hair_triangles):
        return p
    n = nrm[f] / np.maximum(2.0 * area[f], 1e-30)[:, None]
    # the volume's outward normal, whatever the mesh's winding
    n[winding(hair_points, hair_triangles, p + 0.05 * n) >= 0.5] *= -1.0
    _, c_head = closest(head_points, head_triangles, p)
    return p[np.einsum("ij,ij->i", p - c_head, n) > 0]


def densified(strands: np.ndarray, step: float = 1.0) -> np.ndarray:
    """(P, 3) points of strands (n, m, 3) with every segment split into pieces of at most
    ``step`` mm, all strands at once (grouped by how finely each needs it)."""
    seg = np.linalg.norm(np.diff(strands, axis=1), axis=2)
    sub = np.maximum(1, np.ceil(seg.max(axis=1, initial=0.0) / step)).astype(np.int64)
    out = [strands[:, -1]]
    for s in np.unique(sub):
        rows = strands[sub == s]
        t = (np.arange(s) / s)[None, None, :, None]
        out.append((rows[:, :-1, None] * (1 - t) + rows[:, 1:, None] * t).reshape(-1, 3))
    return np.concatenate(out)


def strand_metrics(strands: np.ndarray, truth: Truth, *, hair_points: np.ndarray, hair_triangles: np.ndarray,
                   parting_points: np.ndarray | None, gravity: np.ndarray, sample: int = 5000,
                   surface_samples: int = 20000, seed: int = 0) -> dict:
    """The groom preview's metrics for one shot's strands (n, m, 3), world mm.

    ``strand_in_volume_share`` (points with :func:`stray_distances` 0) and
    ``strand_dir_err_deg_median`` / ``_p90`` (:func:`flow_errors` against the whole truth
    strands) on ``sample`` strands drawn at random; ``outer_within_3mm``: share of
    ``surface_samples`` points of the outer surface (:func:`outer_surface_samples`) within
    3 mm of a strand (its points :func:`densified` to 1 mm); ``strand_points_inside_head``
    (as ``points_inside_head``) and ``strands_crossing_part`` (:func:`part_crossings`) over
    all strands, and ``truth_crossing_part``, the truth's own count by the same rule.
    """
    rng = np.random.default_rng(seed)
    pick = np.sort(rng.choice(len(strands), size=min(sample, len(strands)), replace=False))
    sub = strands[pick].reshape(-1, 3)
    stray = stray_distances(sub, hair_points, hair_triangles, truth.head_points, truth.head_triangles)
    out: dict = {"strands": int(len(strands)), "strand_in_volume_share": float(np.mean(stray == 0.0)),
                 "strand_stray_mm_max": float(stray.max())}
    sp, st, _ = _dense(list(strands[pick]))
    wp, wt, wown = _dense(truth.whole)
    ang, has = flow_errors(sp, st, wp, wt, np.asarray(truth.layer)[wown])
    out["strand_dir_err_deg_median"] = float(np.median(ang[has])) if has.any() else float("nan")
    out["strand_dir_err_deg_p90"] = float(np.percentile(ang[has], 90)) if has.any() else float("nan")
    surf = outer_surface_samples(hair_points, hair_triangles, truth.head_points, truth.head_triangles,
                                 surface_samples, seed)
    d, _ = cKDTree(densified(strands)).query(surf, distance_upper_bound=3.0)
    out["outer_within_3mm"] = float(np.mean(np.isfinite(d)))
    flat = strands.reshape(-1, 3)
    w = winding(truth.head_points, truth.head_triangles, flat)
    cand = np.flatnonzero(w >= 0.5)
    d_head, _ = closest(truth.head_points, truth.head_triangles, flat[cand])
    out["strand_points_inside_head"] = int(np.sum(d_head > 0.01))
    if parting_points is not None and len(parting_points) >= 2:
        out["strands_crossing_part"] = int(part_crossings(strands, parting_points, gravity).sum())
        out["truth_crossing_part"] = int(sum(part_crossings(np.asarray(s)[None], parting_points, gravity)[0]
                                             for s in truth.whole))
    return out
