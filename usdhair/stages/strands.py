"""The groom preview (beyond the paper, its future work): dense strands grown from the guides.

**Roots** are blue noise on the scalp: Luby's maximal independent set
(:func:`usdhair.geometry.blue_noise`) over random candidates on the scalp triangles, at the
spacing that gives ``count`` roots on the scalp's area (the spacing is estimated, then
corrected from the count found; the few roots beyond ``count`` are dropped at random). The
same seed gives the same roots, jitter and lengths.

**Shape.** Each strand follows the k guides whose roots are nearest its root *on its side of
the parting* (a guide of the other side is never a candidate: weight 0), weighted by
Franke–Little inverse distance, w_i ∝ ((R − d_i)₊ / (R d_i))² with R the distance to the
(k+1)-th nearest: the weights are continuous over the scalp, a guide entering or leaving a
strand's neighbourhood with weight 0, and a strand at a guide's root is that guide. Every step
of a strand is the weighted sum of its guides' steps at the same share of their length, each
rotated by the rotation that takes the head's normal at the guide's root to the normal at the
strand's root (on a curved head a strand 10 mm beside a guide keeps the guide's height over
the head instead of its direction in space). Where the guides that matter (weight ≥
:data:`SIGNIFICANT`) point more than ``max_divergence`` degrees apart (a whorl, guides that
split, the end of a part), the step follows the flow field instead, at the guides' weighted
step length. Past its guides' tips a strand goes on along the flow field by up to
``extend`` mm, in steps of at most :data:`EXTEND_STEP`, until the constraints below end it at
the sculpt's surface or tips (:func:`_extend`: more strictly than along its guides), or the
flow turns more than 45° in a step (:data:`EXTEND_TURN`: flows that meet, a curl's
underside): guides end where their grooves fade or where a traced guide stopped (a hem's
fold, a curl), often well inside the hair, and strands that ended with them left the hair
beyond bare. Optional: clumping towards the nearest guide (growing along
the strand), a seeded drift of up to ``jitter`` mm at the tip, a seeded shortening
(``length_jitter``, a share of the strand's grown length, taken last so that tips spread
wherever the strands end).

**Filling.** Guides run in the sculpt's grooves, and strands that only followed them would
leave its crests bare. Each strand is written *lifted*: every point that runs less than
:data:`LIFT_DEPTH` under the outer surface is moved a seeded share (up to ``fill``) of the way
up to :data:`INSET` under it, so strands spread from their guides' depth to the surface.

**Constraints**, all strands at once, one step at a time:

* the sculpt (nearest of dense samples of its surface, :class:`SculptSurface`): near its
  outer surface a step loses its outward part, and a point less than :data:`INSET` mm under it
  is put back at that depth; a strand whose step points out of the hair (less than
  :data:`KEEP` of it is left without its outward part) or that is past the sculpt's edge or
  above it ends there: strands end at the sculpt's surface or tips, never past them;
* the head: every point but the root is kept :data:`CLEARANCE` off it by its level set
  (:func:`keep_off`: a step into the head slides along it instead, one nearer is moved out
  along its gradient), a point the level set cannot clear is moved off the exact mesh, and a
  strand that runs into one of the head's openings as authored (a ponytail's tail by the neck
  cut, :func:`in_openings`) ends before it;
* the part: within :data:`PART_ZONE` mm of the painted line every point stays on its strand's
  side of the parting plane; where the head and the part disagree (a crease near the scalp)
  the head wins, the point moving off it along the part.

Strands are resampled to ``point_count`` points along what they keep of their length (one
that grew exactly ``point_count`` points and keeps all of it is left as it grew); those
shorter than :data:`MIN_LENGTH` mm are dropped. The passes over every point of every strand
work in place and a chunk at a time (200,000 strands of 32 points are 6.4 million points).
Every strand grows alone, so the strands grow on every core, a slab of the scalp a thread,
and are the same as on one.
"""

from __future__ import annotations

import copy
import logging
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

from ..geometry import area_samples, blue_noise, core_slices, triangle_grid
from ..guides import Guides
from ..interop import barycentric, parting_plane, parting_side, with_point_count
from ..params import StrandsParams
from ..strands import Strands
from .flowfield import FlowField
from .headsdf import HeadSDF
from .repulsion import push_out
from .scalp import Scalp

log = logging.getLogger(__name__)

#: mm: strands run at least this deep under the sculpt's outer surface
INSET = 0.5
#: mm: within this of the outer surface a step loses its outward part
NEAR = 2.0
#: a step that keeps less than this share of itself without its outward part ends the strand
KEEP = 0.3
#: mm: a point this far from the sculpt and not under it is past the sculpt: the strand ends
FAR = 3.0
#: a point more than FAR from the sculpt is under it when it lies within acos(UNDER) (45°) of
#: the inward normal of the sample nearest it (beside an open shell's edge, its curved normal
#: there would take in much of the space past it with a wider cone), or, that sample's face
#: turned to the head, in the gap: within acos(UNDER) of its outward normal
UNDER = 0.7
#: guides with a smaller weight do not count when deciding whether a strand's guides diverge
SIGNIFICANT = 0.1
#: mm: the part's barrier reaches this far from the painted parting line
PART_ZONE = 20.0
#: mm: strands are lifted towards the outer surface where they run at most LIFT_DEPTH[0] under
#: it, less and less down to LIFT_DEPTH[1], not deeper
LIFT_DEPTH = (4.0, 8.0)
#: mm: at the end every strand point but the root is this far off the head by its level set,
#: which strays from the exact mesh by about a tenth of a millimetre (the exact mesh moves the
#: points the level set puts within half of it; nearer, the winding number of a head with
#: holes is not a clear inside or outside)
CLEARANCE = 0.5
#: mm: only points the level set puts this near the closed head are tested for openings (a
#: neck loop that is not flat leaves points up to 3 mm outside its fan patch inside the open
#: head by its winding number: zoo140's nape at 2.5 mm)
OPENING_NEAR = 4.0
#: points looked at a chunk at a time in the passes over every point of every strand
CHUNK = 500_000
#: mm: shorter strands are dropped
MIN_LENGTH = 1.0
#: guides are tabulated at this many points per strand point
TABLE_FACTOR = 2
#: strands resampled at a time (the resampling's temporaries are several times the rows)
RESAMPLE_ROWS = 20_000
#: mm: past its guides' tips a strand goes on along the flow by steps of at most this
EXTEND_STEP = 3.0
#: a strand going on along the flow ends where it turns more than acos(EXTEND_TURN) (45°) in a step
EXTEND_TURN = 0.7
#: mm: ... or where it is this far from the sculpt and not under it (as FAR for the growth)
EXTEND_FAR = 1.0
#: mm: the sculpt is sampled this densely (at least one sample per square of this side)
SAMPLE_SPACING = 2.0
#: a sample's normal is the mean of this many nearest samples' face normals
SMOOTHING = 12
#: mm: the memo of nearest samples and head distances is kept per voxel of this size
VOXEL = 1.5
#: strands a thread grows at least (fewer are not worth a thread)
GROW_LEAST = 4096
#: mm: a point farther than this from every sample of the sculpt is far out of the hair
REACH = 60.0
#: memo voxels farther than FINE mm from every COARSE-th sample take the nearest of those
COARSE, FINE = 9, 14.0


class SculptSurface:
    """The sculpt's surface as dense samples with smoothed normals (oriented away from the
    head, as :mod:`usdhair.stages.prepare` leaves it), and the head near it, for cheap queries
    of millions of points.

    Queries go through a memo of :data:`VOXEL` mm voxels, filled as strands reach them: per
    voxel the sample nearest its centre and the head's level set there. Neighbouring strands
    share voxels, so a few hundred thousand nearest-sample searches answer every step of every
    strand; the sample is at most half a voxel's diagonal farther than the nearest one, and
    distances are measured from the point itself along the sample's normal.

    Parameters
    ----------
    points, triangles : the prepared sculpt, mm.
    sdf : the head's distance field: a face whose normal points at the head (a closed
        sculpt's inner shell) is not *outer*.
    """

    def __init__(self, points: np.ndarray, triangles: np.ndarray, *, sdf: HeadSDF,
                 spacing: float = SAMPLE_SPACING) -> None:
        pts = np.asarray(points, dtype=np.float64)
        tri = pts[np.asarray(triangles, dtype=np.int64)]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        self.samples, owner = face_samples(tri, max_area=spacing ** 2)
        # larger leaves: queries from off the surface visit fewer of them (1.6 times faster)
        self.tree = cKDTree(self.samples, leafsize=32)
        # every COARSE-th sample: most voxels are far enough from the surface for it to do
        self._coarse = cKDTree(self.samples[::COARSE], leafsize=32)
        faces = (n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30))[owner]
        # each sample's normal is the mean of its SMOOTHING nearest faces': a strand lifted
        # along faceted normals would zig-zag from one face to the next
        _, near = self.tree.query(self.samples, k=min(SMOOTHING, len(self.samples)), workers=-1)
        mean = faces[near.reshape(len(self.samples), -1)].sum(axis=1)
        self.normals = mean / np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-30)
        self.outer = ~_faces_head(self.samples, self.normals, sdf)
        self.sdf = sdf
        self._empty_memo()

    def _empty_memo(self) -> None:
        self._keys = np.zeros(0, dtype=np.int64)
        self._sample = np.zeros(0, dtype=np.int64)
        self._head = np.zeros(0)

    def with_own_memo(self) -> "SculptSurface":
        """The same surface with an empty memo of its own (for a thread: the memo is a pure
        cache, a voxel's entry depends on the voxel alone, so answers are the same)."""
        other = copy.copy(self)
        other._empty_memo()
        return other

    def _voxels(self, q: np.ndarray) -> np.ndarray:
        """(P,) index of each point's voxel in the memo, filling in the voxels not seen yet."""
        ijk = np.floor(q / VOXEL).astype(np.int64) + 2 ** 20
        # one search per voxel, in order: sorted needles search a sorted memo fastest
        key, inverse = np.unique((ijk[:, 0] << 42) | (ijk[:, 1] << 21) | ijk[:, 2], return_inverse=True)
        pos = np.searchsorted(self._keys, key)
        seen = self._keys[np.minimum(pos, len(self._keys) - 1)] == key if len(self._keys) else np.zeros(len(key), bool)
        if not seen.all():
            new = key[~seen]
            cells = np.stack([new >> 42, (new >> 21) & (2 ** 21 - 1), new & (2 ** 21 - 1)], axis=1) - 2 ** 20
            centres = (cells + 0.5) * VOXEL
            sample = self._nearest(centres)
            at = pos[~seen]
            self._keys = np.insert(self._keys, at, new)
            self._sample = np.insert(self._sample, at, sample)
            self._head = np.insert(self._head, at, self.sdf.near_distance(centres))
            # every voxel moves up by the new ones inserted before it
            pos = pos + np.cumsum(~seen) - (~seen)
        return pos[inverse.ravel()]

    def _nearest(self, centres: np.ndarray) -> np.ndarray:
        """(V,) the sample nearest each point, -1 where none is within :data:`REACH`: from
        the coarse samples where they are far enough for it not to matter (their nearest is
        then at most FINE mm nearer than it: no decision looks beyond LIFT_DEPTH and FAR)."""
        d, i = self._coarse.query(centres, workers=-1, distance_upper_bound=REACH)
        sample = np.where(i < self._coarse.n, i * COARSE, -1)
        fine = np.flatnonzero(d < FINE)
        if len(fine):
            sample[fine] = self.tree.query(centres[fine], workers=-1)[1]
        return sample

    def query(self, q: np.ndarray) -> tuple[np.ndarray, ...]:
        """For (P, 3) points: (P,) signed distance along the sample's normal (mm, negative
        under the surface), (P,) distance to that sample, (P, 3) its normal, (P,) whether its
        face is outer and (P,) whether the point may lie within :data:`CLEARANCE` mm of the head
        or in it (all the others certainly do not)."""
        pos = self._voxels(q)  # first: it may replace the memo's arrays
        i = self._sample[pos]
        e = q - self.samples[i]
        n = self.normals[i]
        sd, dist = np.einsum("ij,ij->i", e, n), np.linalg.norm(e, axis=1)
        far = i < 0
        sd[far], dist[far] = np.inf, np.inf
        return sd, dist, n, self.outer[i] | far, self._may_touch(self._head[pos], CLEARANCE)

    def near_head(self, q: np.ndarray, distance: float) -> np.ndarray:
        """(P,) bool: the points that may lie within ``distance`` mm of the head or in it."""
        pos = self._voxels(q)
        return self._may_touch(self._head[pos], distance)

    def _may_touch(self, f: np.ndarray, distance: float) -> np.ndarray:
        # beyond its band the level set holds the band's width, no more than the distance; a
        # voxel's points are within half its diagonal of its centre; NaN (outside its crop)
        # may be anything
        return ~(np.minimum(f, self.sdf.band) - 0.5 * np.sqrt(3.0) * VOXEL > distance)


def face_samples(tri: np.ndarray, *, max_area: float) -> tuple[np.ndarray, np.ndarray]:
    """Centroids of each triangle's n² similar pieces (n the smallest with area / n² <=
    ``max_area``) and the triangle of each. tri : (M, 3, 3) mm."""
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    levels = np.maximum(1, np.ceil(np.sqrt(area / max_area) - 1e-9)).astype(np.int64)
    out, owner = [], []
    for n in np.unique(levels):
        sel = np.flatnonzero(levels == n)
        i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        up = (i + j) <= n - 1
        down = (i + j) <= n - 2
        a = np.concatenate([i[up] + 1 / 3, i[down] + 2 / 3]) / n
        b = np.concatenate([j[up] + 1 / 3, j[down] + 2 / 3]) / n
        w = np.stack([1 - a - b, a, b], axis=1)
        out.append(np.einsum("sk,tkd->tsd", w, tri[sel]).reshape(-1, 3))
        owner.append(np.repeat(sel, len(w)))
    return np.concatenate(out), np.concatenate(owner)


def _faces_head(samples: np.ndarray, normals: np.ndarray, sdf: HeadSDF) -> np.ndarray:
    """(S,) bool: the head lies within 32 mm along the normal (probes at 1, 2, 4 ... 32 mm)."""
    hit = np.zeros(len(samples), dtype=bool)
    for t in (1.0, 2.0, 4.0, 8.0, 16.0, 32.0):
        todo = np.flatnonzero(~hit)
        hit[todo] = sdf.is_inside(samples[todo] + t * normals[todo])
    return hit


# ------------------------------------------------------------------------------ roots
@dataclass(frozen=True, eq=False)
class Roots:
    """Strand roots on the scalp: (n, 3) points (mm), (n,) the closed head's triangle each lies
    on (one of the head's own), (n, 3) barycentric weights there, and the blue-noise spacing."""

    points: np.ndarray
    triangle: np.ndarray
    weights: np.ndarray
    spacing: float


def scalp_roots(sdf: HeadSDF, scalp: Scalp, count: int, seed: int) -> Roots:
    """``count`` blue-noise roots on the scalp (fewer only when the scalp cannot hold them)."""
    tri_ids = np.flatnonzero(scalp.triangle)
    tri = sdf.points[sdf.triangles[tri_ids]]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    rng = np.random.default_rng([seed, 1])
    # four candidates a root: a maximal independent set over them is close to a maximal
    # Poisson-disk set, whose density is about 0.6 of the hexagonal packing's
    pick, w = area_samples(area, 4 * count, rng)
    cand = np.einsum("nk,nkd->nd", w, tri[pick])
    # the independent set over four candidates a root holds about count roots at this spacing;
    # it is corrected from the count found (roots scale as 1 / spacing²) while it misses by more
    # than 5 %
    spacing = 0.672 * np.sqrt(area.sum() / count)
    for _ in range(5):
        chosen = blue_noise(cand, spacing, seed=seed)
        if count <= len(chosen) <= 1.05 * count:
            break
        spacing *= np.sqrt(len(chosen) / count) * (0.99 if len(chosen) < count else 1.0)
    if len(chosen) > count:
        chosen = np.sort(rng.choice(chosen, size=count, replace=False))
    elif len(chosen) < count:
        log.warning("the scalp holds %d strand roots, not %d", len(chosen), count)
    return Roots(cand[chosen], tri_ids[pick[chosen]], w[chosen], float(spacing))


# ------------------------------------------------------------------------------ weights
def guide_weights(roots: np.ndarray, side: np.ndarray, guide_roots: np.ndarray, guide_side: np.ndarray,
                  k: int) -> tuple[np.ndarray, np.ndarray]:
    """The k guides each strand follows and their weights (see the module docstring).

    Parameters
    ----------
    roots : (n, 3) strand roots, mm; side : (n,) their parting side (-1/+1, 0: no parting).
    guide_roots : (G, 3) mm; guide_side : (G,) the side of each guide (``region``).
    k : guides per strand.

    Returns
    -------
    (n, k) int64 guide indices, nearest first (-1 where fewer than k exist on the side) and
    (n, k) float64 weights summing to 1 (0 for -1).
    """
    n = len(roots)
    idx = np.full((n, k), -1, dtype=np.int64)
    w = np.zeros((n, k))
    for s in np.unique(side):
        rows = np.flatnonzero(side == s)
        pool = np.flatnonzero(guide_side == s) if s != 0 else np.arange(len(guide_roots))
        if len(pool) == 0:
            log.warning("no guide on side %d of the parting: its strands follow the other side's", s)
            pool = np.arange(len(guide_roots))
        m = min(k + 1, len(pool))
        d, j = cKDTree(guide_roots[pool]).query(roots[rows], k=m)
        d, j = d.reshape(len(rows), m), j.reshape(len(rows), m)
        used = min(k, m)
        # R: the next guide's distance, or (too few guides) beyond the farthest
        R = d[:, k] if m > k else 1.5 * d[:, -1] + 1.0
        dk = np.maximum(d[:, :used], 1e-6)
        wt = (np.maximum(R[:, None] - dk, 0.0) / (R[:, None] * dk)) ** 2
        wt[wt.sum(axis=1) <= 0, 0] = 1.0  # ties with the next guide: the nearest alone
        idx[rows, :used] = pool[j[:, :used]]
        w[rows, :used] = wt / wt.sum(axis=1, keepdims=True)
    return idx, w


def surface_normals(sdf: HeadSDF, points: np.ndarray, triangle: np.ndarray | None = None) -> np.ndarray:
    """(P, 3) smooth unit normals of the closed head at points on it: its vertex normals
    interpolated in the triangle each point lies on (found when not given)."""
    p = np.atleast_2d(points)
    if triangle is None:
        p, _, triangle = sdf.proximity.query(p)
    t = sdf.triangles[triangle]
    b = barycentric(p, sdf.points[t[:, 0]], sdf.points[t[:, 1]], sdf.points[t[:, 2]])
    n = np.einsum("pk,pkd->pd", b, sdf.vertex_normals[t])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


# ------------------------------------------------------------------------------ following
class Follow:
    """What every strand follows, tabulated once: its guides' steps (the guides resampled to
    ``steps`` equal shares of their length), and per strand its k guides' weights times the
    rotation from each guide root's normal to its own.

    Parameters
    ----------
    table : (G, T, 3) the guides at T equal shares of their length, mm.
    idx, w : (n, k) the guides each strand follows and their weights (:func:`guide_weights`).
    guide_normals : (G, 3) and normals : (n, 3) the head's unit normals at the roots.
    steps : steps per strand.
    """

    def __init__(self, table: np.ndarray, idx: np.ndarray, w: np.ndarray, guide_normals: np.ndarray,
                 normals: np.ndarray, steps: int) -> None:
        T = table.shape[1]
        x = np.linspace(0.0, 1.0, steps + 1) * (T - 1)
        i0 = np.clip(np.floor(x).astype(np.int64), 0, T - 2)
        a = (x - i0)[None, :, None]
        self.points = (1 - a) * table[:, i0] + a * table[:, i0 + 1]                          # (G, steps + 1, 3)
        # float32 for the per-step work (its reads dominate); the strands add up in float64
        self.steps = np.ascontiguousarray(np.diff(self.points, axis=1).transpose(1, 0, 2), dtype=np.float32)
        g = self.slot = np.where(idx >= 0, idx, 0)  # unused slots have weight 0
        self.w = w
        wr = w[..., None, None] * rotations(guide_normals[g], normals[:, None, :])          # (n, k, 3, 3)
        # as (n, 3, 3k): one small matrix product per strand sums its k turned, weighted steps
        self.wr = np.ascontiguousarray(wr.transpose(0, 2, 1, 3).reshape(len(w), 3, -1), dtype=np.float32)
        sig = w >= SIGNIFICANT
        k = w.shape[1]
        # (a, b, (n,) both significant) for each pair of slots
        self.pairs = [(a, b, sig[:, a] & sig[:, b]) for a in range(k) for b in range(a + 1, k)]

    def rows(self, r: np.ndarray) -> "Follow":
        """What the strands ``r`` follow (the guides' tables shared, not copied)."""
        other = copy.copy(self)
        other.slot, other.w, other.wr = self.slot[r], self.w[r], self.wr[r]
        other.pairs = [(a, b, sig[r]) for a, b, sig in self.pairs]
        return other

    def step(self, j: int, at: np.ndarray, flow: FlowField, cos_max: float) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3) every strand's j-th step from ``at`` (n, 3): its guides' steps turned and
        weighted, or where its significant guides' steps are more than acos(``cos_max``)
        apart, the flow at ``at`` with their weighted length; and (n,) which followed the
        flow. The test is on the guides' own steps (their turns differ by the few degrees
        between their roots' normals)."""
        d = self.steps[j][self.slot]                                                          # (n, k, 3)
        length = np.sqrt(np.einsum("nkd,nkd->nk", d, d))
        unit = d / np.maximum(length, 1e-12)[..., None]
        div = np.zeros(len(d), dtype=bool)
        # pair by pair: a batch of tiny (k, k) products is ten times slower
        for a, b, sig in self.pairs:
            div |= sig & (np.einsum("nd,nd->n", unit[:, a], unit[:, b]) < cos_max)
        out = np.matmul(self.wr, d.reshape(len(d), -1, 1))[..., 0].astype(np.float64)
        if div.any():
            out[div] = (self.w[div] * length[div]).sum(axis=1)[:, None] * flow.sample(at[div])
        return out, div

    def nearest(self, j: int) -> np.ndarray:
        """(n, 3) each strand's nearest guide's j-th point (mm)."""
        return self.points[self.slot[:, 0], j]


def rotations(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 3, 3) the least rotations taking unit vectors ``a`` to ``b`` (broadcast):
    R = c I + [v]x + v vᵀ / (1 + c), v = a × b, c = a · b (Rodrigues)."""
    a, b = np.broadcast_arrays(a, b)
    v = np.cross(a, b)
    c = np.einsum("...d,...d->...", a, b)[..., None, None]
    vx = np.zeros(v.shape + (3,))
    vx[..., 0, 1], vx[..., 0, 2], vx[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    vx[..., 1, 0], vx[..., 2, 0], vx[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return c * np.eye(3) + vx + v[..., :, None] * v[..., None, :] / np.maximum(1.0 + c, 1e-6)


# ------------------------------------------------------------------------------ constraints
class PartBarrier:
    """The part as a wall where it is: within :data:`PART_ZONE` mm of the painted line every
    strand point stays on its strand's side of the parting plane (farther away hair may
    cross the plane, as it does behind a part's end)."""

    def __init__(self, plane: tuple[np.ndarray, np.ndarray], parting_points: np.ndarray, side: np.ndarray) -> None:
        self.c, self.n = plane
        self.tree = cKDTree(parting_points)
        self.side = side  # (n,) each strand's side: -1/+1, 0 any

    def rows(self, r: np.ndarray) -> "PartBarrier":
        """The barrier for the strands ``r``."""
        other = copy.copy(self)
        other.side = self.side[r]
        return other

    def __call__(self, q: np.ndarray, side: np.ndarray | None = None,
                 in_place: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Points (n, 3), one of each strand (or of strands of ``side``), with those on the
        other side where the part is put back 0.5 mm on theirs (a copy, or ``q`` itself), and
        which."""
        side = self.side if side is None else side
        h = (q - self.c) @ self.n
        wrong = np.flatnonzero(np.sign(h) * side < 0)
        hit = np.zeros(len(q), dtype=bool)
        if len(wrong):
            d, _ = self.tree.query(q[wrong], distance_upper_bound=PART_ZONE)
            hit[wrong[np.isfinite(d)]] = True
        if not hit.any():
            return q, hit
        q = q if in_place else q.copy()
        q[hit] -= (h[hit] - 0.5 * side[hit])[:, None] * self.n
        return q, hit

    def keep_sides(self, strands: np.ndarray) -> np.ndarray:
        """(n, m) which points of the strands (n, m, 3) were put back on their side where the
        part is, in place (the strands' own array, not a copy: they are millions of points)."""
        n, m = strands.shape[:2]
        flat = strands.reshape(-1, 3)  # a view: strands is contiguous
        return self(flat, np.repeat(self.side, m), in_place=True)[1].reshape(n, m)


def _constrain(u: np.ndarray, step: np.ndarray, at_u: tuple, surface: SculptSurface, sdf: HeadSDF,
               barrier: PartBarrier | None, offset: float) -> tuple:
    """One step of n strands from ``u`` (n, 3) by ``step`` (n, 3), kept in the hair, out of the
    head and on its side of the part (see the module docstring).

    at_u : the sculpt query at ``u`` (signed distance, normal, outer).
    Returns the new points, (n,) which strands end instead, the query at the new points and
    how many steps the part stopped.
    """
    sd_u, n_u, outer_u = at_u
    near = outer_u & (sd_u > -NEAR)
    out = np.maximum(np.einsum("ij,ij->i", step, n_u), 0.0) * near
    kept = step - out[:, None] * n_u
    ends = near & (np.linalg.norm(kept, axis=1) < KEEP * np.linalg.norm(step, axis=1))
    q = u + kept
    sd, dist, n, outer, close = surface.query(q)
    # past the sculpt: far from it and not under it; beside a face turned to the head (a
    # closed sculpt's inner shell, a curl's underside) a point may also lie in the gap below
    # it, between it and the head
    beyond = (dist > FAR) & (sd > -UNDER * dist) & (outer | (sd < UNDER * dist))
    shallow = outer & ~beyond & (sd > -INSET)
    q[shallow] -= (sd[shallow] + INSET)[:, None] * n[shallow]
    sd[shallow] = -INSET
    crossed = np.zeros(len(q), dtype=bool)
    if barrier is not None:
        # after the move under the surface: the sculpt's normal leans across the part in its crease
        q, crossed = barrier(q)
    # last the head, which wins where the two disagree (the memo's word was for the points
    # before they moved)
    rows = np.flatnonzero(close | shallow | crossed)
    q[rows] = keep_off(q[rows], sdf, offset, prev=u[rows])
    return q, ends | beyond, (sd, n, outer, dist), int(crossed.sum())


def _grow(roots: np.ndarray, follow: Follow, drift: np.ndarray, lift: np.ndarray, *, surface: SculptSurface,
          sdf: HeadSDF, flow: FlowField, barrier: PartBarrier | None, max_divergence: float,
          offset: float, extend: float) -> tuple[np.ndarray, np.ndarray, dict]:
    """Every strand, all at once, a step at a time: (n, steps + extra + 1, 3) points (a
    strand's last point repeats after its end), (n,) how many each has and counts of what
    the steps did. Strands grow unlifted; each point is written lifted by the strand's share
    ``lift`` (n,) (:func:`_lifted`). Past its guides' tips a strand goes on along the flow
    (:func:`_extend`) by up to ``extend`` mm."""
    n, steps = len(roots), follow.steps.shape[0]
    extra = int(np.ceil(extend / EXTEND_STEP))
    track = np.empty((n, steps + extra + 1, 3))
    track[:, 0] = roots
    used = np.ones(n, dtype=np.int64)
    active = np.ones(n, dtype=bool)
    u = roots.copy()
    sd, _, nrm, outer, _ = surface.query(u)
    cos_max = np.cos(np.radians(max_divergence))
    stats = {"steps": 0, "flow_steps": 0, "part_blocked": 0, "extended": 0, "extension_steps": 0, "guides_ended": 0}
    for j in range(steps):
        step, div = follow.step(j, u, flow, cos_max)
        step += drift
        step[~active] = 0.0  # an ended strand stays where it ended
        q, ends, at_q, blocked = _constrain(u, step, (sd, nrm, outer), surface, sdf, barrier, offset)
        stats["steps"] += int(active.sum())
        stats["flow_steps"] += int((div & active).sum())
        stats["part_blocked"] += blocked
        active &= ~ends
        used += active
        u[active], sd[active], nrm[active], outer[active] = q[active], at_q[0][active], at_q[1][active], at_q[2][active]
        track[:, j + 1] = _lifted(u, sd, nrm, outer, lift, surface, sdf)
    stats["guides_ended"] = int(active.sum())
    if extra:
        _extend(track, used, active, (u, sd, nrm, outer), step, lift, steps, extend / extra, surface=surface, sdf=sdf,
                flow=flow, barrier=barrier, offset=offset, stats=stats)
    return track, used, stats


def _extend(track: np.ndarray, used: np.ndarray, active: np.ndarray, state: tuple, last: np.ndarray, lift: np.ndarray,
            start: int, step: float, *,
            surface: SculptSurface, sdf: HeadSDF, flow: FlowField, barrier: PartBarrier | None, offset: float,
            stats: dict) -> None:
    """The strands still ``active`` (n,) at their guides' tips go on along the flow field,
    ``step`` mm a step, in place on ``track`` (n, K, 3) past its column ``start`` and on
    ``used``, under the same constraints as along their guides, which end them at the
    sculpt's surface or tips. ``state`` is where they are (points, signed distance, normal,
    outer: each (n, ...), updated), ``last`` (n, 3) their last steps. A guide may end well
    inside the hair (a traced guide stopped at a hem's fold or under a curl, a guide cut
    where it left the hair), and a strand that ended with it would leave the hair beyond
    bare. A strand ends where the flow turns more than acos(:data:`EXTEND_TURN`) from its
    last step (a flow that meets another, or reverses under a curl)."""
    u, sd, nrm, outer = state
    rows = np.flatnonzero(active)
    heading = last[rows] / np.maximum(np.linalg.norm(last[rows], axis=1), 1e-12)[:, None]
    for j in range(start, track.shape[1] - 1):
        track[:, j + 1] = track[:, j]
        if not len(rows):
            continue
        d = flow.sample(u[rows])
        turned = np.einsum("ij,ij->i", d, heading) < EXTEND_TURN
        b = barrier and barrier.rows(rows)
        q, ends, at_q, blocked = _constrain(u[rows], step * d, (sd[rows], nrm[rows], outer[rows]), surface, sdf, b,
                                            offset)
        stats["extension_steps"] += len(rows)
        stats["part_blocked"] += blocked
        # stricter than the growth along the guides, which may cut a corner past the sculpt:
        # it stays on the hair's side of the sculpt's nearest face (not into the gap under a
        # fringe or a closed sculpt's inner shell) and ends EXTEND_FAR (not FAR) past an open
        # shell's edge
        sd_q, dist_q = at_q[0], at_q[3]
        past = (dist_q > EXTEND_FAR) & (sd_q > -UNDER * dist_q)
        go = ~(ends | turned | (sd_q > 0.0) | past)
        if j == start:
            stats["extended"] += int(go.sum())
        moved, rows, heading = rows[go], rows[go], d[go]
        used[moved] += 1
        u[moved], sd[moved], nrm[moved], outer[moved] = q[go], at_q[0][go], at_q[1][go], at_q[2][go]
        track[moved, j + 1] = _lifted(u[moved], sd[moved], nrm[moved], outer[moved], lift[moved], surface, sdf)


def _grow_on_cores(roots: np.ndarray, follow: Follow, drift: np.ndarray, lift: np.ndarray, share: np.ndarray, *,
                   surface: SculptSurface, barrier: PartBarrier | None, clump: float, point_count: int,
                   **options) -> tuple[np.ndarray, np.ndarray, int, dict]:
    """:func:`_grow` and :func:`_finish` on every core: each thread grows and finishes the
    strands of one slab of the scalp (along the roots' widest axis, so that neighbours, which
    meet the same voxels, share a memo) with a memo of its own. Every strand grows and is
    finished alone, so the strands are the ones one core gives. Returns the strands (n, m, 3)
    (``point_count`` points each), (n,) which are kept, how many points the exact mesh moved
    off the head and the counts of what the steps did."""
    def slab(r: np.ndarray | None, memo: SculptSurface) -> tuple[np.ndarray, np.ndarray, int, dict]:
        if r is None:  # every strand, as they are (no copies of what they follow)
            f, b, ro, dr, li, sh = follow, barrier, roots, drift, lift, share
        else:
            f, b, ro, dr, li, sh = follow.rows(r), barrier and barrier.rows(r), roots[r], drift[r], lift[r], share[r]
        grown, used, stats = _grow(ro, f, dr, li, surface=memo, barrier=b, **options)
        track, keep, moved = _finish(grown, used, sh, point_count, f, clump, memo, options["sdf"], b, stats)
        return track, keep, moved, stats

    slices = core_slices(len(roots), least=GROW_LEAST)
    if len(slices) == 1:
        return slab(None, surface)
    order = np.argsort(roots[:, int(np.argmax(np.ptp(roots, axis=0)))], kind="stable")
    parts = [order[s] for s in slices]
    with ThreadPoolExecutor(max_workers=len(parts)) as pool:
        results = list(pool.map(slab, parts, [surface.with_own_memo() for _ in parts]))
    track = np.empty((len(roots),) + results[0][0].shape[1:])
    keep = np.empty(len(roots), dtype=bool)
    stats = dict.fromkeys(results[0][3], 0)
    for r, (t, k, _, st) in zip(parts, results):
        track[r], keep[r] = t, k
        for key in stats:
            stats[key] += st[key]
    return track, keep, sum(res[2] for res in results), stats


def _lifted(q: np.ndarray, sd: np.ndarray, n: np.ndarray, outer: np.ndarray, lift: np.ndarray,
            surface: SculptSurface, sdf: HeadSDF) -> np.ndarray:
    """Points (r, 3) under the outer surface (signed distance ``sd``, normal ``n`` there)
    moved the share ``lift`` (r,) of the way up to :data:`INSET` under it: fully within
    LIFT_DEPTH[0] mm of it, not at all beyond LIFT_DEPTH[1] (the roots' gap to the scalp).
    A point the lift would take nearer than :data:`CLEARANCE` to the head (where the sculpt
    folds back towards it) stays where it is."""
    depth = -sd
    lo, hi = LIFT_DEPTH
    ramp = np.clip((hi - depth) / (hi - lo), 0.0, 1.0)
    amount = np.where(outer & (depth > INSET), (depth - INSET) * lift * ramp, 0.0)
    out = q + amount[:, None] * n
    near = np.flatnonzero(surface.near_head(out, CLEARANCE))
    # NaN (outside the level set's crop) is no nearer than the point it came from
    back = near[sdf.near_distance(out[near]) < CLEARANCE]
    out[back] = q[back]
    return out


# ------------------------------------------------------------------------------ finishing
def _clump(track: np.ndarray, follow: Follow, clump: float) -> None:
    """Each strand (n, K, 3) drawn towards its nearest guide, by ``clump`` times the share of
    its guides' length (0 at the root), in place; what it grew past its guides' tips moves
    with its point at their tips."""
    steps = follow.steps.shape[0]
    tip = clump * (follow.nearest(steps) - track[:, steps])
    for j in range(1, steps + 1):
        track[:, j] += clump * (j / steps) * (follow.nearest(j) - track[:, j])
    track[:, steps + 1:] += tip[:, None]


def resample_rows(track: np.ndarray, used: np.ndarray, m: int, share: np.ndarray | None = None) -> np.ndarray:
    """(r, m, 3): the first ``used[i]`` points of each row of ``track`` (r, K, 3) resampled to
    ``m`` points equally spaced along them (along the first ``share[i]`` of their length, if
    given), all rows at once."""
    r, K, _ = track.shape
    seg = np.linalg.norm(np.diff(track, axis=1), axis=2)
    seg[np.arange(K - 1)[None, :] >= (used - 1)[:, None]] = 0.0
    cum = np.concatenate([np.zeros((r, 1)), np.cumsum(seg, axis=1)], axis=1)
    target = np.linspace(0.0, 1.0, m)[None, :] * cum[:, -1:]
    if share is not None:
        target *= np.asarray(share)[:, None]
    # one searchsorted for every row: rows shifted apart so that they never overlap
    shift = (np.arange(r) * (float(cum[:, -1].max(initial=0.0)) + 1.0))[:, None]
    pos = np.searchsorted((cum + shift).ravel(), (target + shift).ravel(), side="right").reshape(r, m) - 1
    pos = np.clip(pos - (np.arange(r) * K)[:, None], 0, np.maximum(used - 2, 0)[:, None])
    c0 = np.take_along_axis(cum, pos, axis=1)
    c1 = np.take_along_axis(cum, np.minimum(pos + 1, K - 1), axis=1)
    a = np.clip(np.divide(target - c0, c1 - c0, out=np.zeros_like(c0), where=c1 > c0), 0.0, 1.0)
    i = np.arange(r)[:, None]
    p0, p1 = track[i, pos], track[i, np.minimum(pos + 1, K - 1)]
    return p0 + a[..., None] * (p1 - p0)


def keep_off(q: np.ndarray, sdf: HeadSDF, distance: float, prev: np.ndarray | None = None) -> np.ndarray:
    """(P, 3) points out of the head and at least ``distance`` mm from it by its level set (a
    copy), those nearer moved out along its gradient.

    prev : (P, 3) where each point stepped from (out of the head): a point that stepped into
        the head slides along it instead (the step loses its part into the head at ``prev``),
        or stays at ``prev``; without it, points inside are pushed out to the nearest surface
        (:func:`usdhair.stages.repulsion.push_out`), which inside a head with inner shells
        (a mouth, eyes) need not be its outside.
    """
    if prev is None:
        q, _ = push_out(q, sdf, offset=distance)
    else:
        q = q.copy()
        inside = np.flatnonzero(sdf.is_inside(q))
        if len(inside):
            g = sdf.gradient(prev[inside])
            d = q[inside] - prev[inside]
            d -= np.minimum(np.einsum("ij,ij->i", d, g), 0.0)[:, None] * g
            q[inside] = prev[inside] + d
            still = inside[sdf.is_inside(q[inside])]
            q[still] = prev[still]
    f = sdf.near_distance(q)
    low = np.flatnonzero(f < distance)
    if len(low):
        q[low] += (distance - f[low])[:, None] * sdf.gradient(q[low])
    return q


def clear_head(points: np.ndarray, check: np.ndarray, sdf: HeadSDF, offset: float,
               plane: np.ndarray | None = None) -> int:
    """The points of ``check`` (n, m) (but the roots) of the strands ``points`` (n, m, 3)
    kept ``offset`` mm off the head by its level set (:func:`keep_off`), and any the level set
    still puts within half of that moved ``offset`` out of the exact mesh, in place (the
    strands' own array); how many points the exact mesh moved.

    plane : a unit normal: the points move only parallel to that plane (the part's: they
        stay on their side), as far as it takes them ``offset`` off the head (at most 3
        times as far as straight out would).
    """
    flat = points.reshape(-1, 3)  # a view: points is contiguous
    mask = np.array(check, dtype=bool)
    mask[:, 0] = False
    rows = np.flatnonzero(mask.ravel())
    if plane is not None:
        rows = rows[sdf.near_distance(flat[rows]) < offset]
        d, c = sdf.exact_distance(flat[rows])
        a = (flat[rows] - c) * np.where(d < 0, -1.0, 1.0)[:, None]
        a /= np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)
        t = a - np.outer(a @ plane, plane)
        along = np.maximum(np.linalg.norm(t, axis=1), 1.0 / 3.0)
        flat[rows] += (np.maximum(offset - d, 0.0) / along ** 2)[:, None] * t
        return len(rows)
    # a chunk at a time: the level set's gradient samples it six times a point
    for i in range(0, len(rows), CHUNK // 8):
        part = rows[i:i + CHUNK // 8]
        flat[part] = keep_off(flat[part], sdf, offset)
    f = chunked(sdf.near_distance, flat[rows])
    # NaN: outside the level set's crop, where only a point within the head's bounds can be in it
    lo, hi = sdf.bounds
    in_box = np.all((flat[rows] >= lo) & (flat[rows] <= hi), axis=1)
    rows = rows[(f < 0.5 * offset) | (~np.isfinite(f) & in_box)]
    d, c = sdf.exact_distance(flat[rows])
    bad = d < offset
    rows, d, c = rows[bad], d[bad], c[bad]
    away = (flat[rows] - c) * np.where(d < 0, -1.0, 1.0)[:, None]
    size = np.linalg.norm(away, axis=1, keepdims=True)
    on = size[:, 0] < 1e-9
    if on.any():
        away[on] = sdf.surface_normal_near(c[on])
        size[on] = 1.0
    flat[rows] = c + offset * away / size
    return len(rows)


def chunked(fn, points: np.ndarray, size: int = CHUNK) -> np.ndarray:
    """``fn`` (P, 3) -> (P,) of millions of points, a chunk at a time: its temporaries are a
    few times the points' size, and the memory peak with them."""
    return np.concatenate([fn(points[i:i + size]) for i in range(0, len(points), size)]) if len(points) else \
        fn(points)


def near_openings(points: np.ndarray, sdf: HeadSDF) -> np.ndarray:
    """(P,) bool: points within :data:`OPENING_NEAR` of the patch that closes one of the
    head's openings for its distance field (by the level set and a grid of cells near the
    patches first, see :class:`_OpeningCells`, then exactly): the only points that may be in
    an opening. (A point anywhere else in the opening's reach is either outside the head or
    in the closed head, where no strand point is: the level set keeps them out.)"""
    out = np.zeros(len(points), dtype=bool)
    patch = sdf.triangles[sdf.own_triangles:]
    if not len(patch) or not len(points):
        return out
    # near the closed head, as the level set sees it (NaN: outside its crop, looked at too)
    cand = np.flatnonzero(~(chunked(sdf.near_distance, points) >= OPENING_NEAR))
    if len(cand):
        # the exact query costs 2 µs a point (3.5 s for zoo124's 1.5 million strand points
        # near its head, of which 25,000 are near a patch): cells that may be near go first
        cells = _OpeningCells(patch, sdf.points)
        cand = cand[np.concatenate([cells.may_be_near(points[cand[i:i + CHUNK]])
                                    for i in range(0, len(cand), CHUNK)])]
    if len(cand):
        _, d, _ = sdf.patches.query(points[cand])
        out[cand[d < OPENING_NEAR]] = True
    return out


class _OpeningCells:
    """Which cells of a grid (``CELL`` mm) may hold a point within :data:`OPENING_NEAR` of
    the triangles ``patch``: a point in any other cell is farther (exactly, not about).

    The triangles are sampled on a barycentric grid with pieces no longer than ``SAMPLE`` mm
    (n pieces along each triangle's longest edge, so a sliver too): every point of them is
    within ``slack`` (the longest piece edge, a piece's diameter) of a sample. A point x
    within OPENING_NEAR of them is then within OPENING_NEAR + slack of a sample, and the
    centres of their two cells within ``reach`` = OPENING_NEAR + slack + a cell's diagonal
    of each other. A cell is kept when some sampled cell's centre is that near.
    """

    CELL, SAMPLE = 3.0, 3.0

    def __init__(self, patch: np.ndarray, points: np.ndarray) -> None:
        tri = points[patch]
        edge = np.linalg.norm(tri - tri[:, [1, 2, 0]], axis=2).max(axis=1)
        levels = np.maximum(1, np.ceil(edge / self.SAMPLE)).astype(np.int64)
        self.reach = OPENING_NEAR + float((edge / levels).max()) + np.sqrt(3.0) * self.CELL
        self._tree = cKDTree(_distinct_cells(triangle_grid(tri, levels) / self.CELL)[0])

    def may_be_near(self, x: np.ndarray) -> np.ndarray:
        """(P,) bool: ``x`` lies in a kept cell (one query per distinct cell)."""
        centres, inverse = _distinct_cells(x / self.CELL)
        # in cell units; "within reach" includes reach itself (the tree's bound is strict)
        d, _ = self._tree.query(centres, distance_upper_bound=self.reach / self.CELL * (1.0 + 1e-12))
        return np.isfinite(d)[inverse]


def _distinct_cells(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct unit cells (integer corners, (C, 3)) of points ``x`` (P, 3), in cell
    units, and each point's (P,) among them: by one 1-D key of the three coordinates
    (NumPy's unique over rows sorts lexicographically and takes several times longer)."""
    c = np.floor(x).astype(np.int64)
    lo = c.min(axis=0)
    dims = c.max(axis=0) - lo + 1
    key = ((c[:, 0] - lo[0]) * dims[1] + (c[:, 1] - lo[1])) * dims[2] + (c[:, 2] - lo[2])
    cells, inverse = np.unique(key, return_inverse=True)
    return np.stack(np.unravel_index(cells, tuple(int(v) for v in dims)), axis=1) + lo, inverse.ravel()


def in_openings(points: np.ndarray, sdf: HeadSDF) -> np.ndarray:
    """(P,) bool: points in one of the head's openings (a neck, a mouth) as the head is
    authored, open: its winding number there is at least a half, though the patch that
    closes the opening for the distance field (:func:`usdhair.geometry.close_holes`) leaves
    them outside. Only points near an opening's patch (:func:`near_openings`) are looked at."""
    out = np.zeros(len(points), dtype=bool)
    cand = np.flatnonzero(near_openings(points, sdf))
    if len(cand):
        out[cand] = sdf.authored.winding(points[cand]) >= 0.5
    return out


# ------------------------------------------------------------------------------ the stage
def grow_strands(guides: Guides, *, sdf: HeadSDF, scalp: Scalp, flow: FlowField,
                 surface: SculptSurface | Callable[[], SculptSurface],
                 params: StrandsParams, gravity: np.ndarray, parting_points: np.ndarray | None = None,
                 push_offset: float = 0.2) -> tuple[Strands, dict]:
    """Dense strands grown from the guides (see the module docstring).

    Parameters
    ----------
    guides : the final guides, mm, root first, with ``region`` (their parting side) set.
    sdf, scalp : the head's distance field and its scalp; flow : the hair-flow field.
    surface : the sculpt (:class:`SculptSurface`), or a function that makes it (called on a
        second thread while the roots are placed).
    params : count, seed, points, k, divergence, fill, clump and jitter (:class:`StrandsParams`).
    gravity : (3,) unit; parting_points : (L, 3) mm on the painted part, or None (no
        parting, or rising hair, which ignores it).
    push_offset : mm strands keep from the head while they grow (:data:`CLEARANCE` at the end).

    Returns
    -------
    The strands (``point_count`` points each, mm; not yet bound to the head's faces) and the
    stage's counts.
    """
    with ThreadPoolExecutor(max_workers=1) as pool:
        # the sculpt's samples on a second core while the roots are placed (each about half a second)
        pending = None if isinstance(surface, SculptSurface) else pool.submit(surface)
        roots = scalp_roots(sdf, scalp, params.count, params.seed)
        side = parting_side(roots.points, parting_points, gravity)
        guide_side = guides.get("region") if parting_points is not None else np.zeros(len(guides), dtype=np.int64)
        idx, w = guide_weights(roots.points, side, guides.roots, guide_side, params.neighbours)
        follow, drift, lift, share = _setup(guides, roots, idx, w, sdf, params)
        surface = surface if pending is None else pending.result()
    barrier = None
    if parting_points is not None and len(parting_points) >= 2:
        barrier = PartBarrier(parting_plane(parting_points, gravity), parting_points, side)
    track, keep, moved, stats = _grow_on_cores(roots.points, follow, drift, lift, share, surface=surface, sdf=sdf,
                                               flow=flow, barrier=barrier, clump=params.clump,
                                               point_count=params.point_count, extend=params.extend,
                                               max_divergence=params.max_divergence,
                                               offset=max(push_offset, CLEARANCE))
    track = track[keep]
    points = track.reshape(-1, 3)
    points.setflags(write=False)  # the record keeps it as it is, no copy
    strands = Strands(points, np.full(int(keep.sum()), track.shape[1]), idx[keep], w[keep], side[keep],
                      roots.triangle[keep])
    lengths = strands.lengths()
    summary = {"requested": params.count, "count": len(strands), "spacing_mm": round(roots.spacing, 4),
               "dropped_short": int((~keep).sum()), "ended_early": len(keep) - stats["guides_ended"],
               "extended": stats["extended"],
               "flow_steps_share": round(stats["flow_steps"] / max(stats["steps"], 1), 6),
               "part_blocked_steps": stats["part_blocked"], "points_moved_off_head": moved,
               "length_mm_p50": round(float(np.median(lengths)) if len(lengths) else 0.0, 3)}
    return strands, summary


def _setup(guides: Guides, roots: Roots, idx: np.ndarray, w: np.ndarray, sdf: HeadSDF,
           params: StrandsParams) -> tuple[Follow, np.ndarray, np.ndarray, np.ndarray]:
    """What the strands follow (:class:`Follow`), their seeded drift per step (n, 3), their
    lift shares (n,) and the shares of their grown length they keep (n,)."""
    steps = params.point_count - 1
    normals = surface_normals(sdf, roots.points, roots.triangle)
    table = np.stack(with_point_count(list(guides.curves), TABLE_FACTOR * steps + 1))
    rng = np.random.default_rng([params.seed, 2])
    share = 1.0 - params.length_jitter * rng.random(len(roots.points))
    follow = Follow(table, idx, w, surface_normals(sdf, guides.roots), normals, steps)
    drift = _drift(rng, normals, params.jitter) / steps
    return follow, drift, params.fill * rng.random(len(roots.points)), share


def _finish(grown: np.ndarray, used: np.ndarray, share: np.ndarray, m: int, follow: Follow, clump: float,
            surface: SculptSurface, sdf: HeadSDF, barrier: PartBarrier | None,
            stats: dict) -> tuple[np.ndarray, np.ndarray, int]:
    """Clumping (in place on ``grown`` (n, K, 3), of which each strand has ``used`` points),
    then the strands resampled to ``m`` points along the share ``share`` (n,) of their length
    (the length jitter), those that run into an opening of the head ended before it, too short
    ones dropped, the head cleared and the part kept, in place on the resampled strands
    (millions of points: no more copies): the strands (n, m, 3), which were kept, and how many
    points the exact mesh moved off the head."""
    n, K = grown.shape[:2]
    # the points that grew were kept off the head as they grew; these moved since (a
    # resampled chord may cut a corner of it)
    redo = (used < K) | (share < 1.0) | (K != m)
    moved = redo | (clump > 0)
    if clump > 0:
        _clump(grown, follow, clump)
    track = np.empty((n, m, 3))
    if K == m:
        track[~redo] = grown[~redo]
    rows = np.flatnonzero(redo)
    for s in range(0, len(rows), RESAMPLE_ROWS):
        r = rows[s:s + RESAMPLE_ROWS]
        track[r] = resample_rows(grown[r], used[r], m, share[r])
    opened = _end_at_openings(track, sdf)
    moved |= opened
    keep = _long_enough(track)
    check = np.zeros((n, m), dtype=bool)
    if barrier is not None:
        # lifting, clumping and resampling may each have stepped across the part
        check = barrier.keep_sides(track)
        stats["part_blocked"] += int(check.sum())
    # then the head, which wins: no point is in it, whatever the part
    check[moved] = True
    check &= chunked(lambda q: surface.near_head(q, CLEARANCE), track.reshape(-1, 3)).reshape(n, m)
    exact = clear_head(track, check, sdf, CLEARANCE)
    if barrier is not None:
        # where the part's crease comes near the scalp the way off the head may cross it:
        # back to their side, then off the head along the part
        exact += clear_head(track, barrier.keep_sides(track), sdf, CLEARANCE, plane=barrier.n)
    # off the closed head is, by an opening's patch, into the opening: a strand that ended
    # there and was cleared may reach in again, and ends before it again (no other strand
    # came near one: inside the head by it counts as in it)
    rows = np.flatnonzero(opened)
    if len(rows):
        again = track[rows]
        if _end_at_openings(again, sdf).any():
            track[rows] = again
            keep[rows] &= _long_enough(again)
    return track, keep, exact


def _long_enough(track: np.ndarray) -> np.ndarray:
    """(n,) bool: the strands (n, m, 3) at least :data:`MIN_LENGTH` mm long."""
    return np.linalg.norm(np.diff(track, axis=1), axis=2).sum(axis=1) >= MIN_LENGTH


def _end_at_openings(track: np.ndarray, sdf: HeadSDF) -> np.ndarray:
    """Strands (n, m, 3) that run into an opening of the head (:func:`in_openings`: a
    ponytail's tail by the neck) ended before it and resampled, in place; (n,) which (one
    whose first step is in an opening keeps its root alone, and is dropped as too short)."""
    m = track.shape[1]
    bad = in_openings(track[:, 1:].reshape(-1, 3), sdf).reshape(len(track), m - 1)
    rows = np.flatnonzero(bad.any(axis=1))
    if len(rows):
        first = np.argmax(bad[rows], axis=1) + 1  # points before the first one in an opening
        track[rows] = resample_rows(track[rows], first, m)
    out = np.zeros(len(track), dtype=bool)
    out[rows] = True
    return out


def _drift(rng: np.random.Generator, normals: np.ndarray, jitter: float) -> np.ndarray:
    """(n, 3) each strand's drift at its tip: up to ``jitter`` mm in a random direction along
    the head (never into it or straight out of the hair)."""
    v = rng.normal(size=normals.shape)
    v -= np.einsum("ij,ij->i", v, normals)[:, None] * normals
    v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
    return jitter * np.sqrt(rng.random(len(v)))[:, None] * v
