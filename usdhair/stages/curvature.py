"""§3.1 Curvature analysis: per-vertex curvature from the Weingarten map, and the triangles
whose vertices all curve less than a threshold (the strand grooves).

The shape operator is estimated per face from the change of the vertex normals along its
edges (Rusinkiewicz, "Estimating curvatures and their derivatives on triangle meshes", 2004),
carried to the vertices as an area-weighted average of ambient 3×3 tensors and projected on
each vertex's tangent plane. Gaussian curvature is the determinant of that 2×2 map; it is not
the angle defect, which is an integrated quantity.

Beyond the paper, at a geometric ``scale`` (mm): the surface is first denoised by Taubin's
λ|μ smoothing over about half that radius, and the vertex tensors are averaged over about that
radius, so that what is measured is the sculpt's grooves, not its triangles or its noise, and
the same sculpt at 50k or 1M triangles gives the same curvatures. The number of smoothing
passes follows from the mean edge length (a pass spreads over about 0.65 edge).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy import sparse

from ..geometry import core_slices, on_cores
from ..mesh import vertex_normals
from ..params import CurvatureParams


@dataclass(frozen=True, eq=False)
class Curvature:
    """Per-vertex curvatures of a mesh (outward normals: convex is positive).

    Attributes
    ----------
    gaussian : (N,) mm⁻².
    mean : (N,) mm⁻¹.
    k_min, k_max : (N,) principal curvatures, mm⁻¹; with ``CurvatureParams.relief`` (and
        where a tube hangs off the head, ``hanging_relief``), k_min is the relief's: the
        bending across the groove less its base shape's (see :func:`base_tensors`); where a
        tube hangs, k_min is measured at ``hanging_scale`` (by the relief's weight), while
        k_max, the directions, normals, points and line field stay at ``scale``.
    dir_min, dir_max : (N, 3) their unit directions (tangent).
    normals : (N, 3) unit normals of the (denoised) surface.
    outer : (N,) bool, vertices whose surface faces away from the head (all True when unknown).
    flow, flow_strength : (N, 3), (N,) the strand-direction line field (see :func:`line_field`).
    flow_coherence : (N,) how much the line field's votes agree there, in [0, 1] (see
        :func:`line_field`).
    points : (N, 3) the denoised vertex positions the curvatures were measured on (mm).
    averaging : the (N, N) :func:`umbrella` of the mesh as given (before denoising) when the
        measurement scale built it, for :func:`kept_triangles` to reuse (2 s at 2M triangles).
    """

    gaussian: np.ndarray
    mean: np.ndarray
    k_min: np.ndarray
    k_max: np.ndarray
    dir_min: np.ndarray | None = None
    dir_max: np.ndarray | None = None
    normals: np.ndarray | None = None
    outer: np.ndarray | None = None
    flow: np.ndarray | None = None
    flow_strength: np.ndarray | None = None
    points: np.ndarray | None = None
    averaging: sparse.csr_matrix | None = None
    flow_coherence: np.ndarray | None = None

    def measure(self, name: str) -> np.ndarray:
        return {"gaussian": self.gaussian, "mean": self.mean, "min_principal": self.k_min}[name]

    def along(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) the direction of least bending across the strongest one (along a groove or a
        crest), and its strength ||k_max| − |k_min|| (mm⁻¹); the line field smoothed over the
        flow radius when it was computed (see :func:`line_field`)."""
        if self.flow is not None:
            return self.flow, self.flow_strength
        across_is_min = np.abs(self.k_min) >= np.abs(self.k_max)
        d = np.where(across_is_min[:, None], self.dir_max, self.dir_min)
        return d, np.abs(np.abs(self.k_min) - np.abs(self.k_max))


def umbrella(points: np.ndarray, triangles: np.ndarray) -> sparse.csr_matrix:
    """(N, N) row-stochastic averaging over each vertex and its edge neighbours, weighted by
    the inverse edge length (so an uneven triangulation does not drag vertices sideways)."""
    n = len(points)
    t = np.asarray(triangles, dtype=np.int64)
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    # each edge's length once: the reverse edge's difference is the same one negated, so the
    # same length to the bit (measuring both took 0.15 s of 0.25 s at 425k triangles)
    w = 1.0 / np.maximum(np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1), 1e-9)
    e = np.concatenate([e, e[:, ::-1]])
    w = np.concatenate([w, w])
    W = sparse.coo_matrix((w, (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    W.sum_duplicates()
    d = np.asarray(W.sum(axis=1)).ravel()
    return sparse.diags(1.0 / np.maximum(d, 1e-30)) @ W


class _RowParts:
    """``A @ x`` for a sparse ``A`` (N, N) with its rows split over the cores (SciPy's product
    lets go of the GIL): each row's sum is the same arithmetic in the same order as ``A @ x``,
    so the same bits. The averaging passes of the curvature stage were 0.4 s of its 1.1 s on
    a 425k-triangle sculpt (zoo139), all on one core."""

    def __init__(self, A: sparse.csr_matrix) -> None:
        self.A = A
        self.slices = core_slices(A.shape[0], least=PARALLEL_ROWS)
        self.parts = [A[s] for s in self.slices] if len(self.slices) > 1 else None

    def __matmul__(self, x: np.ndarray) -> np.ndarray:
        if self.parts is None:
            return self.A @ x
        out = np.empty((self.A.shape[0],) + np.shape(x)[1:])

        def job(k: int) -> None:
            out[self.slices[k]] = self.parts[k] @ x

        on_cores(job, range(len(self.parts)), len(self.parts))
        return out


#: rows per core below which the averaging stays on one core (the threads' hand-over costs more)
PARALLEL_ROWS = 20000


def passes_for(radius: float, edge: float) -> int:
    """Averaging passes that spread over about ``radius`` mm on a mesh of mean ``edge``."""
    if radius <= 0 or edge <= 0:
        return 0
    return int(min(200, math.ceil((radius / (0.65 * edge)) ** 2)))


def taubin(points: np.ndarray, A: sparse.csr_matrix, passes: int, lam: float = 0.5, mu: float = -0.53) -> np.ndarray:
    """Taubin λ|μ smoothing (low-pass without shrinking), ``passes`` pairs of steps."""
    x = np.array(points, dtype=np.float64)
    for _ in range(passes):
        x = x + lam * (A @ x - x)
        x = x + mu * (A @ x - x)
    return x


def vertex_curvature(points: np.ndarray, triangles: np.ndarray, params: CurvatureParams | None = None, *,
                     normals: np.ndarray | None = None, outward=None, off_head=None) -> Curvature:
    """Curvatures at every vertex.

    Parameters
    ----------
    points : (N, 3) mm.
    triangles : (M, 3) counter-clockwise seen from outside.
    params : the measurement scale (``params.scale``; 0 = per vertex, the paper's).
    normals : (N, 3) unit vertex normals; area-weighted face normals by default.
    outward : callable (P, 3) -> (P, 3) directions away from the head, for ``outer``.
    off_head : callable (P, 3) -> (P,) distance from the head (mm), for ``hanging_relief``
        (None: the sculpt is taken to lie on the head).
    """
    p = params or CurvatureParams()
    pts = np.asarray(points, dtype=np.float64)
    tris = np.asarray(triangles, dtype=np.int64)
    A = P = None
    if p.scale > 0:
        A = umbrella(pts, tris)
        P = _RowParts(A)
        e = tris[:, [0, 1]]
        edge = float(np.linalg.norm(pts[e[:, 0]] - pts[e[:, 1]], axis=1).mean())
        pts, acc, wsum, nrm = _measured(pts, tris, P, p.scale, edge)
    else:
        nrm = vertex_normals(pts, tris) if normals is None else np.asarray(normals, dtype=np.float64)
        acc, wsum = _accumulate(pts, tris, nrm)
    away = None
    if outward is not None:
        away = np.einsum("ij,ij->i", nrm, outward(np.asarray(points, dtype=np.float64)))
    curv = _principal(acc.reshape(len(pts), 3, 3) / np.maximum(wsum, 1e-30)[:, None, None], nrm)
    if p.relief > 0:
        # across the groove only: the directions stay the surface's, so that round a curl's
        # roll (far more convex along the groove than its base is across it) the groove does
        # not turn into one running along the hem
        curv = replace(curv, k_min=curv.k_min - _base_bend(pts, acc, wsum, p.relief, away, curv.dir_min))
    elif p.hanging_relief > 0 and off_head is not None:
        # only where a tube hangs off the head: taken off everywhere, the base's bending turned
        # shells' borderline bends into grooves and cost precision on 20 of 22 tuning shots
        (near, far), (loose, tight) = HANGING
        q = np.asarray(points, dtype=np.float64)
        # a sample of the vertices first: most sculpts lie on the head, and the exact distance
        # of every vertex took 0.12 s of the 200k bench's 0.5 s here
        hang = np.zeros(len(q))
        if len(q) and off_head(q[::PROBE]).max() > near - PROBE_SLACK:
            hang = np.clip((off_head(q) - near) / (far - near), 0.0, 1.0)
        if hang.any():
            bend = _base_bend(pts, acc, wsum, p.hanging_relief, away, curv.dir_min)
            tube = np.clip((bend - loose) / (tight - loose), 0.0, 1.0)
            w = hang * tube
            k_min = curv.k_min
            if A is not None and 0.0 < p.hanging_scale < p.scale and w.any():
                # A tail's grooves narrow where its strands bunch, towards the tie and the tip,
                # to 3 mm or less across (the zoo's tubes: as many grooves round the tie as round
                # the widest part); the sculpt's scale flattens them (zoo123's tail: the groove
                # bottoms' minimum curvature -0.028 mm⁻¹, a median, at 1.5 mm, -0.128 at 1 mm,
                # the head's grooves -0.097 and -0.146). The finer scale everywhere made
                # precision worse on 16 of 22 tuning shots; on the tube only it covers the tails.
                fine = _k_min_at_scale(q, tris, A, p.hanging_scale, edge, w > 0.0)
                k_min = k_min + w * (fine - k_min)
            curv = replace(curv, k_min=k_min - w * bend)
    outer = None if away is None else away > 0.0
    flow = strength = coherence = None
    if A is not None:
        flow, strength, coherence = line_field(curv, P, passes_for(FLOW_RADIUS_FACTOR * p.scale, edge))
    return Curvature(curv.gaussian, curv.mean, curv.k_min, curv.k_max, curv.dir_min, curv.dir_max, curv.normals,
                     outer, flow, strength, pts, A, coherence)


#: the surface is denoised over this share of the curvature scale before it is measured
DENOISE = 1.0
#: ``hanging_relief`` applies from the first to the second distance off the head (mm, ramped:
#: the shells lying on the head, a thick hem 15-25 mm off, stay out), where the base bends
#: across the groove from the first to the second curvature (mm⁻¹, ramped: a tube of 40 to 25 mm
#: radius and tighter; a curtain of long hair hanging round the head bends far less)
HANGING = ((25.0, 35.0), (1.0 / 40.0, 1.0 / 25.0))
#: the hanging test asks every PROBE-th vertex first, and the rest only where one of those lies
#: within PROBE_SLACK mm of the nearer distance (a part that hangs has hundreds of vertices)
PROBE, PROBE_SLACK = 16, 10.0


def _measured(points: np.ndarray, triangles: np.ndarray, P, scale: float,
              edge: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The measurement at ``scale`` mm on a mesh of mean ``edge``: the points denoised, the
    vertex tensor sums (N, 9) and weights (N,) averaged over the scale, and the unit normals
    they are read in; ``P`` averages over the mesh's :func:`umbrella`."""
    passes = passes_for(scale, edge)
    pts = taubin(points, P, passes_for(DENOISE * scale, edge))
    nrm = vertex_normals(pts, triangles)
    acc, wsum = _accumulate(pts, triangles, nrm)
    for _ in range(passes):
        acc = P @ acc
        wsum = P @ wsum
    # the normals the tensors are read in, smoothed like the tensors: the noise of a jittered
    # sculpt tilts per-vertex normals by tens of degrees
    return pts, acc, wsum, _smooth_normals(nrm, P, passes)


def _k_min_at_scale(points: np.ndarray, triangles: np.ndarray, A: sparse.csr_matrix, scale: float, edge: float,
                    where: np.ndarray) -> np.ndarray:
    """(N,) the minimum principal curvature (mm⁻¹) measured at ``scale`` mm, as
    :func:`vertex_curvature` measures it on a mesh of mean ``edge`` (its passes), at the
    vertices ``where`` (N,) bool; 0 at the others. Only the part of the mesh within reach of
    them is measured: each averaging pass reaches one ring of neighbours (``A``, the mesh's
    :func:`umbrella`), so the vertices within as many rings as the passes take, and a margin,
    give ``where`` what the whole mesh would (a tail is a tenth of a sculpt)."""
    where = np.asarray(where, dtype=bool)
    if not where.any():
        return np.zeros(len(points))
    denoise, passes = passes_for(DENOISE * scale, edge), passes_for(scale, edge)
    reach = where.copy()
    # denoising's pairs of steps, the normals and the face tensors, then the averaging passes
    # (the smoothed normals take as many), and a margin of two
    for _ in range(2 * denoise + passes + 4):
        reach |= (A @ reach.astype(np.float64)) > 0.0
    sub = np.flatnonzero(reach)
    remap = np.full(len(points), -1, dtype=np.int64)
    remap[sub] = np.arange(len(sub))
    tris = remap[triangles[reach[triangles].all(axis=1)]]
    _, acc, wsum, nrm = _measured(points[sub], tris, _RowParts(umbrella(points[sub], tris)), scale, edge)
    out = np.zeros(len(points))
    out[sub] = _principal(acc.reshape(len(sub), 3, 3) / np.maximum(wsum, 1e-30)[:, None, None], nrm).k_min
    return np.where(where, out, 0.0)


def _base_bend(points: np.ndarray, acc: np.ndarray, wsum: np.ndarray, radius: float, away: np.ndarray | None,
               across: np.ndarray) -> np.ndarray:
    """(N,) how much the base shape (:func:`base_tensors` over ``radius`` mm) bends along the
    unit directions ``across`` (N, 3), mm⁻¹: what the relief takes off the curvature across a
    groove."""
    base = base_tensors(points, acc, wsum, radius, facing=away).reshape(len(points), 3, 3)
    return np.einsum("ni,nij,nj->n", across, base, across)


def base_tensors(points: np.ndarray, acc: np.ndarray, wsum: np.ndarray, radius: float, *,
                 facing: np.ndarray | None = None) -> np.ndarray:
    """(N, 9) the shape operator of the surface's base shape at each vertex: the
    area-weighted mean of the vertex tensors over about ``radius`` mm.

    Beyond the paper. A groove carved along a ponytail's tube or over a bun bends across by
    the groove's concavity *plus* the convexity of the shape it is carved into: on a 12 mm
    tube that convexity cancels it (zoo005's tail: k_min −0.029 mm⁻¹ at the
    groove bottoms against −0.109 on the head, so 43 % of them passed the −0.03 threshold
    against 96 %). Over a patch wider than a groove and its crests, the relief's own bending
    averages out (the integral of the shape operator depends on the normals at the patch's
    rim), leaving the base's; the groove is that much more concave than its base.

    The mean is taken on a voxel grid (cells of ``radius``/3, a Gaussian of σ = ``radius``/2,
    read back trilinearly): O(N), where a mesh average over that radius would take hundreds of
    passes at 2M triangles. With ``facing`` ((N,) the cosine between each vertex normal and
    the direction away from the head), the sides facing the head and facing away are kept
    apart, softly: the two sheets of a closed sculpt, a hem's fold or a curl's roll lie closer
    than ``radius`` and bend opposite ways.

    acc, wsum : (N, 9) area-weighted tensor sums and (N,) their weights at each vertex.

    The grid (10 floats a cell, per side) is not counted in the run's memory budget: a head's
    sculpt at ``radius`` 12 mm takes some 60³ cells (17 MB a side), but a sculpt a metre across
    would take 1.3 GB a side.
    """
    from scipy import ndimage

    h = radius / 3.0
    lo = points.min(axis=0) - 4 * h
    g = (points - lo) / h
    i0 = np.floor(g).astype(np.int64)
    f = g - i0
    dims = i0.max(axis=0) + 6
    n = len(points)
    # trilinear weights of each vertex on its cell's 8 corners, as one sparse (N, cells) map
    # (rows of 8 distinct cells, built as CSR directly): splatting is its transpose, reading
    # back the map itself
    wx, wy, wz = (np.stack([1 - f[:, k], f[:, k]], axis=1) for k in range(3))
    ix, iy, iz = (i0[:, [k]] + np.array([[0, 1]]) for k in range(3))
    stride = np.array([dims[1] * dims[2], dims[2], 1])
    cols = (ix[:, :, None, None] * stride[0] + iy[:, None, :, None] * stride[1] + iz[:, None, None, :]).reshape(n, 8)
    data = (wx[:, :, None, None] * wy[:, None, :, None] * wz[:, None, None, :]).reshape(n, 8)
    ncell = int(np.prod(dims))
    M = sparse.csr_matrix((data.ravel(), cols.ravel(), np.arange(0, 8 * n + 1, 8)), shape=(n, ncell))
    if facing is None:
        sides = np.ones((n, 1))
    else:
        c = np.clip(facing, -1.0, 1.0)
        sides = np.stack([(0.5 * (1 + c)) ** 2, (0.5 * (1 - c)) ** 2], axis=1)
    vals = np.concatenate([acc, wsum[:, None]], axis=1)   # (N, 10)
    out = np.zeros((n, 10))
    for k in range(sides.shape[1]):
        grid = np.asarray(M.T @ (vals * sides[:, [k]])).reshape(*dims, 10)
        grid = ndimage.gaussian_filter(grid, sigma=(1.5, 1.5, 1.5, 0), mode="constant")
        out += sides[:, [k]] * (M @ grid.reshape(ncell, 10))
    return out[:, :9] / np.maximum(out[:, [9]], 1e-30)


def _smooth_normals(nrm: np.ndarray, A: sparse.csr_matrix, passes: int) -> np.ndarray:
    n = nrm
    for _ in range(passes):
        n = A @ n
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)


#: the strand-direction field is averaged over this many times the curvature scale
FLOW_RADIUS_FACTOR = 1.0


def line_field(curv: Curvature, A: sparse.csr_matrix,
               passes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sculpt's strand directions (unsigned) averaged as a structure tensor: where the
    surface is concave across (a groove), the direction along it (the principal direction of
    the larger curvature), weighted by that concavity, summed as ``w a aᵀ`` over the
    neighbourhood (so opposite signs agree), and the tensor's main axis in the tangent plane;
    the strength is the tensor's anisotropy λ₁ − λ₂ (mm⁻¹), the coherence (λ₁ − λ₂) / (λ₁ +
    λ₂), in [0, 1] (0 where nothing votes). Only concavity votes: a convex bend can be a
    crest, or a curl or a fold the groove runs round, with opposite directions.

    Returns (N, 3) directions, (N,) strengths, (N,) coherences."""
    a = curv.dir_max
    w = np.maximum(-curv.k_min, 0.0)
    T = (w[:, None, None] * a[:, :, None] * a[:, None, :]).reshape(len(a), 9)
    for _ in range(passes):
        T = A @ T
    T = T.reshape(len(a), 3, 3)
    nrm = curv.normals
    ref = np.where(np.abs(nrm[:, [0]]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    t1 = np.cross(nrm, ref)
    t1 /= np.maximum(np.linalg.norm(t1, axis=1, keepdims=True), 1e-30)
    t2 = np.cross(nrm, t1)
    m11 = np.einsum("ni,nij,nj->n", t1, T, t1)
    m12 = np.einsum("ni,nij,nj->n", t1, T, t2)
    m22 = np.einsum("ni,nij,nj->n", t2, T, t2)
    c, s, strength = _major_axis(m11, m12, m22)
    d = c[:, None] * t1 + s[:, None] * t2
    # where a groove ends in a rounded cap, the cap's rim votes across the groove's own votes:
    # on the zoo the line there was 20-30° off the strands, its coherence about 0.7 (0.99 along
    # a straight groove)
    total = m11 + m22
    coherence = np.where(total > 0, np.minimum(strength / np.where(total > 0, total, 1.0), 1.0), 0.0)
    return d, strength, coherence


def _major_axis(m11: np.ndarray, m12: np.ndarray, m22: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cosine and sine of θ, the angle of the eigenvector of the larger eigenvalue of each
    symmetric [[m11, m12], [m12, m22]]: θ = ½ atan2(2 m12, m11 − m22), in (−π/2, π/2], so cos θ
    ≥ 0; θ = 0 where the matrix is a multiple of the identity. Also the gap between the two
    eigenvalues, √((m11 − m22)² + 4 m12²) (≥ 0). Arrays (N,), results (N,).

    By the half-angle formulas, with square roots and divisions only: those are correctly
    rounded on every CPU, where NumPy's arctan2, cos and sin run its own SIMD code on a CPU
    with AVX-512 (and the C library's elsewhere) and differ in the last bit. Each vertex's
    directions lead the groove traces, whose stop tests are thresholds, so a last bit moved
    guides by a trace step (the golden shot on an AVX-512 machine against one without)."""
    a = m11 - m22
    b = 2.0 * m12
    gap = np.sqrt(a * a + b * b)
    flat = gap == 0
    r = np.where(flat, 1.0, gap)
    cos2 = np.where(flat, 1.0, a / r)
    sin2 = np.where(flat, 0.0, b / r)
    # the larger of cos θ and |sin θ| from its half-angle root, the other from sin 2θ = 2 sin θ cos θ
    # (no cancellation in either)
    near = cos2 >= 0
    c_root = np.sqrt(0.5 * (1.0 + cos2))
    s_root = np.copysign(np.sqrt(0.5 * (1.0 - cos2)), np.where(sin2 == 0, 1.0, sin2))
    c = np.where(near, c_root, sin2 / (2.0 * np.where(near, 1.0, s_root)))
    s = np.where(near, sin2 / (2.0 * np.where(near, c_root, 1.0)), s_root)
    return c, s, gap


def _accumulate(pts: np.ndarray, tris: np.ndarray, nrm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted sums of the face shape operators at each vertex: (N, 9) and (N,).

    Each face's shape operator is the least-squares second fundamental form over its three
    edges (the normals' change along each edge, in the face's frame). The faces' systems and
    the sums are compiled loops (:mod:`usdhair.kernels`): the arithmetic of the NumPy code
    they replaced, in the same order, so the same sums bit for bit (the test keeps that code
    as the reference), at a fifth of the time without its dozen (M, 3, 3) temporaries. The
    3 x 3 solves stay NumPy's (LAPACK's), so that no bit of them changes either."""
    from .. import kernels

    n_pts = len(pts)
    acc = np.zeros((n_pts, 9))
    wsum = np.zeros(n_pts)
    scratch = np.zeros((n_pts, 10))
    p = np.ascontiguousarray(pts, dtype=np.float64)
    nr = np.ascontiguousarray(nrm, dtype=np.float64)
    for lo in range(0, len(tris), _CHUNK):
        t = np.ascontiguousarray(tris[lo:lo + _CHUNK], dtype=np.int64)
        m = len(t)
        u, v, atb = np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 3))
        ata, area2, ok = np.empty((m, 3, 3)), np.empty(m), np.empty(m, dtype=bool)
        kernels.face_systems(p, t, nr, u, v, ata, atb, area2, ok)
        abc = np.ascontiguousarray(np.linalg.solve(ata, atb[..., None])[..., 0])
        kernels.accumulate_shape(t, abc, u, v, area2, ok, scratch, acc, wsum)
    return acc, wsum


def _principal(acc: np.ndarray, nrm: np.ndarray) -> Curvature:
    """Principal curvatures and directions of (N, 3, 3) ambient tensors on tangent planes."""
    ref = np.where(np.abs(nrm[:, [0]]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    t1 = np.cross(nrm, ref)
    t1 /= np.maximum(np.linalg.norm(t1, axis=1, keepdims=True), 1e-30)
    t2 = np.cross(nrm, t1)
    a1 = np.matmul(acc, t1[:, :, None])[:, :, 0]
    a2 = np.matmul(acc, t2[:, :, None])[:, :, 0]
    m11 = (t1 * a1).sum(1)
    m12 = 0.5 * ((t1 * a2).sum(1) + (t2 * a1).sum(1))
    m22 = (t2 * a2).sum(1)
    K = m11 * m22 - m12 * m12
    H = 0.5 * (m11 + m22)
    disc = np.sqrt(np.maximum(H * H - K, 0.0))
    k_min, k_max = H - disc, H + disc
    c, s, _ = _major_axis(m11, m12, m22)
    c, s = c[:, None], s[:, None]
    d_max = c * t1 + s * t2
    d_min = -s * t1 + c * t2
    return Curvature(K, H, k_min, k_max, d_min, d_max, nrm)


#: faces per call of the compiled loops: it bounds the per-face arrays between them (the
#: frames and the systems NumPy solves) on a mesh of millions of faces
_CHUNK = 1 << 16


def kept_triangles(values: np.ndarray, triangles: np.ndarray, *, threshold: float,
                   mask: np.ndarray | None = None, rule: str = "all", points: np.ndarray | None = None,
                   averaging: sparse.csr_matrix | None = None) -> np.ndarray:
    """(M,) bool: the triangles of the strand grooves.

    ``rule = all`` (the paper's): triangles whose three vertices have ``values`` below
    ``threshold``. ``majority``: a vertex passes when its value is below the threshold or most
    of its neighbours' are (``points`` needed for the neighbourhood), and a triangle is kept
    when two of its vertices pass. Vertices outside ``mask`` never pass. ``averaging``: the
    mesh's :func:`umbrella` when built already (:attr:`Curvature.averaging`).
    """
    t = np.asarray(triangles)
    ok = np.asarray(values) < threshold
    if mask is not None:
        ok &= np.asarray(mask, dtype=bool)
    if rule == "all":
        return np.all(ok[t], axis=1)
    A = averaging if averaging is not None else umbrella(points, t)
    share = A @ ok.astype(np.float64)
    ok = ok | (share > 0.5)
    if mask is not None:
        ok &= np.asarray(mask, dtype=bool)
    return ok[t].sum(axis=1) >= 2
