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
from .headsdf import HeadSDF


@dataclass(frozen=True, eq=False)
class Repulsion:
    """Result of :func:`repulse_guides`.

    Attributes
    ----------
    guides : (K_i, 3) polylines, root first.
    moved : (len(guides),) bool, guides that were changed.
    control_points_moved : control points pushed out, all rounds together.
    points_projected : polyline points projected out one by one at the end.
    max_penetration_before : deepest guide point inside the head before repulsion, mm (0 if none).
    inside_after : guide points still inside (0 unless ``keep_first`` protected them).
    truncated : guides cut short before a point that rounds of pushing could not clear.
    """

    guides: list[np.ndarray]
    moved: np.ndarray
    control_points_moved: int
    points_projected: int
    max_penetration_before: float
    inside_after: int
    truncated: int = 0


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


def repulse_guides(guides: list[np.ndarray], sdf: HeadSDF, *, push_offset: float = 0.2, segment_length: float = 2.0,
                   order: int = 6, rounds: int = 3, keep_first: bool = False) -> Repulsion:
    """Push guides out of the head.

    Parameters
    ----------
    guides : (K_i, 3) polylines in mm, root first.
    sdf : the head's distance field.
    push_offset : extra distance along the head normal (mm, paper: 0.2).
    segment_length : resampling step (mm).
    order : order of the temporary splines.
    rounds : spline rounds before points still inside are projected one by one.
    keep_first : leave each guide's first point where it is (a root already on the scalp).
    """
    out = [np.array(g, dtype=np.float64) for g in guides]
    moved = np.zeros(len(out), dtype=bool)
    if not out:
        return Repulsion(out, moved, 0, 0, 0.0, 0)
    sizes = [len(g) for g in out]
    f_all = sdf.distance(np.concatenate(out))
    max_pen = float(max(0.0, -f_all.min()))
    cp_moved = 0
    splits = np.cumsum(sizes)[:-1]
    inside_per = [np.any(f < 0) for f in np.split(f_all, splits)]
    for _ in range(rounds):
        todo = [i for i, flag in enumerate(inside_per) if flag]
        if not todo:
            break
        for i in todo:
            g = out[i]
            spline = fit_spline(g, order=order, smoothing=0.0)
            ctrl, hit = push_out(spline.control_points, sdf, offset=push_offset)
            cp_moved += int(hit.sum())
            new = spline.with_control_points(ctrl).to_polyline(segment_length)
            if keep_first:
                new = np.concatenate([g[:1], new[1:]])
            out[i] = resample(new, segment_length)
            moved[i] = True
        f_all = sdf.distance(np.concatenate(out))
        sizes = [len(g) for g in out]
        splits = np.cumsum(sizes)[:-1]
        inside_per = [np.any(f[1:] < 0) if keep_first else np.any(f < 0) for f in np.split(f_all, splits)]
    projected = 0
    truncated = 0
    start = 1 if keep_first else 0
    for _ in range(6):
        todo = [i for i, flag in enumerate(inside_per) if flag]
        if not todo:
            break
        for i in todo:
            g = out[i].copy()
            g[start:], hit = push_out(g[start:], sdf, offset=push_offset)
            # Points pushed one by one leave uneven steps; resampling restores them, and the
            # chords may sag back in over a coarse head's creases: hence the rounds.
            out[i] = resample(g, segment_length)
            projected += int(hit.sum())
            moved[i] = True
        inside_per = [bool(np.any(sdf.distance(g[start:]) < 0)) if i in todo else False
                      for i, g in enumerate(out)]
    for i in [i for i, flag in enumerate(inside_per) if flag]:
        # the last few (a stretch that crosses a crease of a coarse head again and again):
        # the guide ends before its first point still inside
        g = out[i]
        first = start + int(np.flatnonzero(sdf.distance(g[start:]) < 0)[0])
        g = g[:max(first, 2)].copy()
        if first < 2:  # nothing usable beyond the root: a 2 mm stub along the head's normal
            g[1] = g[0] + segment_length * sdf.gradient(g[:1])[0]
        out[i] = g
        truncated += 1
    f_all = sdf.distance(np.concatenate(out))
    if keep_first:
        firsts = np.cumsum([0] + [len(g) for g in out[:-1]])
        f_all[firsts] = 0.0
    return Repulsion(out, moved, cp_moved, projected, max_pen, int((f_all < 0).sum()), truncated)
