"""§3.4 Direction analysis: choose each guide's root and put it first.

``paper`` (the paper's rule):

* ``falling`` hair with a parting: a guide with an end within ``parting_influence`` mm of the
  painted parting line is rooted at its end nearest the line;
* every other ``falling`` guide is rooted at its highest end (against gravity);
* ``rising`` hair ignores the parting and is rooted at its lowest end.

``flow`` (beyond the paper; the paper's rule fails where hair rises or converges: pulled back
to a tie, 85–95 % of guides came out reversed): root and tip are decided from the whole flow.
Each guide gets evidence for one orientation or the other, then neighbouring guides that run
side by side are made to agree (the hair flows as a whole):

* the parting, where painted: the end nearest it is the root (the strongest hint), as clear
  as the one end is nearer it than the other against half the guide's chord (at most 30 mm);
* reach: hair leaves the scalp and gathers towards its tips, so the end nearer to where the
  sculpt reaches far from the scalp is the tip: a hanging hem, a tie with its tail (hair
  pulled back converges at the tie, though it rises to get there); and the end nearer the
  scalp is the root. Both tell nothing for hair lying flat on the head;
* where hair hangs (a tail, hanging lengths: sculpt points more than :data:`TAIL` mm off the
  scalp, :data:`TAIL_AREA` mm² of them or more, in connected pieces of :data:`PIECE_AREA` mm² or
  more), the hair lying on the head flows into it: for a
  guide lying on the head at both ends, the end nearer to where the hanging hair leaves the
  lying hair is the tip, in place of the reach. The reach alone is fooled by a thick hem at a
  pulled-back hairline (a fold or curl 15–25 mm off the scalp, where the crown's hair is 10):
  it read the hairline as a hanging hem's tips, and rooted the front of a ponytail at the
  crown (zoo117: 30 % of its groove guides' points reversed);
* gravity: the higher end is the root (``rising`` reverses it), the weakest hint;
* off the head: a guide both of whose ends stand off the head (:meth:`SculptReach.off_head`:
  on a tail, a hem hanging free) hangs, and its higher end is its root; the reach and the
  scalp, which there only say how far each end stands from the head, are not counted (a
  tail's top stands farther out than its tip when the tail leans back to the neck). So does
  a guide that stands off the head over most of its length (:data:`HANG_SHARE`) and runs
  steeply down (its ends' heights differ by :data:`HANG_STEEP` of its chord or more): a tail
  whose end hangs down to the nape, within a few millimetres of the lying hair there (zoo145:
  five of its tail's groove guides rooted at the tail's end, a fifth of its VDB reversed).
  Hair that rises off the head into a tie or a bun does so at a slant, and keeps the reach.

The orientations then maximise Σ evidence·x + λ Σ agreement (an Ising energy over the
side-by-side neighbour graph, solved to a state no single flip improves: see :func:`_agree`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from ..curves import resampled_with_tangents
from ..guides import Guides
from ..params import DirectionParams

#: weights of the evidence (see the module docstring); gravity is the unit
W_PARTING, W_SCALP, W_REACH, W_GRAVITY = 3.0, 1.0, 4.0, 0.5
#: mm: the decay length of the reach potential (see :class:`SculptReach`)
REACH_RADIUS = 80.0
#: the reach potential's lower bound per point comes from this many nearest far samples; a
#: sample is passed over when its log-potential falls this far below the bound or more; and
#: the potential is taken for about this many point-sample pairs at a time
REACH_BOUND_SAMPLES, REACH_LOG_SLACK, REACH_CHUNK = 8, 1e-9, 1 << 21
#: mm of slack the screen gives distances taken from dot products (about the samples' centre,
#: their rounding error is below 1e-4 mm for a sculpt a metre across)
REACH_SCREEN_MM = 0.01
#: mm of height between a hanging guide's ends (see :meth:`SculptReach.off_head`) that make
#: its evidence firm
HANG_SCALE = 20.0
#: mm: sculpt points up to this much farther from the scalp than the hair nearest it lie on the
#: head (a closed sculpt's outer shell over its inner one, thick hair), not out from it
LYING = 15.0
#: mm off the scalp beyond the hair lying on it where hair hangs (a tail, hanging lengths; a
#: thick hem stands 15–25 mm off), and the least area of it (mm²) that holds hair the lying hair
#: flows into (less is a stray lock, which must not orient the whole head)
TAIL, TAIL_AREA = 25.0, 2000.0
#: mm²: the least area of one connected piece of that hanging hair (about 32 × 32 mm; less is a
#: bump of a thick hem: pieces of 99, 378 and 648 mm² beside a hairline that hair rises from,
#: holdout zoo154, tuning zoo019 and validation zoo117, turned its hair; a nape's curled hem of
#: 1,224 mm² that the back's hair falls to, validation zoo132, is one; a pigtail is 1,700)
PIECE_AREA = 1000.0
#: mm of difference in the ends' distances to the hanging hair that make the evidence firm
ATTACH_SCALE = 20.0
#: a guide hangs when this share of its points (every 2 mm) stands off the head (more than
#: :data:`LYING` mm farther from the scalp than the hair lying on it) and its ends' heights
#: differ by this share of its chord or more (it runs within 37° of straight down)
HANG_SHARE, HANG_STEEP = 0.6, 0.8
#: neighbours: sample points closer than this (mm), tangents within acos(0.8)
NEIGHBOUR_DISTANCE, NEIGHBOUR_COS = 12.0, 0.8
AGREEMENT = 0.5


def orient_guides(guides: Guides, gravity: np.ndarray, params: DirectionParams, *,
                  parting_points: np.ndarray | None = None, scalp_distance=None,
                  reach=None) -> tuple[Guides, dict]:
    """Guides with their root first (see the module docstring).

    Parameters
    ----------
    guides : polylines (mm).
    gravity : (3,) unit vector.
    params : ``flow``, ``parting_influence`` (mm) and ``method``.
    parting_points : (P, 3) mm, points of the painted parting line, or None.
    scalp_distance : callable (P, 3) -> (P,) mm to the scalp (``flow`` only).
    reach : the :class:`SculptReach` of the sculpt (``flow`` only), or any callable (P, 3) ->
        (P,) reach potential (mm), which then has no off-head rule.
    """
    n = len(guides)
    if n == 0:
        return guides, {"rooted_by_parting": 0, "rooted_by_gravity": 0, "flow": params.flow, "reversed": 0}
    ends = np.array([[c[0], c[-1]] for c in guides.curves])
    g = np.asarray(gravity, dtype=np.float64)
    if params.method == "paper" or scalp_distance is None:
        keep, by_parting = _paper(ends, g, params, parting_points)
        evidence = None
    else:
        score, by_parting = _evidence(guides, ends, g, params, parting_points, scalp_distance, reach)
        keep = _agree(guides, score)
        evidence = score
    curves = [c if k else c[::-1].copy() for c, k in zip(guides.curves, keep)]
    out = guides.replace(curves=curves, byParting=by_parting.astype(np.int64))
    summary = {"rooted_by_parting": int(by_parting.sum()), "rooted_by_gravity": int((~by_parting).sum()),
               "flow": params.flow, "method": params.method, "reversed": int((~keep).sum())}
    if evidence is not None:
        summary["overruled_evidence"] = int(np.sum((evidence > 0) != keep))
    return out, summary


def _paper(ends: np.ndarray, g: np.ndarray, params: DirectionParams,
           parting_points: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    n = len(ends)
    height = -(ends @ g)
    by_parting = np.zeros(n, dtype=bool)
    if params.flow == "rising":
        return height[:, 0] <= height[:, 1], by_parting
    root_first = height[:, 0] >= height[:, 1]
    if parting_points is not None and len(parting_points):
        d, _ = cKDTree(np.asarray(parting_points, dtype=np.float64)).query(ends.reshape(-1, 3))
        d = d.reshape(n, 2)
        by_parting = d.min(axis=1) < params.parting_influence
        root_first = np.where(by_parting, d[:, 0] <= d[:, 1], root_first)
    return root_first, by_parting


def _evidence(guides: Guides, ends: np.ndarray, g: np.ndarray, params: DirectionParams,
              parting_points: np.ndarray | None, scalp_distance, reach) -> tuple[np.ndarray, np.ndarray]:
    """(n,) evidence for the current orientation (root = first point) and the guides the
    parting decides."""
    n = len(ends)
    sign = -1.0 if params.flow == "rising" else 1.0
    height = -(ends @ g)
    score = sign * W_GRAVITY * np.clip((height[:, 0] - height[:, 1]) / 40.0, -1.0, 1.0)
    d = scalp_distance(ends.reshape(-1, 3)).reshape(n, 2)
    score += sign * W_SCALP * np.clip((d[:, 1] - d[:, 0]) / 20.0, -1.0, 1.0)
    if reach is not None:
        r = reach(ends.reshape(-1, 3)).reshape(n, 2)
        term = np.tanh((r[:, 1] - r[:, 0]) / 2.0)
        if isinstance(reach, SculptReach):
            # one look-up of the ends' excess serves both rules below
            excess = reach.nearest_excess(ends.reshape(-1, 3)).reshape(n, 2)
            # a guide off the head at both ends (on a tail, a free hem) hangs: its higher end
            # is the root, and nearness to the scalp or the reach tells nothing (a tail's top
            # may stand farther from the head than its tip)
            tail = (excess > LYING).all(axis=1) | _hangs(guides, ends, height, reach)
            hang = np.clip((height[:, 0] - height[:, 1]) / HANG_SCALE, -1.0, 1.0)
            term = np.where(tail, hang, term)
            # on the head at both ends (a thick hem included): its tip is the end nearer the
            # hanging hair
            da = reach.attachment_distance(ends.reshape(-1, 3))
            if da is not None:
                da = da.reshape(n, 2)
                lying = ~(excess > TAIL).any(axis=1)
                term = np.where(lying, np.clip((da[:, 0] - da[:, 1]) / ATTACH_SCALE, -1.0, 1.0), term)
            score -= np.where(tail, sign * W_SCALP * np.clip((d[:, 1] - d[:, 0]) / 20.0, -1.0, 1.0), 0.0)
        score += sign * W_REACH * term
    by_parting = np.zeros(n, dtype=bool)
    if parting_points is not None and len(parting_points) and params.flow == "falling":
        dp, _ = cKDTree(np.asarray(parting_points, dtype=np.float64)).query(ends.reshape(-1, 3))
        dp = dp.reshape(n, 2)
        by_parting = dp.min(axis=1) < params.parting_influence
        # how clearly the guide runs away from the parting: the difference of its ends'
        # distances against half its chord (at most 30 mm). A short piece beside the parting
        # that runs straight away from it is as clear as a long guide (against 30 mm alone,
        # 20 mm pieces of curly grooves over a crown were left to the weaker hints and rooted
        # away from the parting: zoo120), and one that runs along the parting is not
        chord = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
        decisive = np.clip(np.abs(dp[:, 1] - dp[:, 0]) / np.clip(0.5 * chord, 1e-6, 30.0), 0.0, 1.0)
        score += np.where(by_parting, W_PARTING * np.sign(dp[:, 1] - dp[:, 0]) * decisive, 0.0)
    return score, by_parting


def _hangs(guides: Guides, ends: np.ndarray, height: np.ndarray, reach: "SculptReach") -> np.ndarray:
    """(n,) bool: the guides that stand off the head over :data:`HANG_SHARE` of their length
    or more and run steeply down (:data:`HANG_STEEP`; ``ends`` (n, 2, 3), ``height`` (n, 2)
    mm against gravity)."""
    n = len(ends)
    pts, _, own = resampled_with_tangents(guides.curves, 2.0)
    off = reach.off_head(pts) if len(pts) else np.zeros(0, dtype=bool)
    share = np.bincount(own, weights=off.astype(np.float64), minlength=n) / np.maximum(np.bincount(own, minlength=n), 1)
    chord = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
    return (share >= HANG_SHARE) & (np.abs(height[:, 0] - height[:, 1]) >= HANG_STEEP * chord) & (chord > 0)


def neighbour_graph(guides: Guides, step: float = 4.0) -> sparse.csr_matrix:
    """(n, n) signed weights between guides that run side by side: + when their current
    orientations agree, − when they oppose; the weight grows with the length they share."""
    pts, tan, own = resampled_with_tangents(guides.curves, step)
    pairs = cKDTree(pts).query_pairs(NEIGHBOUR_DISTANCE, output_type="ndarray")
    n = len(guides)
    if len(pairs) == 0:
        return sparse.csr_matrix((n, n))
    a, b = pairs[:, 0], pairs[:, 1]
    other = own[a] != own[b]
    a, b = a[other], b[other]
    cos = np.einsum("ij,ij->i", tan[a], tan[b])
    parallel = np.abs(cos) >= NEIGHBOUR_COS
    a, b, cos = a[parallel], b[parallel], cos[parallel]
    w = np.sign(cos) * step / 20.0
    m = sparse.coo_matrix((w, (own[a], own[b])), shape=(n, n)).tocsr()
    m = m + m.T
    m.data = np.clip(m.data, -2.0, 2.0)
    return m


def _agree(guides: Guides, score: np.ndarray, iterations: int = 30) -> np.ndarray:
    """Orientations (True: keep) at a local maximum of evidence plus agreement between
    neighbours, E(x) = score·x + (λ/2) xᵀWx, the higher of two: iterated conditional modes
    from the evidence (every guide updated at once), then single flips; and single flips from
    the evidence alone. A single flip is the one that raises E most, made while any raises it
    (each raises it, so they end, at a state no single flip improves).

    Updating every guide at once can end in a cycle of two states, and the state after the
    last step was kept: on zoo990 with a 12 mm ``guides.groove_gap`` and a 15 mm
    ``guides.groove_min_length``, four guides of 86 took each other's old orientation at every
    step and were left reversed (240 mm of guides). Single flips from the evidence alone end at
    a lower maximum on some sculpts than the updates at once (zoo134, a ponytail: E 467.5
    against 473.4; 3.8 % of its written guides' points reversed against 0.13 %), so both are
    climbed and the higher kept (on a tie, the first).
    """
    W = neighbour_graph(guides)
    start = np.where(score >= 0, 1.0, -1.0)
    x = start
    for _ in range(iterations):
        new = np.where(score + AGREEMENT * (W @ x) >= 0, 1.0, -1.0)
        if np.array_equal(new, x):
            break
        x = new
    best, best_e = None, -np.inf
    for x0 in (x, start):
        y = _climb(W, score, x0)
        e = float(score @ y + 0.5 * AGREEMENT * (y @ (W @ y)))
        if e > best_e + 1e-9:
            best, best_e = y, e
    return best > 0


def _climb(W: sparse.csr_matrix, score: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """Single flips from orientations ``x0`` (±1), the one that raises E most first, while one
    raises it (see :func:`_agree`)."""
    x = x0.copy()
    field = score + AGREEMENT * (W @ x)
    for _ in range(10 * len(x) + 10):  # a bound only: each flip raises E
        # flipping guide i changes E by -2 x_i field_i
        gain = -2.0 * x * field
        i = int(np.argmax(gain))
        if gain[i] <= 1e-12:
            break
        x[i] = -x[i]
        lo, hi = W.indptr[i], W.indptr[i + 1]
        field[W.indices[lo:hi]] += 2.0 * AGREEMENT * W.data[lo:hi] * x[i]
    return x


@dataclass(frozen=True, eq=False)
class SculptReach:
    """The ``reach`` of :func:`orient_guides` for a sculpt (:func:`sculpt_reach`).

    Calling it gives the reach potential at points (mm): at q, the max over sculpt samples s
    of e(s) exp(−|q − s| / :data:`REACH_RADIUS`), e(s) how much farther s is from the scalp
    than the hair lying on the head (its distance less the 20th percentile of all). It
    rises towards where the hair gathers far from the scalp, felt over the whole head: hair
    pulled back to a tie climbs it all the way from the hairline; a hanging hem's tips are
    at its top. On a tail it only follows the distance to the scalp, which says nothing of
    which way the tail hangs: see :meth:`off_head`.
    """

    samples: np.ndarray      # (S, 3) blue-noise sculpt points (mm)
    excess: np.ndarray       # (S,) e(s), mm
    spacing: float = 3.0     # mm between the samples

    def __post_init__(self) -> None:
        object.__setattr__(self, "_tree", cKDTree(self.samples))
        far = self.excess > 1.0
        object.__setattr__(self, "_far", (cKDTree(self.samples[far]), self.excess[far]) if far.any() else None)
        object.__setattr__(self, "_held", self._held_pieces())
        object.__setattr__(self, "_attachment", self._hanging_attachment())

    def _held_pieces(self) -> np.ndarray:
        """(S,) bool: the samples in a connected piece of hanging hair (more than :data:`TAIL`
        mm off, neighbours within two spacings) of :data:`PIECE_AREA` mm² or more, when
        :data:`TAIL_AREA` mm² hang in all.

        The area counts per piece too: a patch of a hem's underside a few millimetres beyond
        :data:`TAIL` at the nape (holdout zoo154: 99 mm², beside a 3,546 mm² tail) is a stray
        bump, and taken as hanging hair it rooted the nape's hair, which rises to the tie, at
        the tie (a sixth of its VDB reversed)."""
        hangs = self.excess > TAIL
        held = np.zeros(len(self.samples), dtype=bool)
        if hangs.sum() * self.spacing ** 2 < TAIL_AREA or hangs.all():
            return held
        m = int(hangs.sum())
        pairs = cKDTree(self.samples[hangs]).query_pairs(2.0 * self.spacing, output_type="ndarray")
        graph = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
        _, piece = csgraph.connected_components(graph, directed=False)
        held[np.flatnonzero(hangs)] = (np.bincount(piece) * self.spacing ** 2 >= PIECE_AREA)[piece]
        return held

    def _hanging_attachment(self) -> cKDTree | None:
        """A tree of the samples where hanging hair leaves the lying hair: in a held piece (see
        :meth:`_held_pieces`) and within two spacings of a lying sample (:data:`TAIL` mm off or
        less); None when no piece is held."""
        if not self._held.any():
            return None
        d, _ = cKDTree(self.samples[self.excess <= TAIL]).query(self.samples[self._held],
                                                               distance_upper_bound=2.0 * self.spacing)
        edge = self.samples[self._held][np.isfinite(d)]
        return cKDTree(edge) if len(edge) else None

    def held(self, q: np.ndarray) -> np.ndarray:
        """(P,) bool: the nearest sample lies in a piece of hanging hair the lying hair flows
        into (a tail, hanging lengths; see :meth:`_held_pieces`)."""
        return self._held[self._tree.query(np.atleast_2d(q))[1]]

    def nearest_excess(self, q: np.ndarray) -> np.ndarray:
        """(P,) e(s) of the sample nearest each point (mm)."""
        return self.excess[self._tree.query(np.atleast_2d(q))[1]]

    def hangs(self, q: np.ndarray) -> np.ndarray:
        """(P,) bool: the nearest sample hangs, more than :data:`TAIL` mm farther from the scalp
        than the hair lying on the head (a thick hem does not)."""
        return self.nearest_excess(q) > TAIL

    def attachment_distance(self, q: np.ndarray) -> np.ndarray | None:
        """(P,) mm from each point to where hanging hair leaves the lying hair, or None when
        nothing hangs (see :data:`TAIL`)."""
        if self._attachment is None:
            return None
        return self._attachment.query(np.atleast_2d(q))[0]

    def __call__(self, q: np.ndarray) -> np.ndarray:
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        out = np.zeros(len(q))
        if self._far is None or not len(q):
            return out
        tree, excess = self._far
        pts, cut = tree.data, 4.0 * REACH_RADIUS
        # Every far sample within the cut weighs in (the k-d tree's sparse distance matrix of
        # them all took 0.16 s of zoo107's 0.2 s here). The nearest few bound each point's
        # maximum from below; a sample whose log-potential falls short of that bound cannot
        # reach it, and only the rest take the exponential: the same values, the same maximum.
        k = min(REACH_BOUND_SAMPLES, len(excess))
        dk, jk = tree.query(q, k=k)
        dk, jk = dk.reshape(len(q), k), jk.reshape(len(q), k)
        low = np.max(np.where(dk <= cut, excess[jk] * np.exp(-dk / REACH_RADIUS), 0.0), axis=1)
        floor = np.log(np.maximum(low, 1e-300)) - REACH_LOG_SLACK
        log_e = np.log(excess)
        # the screen reads distances from the dot products (a matrix product: fast, but off by
        # up to about 1e-4 mm for coordinates of a metre, so taken about the samples' centre
        # whatever the stage's offset), with REACH_SCREEN_MM more slack; the pairs it keeps
        # take their distance as the tree does, |q - s| from the components
        centre = pts.mean(axis=0)
        pc, qc = pts - centre, q - centre
        p2 = np.einsum("ij,ij->i", pc, pc)
        step = max(1, REACH_CHUNK // len(pts))
        for a in range(0, len(q), step):
            qa, qca = q[a:a + step], qc[a:a + step]
            d2 = np.einsum("ij,ij->i", qca, qca)[:, None] + p2[None, :] - 2.0 * (qca @ pc.T)
            rough = np.sqrt(np.maximum(d2, 0.0))
            i, j = np.nonzero((rough <= cut + REACH_SCREEN_MM)
                              & (log_e[None, :] - (rough - REACH_SCREEN_MM) / REACH_RADIUS >= floor[a:a + step, None]))
            d = np.sqrt(((pts[j] - qa[i]) ** 2).sum(axis=1))
            keep = (d <= cut) & (log_e[j] - d / REACH_RADIUS >= floor[a + i])
            i, j, d = i[keep], j[keep], d[keep]
            np.maximum.at(out, a + i, excess[j] * np.exp(-d / REACH_RADIUS))
        return out

    def off_head(self, q: np.ndarray) -> np.ndarray:
        """(P,) bool: the nearest sample is more than :data:`LYING` mm farther from the scalp
        than the hair lying on the head (on a tail, a hem hanging free)."""
        return self.nearest_excess(q) > LYING


def sculpt_reach(points: np.ndarray, scalp_distance, *, spacing: float = 3.0) -> SculptReach:
    """The :class:`SculptReach` of a sculpt (points in mm, ``scalp_distance`` a callable
    (P, 3) -> (P,) mm), from blue-noise samples ``spacing`` mm apart."""
    from ..geometry import blue_noise

    sample = np.asarray(points)[blue_noise(points, spacing)]
    far = scalp_distance(sample)
    return SculptReach(sample, np.maximum(far - np.percentile(far, 20), 0.0), spacing)
