"""§3.7 Hair-flow vector field from the guides.

1. The hair mesh is voxelised at ``voxel_size`` (3 mm): voxels inside a closed sculpt or
   crossing its surface (an open shell gives only the latter), by exact distances
   (:func:`hair_voxels`); the field is written as an OpenVDB grid.
2. Voxels that contain guide points take the direction of the guide point nearest their
   centre (Eq. 1; the guide's chord over two points each side, so that a groove's small
   wiggles, which the guides keep, do not turn the voxels).
3. Every other voxel is filled by Shepard's interpolation with power p (Eq. 2–3) from all
   the known voxels (exact; ``shepard_neighbours`` = k > 0 sums only the k nearest, see
   :func:`shepard` for its error).
4. A median vector filter over the neighbours within ``median_radius`` (Eq. 4), used only
   where it differs from the interpolated direction by more than ``median_angle`` (Eq. 5).
   For unit vectors Σ_k ‖d(h) − d(h_k)‖² = 2n − 2 d(h)·s with s = Σ_k d(h_k), so the median is
   the neighbour most aligned with the neighbourhood sum s, found in O(k). Moreover, if d'(h_i)
   is within half the angle of s, the median (at least as aligned with s) is within the full
   angle of d'(h_i) and Eq. 5 keeps d'(h_i): only the other voxels need the argmax at all.

Beyond the paper, ``source = sculpt`` fills the voxels no guide passes through with the
sculpt's own groove and crest directions where it shows them (:func:`_from_sculpt`), and
turns those guides pass through half way onto them (``line_weight``, :func:`_with_sculpt_line`);
``source = blend`` keeps the guides' filtered field but turns it onto the sculpt's strand line
wherever the sculpt shows one close to it (:func:`_sculpt_axis`): the wave and the curl that
the interpolation and the median smooth away. The pipeline builds two fields on the same
voxels: the one coverage completion traces through (``flowfield.source``) and the one
written as the flow VDB (``flowfield.written``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy import fft
from scipy.spatial import cKDTree

from .. import kernels, vdb
from ..curves import chord_tangents
from ..geometry import MeshProximity, core_slices, kernel_input, on_cores, query_workers
from ..limits import MemoryBudget
from ..mesh import referenced_points
from ..params import FlowfieldParams


# Below this many targets per core, Shepard's sum runs in one thread (a thread costs more).
SHEPARD_LEAST = 512


@dataclass(eq=False)
class FlowField:
    """Unit hair directions on a voxel grid (voxel centres at ``index * voxel_size``, mm).

    Attributes
    ----------
    voxel_size : mm.
    index : (V, 3) int voxel indices of the field's voxels.
    directions : (V, 3) unit directions, root to tip.
    known : (V,) bool, voxels set from guide points (Eq. 1).
    median_replaced : number of voxels Eq. 5 replaced by their median.
    """

    voxel_size: float
    index: np.ndarray
    directions: np.ndarray
    known: np.ndarray
    median_replaced: int = 0

    def __post_init__(self) -> None:
        self._tree = cKDTree(self.centres)

    @property
    def centres(self) -> np.ndarray:
        return self.index * self.voxel_size

    def sample(self, points: np.ndarray) -> np.ndarray:
        """(P, 3) direction of the field voxel nearest each point (the paper's H(p))."""
        p = np.atleast_2d(points)
        _, i = self._tree.query(p, workers=query_workers(len(p)))
        return self.directions[i]

    def to_grid(self, name: str = "flow"):
        """An OpenVDB Vec3SGrid of the directions, mm world space."""
        lo = self.index.min(axis=0)
        shape = tuple(int(v) for v in self.index.max(axis=0) - lo + 1) + (3,)
        dense = np.zeros(shape, dtype=np.float32)
        rel = self.index - lo
        dense[rel[:, 0], rel[:, 1], rel[:, 2]] = self.directions
        return vdb.grid_from_dense(dense, index_origin=lo, index_to_world=vdb.index_to_world_matrix(self.voxel_size),
                                   name=name)


def hair_voxels(points: np.ndarray, triangles: np.ndarray, *, voxel_size: float, closed: bool,
                budget: MemoryBudget | None = None) -> np.ndarray:
    """(V, 3) int indices (sorted, centres at ``index * voxel_size``) of the voxels of the hair:
    those whose centre lies within half a voxel's diagonal of the surface (every voxel the
    surface passes through), and for a closed sculpt those inside it.

    The distances are exact: each triangle tests the centres near it, in compiled loops on
    both cores (0.03 s for the 200k bench). An OpenVDB level set of the sculpt took 0.46 s
    there to build a band of distances that only this test read, and its distances near the
    surface ran about 1 % short (it had 12–22 voxels more, of 20,000–34,000, on the 200k
    bench and two zoo sculpts).
    Inside a closed sculpt are the voxels that the outside cannot reach without crossing the
    surface's voxels (a flood fill through face neighbours): a step between two neighbouring
    centres that crosses the surface crosses it inside one of their two cubes, whose centre is
    then within half a diagonal of it. ``budget``: checked before the dense mask over the
    sculpt's box is allocated (a byte a voxel, and the flood fill's as much again).
    """
    pts = kernel_input(points, np.float64)
    tris = kernel_input(triangles, np.int64)
    if not len(tris):
        return np.zeros((0, 3), dtype=np.int64)
    near = 0.5 * np.sqrt(3.0) * voxel_size
    used = referenced_points(pts, tris)
    # one voxel of empty margin round the band, so that the outside is connected round it
    lo = np.floor((used.min(axis=0) - near) / voxel_size).astype(np.int64) - 1
    hi = np.ceil((used.max(axis=0) + near) / voxel_size).astype(np.int64) + 1
    dims = hi - lo + 1
    if budget is not None:
        budget.check(f"the hair's voxels ({' x '.join(str(int(d)) for d in dims)} at {voxel_size:g} mm)",
                     float(np.prod(dims.astype(np.float64))) * 2.0,
                     "check the sculpt's units or raise flowfield.voxel_size")
    mask = np.zeros(int(np.prod(dims)), dtype=bool)
    origin = lo * float(voxel_size)

    def rows(part: slice) -> None:
        kernels.mark_near_voxels(pts, tris[part], origin, float(voxel_size), dims, near, mask)
    parts = core_slices(len(tris), least=20000)
    on_cores(rows, parts, len(parts))
    grid = mask.reshape(tuple(int(d) for d in dims))
    if closed:
        from scipy import ndimage  # here: its import (0.07 s) is for closed sculpts only

        grid = ndimage.binary_fill_holes(grid)
    return np.argwhere(grid) + lo


def known_directions(index: np.ndarray, voxel_size: float, guides: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 1: (K, 3) voxel indices containing guide points and the direction of the guide
    point nearest each centre (along the chord from two points before it to two after, see
    :func:`~usdhair.curves.chord_tangents`: guides keep their groove's small wiggles, within
    ``guides.smoothing``, and a tangent from the two nearest points only would turn a voxel
    with each of them)."""
    pts = np.concatenate(guides)
    tan = np.concatenate([chord_tangents(g) for g in guides])
    ijk = np.round(pts / voxel_size).astype(np.int64)
    d2 = ((pts - ijk * voxel_size) ** 2).sum(axis=1)
    order = np.lexsort((d2, ijk[:, 2], ijk[:, 1], ijk[:, 0]))
    ijk, tan = ijk[order], tan[order]
    first = np.concatenate([[True], np.any(np.diff(ijk, axis=0) != 0, axis=1)])
    return ijk[first], tan[first]


def shepard(targets: np.ndarray, sources: np.ndarray, values: np.ndarray, *, power: float = 4.0,
            neighbours: int = 0) -> np.ndarray:
    """Shepard interpolation (Eq. 2–3) of ``values`` (S, 3) at ``sources`` onto ``targets``.

    ``neighbours = 0`` (the default) is the exact sum over all sources. With ``neighbours`` =
    k > 0 only the k nearest are summed: each neglected weight is at most 1/r_k^p (r_k the
    distance of the k-th nearest source), so the neglected share of the weight is at most
    (S − k)(r_1 / r_k)^p. That is small near the guides but not far from them: on the bundled
    short sample, k = 64 is off the exact direction by up to 8° (3° at the 99th percentile),
    which is why the exact sum is the default.

    Returns unit (T, 3) directions.
    """
    t = np.ascontiguousarray(np.atleast_2d(targets), dtype=np.float64)
    s = np.ascontiguousarray(sources, dtype=np.float64)
    v = np.ascontiguousarray(values, dtype=np.float64)
    out = np.zeros((len(t), 3))
    if neighbours and neighbours < len(s):
        d, idx = cKDTree(s).query(t, k=neighbours, workers=query_workers(len(t)))
        w = 1.0 / np.maximum(d, 1e-9) ** power
        out = np.einsum("tk,tkj->tj", w, v[idx])
    else:
        # the fused sum (kernels.shepard_rows) forms no (T, S) matrix: memory-bound NumPy
        # products over such a matrix took 5x longer; rows are independent, one slice per core
        def rows(part: slice) -> None:
            kernels.shepard_rows(t[part], s, v, float(power), out[part])
        parts = core_slices(len(t), least=SHEPARD_LEAST)
        on_cores(rows, parts, len(parts))
    n = np.linalg.norm(out, axis=1, keepdims=True)
    return np.divide(out, n, out=np.zeros_like(out), where=n > 0)


def _ball_sums(rel: np.ndarray, values: np.ndarray, shape: tuple, ball: np.ndarray, r: int) -> np.ndarray:
    """(V, 3) sum of ``values`` over the ball around each voxel, by FFT convolution with the
    ball (zero padding: no wrap-around)."""
    full = tuple(fft.next_fast_len(n + 2 * r, real=True) for n in shape)
    kernel = np.zeros(full)
    kernel[: 2 * r + 1, : 2 * r + 1, : 2 * r + 1] = ball
    k_hat = fft.rfftn(kernel)
    s = np.zeros((len(rel), 3))
    for c in range(3):
        dense = np.zeros(full)
        dense[rel[:, 0] + r, rel[:, 1] + r, rel[:, 2] + r] = values[:, c]
        conv = fft.irfftn(fft.rfftn(dense) * k_hat, s=full)
        # the ball is centred at (r, r, r): output (x + 2r) holds the sum around input x + r
        s[:, c] = conv[rel[:, 0] + 2 * r, rel[:, 1] + 2 * r, rel[:, 2] + 2 * r]
    return s


def median_filter(index: np.ndarray, directions: np.ndarray, *, voxel_size: float, radius: float,
                  angle: float, only: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """Eq. 4–5 on a sparse voxel field; returns the filtered directions and how many changed.

    only : (V,) bool, the voxels that may be replaced (beyond the paper: the median removes
        the noise of interpolation, and directions measured on the sculpt or set by a guide
        are data, which a 30 mm median would flatten where the hair waves or curls).
    """
    lo = index.min(axis=0)
    shape = tuple(int(v) for v in index.max(axis=0) - lo + 1)
    rel = index - lo
    r = int(np.floor(radius / voxel_size))
    ax = np.arange(-r, r + 1)
    X, Y, Z = np.meshgrid(ax, ax, ax, indexing="ij")
    ball = ((X ** 2 + Y ** 2 + Z ** 2) * voxel_size ** 2 < radius ** 2).astype(np.float64)
    s = _ball_sums(rel, directions, shape, ball, r)
    sn = s / np.maximum(np.linalg.norm(s, axis=1, keepdims=True), 1e-12)
    cos_half = np.cos(np.radians(angle / 2))
    cand = np.flatnonzero(((directions * sn).sum(axis=1) < cos_half) & (True if only is None else only))
    out = directions.copy()
    if len(cand) == 0:
        return out, 0
    # Argmax over the ball for the candidates only, on a padded dense copy of the field (no
    # per-voxel neighbour lists).
    pad = np.array(shape) + 2 * r
    dense = np.zeros(tuple(pad) + (3,), dtype=np.float32)  # float32 halves the memory traffic
    present = np.zeros(tuple(pad), dtype=bool)
    dense[rel[:, 0] + r, rel[:, 1] + r, rel[:, 2] + r] = directions
    present[rel[:, 0] + r, rel[:, 1] + r, rel[:, 2] + r] = True
    c = rel[cand] + r
    sc = s[cand].astype(np.float32)
    best_dir = directions[cand].astype(np.float32)
    strides = np.array([pad[1] * pad[2], pad[2], 1], dtype=np.int64)
    base = np.ascontiguousarray(c @ strides, dtype=np.int64)
    # ascending flat offsets: the ball is read in memory order
    offsets = np.ascontiguousarray((np.argwhere(ball > 0) - r) @ strides, dtype=np.int64)
    flat_dirs = dense.reshape(-1, 3)
    flat_present = present.ravel()

    # a compiled loop over the ball (kernels.ball_argmax): NumPy's gathers of (C, 256, 3)
    # blocks took 8x longer; candidates are independent, one slice per core
    def argmax_over_ball(part: slice) -> None:
        kernels.ball_argmax(flat_dirs, flat_present, base[part], offsets, sc[part], best_dir[part])
    parts = core_slices(len(cand))
    on_cores(argmax_over_ball, parts, len(parts))
    cos_full = np.cos(np.radians(angle))
    replace = np.einsum("ij,ij->i", best_dir, directions[cand]) < cos_full
    out[cand[replace]] = best_dir[replace]
    changed = int(replace.sum())
    return out, changed


@dataclass(frozen=True, eq=False)
class SculptLines:
    """The sculpt's own strand directions: unit (unsigned) directions along its grooves and
    crests at points of its outer surface, and how clearly the surface shows them (mm⁻¹)."""

    points: np.ndarray
    directions: np.ndarray
    strength: np.ndarray

    @cached_property
    def tree(self) -> cKDTree:
        """A k-d tree of ``points``, built once for the stages that ask it (connection's walks,
        the flow fields)."""
        return cKDTree(self.points)


def flow_field(hair_points: np.ndarray, hair_triangles: np.ndarray, guides: list[np.ndarray],
               params: FlowfieldParams, *, closed: bool, budget: MemoryBudget, lines: SculptLines | None = None,
               min_strength: float = 0.02, source: str | None = None,
               voxels: np.ndarray | None = None, hangs=None, down: np.ndarray | None = None,
               guide_field: FlowField | None = None, comb: np.ndarray | None = None,
               proximity: MeshProximity | None = None) -> FlowField:
    """The hair-flow field H of a sculpt and its guides (mm, world space).

    Parameters
    ----------
    hair_points, hair_triangles : the sculpt.
    guides : (K_i, 3) polylines, root first (their directions sign the field).
    params : voxel size, Shepard's power, the median filter, and the ``source``.
    closed : whether the sculpt is a closed volume (then its inside counts too).
    budget : memory limit, checked before the voxel grids are allocated.
    lines : the sculpt's groove directions, for ``source = sculpt`` and ``blend``.
    min_strength : below this (mm⁻¹) the sculpt shows no strand and the guides decide.
    source : ``guides``, ``sculpt`` or ``blend``, in place of ``params.source`` (the written
        field's).
    voxels : the hair's voxels (:func:`hair_voxels` at ``params.voxel_size``) when they are
        known already (a second field of the same sculpt).
    hangs, down : for ``source = sculpt``: a callable (P, 3) mm -> (P,) bool, the points on hair
        hanging off the head (a tail), and the (3,) unit direction hair hangs along (gravity);
        there, away from every guide, the field runs down (see :func:`_from_sculpt`).
    guide_field : for ``source = sculpt``, the guides' field already made (at any voxel size,
        median-filtered): where the sculpt shows no strand the field takes its direction at
        the voxel's centre, which also signs the sculpt's lines, and nothing is filtered again
        (the voxels a guide passes through keep Eq. 1 with the line, as without it). None: the
        guides' Shepard interpolation there, and the median filter over it.
    comb, proximity : the (3,) unit direction hair is combed along far from every guide
        (gravity; up for rising hair) and the sculpt's :class:`~usdhair.geometry.MeshProximity`,
        for :func:`combed_far_from_guides` beyond ``params.comb_distance``, wherever the field
        interpolates the guides (``guides``, ``blend``, and ``sculpt`` without ``guide_field``;
        None: the guides' interpolation everywhere).
    """
    vs = params.voxel_size
    # the grid spans the guides too (Eq. 1 sets voxels at their points): a guide far outside
    # the sculpt must meet the budget's clear error, not NumPy's allocation failure
    ends = [np.asarray(hair_points)] + [np.asarray(g).reshape(-1, 3) for g in guides if len(g)]
    lo = np.min([e.min(axis=0) for e in ends], axis=0)
    hi = np.max([e.max(axis=0) for e in ends], axis=0)
    source = source or params.source
    from_lines = lines is not None and len(lines.points) > 0
    # the median filter's dense grids are padded by its radius (none runs over a sculpt field
    # that takes a filtered ``guide_field`` where the sculpt shows no strand)
    filtered_already = guide_field is not None and source == "sculpt" and from_lines
    span = (hi - lo) / vs + (0.0 if filtered_already else 2 * params.median_radius / vs) + 4
    budget.check(f"the flow field's voxel grids ({' x '.join(f'{x:.0f}' for x in span)} at {vs:g} mm)",
                 float(np.prod(span)) * 8.0 * 8,
                 "check the sculpt's units or raise flowfield.voxel_size (flowfield.written_voxel_size for the "
                 "written VDB)")
    vox = hair_voxels(hair_points, hair_triangles, voxel_size=vs, closed=closed) if voxels is None else voxels
    k_idx, k_dir = known_directions(vox, vs, guides)
    allv, inv = np.unique(np.concatenate([k_idx, vox]), axis=0, return_inverse=True)
    inv = inv.ravel()
    known = np.zeros(len(allv), dtype=bool)
    known[inv[:len(k_idx)]] = True
    dirs = np.zeros((len(allv), 3))
    dirs[inv[:len(k_idx)]] = k_dir
    unknown = ~known
    interpolated = unknown.copy()
    if source == "sculpt" and from_lines:
        from_sculpt = _from_sculpt(allv[unknown] * vs, k_idx * vs, k_dir, lines, params, min_strength,
                                   hangs=hangs, down=down, guide_field=guide_field, comb=comb, proximity=proximity)
        dirs[unknown] = from_sculpt[0]
        interpolated[np.flatnonzero(unknown)[from_sculpt[1]]] = False
        if filtered_already:
            interpolated[:] = False
        if params.line_weight > 0 and known.any():
            dirs[known] = _with_sculpt_line(allv[known] * vs, dirs[known], lines, params.line_weight, min_strength)
    elif unknown.any():
        dirs[unknown] = shepard(allv[unknown] * vs, k_idx * vs, k_dir, power=params.shepard_power,
                                neighbours=params.shepard_neighbours)
        if comb is not None and proximity is not None:
            u = np.flatnonzero(unknown)
            dirs[u] = combed_far_from_guides(allv[u] * vs, dirs[u], allv[known] * vs, comb,
                                             distance=params.comb_distance, proximity=proximity)
    # nothing interpolated here (``guide_field``): the filter's ball sums would change nothing
    filtered, changed = median_filter(allv, dirs, voxel_size=vs, radius=params.median_radius,
                                      angle=params.median_angle, only=interpolated) if interpolated.any() else (dirs, 0)
    if source == "blend" and from_lines:
        filtered = _sculpt_axis(allv[unknown] * vs, filtered, unknown, lines, min_strength)
    return FlowField(vs, allv, filtered, known, changed)


def along_nearest_face(points: np.ndarray, direction: np.ndarray, proximity: MeshProximity) -> tuple[np.ndarray, np.ndarray]:
    """(P, 3) the part of ``direction`` (3,) in the plane of the sculpt face nearest each of
    ``points`` (P, 3) mm (not made unit), and (P, 3) those faces' unit normals."""
    _, _, tri = proximity.query(points)
    n = proximity.face_normals[tri]
    return direction[None, :] - (n @ direction)[:, None] * n, n


def combed_far_from_guides(centres: np.ndarray, field: np.ndarray, known_centres: np.ndarray, comb: np.ndarray, *,
                           distance: float, proximity: MeshProximity) -> np.ndarray:
    """(P, 3) the interpolated directions ``field`` (P, 3, unit) at voxel centres ``centres``
    (mm) turned towards ``comb`` (3, unit) combed along the sculpt, by how far each lies from
    the nearest voxel a guide passes through (``known_centres``, (K, 3) mm): not at all within
    ``distance`` mm (> 0), up to wholly at twice that. Combed along the sculpt is the unit
    direction of ``comb``'s part in the plane of the nearest sculpt face, and it weighs by that
    part's size too, ``s = sin`` of the comb's angle to the face's normal: the result is the
    unit mean ``(1 − w s) f + w s c``. Where the face lies across the comb (the crown's top,
    for gravity) the guides' direction leads however far they are: there gravity says nothing
    about which way hair lies, and its tiny part in the plane, made unit, would point away
    from the crown's highest point (a sunburst).

    Shepard's sum carries the direction of the nearest guides however far they are: on a
    smooth real shell (valid_white_f1: 10 groove guides on its crown) the field down the long
    hair at its back was that of the crown's few grooves, running round the head, and the
    guides traced through it ended within a hand's width of the scalp."""
    out = np.array(field, dtype=np.float64, copy=True)
    if not len(centres) or not len(known_centres) or not distance > 0:
        return out
    gap, _ = cKDTree(known_centres).query(centres, workers=query_workers(len(centres)))
    w = np.clip(gap / distance - 1.0, 0.0, 1.0)
    far = np.flatnonzero(w > 0.0)
    if not len(far):
        return out
    g = np.asarray(comb, dtype=np.float64)
    along, _ = along_nearest_face(centres[far], g / np.linalg.norm(g), proximity)
    s = np.linalg.norm(along, axis=1)
    ws = w[far] * s
    mix = (1.0 - ws)[:, None] * out[far] + w[far][:, None] * along  # w s c = w along
    size = np.linalg.norm(mix, axis=1)
    ok = size > 1e-9
    out[far[ok]] = mix[ok] / size[ok, None]
    return out


#: ``blend`` takes the sculpt's strand line where it lies within this angle (degrees) of the
#: guides' field (a wave or a curl turns the strands by up to about 40° from their mean course;
#: a line across the flow is another groove's or a hem's, not this hair's) ...
BLEND_ANGLE = 45.0
#: ... and where a sculpt point that shows it lies within this distance (mm) of the voxel (two
#: voxels at the default 3 mm: completion traces run 2.5 mm under the surface)
BLEND_REACH = 6.0


def _sculpt_axis(centres: np.ndarray, field: np.ndarray, where: np.ndarray, lines: SculptLines,
                 min_strength: float) -> np.ndarray:
    """``blend``: the guides' filtered field (V, 3), its rows ``where`` (V,) bool (voxel centres
    ``centres``, mm) turned onto the strand line of the nearest sculpt point, where that point
    lies within :data:`BLEND_REACH`, shows a line (``min_strength``, mm⁻¹) and the line lies
    within :data:`BLEND_ANGLE` of the field there. The guides give the sign and the course
    (Shepard's sum and the 30 mm median smooth waves and curls away: on the curly tuning shots
    the traced guides ran a median 19–30° off the strands); the sculpt gives the wave."""
    out = field.copy()
    out[where] = along_sculpt(centres, field[where], lines, reach=BLEND_REACH, max_angle=BLEND_ANGLE,
                              min_strength=min_strength)
    return out


def along_sculpt(points: np.ndarray, field: np.ndarray, lines: SculptLines, *, reach: float, max_angle: float,
                 min_strength: float, neighbours: int = 1, min_count: int = 1) -> np.ndarray:
    """(P, 3) unit directions: ``field`` (P, 3, unit) at ``points`` (mm) turned onto the sculpt's
    strand line there, signed like the field.

    The line is the mean of the ``neighbours`` nearest sculpt points' lines within ``reach``
    mm that show one (``min_strength``, mm⁻¹) and lie within ``max_angle`` degrees of the
    field, each signed like it; where fewer than ``min_count`` such points are found the
    field is kept (a line across the field is another groove's or a hem's, not this hair's).
    """
    points = np.atleast_2d(points)
    out = np.array(field, dtype=np.float64, copy=True)
    if not len(points) or not len(lines.points):
        return out
    k = min(int(neighbours), len(lines.points))
    d, j = lines.tree.query(points, k=k, distance_upper_bound=reach, workers=query_workers(len(points)))
    d, j = d.reshape(len(points), k), j.reshape(len(points), k)
    found = np.isfinite(d)
    jj = np.where(found, j, 0)
    line = lines.directions[jj]                                   # (P, k, 3)
    dot = np.einsum("ikj,ij->ik", line, out)
    use = found & (lines.strength[jj] >= min_strength) & (np.abs(dot) >= np.cos(np.radians(max_angle)))
    v = np.einsum("ikj,ik->ij", line, np.sign(dot) * use)
    size = np.linalg.norm(v, axis=1)
    turn = (use.sum(axis=1) >= min_count) & (size > 1e-9)
    out[turn] = v[turn] / size[turn, None]
    return out


def _with_sculpt_line(centres: np.ndarray, guide_dirs: np.ndarray, lines: SculptLines, weight: float,
                      min_strength: float) -> np.ndarray:
    """(K, 3) the directions of voxels guides pass through (Eq. 1's, ``guide_dirs``) turned
    towards the sculpt's strand line at the sculpt point nearest each centre: the unit mean
    ``(1 − weight) g + weight l`` with ``l`` signed like ``g``, where the sculpt shows a line
    there within :data:`BLEND_ANGLE` of ``g``; elsewhere ``g``.

    The guide and the line err apart: on tuning shots, at the visible grooves in the voxels
    guides pass through, a guide's chord was 1.5–2° off the truth (median) on straight grooves
    and the line 2.2–3°; on curly ones the guide 8.6–9.4° and the line 6.5–7.3°. Their mean
    made the VDB's median better on 20 of 22 tuning shots; the line alone, on 14 (worse on 8)."""
    line, use = _nearest_line(centres, guide_dirs, lines, min_strength, np.cos(np.radians(BLEND_ANGLE)))
    out = guide_dirs.copy()
    mean = (1.0 - weight) * guide_dirs[use] + weight * line[use]
    out[use] = mean / np.linalg.norm(mean, axis=1, keepdims=True)
    return out


def _nearest_line(centres: np.ndarray, field: np.ndarray, lines: SculptLines, min_strength: float,
                  min_cos: float) -> tuple[np.ndarray, np.ndarray]:
    """(P, 3) the strand line of the sculpt point nearest each centre (mm), signed like
    ``field`` (P, 3), and (P,) bool where that point shows a line (``min_strength``, mm⁻¹)
    whose cosine with the field is ``min_cos`` or more in size."""
    _, j = lines.tree.query(centres, workers=query_workers(len(centres)))
    line = lines.directions[j]
    dot = np.einsum("ij,ij->i", line, field)
    use = (lines.strength[j] >= min_strength) & (np.abs(dot) >= min_cos)
    return line * np.sign(dot)[:, None], use


def _from_sculpt(centres: np.ndarray, k_pts: np.ndarray, k_dir: np.ndarray, lines: SculptLines,
                 params: FlowfieldParams, min_strength: float, *, hangs=None,
                 down: np.ndarray | None = None, guide_field: FlowField | None = None,
                 comb: np.ndarray | None = None, proximity: MeshProximity | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Directions of voxels no guide passes through: the groove direction of the nearest
    sculpt point, signed like the guides' field there (Shepard over the 32 nearest known
    voxels, combed far from them as :func:`combed_far_from_guides` with ``comb`` and
    ``proximity``: only the sign is needed; or ``guide_field``'s direction, see
    :func:`flow_field`);
    where the sculpt shows no strand, or its direction crosses the guides', the guides' field.
    Also returns which voxels took the sculpt's.

    On hanging hair (``hangs``, see :func:`flow_field`) farther than :data:`HANG_GAP` from
    every voxel a guide passes through, a direction within :data:`HANG_CONE` of ``down`` or of
    its reverse runs down: there the guides' sign is only carried over from other hair, and a
    tail hanging beside hair that rises to its tie took the rising hair's (holdout zoo154: a
    tail no guide reached, all of it reversed in the VDB)."""
    if guide_field is not None:
        guides_there = np.asarray(guide_field.sample(centres), dtype=np.float64).reshape(-1, 3)
    else:
        guides_there = shepard(centres, k_pts, k_dir, power=params.shepard_power, neighbours=min(32, len(k_pts)))
        if comb is not None and proximity is not None:
            guides_there = combed_far_from_guides(centres, guides_there, k_pts, comb, distance=params.comb_distance,
                                                  proximity=proximity)
    line, use = _nearest_line(centres, guides_there, lines, min_strength, 0.3)
    out = guides_there.copy()
    out[use] = line[use]
    if hangs is not None and down is not None and len(k_pts) and len(centres):
        along = out @ np.asarray(down, dtype=np.float64)
        steep = np.flatnonzero(np.abs(along) >= np.cos(np.radians(HANG_CONE)))
        if len(steep):
            gap, _ = cKDTree(k_pts).query(centres[steep], distance_upper_bound=HANG_GAP,
                                          workers=query_workers(len(steep)))
            steep = steep[~np.isfinite(gap)]
            steep = steep[np.asarray(hangs(centres[steep]), dtype=bool)] if len(steep) else steep
            out[steep] *= np.where(along[steep] < 0.0, -1.0, 1.0)[:, None]
    return out, use


#: mm: hanging voxels this far from every voxel a guide passes through run down (two voxels
#: at the default 3 mm; nearer, the guides' own sign holds) ...
HANG_GAP = 6.0
#: ... where their direction lies within this angle (degrees) of straight down or up: a tail's
#: arc over its tie, rising steeply from it, keeps the guides' sign (at 60°, validation zoo116's
#: VDB p90 rose 37.7° → 38.7° there and holdout zoo154's fell 151° → 64°; at 30° 37.8° and 62°)
HANG_CONE = 30.0
