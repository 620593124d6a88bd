"""§3.6 (second half) Repulsion of guides out of the head.

Guides that enter the head are turned back into splines (interpolating the 2 mm points, so a
control point moves the curve only over a few segments around it); each control point inside is moved
to the surface along the distance gradient (with f < 0 inside, p ← p − f(p)∇f(p)), then
``push_offset`` mm further along the normal of the nearest head vertex; the spline is sampled
back into a polyline. Beyond the paper, this is repeated while a polyline point is still
inside, and the few points a spline cannot clear are projected out one by one (a guide whose
points keep sagging back in over a coarse head's crease ends before them), so that **no**
guide point ends inside the head.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..curves import fit_spline, resample
from ..guides import Guides
from ..params import RepulsionParams
from .headsdf import HeadSDF


@dataclass(frozen=True, eq=False)
class Repulsion:
    """What :func:`repulse_guides` did.

    Attributes
    ----------
    moved : (len(guides),) bool, guides that were changed.
    control_points_moved : control points pushed out, all rounds together.
    points_projected : polyline points projected out one by one at the end.
    max_penetration_before : deepest guide point inside the head before repulsion, mm (0 if none).
    inside_after : guide points still inside (0 unless ``keep_first`` protected them).
    truncated : guides cut short before a point that rounds of pushing could not clear.
    """

    moved: np.ndarray
    control_points_moved: int
    points_projected: int
    max_penetration_before: float
    inside_after: int
    truncated: int = 0

    def summary(self) -> dict:
        return {"guides_moved": int(self.moved.sum()), "control_points_moved": self.control_points_moved,
                "points_projected": self.points_projected, "max_penetration_mm": round(self.max_penetration_before, 4),
                "points_inside_after": self.inside_after, "guides_truncated": self.truncated}


def push_out(points: np.ndarray, sdf: HeadSDF, *, offset: float) -> tuple[np.ndarray, np.ndarray]:
    """Move the points that are inside the head onto its surface plus ``offset`` mm.

    Returns the new (P, 3) points and the (P,) mask of those that moved.
    """
    p = np.array(points, dtype=np.float64)
    inside = sdf.is_inside(p)
    if inside.any():
        q = p[inside]
        q = q - sdf.distance(q)[:, None] * sdf.gradient(q)
        q = q + offset * sdf.surface_normal_near(q)
        # The gradient step is first order: finish any point still inside with the exact
        # closest point on the mesh.
        still = sdf.distance(q) < 0
        if still.any():
            c, _, tri = sdf.proximity.query(q[still])
            q[still] = c + offset * sdf.proximity.face_normals[tri]
        # The field is what "inside" means downstream (the headSdf grid): where its trilinear
        # value still disagrees with the exact mesh by a fraction of a voxel, step along it.
        for _ in range(3):
            f = sdf.distance(q)
            still = f < 0
            if not still.any():
                break
            q[still] += (offset - f[still])[:, None] * sdf.gradient(q[still])
        p[inside] = q
    return p, inside


def repulse_guides(guides: Guides, sdf: HeadSDF, params: RepulsionParams, *, segment_length: float, order: int,
                   keep_first: bool = False, rounds: int = 3) -> tuple[Guides, Repulsion]:
    """Push guides out of the head.

    Parameters
    ----------
    guides : polylines in mm, root first.
    sdf : the head's distance field.
    params : ``push_offset``, the extra distance along the head normal (mm, paper: 0.2).
    segment_length : resampling step (mm).
    order : order of the temporary splines.
    keep_first : leave each guide's first point where it is (a root already on the scalp).
    rounds : spline rounds before points still inside are projected one by one.

    Returns
    -------
    The guides (``repelled`` set on those that moved) and the stage's figures.
    """
    out = [np.array(g, dtype=np.float64) for g in guides.curves]
    moved = np.zeros(len(out), dtype=bool)
    if not out:
        return guides, Repulsion(moved, 0, 0, 0.0, 0)
    start = 1 if keep_first else 0
    f_all = sdf.distance(np.concatenate(out))
    max_pen = float(max(0.0, -f_all.min()))
    inside = _inside_per_guide(out, f_all, start)
    cp_moved = 0
    for _ in range(rounds):
        todo = np.flatnonzero(inside)
        if len(todo) == 0:
            break
        # one spline per guide (scipy fits them one at a time), one push for all their
        # control points together
        splines = [fit_spline(out[i], order=order, smoothing=0.0) for i in todo]
        ctrl = np.concatenate([sp.control_points for sp in splines])
        pushed, hit = push_out(ctrl, sdf, offset=params.push_offset)
        cp_moved += int(hit.sum())
        bounds = np.cumsum([0] + [len(sp.control_points) for sp in splines])
        for k, i in enumerate(todo):
            new = splines[k].with_control_points(pushed[bounds[k]:bounds[k + 1]]).to_polyline(segment_length)
            if keep_first:
                new = np.concatenate([out[i][:1], new[1:]])
            out[i] = resample(new, segment_length)
        moved[todo] = True
        inside = _inside_per_guide(out, sdf.distance(np.concatenate(out)), start)
    projected, truncated = _project_rest(out, inside, sdf, params.push_offset, segment_length, start, moved)
    projected += _exact_clearance(out, sdf, params.push_offset, start, moved)
    f_all = sdf.distance(np.concatenate(out))
    if keep_first:
        firsts = np.cumsum([0] + [len(g) for g in out[:-1]])
        f_all[firsts] = 0.0
    rep = Repulsion(moved, cp_moved, projected, max_pen, int((f_all < 0).sum()), truncated)
    return guides.replace(curves=out, repelled=guides.get("repelled") | moved.astype(np.int64)), rep


def _inside_per_guide(curves: list[np.ndarray], f_all: np.ndarray, start: int) -> np.ndarray:
    splits = np.cumsum([len(g) for g in curves])[:-1]
    return np.array([bool(np.any(f[start:] < 0)) for f in np.split(f_all, splits)])


def _exact_clearance(out: list[np.ndarray], sdf: HeadSDF, offset: float, start: int, moved: np.ndarray) -> int:
    """Points the exact mesh puts inside (or within half the offset of) the head, moved to
    the surface plus ``offset`` along the way out, all guides at once."""
    body = np.concatenate([g[start:] for g in out])
    # Only points the level set puts near the head or in it can be: its trilinear value is
    # within half a voxel's diagonal of the distance in the band (and its sign holds beyond),
    # so a point it puts two voxels out is not within the offset; off its crop (which ends a
    # band beyond the head's bounds), a point farther than that from the head's bounding box
    # is farther from the head. The exact distance's winding number costs about 12 µs a point
    # near a real head, and nearly every guide point is far.
    tol = 0.5 * offset
    f = sdf.near_distance(body)
    lo, hi = sdf.bounds
    off_box = np.linalg.norm(np.maximum(np.maximum(lo - body, body - hi), 0.0), axis=1)
    ask = np.flatnonzero(np.where(np.isnan(f), off_box <= tol, f <= 2.0 * sdf.voxel_size + tol))
    d, c = sdf.exact_distance(body[ask])
    hit = d < tol
    if not hit.any():
        return 0
    near, d, c = ask[hit], d[hit], c[hit]
    away = body[near] - c
    away *= np.where(d < 0, -1.0, 1.0)[:, None]
    n = np.linalg.norm(away, axis=1, keepdims=True)
    flat = n[:, 0] < 1e-9
    away[flat] = sdf.surface_normal_near(c[flat])
    n[flat] = 1.0
    body[near] = c + offset * away / n
    bounds = np.cumsum([0] + [len(g) - start for g in out])
    for i in np.unique(np.searchsorted(bounds, near, side="right") - 1):
        out[i] = np.concatenate([out[i][:start], body[bounds[i]:bounds[i + 1]]])
        moved[i] = True
    return len(near)


def _project_rest(out: list[np.ndarray], inside: np.ndarray, sdf: HeadSDF, offset: float, segment_length: float,
                  start: int, moved: np.ndarray) -> tuple[int, int]:
    """The few points a spline cannot clear: projected out one by one (all guides at once);
    a guide whose points keep sagging back in over a coarse head's crease ends before them."""
    projected = 0
    for _ in range(6):
        todo = np.flatnonzero(inside)
        if len(todo) == 0:
            break
        body = np.concatenate([out[i][start:] for i in todo])
        pushed, hit = push_out(body, sdf, offset=offset)
        projected += int(hit.sum())
        bounds = np.cumsum([0] + [len(out[i]) - start for i in todo])
        for k, i in enumerate(todo):
            g = out[i].copy()
            g[start:] = pushed[bounds[k]:bounds[k + 1]]
            # Points pushed one by one leave uneven steps; resampling restores them, and the
            # chords may sag back in over a coarse head's creases: hence the rounds.
            out[i] = resample(g, segment_length)
        moved[todo] = True
        body = np.concatenate([out[i][start:] for i in todo])
        f = sdf.distance(body)
        bounds = np.cumsum([0] + [len(out[i]) - start for i in todo])
        inside = np.zeros(len(out), dtype=bool)
        inside[todo] = [bool(np.any(f[bounds[k]:bounds[k + 1]] < 0)) for k in range(len(todo))]
    truncated = 0
    for i in np.flatnonzero(inside):
        g = out[i]
        first = start + int(np.flatnonzero(sdf.distance(g[start:]) < 0)[0])
        g = g[:max(first, 2)].copy()
        if first < 2:  # nothing usable beyond the root: a 2 mm stub along the head's normal
            g[1] = g[0] + segment_length * sdf.gradient(g[:1])[0]
        out[i] = g
        truncated += 1
    return projected, truncated
