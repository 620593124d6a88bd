"""The hair volume: where guides may run.

A closed sculpt's volume is its inside; an open sculpt's is the layer between the head and the
shell. For both, the gap between the scalp and the sculpt counts as inside (a guide grown to
the scalp crosses it). A point is in the layer when its nearest head point and its nearest
sculpt point lie on opposite sides of it and the sculpt is above it (not past its edge). Beyond
the scalp (the nearest head point off it) an open shell's hair is the sheet itself: with a
``sheet_depth``, a point there deeper than that under the shell is outside (the air between
long hair hanging off the head and the neck lies between head and shell too). Distances are
exact (libigl): the signed distance to the sculpt is negative on the inner side of its surface
(inside a closed sculpt, under an open one: a closed sculpt's side by its winding number, an
open one's by the surface's normal at the nearest face, :data:`NORMAL_RADIUS`; the sculpt is
oriented away from the head by :mod:`usdhair.stages.prepare`).
"""

from __future__ import annotations

import numpy as np

from ..geometry import MeshProximity
from .headsdf import HeadSDF

#: a point is under the sculpt when the nearest sculpt point lies within acos(UNDER) of the
#: sculpt's normal there, seen from it
UNDER = 0.3
#: mm: a point this close to the head (as authored) is judged this far off it, along the
#: head's outward direction: on the head the nearest head point is the point itself, and
#: whether it lies between head and sculpt is not defined there (the zoo's metric does the same)
NEAR_HEAD = 1.0
#: mm: a point whose nearest scalp point is farther than its nearest head point by more than
#: this lies beyond the scalp
BEYOND_SCALP = 0.5
#: mm: the sculpt's normals here are its surface's over this much of it, not its triangles'
#: (:meth:`usdhair.geometry.MeshProximity.smooth_normals`): on a fine, noisy sculpt the
#: triangles' normals are noise, and every test of which way the shell faces (under it, its
#: top side or underside, a rim, an overhang) read them wrong: on ten of the zoo's shots of
#: 0.5-2M triangles, jittered 0.2-0.3 mm, completion dropped 72-99 % of its traces, most as they
#: rose from the scalp (zoo003: 574 of 698 left the hair within 20 mm), and left the scalp bare
#: between the grooves
NORMAL_RADIUS = 2.0


def _stays_on_one_side(d_a: np.ndarray, d_b: np.ndarray, length: np.ndarray) -> np.ndarray:
    """(P,) bool: a straight segment of ``length`` whose ends lie ``d_a`` and ``d_b`` from the
    surface cannot cross it. A segment that meets the surface has a point X on it with
    |aX| + |Xb| = |ab|, and each end is at least its distance from X away: so where the two
    distances add up to more than the length, it stays on one side (and a closed surface's
    winding number changes only across the surface)."""
    return d_a + d_b > length


class HairVolume:
    """Inside tests and the outward direction of the hair volume's boundary.

    Parameters
    ----------
    points, triangles : the prepared sculpt (mm), oriented away from the head.
    closed : whether it is a closed surface.
    head : the head's distance field.
    proximity : the sculpt's :class:`MeshProximity`, when one is built already (of these
        points and triangles).
    sheet_depth, scalp : for an open sculpt, how deep (mm) under the shell the hair reaches
        beyond the scalp (see :func:`sheet_depth`; None: down to the head), and the scalp
        (anything with ``distance(points)``, exact mm) that says where that is.
    """

    def __init__(self, points: np.ndarray, triangles: np.ndarray, *, closed: bool, head: HeadSDF,
                 proximity: MeshProximity | None = None, sheet_depth: float | None = None,
                 scalp=None) -> None:
        self.closed = closed
        self.head = head
        self.sculpt = proximity if proximity is not None else MeshProximity(points, triangles)
        self.sheet_depth = None if (closed or sheet_depth is None or scalp is None) else float(sheet_depth)
        self.scalp = scalp

    def beyond_scalp(self, p: np.ndarray, head_distance: np.ndarray | None = None) -> np.ndarray:
        """(P,) bool: the nearest head point of each point lies off the scalp (False without a
        scalp). ``head_distance``: the points' exact distance to the head, when known."""
        p = np.atleast_2d(np.asarray(p, dtype=np.float64))
        if self.scalp is None or not len(p):
            return np.zeros(len(p), dtype=bool)
        d_h = self.head.proximity.query(p)[1] if head_distance is None else head_distance
        return _beyond(self.scalp.distance(p), d_h)

    def signed_distance(self, p: np.ndarray, *, came_from: np.ndarray | None = None,
                        came_from_distance: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(P,) distance to the sculpt, negative on its inner side; the closest points; and
        the surface's outward unit normals there (over :data:`NORMAL_RADIUS` of it).

        ``came_from`` (P, 3) and ``came_from_distance`` (P,): where each point moved from in a
        straight line and what this gave there. A closed sculpt's side is then inherited
        where the move cannot have crossed the surface (:func:`_stays_on_one_side`), and the
        winding number is asked only for the rest (a trace's points, each one step from the
        last, mostly lie deep in the hair: the winding number was half of tracing's time).
        """
        p, c, d, n = self._nearest(p)
        if not self.closed:
            return self._open_signed(p, c, d, n), c, n
        inside = np.zeros(len(p), dtype=bool)
        ask = np.ones(len(p), dtype=bool)
        if came_from is not None and came_from_distance is not None and len(p):
            prev = np.asarray(came_from_distance, dtype=np.float64)
            moved = np.linalg.norm(p - np.atleast_2d(came_from), axis=1)
            known = (prev != 0.0) & _stays_on_one_side(np.abs(prev), d, moved)
            inside[known] = prev[known] < 0
            ask = ~known
        if ask.any():
            inside[ask] = self._winding_inside(p[ask])
        return np.where(inside, -d, d), c, n

    def signed_distance_along(self, p: np.ndarray, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`signed_distance` of the points of polylines, (P, 3) one after the other
        (``starts`` (P,) bool: where each begins). A closed sculpt's side is inherited along
        each segment that cannot cross the surface (:func:`_stays_on_one_side`), so the
        winding number is asked once per run of such segments: a guide's points, 2 mm apart,
        mostly lie deep in the hair."""
        p, c, d, n = self._nearest(p)
        if not self.closed or not len(p):
            return self._open_signed(p, c, d, n), c, n
        starts = np.asarray(starts, dtype=bool)
        linked = np.zeros(len(p), dtype=bool)
        seg = np.linalg.norm(p[1:] - p[:-1], axis=1)
        linked[1:] = ~starts[1:] & (d[:-1] > 0.0) & (d[1:] > 0.0) & _stays_on_one_side(d[:-1], d[1:], seg)
        run = np.cumsum(~linked) - 1
        inside = self._winding_inside(p[np.flatnonzero(~linked)])[run]
        return np.where(inside, -d, d), c, n

    def _nearest(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The points as (P, 3) float64, their closest sculpt points, distances and the
        surface's normals there (those of the faces they lie on, averaged over
        :data:`NORMAL_RADIUS` mm of the surface)."""
        p = np.atleast_2d(np.asarray(p, dtype=np.float64))
        c, d, tri = self.sculpt.query(p)
        return p, c, d, self.sculpt.smooth_normals(NORMAL_RADIUS)[tri]

    @staticmethod
    def _open_signed(p: np.ndarray, c: np.ndarray, d: np.ndarray, n: np.ndarray) -> np.ndarray:
        """An open sculpt's signed distance: negative under the nearest face (by the surface's
        normal there, ``n``)."""
        return np.where(np.einsum("ij,ij->i", p - c, n) < 0, -d, d)

    def _winding_inside(self, p: np.ndarray) -> np.ndarray:
        """(P,) bool, inside the closed sculpt by its winding number, of either sign (a closed
        sculpt as authored may face inwards)."""
        return np.abs(self.sculpt.winding(p)) > 0.5

    def contains(self, p: np.ndarray, margin: float = 0.0, *, beside_edge: bool = False,
                 sculpt: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """(P,) bool: in the volume, or within ``margin`` mm outside it. With ``beside_edge``
        a point between the head and the sculpt counts as inside even where it is not under
        the sculpt (past an open shell's hem, in the gap round a closed one's edge): the hair
        volume as the zoo's stray metric defines it, the head taken as authored (its holes
        open), points within :data:`NEAR_HEAD` of it judged that far off it (by their own
        nearest head and sculpt points), along the line from the nearest head point and along
        the normal of each face that point lies on: inside only when all agree. ``sculpt``:
        what :meth:`signed_distance` gave for these points, when the caller has it already."""
        p = np.atleast_2d(np.asarray(p, dtype=np.float64))
        # beside an edge, the head as authored: past a hem, next to the neck, the nearest head
        # point must be on the neck, not on the patch that closes it
        head = self.head.authored if beside_edge else self.head.proximity
        c_h, d_h, f_h = head.query(p)
        d, c_s, n_s = self.signed_distance(p) if sculpt is None else sculpt
        # where the nearest head and sculpt points are seen from: the point, or for a point on
        # the head, NEAR_HEAD off it (the nearest points stay those of the point itself, as
        # the zoo's stray metric has them: seen from a point re-placed off the head, the hem's
        # nearest sculpt point can move round its edge and let a tip on the skin beside the
        # hem count as under the hair)
        eye, by_face = p, None
        if beside_edge:
            on = np.flatnonzero(d_h < NEAR_HEAD)
            if len(on):
                # away from the head: from its nearest point to the point, or where the point
                # is on it, the distance field's gradient (whatever way the mesh faces)
                v = p[on] - c_h[on]
                size = np.linalg.norm(v, axis=1, keepdims=True)
                flat = size[:, 0] < 1e-6
                v = v / np.maximum(size, 1e-12)
                if flat.any():
                    v[flat] = self.head.gradient(p[on][flat])
                eye = p.copy()
                eye[on] = c_h[on] + NEAR_HEAD * v
                # At an edge or a vertex of the head's mesh the way off it is not one
                # direction: each face there has its own normal, and a sculpt seen at a grazing
                # angle (beside its edge) can be on the far side of one and not of another
                # (zoo911: a point 0.2 mm off the head, 6.7 mm from the shell, in by the line
                # from its nearest point and out by the stray metric's face). A point on the
                # head is in only when it is between head and sculpt seen from every face
                # its nearest point lies on, and from that line.
                faces = head.faces_through(c_h[on], f_h[on])
                normal = head.face_normals[np.maximum(faces, 0)]
                normal *= np.where(np.einsum("pkj,pj->pk", normal, v) < 0, -1.0, 1.0)[:, :, None]
                # (seen from NEAR_HEAD off the head along a normal, the sculpt point lies beyond)
                seen = np.einsum("pkj,pj->pk", normal, c_s[on] - c_h[on]) > NEAR_HEAD
                by_face = np.all(seen | (faces < 0), axis=1)
        to_s = c_s - eye
        to_h = c_h - eye
        between = np.einsum("ij,ij->i", to_h, to_s) < 0
        if by_face is not None:
            between[on] &= by_face
        # and under the sculpt, not beside its edge: seen from the nearest sculpt point, the
        # point lies on the head's side of it, along its normal (a point past an open shell's
        # hem is between the neck and the hem edge, but the hair ends there); a closed
        # sculpt's inner shell faces the head, an open shell faces away from it
        side = -np.einsum("ij,ij->i", to_s, n_s) / np.maximum(np.linalg.norm(to_s, axis=1), 1e-12)
        under = side > UNDER if self.closed else side < -UNDER
        if not beside_edge:
            between &= under | (np.abs(d) <= margin)
        if self.closed:
            return (d <= margin) | between
        if self.sheet_depth is not None:
            # beyond the scalp the hair is the sheet: deeper under it is the air under hanging hair
            deep = np.flatnonzero(between & (d < -(self.sheet_depth + margin)))
            if len(deep):
                between[deep[self.beyond_scalp(p[deep], d_h[deep])]] = False
        return between | ((d <= margin) & (d >= -margin))


def _beyond(scalp_distance: np.ndarray, head_distance: np.ndarray) -> np.ndarray:
    """(P,) bool: a point's nearest head point lies off the scalp, by their exact distances."""
    return scalp_distance > head_distance + BEYOND_SCALP


def sheet_depth(points: np.ndarray, head: HeadSDF, scalp, factor: float) -> float | None:
    """How deep (mm) an open shell's hair reaches under it beyond the scalp: ``factor`` times
    the median distance to the head of the sculpt's vertices over the scalp (their nearest
    head point on it), how high the hair stands where it lies on the head. None for
    ``factor`` 0 or where no vertex lies over the scalp.

    points : (N, 3) the sculpt's vertices, mm; head : its distance field; scalp : anything with
    ``distance(points)`` (exact mm to the scalp).
    """
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    if factor <= 0 or not len(p):
        return None
    d_h = head.proximity.query(p)[1]
    over = ~_beyond(scalp.distance(p), d_h)
    return float(factor * np.median(d_h[over])) if over.any() else None
