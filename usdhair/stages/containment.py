"""Containment (beyond the paper): no guide leaves the hair volume.

Growth to the scalp heads for the nearest scalp point, and near a hem that hangs away from
the head (a bob's flare, the underside of a tail) that straight line leaves the hair and runs
through the air (the scalp stage grows such a guide again inside the hair, where it can); a
groove's extension can run past an open sheet's edge. A groomer's guide
never does either. Every guide is walked from its root: at the first point more than
``margin`` mm outside the hair volume (:class:`~usdhair.stages.volume.HairVolume`, the gap
between the head and the sculpt counting as inside wherever it is, as for the zoo's stray
metric: growth crosses the gap beside a hem on its way to the scalp) it is cut,
and what is left before the cut is kept when it is at least ``min_length`` mm long, else the
guide is dropped (the completion stage, run after, traces the region again through the flow
field, inside the volume). Before it cuts, the pipeline grows such a guide to the scalp again
inside the hair (:func:`usdhair.stages.scalp.connect_to_scalp`, ``in_hair``) and keeps that
where it then stays inside: :func:`first_outside` says which. The root (on the scalp, where
the volume's test is not defined) always counts as inside; other points on the head are judged
1 mm off it, where the test is defined (a tip that slid down the neck below the hem is
outside).
"""

from __future__ import annotations

import numpy as np

from ..curves import length
from ..guides import Guides
from ..params import ContainmentParams
from .volume import HairVolume


def points_inside(lines: list[np.ndarray], volume: HairVolume, margin: float) -> np.ndarray:
    """(P,) for the points of the polylines ``lines`` (mm, one after the other; empty ones
    allowed), whether each lies in the hair volume or within ``margin`` mm outside it, as
    containment judges them (see the module docstring; a closed sculpt's side is carried along
    each polyline)."""
    lines = [np.asarray(c, dtype=np.float64).reshape(-1, 3) for c in lines]
    sizes = np.array([len(c) for c in lines], dtype=np.int64)
    if not sizes.sum():
        return np.zeros(0, dtype=bool)
    pts = np.concatenate(lines)
    first = np.zeros(len(pts), dtype=bool)
    first[(np.cumsum(sizes) - sizes)[sizes > 0]] = True
    return volume.contains(pts, margin=margin, beside_edge=True, sculpt=volume.signed_distance_along(pts, first))


def first_outside(curves: list[np.ndarray], volume: HairVolume, margin: float) -> np.ndarray:
    """(len(curves),) for polylines root first (mm), the index of the first point more than
    ``margin`` mm outside the hair volume, where containment cuts it; -1 where none is (the
    root always counts as inside: see the module docstring)."""
    out = np.full(len(curves), -1, dtype=np.int64)
    if not len(curves):
        return out
    sizes = np.array([len(c) for c in curves], dtype=np.int64)
    starts = np.cumsum(sizes) - sizes
    inside = points_inside(curves, volume, margin)
    inside[starts[sizes > 0]] = True
    for i, ok in enumerate(np.split(inside, np.cumsum(sizes)[:-1])):
        if not ok.all():
            out[i] = int(np.argmin(ok))
    return out


def contain_guides(guides: Guides, volume: HairVolume, params: ContainmentParams, *,
                   cuts: np.ndarray | None = None) -> tuple[Guides, dict]:
    """The guides cut where they first leave the hair volume (see the module docstring).

    Parameters
    ----------
    guides : polylines (mm), root first.
    volume : the hair volume (with the head's distance field).
    params : ``margin`` (mm outside the volume a point may lie), ``min_length`` (mm).
    cuts : (len(guides),) :func:`first_outside` of these guides at ``params.margin``, when
        the caller has it already.

    Returns
    -------
    The kept guides (attributes carried over) and the counts: guides cut, guides dropped,
    points removed.
    """
    counts = {"cut": 0, "dropped": 0, "points_removed": 0}
    if not params.enabled or not len(guides):
        return guides, counts
    keep, curves = [], []
    if cuts is None:
        cuts = first_outside(list(guides.curves), volume, params.margin)
    for i, (c, cut) in enumerate(zip(guides.curves, cuts)):
        if cut < 0:
            keep.append(i)
            curves.append(c)
            continue
        counts["points_removed"] += len(c) - cut
        if cut >= 2 and length(c[:cut]) >= params.min_length:
            counts["cut"] += 1
            keep.append(i)
            curves.append(c[:cut])
        else:
            counts["dropped"] += 1
    return guides.select(np.array(keep, dtype=np.int64)).replace(curves=curves), counts
