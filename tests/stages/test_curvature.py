"""§3.1 curvature: analytic spheres, cylinders and grooves.

Per vertex (``scale = 0``, the paper's) the estimates are checked against the analytic
values; at the default geometric scale (1.5 mm, beyond the paper) against the same values
with the attenuation a low-pass filter must cause, and for what the scale is for: the same
groove measured alike at two resolutions and through vertex noise."""

from __future__ import annotations

import numpy as np
import pytest

from usdhair.params import CurvatureParams
from usdhair.stages.curvature import _major_axis, kept_triangles, vertex_curvature

from ..stagekit import sphere
from .test_groups import plane

PER_VERTEX = CurvatureParams(scale=0.0)


def cylinder(radius: float, height: float = 200.0, nt: int = 96, nz: int = 60):
    th = np.linspace(0, 2 * np.pi, nt, endpoint=False)
    z = np.linspace(-height / 2, height / 2, nz)
    T, Z = np.meshgrid(th, z, indexing="ij")
    pts = np.stack([radius * np.cos(T), radius * np.sin(T), Z], -1).reshape(-1, 3)
    g = np.arange(nt * nz).reshape(nt, nz)
    a, b = g[:, :-1], np.roll(g, -1, 0)[:, :-1]
    c, d = np.roll(g, -1, 0)[:, 1:], g[:, 1:]
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return pts, tris


@pytest.mark.parametrize("radius", [20.0, 50.0, 120.0])
def test_sphere_curvatures(radius):
    pts, tris = sphere(radius, 4)
    c = vertex_curvature(pts, tris, PER_VERTEX)
    np.testing.assert_allclose(c.gaussian, 1 / radius ** 2, rtol=0.15)
    assert np.mean(c.gaussian) == pytest.approx(1 / radius ** 2, rel=0.01)
    # The icosphere's 12 five-valent vertices are the worst (6-7%); the rest are within 5%.
    np.testing.assert_allclose(c.mean, 1 / radius, rtol=0.07)
    np.testing.assert_allclose(np.percentile(np.abs(c.mean * radius - 1), 99), 0.0, atol=0.05)
    np.testing.assert_allclose(c.k_min, 1 / radius, rtol=0.08)
    np.testing.assert_allclose(c.k_max, 1 / radius, rtol=0.08)


@pytest.mark.parametrize("radius", [5.0, 20.0])
def test_cylinder_curvatures(radius):
    pts, tris = cylinder(radius)
    c = vertex_curvature(pts, tris, PER_VERTEX)
    inner = np.abs(pts[:, 2]) < 80  # away from the open ends
    np.testing.assert_allclose(c.gaussian[inner], 0.0, atol=1e-6 / radius ** 2)
    np.testing.assert_allclose(c.mean[inner], 1 / (2 * radius), rtol=0.01)
    np.testing.assert_allclose(c.k_max[inner], 1 / radius, rtol=0.01)
    np.testing.assert_allclose(c.k_min[inner], 0.0, atol=1e-6 / radius)


def test_inward_normals_flip_mean_but_not_gaussian():
    pts, tris = sphere(40.0, 3)
    for params in (PER_VERTEX, CurvatureParams()):
        out = vertex_curvature(pts, tris, params)
        inv = vertex_curvature(pts, tris[:, ::-1], params)
        np.testing.assert_allclose(inv.gaussian, out.gaussian, rtol=1e-6, atol=1e-12)
        np.testing.assert_allclose(inv.mean, -out.mean, rtol=1e-6)
        # seen from inside the sphere is concave: the principal curvatures swap and change sign
        np.testing.assert_allclose(inv.k_min, -out.k_max, rtol=1e-6)
        np.testing.assert_allclose(inv.k_max, -out.k_min, rtol=1e-6)
        assert np.all(inv.k_min < 0) and np.all(out.k_min > 0)


@pytest.mark.parametrize("radius", [20.0, 50.0, 120.0])
def test_sphere_curvatures_at_the_default_scale(radius):
    pts, tris = sphere(radius, 4)
    c = vertex_curvature(pts, tris, CurvatureParams())
    assert CurvatureParams().scale > 0 and CurvatureParams().measure == "min_principal"
    # Taubin smoothing hardly shrinks a sphere and the averaged tensors are those of a sphere:
    # within 4 % at every vertex (per vertex: 7 %), the Gaussian curvature 2.5 % on average
    np.testing.assert_allclose(c.k_min, 1 / radius, rtol=0.04)
    np.testing.assert_allclose(c.k_max, 1 / radius, rtol=0.04)
    np.testing.assert_allclose(c.measure("min_principal"), c.k_min)
    assert np.mean(c.gaussian) == pytest.approx(1 / radius ** 2, rel=0.025)
    # the measured points are the denoised ones, within a few µm of the sphere
    np.testing.assert_allclose(np.linalg.norm(c.points, axis=1), radius, rtol=2e-3)
    np.testing.assert_allclose(np.linalg.norm(c.normals, axis=1), 1.0, atol=1e-9)


def test_outer_marks_the_faces_turned_away_from_the_head():
    pts, tris = sphere(30.0, 2)
    away = lambda q: q / np.linalg.norm(q, axis=1, keepdims=True)  # noqa: E731
    assert vertex_curvature(pts, tris, CurvatureParams(), outward=away).outer.all()
    assert not vertex_curvature(pts, tris[:, ::-1], CurvatureParams(), outward=away).outer.any()
    assert vertex_curvature(pts, tris, CurvatureParams()).outer is None


def wavy(lam=15.0, amp=1.0, step=0.5, noise=0.0, half=(30.0, 20.0)):
    """z = -amp cos(2πx/λ) on a grid: valleys along y at x = kλ, crests at x = (k + ½)λ."""
    x = np.arange(-half[0], half[0] + 1e-9, step)
    y = np.arange(-half[1], half[1] + 1e-9, step)
    X, Y = np.meshgrid(x, y, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), -amp * np.cos(2 * np.pi * X.ravel() / lam)], 1)
    pts[:, 2] += np.random.default_rng(0).normal(scale=noise, size=len(pts)) if noise else 0.0
    g = np.arange(X.size).reshape(X.shape)
    q = np.stack([g[:-1, :-1].ravel(), g[1:, :-1].ravel(), g[1:, 1:].ravel(), g[:-1, 1:].ravel()], 1)
    return pts, np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])


def _valleys(pts, lam, step, half=(20.0, 10.0)):
    inner = (np.abs(pts[:, 0]) < half[0]) & (np.abs(pts[:, 1]) < half[1])  # away from the border
    phase = np.mod(pts[:, 0] + lam / 2, lam) - lam / 2                     # 0 at a valley bottom
    return inner & (np.abs(phase) < step / 2), inner & (np.abs(np.abs(phase) - lam / 2) < step / 2)


def test_groove_curvature_per_vertex_is_the_analytic_one():
    lam, amp = 15.0, 1.0
    pts, tris = wavy(lam, amp)
    c = vertex_curvature(pts, tris, PER_VERTEX)
    valley, crest = _valleys(pts, lam, 0.5)
    k0 = amp * (2 * np.pi / lam) ** 2  # |z''| at a valley's bottom and a crest's top (z' = 0)
    np.testing.assert_allclose(c.k_min[valley], -k0, rtol=0.03)   # concave across the groove
    np.testing.assert_allclose(c.k_max[valley], 0.0, atol=1e-3 * k0)  # straight along it
    np.testing.assert_allclose(c.k_max[crest], k0, rtol=0.03)
    along, strength = c.along()
    np.testing.assert_allclose(np.abs(along[valley, 1]), 1.0, atol=1e-6)  # the groove runs along y
    np.testing.assert_allclose(strength[valley], k0, rtol=0.03)


def test_the_line_fields_votes_agree_all_along_a_straight_groove():
    """The coherence (λ₁ − λ₂) / (λ₁ + λ₂) of the line field's tensor: every vote along a
    straight groove is the same direction (y), so the tensor has rank one there: 1."""
    lam, amp = 15.0, 1.0
    pts, tris = wavy(lam, amp)
    c = vertex_curvature(pts, tris, CurvatureParams())
    valley, _ = _valleys(pts, lam, 0.5)
    np.testing.assert_allclose(c.flow_coherence[valley], 1.0, atol=1e-8)
    assert np.all((c.flow_coherence >= 0.0) & (c.flow_coherence <= 1.0))


def test_default_scale_measures_the_groove_not_the_triangles_or_the_noise():
    lam, amp = 15.0, 1.0
    k0 = amp * (2 * np.pi / lam) ** 2
    fine_p, fine_t = wavy(lam, amp, step=0.25, half=(30.0, 14.0))
    coarse_p, coarse_t = wavy(lam, amp, step=0.5)
    noisy_p, noisy_t = wavy(lam, amp, step=0.5, noise=0.05)
    fine = vertex_curvature(fine_p, fine_t, CurvatureParams())
    coarse = vertex_curvature(coarse_p, coarse_t, CurvatureParams())
    noisy = vertex_curvature(noisy_p, noisy_t, CurvatureParams())
    vf, _ = _valleys(fine_p, lam, 0.25, half=(20.0, 6.0))
    vc, cc = _valleys(coarse_p, lam, 0.5)
    # a low-pass estimate: attenuated (a 1.5 mm scale on a 15 mm groove keeps about 3/4 of it)
    # but never amplified, and concave at the bottom
    assert np.all(coarse.k_min[vc] < -0.6 * k0) and np.all(coarse.k_min[vc] > -1.0 * k0)
    # the same groove at twice the resolution measures the same, within 3 %
    assert np.mean(fine.k_min[vf]) == pytest.approx(np.mean(coarse.k_min[vc]), rel=0.03)
    # vertex noise of 0.05 mm: per vertex the curvature at the bottom is anything (its sign
    # flips); at the default scale it stays within 5 % of the clean value everywhere
    raw = vertex_curvature(noisy_p, noisy_t, PER_VERTEX)
    assert raw.k_min[vc].max() > 0 or raw.k_min[vc].min() < -2 * k0
    np.testing.assert_allclose(noisy.k_min[vc], coarse.k_min[vc], rtol=0.05)
    np.testing.assert_allclose(noisy.k_max[cc], coarse.k_max[cc], rtol=0.05)
    # the strand direction is along the groove, through the noise too
    assert np.abs(noisy.along()[0][vc, 1]).min() > 0.98
    # and the groove passes the default threshold where the crest does not
    p = CurvatureParams()
    assert np.all(noisy.measure(p.measure)[vc] < p.threshold) and np.all(noisy.measure(p.measure)[cc] > p.threshold)


def test_kept_triangles_need_all_three_vertices_below():
    values = np.array([0.0, 0.0, 1.0, 0.0])
    tris = np.array([[0, 1, 3], [0, 1, 2]])
    np.testing.assert_array_equal(kept_triangles(values, tris, threshold=0.5), [True, False])
    np.testing.assert_array_equal(kept_triangles(values, tris, threshold=0.5, mask=[True, True, True, False]),
                                  [False, False])


def test_majority_rule_bridges_a_noisy_vertex_in_a_groove():
    pts, tris = plane(40.0, 40.0)
    x, y = pts[:, 0], pts[:, 1]
    band = (x >= 10) & (x <= 20)
    values = np.where(band, -1.0, 0.0)
    noisy = np.flatnonzero((x == 15) & (y == 20))[0]
    values[noisy] = 1.0  # one vertex in the groove's middle fails the test
    strict = kept_triangles(values, tris, threshold=-0.5, rule="all")
    loose = kept_triangles(values, tris, threshold=-0.5, rule="majority", points=pts)
    touches = np.any(tris == noisy, axis=1)
    inside = np.all(band[tris], axis=1)
    assert not strict[touches].any() and strict[inside & ~touches].all()
    # the vertex passes with its neighbours: the whole groove is kept, nothing far from it
    assert loose[inside].all()
    extra = loose & ~strict  # beyond the strict rule: the noisy vertex's, and the band's edge
    assert np.all((touches | (np.sum(band[tris], axis=1) == 2))[extra])
    assert not loose[np.all((x[tris] < 8) | (x[tris] > 22), axis=1)].any()
    assert np.all(loose[strict])
    # vertices outside the mask never pass, whatever their neighbours
    mask = ~((x >= 14) & (x <= 16))
    masked = kept_triangles(values, tris, threshold=-0.5, rule="majority", points=pts, mask=mask)
    assert not masked[np.sum(~mask[tris], axis=1) >= 2].any()
    # the curvature stage's own averaging matrix (of the mesh as given) gives the same triangles
    from usdhair.params import CurvatureParams
    from usdhair.stages.curvature import umbrella, vertex_curvature

    A = vertex_curvature(pts, tris, CurvatureParams(scale=3.0)).averaging
    assert A is not None and (abs(A - umbrella(pts, tris)) > 0).nnz == 0
    np.testing.assert_array_equal(kept_triangles(values, tris, threshold=-0.5, rule="majority", averaging=A), loose)


def test_inputs_are_not_mutated():
    pts, tris = sphere(30.0, 2)
    p0, t0 = pts.copy(), tris.copy()
    vertex_curvature(pts, tris)
    vertex_curvature(pts, tris, PER_VERTEX, outward=lambda q: q)
    np.testing.assert_array_equal(pts, p0)
    np.testing.assert_array_equal(tris, t0)


def grooved_tube(radius: float, grooves: int, amp: float, step: float = 0.5, height: float = 60.0):
    """A tube along z whose radius dips by ``amp`` mm at ``grooves`` valleys running along it:
    r(θ) = radius − amp cos(grooves θ); the grooves' wavelength round it is 2π radius / grooves."""
    nt = int(round(2 * np.pi * radius / step))
    nz = int(round(height / step)) + 1
    th = np.linspace(0, 2 * np.pi, nt, endpoint=False)
    z = np.linspace(-height / 2, height / 2, nz)
    T, Z = np.meshgrid(th, z, indexing="ij")
    r = radius - amp * np.cos(grooves * T)
    pts = np.stack([r * np.cos(T), r * np.sin(T), Z], -1).reshape(-1, 3)
    g = np.arange(nt * nz).reshape(nt, nz)
    a, b = g[:, :-1], np.roll(g, -1, 0)[:, :-1]
    c, d = np.roll(g, -1, 0)[:, 1:], g[:, 1:]
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    bottom = (np.abs(np.mod(T * grooves / (2 * np.pi) + 0.5, 1.0) - 0.5) * 2 * np.pi * radius / grooves < step / 2)
    return pts, tris, (bottom & (np.abs(Z) < height / 2 - 10)).ravel()


def test_relief_measures_a_groove_on_a_tube_almost_as_on_a_plane():
    # five grooves round a 12 mm tube (a ponytail's tail), and the same grooves on a plane
    radius, n, amp = 12.0, 5, 1.0
    lam = 2 * np.pi * radius / n
    tube_p, tube_t, tube_bottom = grooved_tube(radius, n, amp)
    flat_p, flat_t = wavy(lam, amp)
    flat_bottom, _ = _valleys(flat_p, lam, 0.5)
    relief = CurvatureParams(relief=12.0)
    on_plane = vertex_curvature(flat_p, flat_t, CurvatureParams()).k_min[flat_bottom]
    raw = vertex_curvature(tube_p, tube_t, CurvatureParams()).k_min[tube_bottom]
    carved = vertex_curvature(tube_p, tube_t, relief).k_min[tube_bottom]
    # the tube's convexity (1/12 mm⁻¹) takes more than half of the groove away ...
    assert raw.max() > 0.5 * on_plane.mean()
    # ... and the relief gets most of it back (over the relief's radius the tube's normals turn
    # by some 30°, and the mean of its bending read in one tangent plane is that much smaller)
    assert np.all(carved < 0.8 * on_plane.mean()) and np.all(carved > 1.05 * on_plane.mean())
    # on the plane there is no base to take off: the relief is the groove, but for what of a
    # 15 mm wave a Gaussian of σ = 6 mm lets through into the base (exp(−2π²σ²/λ²) = 4 %)
    flat_relief = vertex_curvature(flat_p, flat_t, relief).k_min[flat_bottom]
    np.testing.assert_allclose(flat_relief, on_plane, rtol=0.06)
    assert np.all(flat_relief > on_plane)
    # a smooth tube bends least along its axis, where its base does not bend: nothing to take off
    smooth_p, smooth_t, smooth_line = grooved_tube(radius, n, 0.0)
    assert np.all(np.abs(vertex_curvature(smooth_p, smooth_t, relief).k_min[smooth_line]) < 1e-3 / radius)


def test_the_hanging_relief_is_taken_off_only_where_a_tube_hangs_off_the_head():
    """``curvature.hanging_relief``: far off the head a grooved 12 mm tube (a ponytail's tail)
    is measured as with the relief everywhere, half way up the distance ramp half of it is
    taken off, and on the head, without a head, or on a plane (whose base does not bend like a
    tube) nothing is."""
    from usdhair.stages.curvature import HANGING

    radius, n, amp = 12.0, 5, 1.0
    tube_p, tube_t, bottom = grooved_tube(radius, n, amp)
    (near, far), (loose, tight) = HANGING
    off = lambda d: (lambda q: np.full(len(q), d))  # noqa: E731
    # (measured at the sculpt's scale throughout: the finer one where it hangs has its own test)
    hanging = CurvatureParams(hanging_scale=0.0)
    assert CurvatureParams().hanging_relief == 12.0 and hanging.relief == 0.0
    raw = vertex_curvature(tube_p, tube_t, CurvatureParams(hanging_relief=0.0)).k_min
    everywhere = vertex_curvature(tube_p, tube_t, CurvatureParams(relief=12.0, hanging_relief=0.0)).k_min
    # over the relief's radius the tube's base bends across by more than half its 1/12 mm⁻¹
    assert np.all(raw[bottom] - everywhere[bottom] > 0.5 / radius)
    hung = vertex_curvature(tube_p, tube_t, hanging, off_head=off(far + 20.0)).k_min
    np.testing.assert_allclose(hung[bottom], everywhere[bottom], rtol=1e-12)
    half = vertex_curvature(tube_p, tube_t, hanging, off_head=off(0.5 * (near + far))).k_min
    np.testing.assert_allclose(half[bottom], 0.5 * (raw[bottom] + everywhere[bottom]), rtol=1e-12)
    for lying in (vertex_curvature(tube_p, tube_t, hanging, off_head=off(near)).k_min,
                  vertex_curvature(tube_p, tube_t, hanging).k_min):
        np.testing.assert_array_equal(lying, raw)
    # (which is past the ramp's tight end: the whole bending is taken off)
    assert 0.5 / radius > tight > loose
    flat_p, flat_t = wavy(2 * np.pi * radius / n, amp)
    np.testing.assert_array_equal(vertex_curvature(flat_p, flat_t, hanging, off_head=off(far + 20.0)).k_min,
                                  vertex_curvature(flat_p, flat_t, CurvatureParams(hanging_relief=0.0)).k_min)


def test_narrow_grooves_on_a_hanging_tube_are_measured_at_the_hanging_scale():
    """``curvature.hanging_scale``: where the hanging relief applies, the minimum curvature is
    measured at the finer scale by the relief's own weight (wholly far off the head, half way
    up its distance ramp half), and nowhere else. Twelve grooves round a 12 mm tube, 6.3 mm
    apart (a tail's grooves where its strands bunch), meshed at 1.2 mm: the sculpt's scale
    still sees them concave across. (Narrower ones it turns convex, and there the weight, read
    along its least bending, is 0: see the README's validation notes.)"""
    from usdhair.stages.curvature import HANGING

    tube_p, tube_t, bottom = grooved_tube(12.0, 12, 0.8, step=1.2)
    (near, far), _ = HANGING
    off = lambda d: (lambda q: np.full(len(q), d))  # noqa: E731
    default, single = CurvatureParams(), CurvatureParams(hanging_scale=0.0)
    assert default.hanging_scale == 1.0 and default.scale == 1.5
    coarse = vertex_curvature(tube_p, tube_t, CurvatureParams(hanging_relief=0.0)).k_min[bottom]
    fine = vertex_curvature(tube_p, tube_t, CurvatureParams(scale=1.0, hanging_relief=0.0)).k_min[bottom]
    hung = vertex_curvature(tube_p, tube_t, default, off_head=off(far + 20.0)).k_min[bottom]
    hung_single = vertex_curvature(tube_p, tube_t, single, off_head=off(far + 20.0)).k_min[bottom]
    # the same base bending taken off either way: what differs is the scale measured at
    np.testing.assert_allclose(hung - hung_single, fine - coarse, rtol=1e-9, atol=1e-12)
    # and the sculpt's scale flattens these grooves to under half of what the finer one sees
    assert np.all(hung < -0.03) and hung.mean() < 2.0 * hung_single.mean()
    half = vertex_curvature(tube_p, tube_t, default, off_head=off(0.5 * (near + far))).k_min[bottom]
    half_single = vertex_curvature(tube_p, tube_t, single, off_head=off(0.5 * (near + far))).k_min[bottom]
    np.testing.assert_allclose(half - half_single, 0.5 * (fine - coarse), rtol=1e-9, atol=1e-12)
    for lying in (off(near), None):
        np.testing.assert_array_equal(vertex_curvature(tube_p, tube_t, default, off_head=lying).k_min,
                                      vertex_curvature(tube_p, tube_t, single, off_head=lying).k_min)


def test_the_finer_scale_is_measured_on_the_part_of_the_mesh_within_reach_as_on_the_whole():
    from usdhair.stages.curvature import _k_min_at_scale, passes_for, umbrella

    pts, tris, _ = grooved_tube(12.0, 12, 0.8, step=0.5)
    # a band across the tube's middle, and several passes: what is measured ends as many rings
    # beyond it as they reach, and two more
    band = np.abs(pts[:, 2]) < 6.0
    edge = float(np.linalg.norm(pts[tris[:, 0]] - pts[tris[:, 1]], axis=1).mean())
    assert passes_for(1.0, edge) >= 6
    A = umbrella(pts, tris)
    got = _k_min_at_scale(pts, tris, A, 1.0, edge, band)
    whole = vertex_curvature(pts, tris, CurvatureParams(scale=1.0, hanging_relief=0.0)).k_min
    np.testing.assert_allclose(got[band], whole[band], rtol=0, atol=1e-13)
    assert np.all(got[~band] == 0.0)
    assert not _k_min_at_scale(pts, tris, A, 1.0, edge, np.zeros(len(pts), dtype=bool)).any()


def test_relief_of_a_sphere_is_flat_across_and_sheets_facing_apart_stay_apart():
    # a closed shell 6 mm thick: its outer sheet faces away from the head inside it, the inner
    # sheet (normals inwards) towards it; the two lie closer than the relief's radius
    outer_p, outer_t = sphere(40.0, 4)
    inner_p, inner_t = sphere(34.0, 4)
    pts = np.concatenate([outer_p, inner_p])
    tris = np.concatenate([outer_t, inner_t[:, ::-1] + len(outer_p)])
    away = lambda q: q / np.linalg.norm(q, axis=1, keepdims=True)  # noqa: E731
    relief = CurvatureParams(relief=12.0)
    c = vertex_curvature(pts, tris, relief, outward=away)
    raw = vertex_curvature(pts, tris, CurvatureParams(), outward=away)
    np.testing.assert_array_equal(c.outer, np.arange(len(pts)) < len(outer_p))
    # a sphere is all base: of its 1/40 and −1/34 mm⁻¹ across, a few per cent are left;
    # k_max and the directions stay the surface's own
    assert np.abs(c.k_min).max() < 0.1 / 40
    np.testing.assert_array_equal(c.k_max, raw.k_max)
    np.testing.assert_array_equal(c.dir_min, raw.dir_min)
    # without telling the sheets apart, each would take the other's bending for its base
    mixed = vertex_curvature(pts, tris, relief)
    assert np.abs(mixed.k_min).max() > 0.5 / 40


# ------------------------------------------------------- the compiled face sums' reference
def _face_tensors_numpy(p: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The NumPy code the compiled loops replaced (usdhair up to e18a8bf): each face's shape operator
    as an ambient (M, 3, 3) tensor and its area; p, n : (M, 3, 3) corners and their normals."""
    e = np.stack([p[:, 2] - p[:, 1], p[:, 0] - p[:, 2], p[:, 1] - p[:, 0]], axis=1)
    dn = np.stack([n[:, 2] - n[:, 1], n[:, 0] - n[:, 2], n[:, 1] - n[:, 0]], axis=1)
    fn = np.cross(e[:, 2], -e[:, 1])
    area2 = np.linalg.norm(fn, axis=1)
    ok = area2 > 1e-12
    fn = np.divide(fn, area2[:, None], out=np.zeros_like(fn), where=ok[:, None])
    u = e[:, 2] / np.maximum(np.linalg.norm(e[:, 2], axis=1, keepdims=True), 1e-12)
    v = np.cross(fn, u)
    eu, ev = (e * u[:, None, :]).sum(2), (e * v[:, None, :]).sum(2)
    nu, nv = (dn * u[:, None, :]).sum(2), (dn * v[:, None, :]).sum(2)
    suu, suv, svv = (eu * eu).sum(1), (eu * ev).sum(1), (ev * ev).sum(1)
    AtA = np.zeros((len(p), 3, 3))
    AtA[:, 0, 0], AtA[:, 0, 1], AtA[:, 1, 0] = suu, suv, suv
    AtA[:, 1, 1], AtA[:, 1, 2], AtA[:, 2, 1], AtA[:, 2, 2] = suu + svv, suv, suv, svv
    Atb = np.stack([(eu * nu).sum(1), (ev * nu).sum(1) + (eu * nv).sum(1), (ev * nv).sum(1)], axis=1)
    AtA[~ok] = np.eye(3)
    Atb[~ok] = 0.0
    a, b, c = np.linalg.solve(AtA, Atb[..., None])[..., 0].T
    uu = u[:, :, None] * u[:, None, :]
    uv = u[:, :, None] * v[:, None, :]
    S = a[:, None, None] * uu + b[:, None, None] * (uv + uv.transpose(0, 2, 1)) + c[:, None, None] * (
        v[:, :, None] * v[:, None, :])
    return S, 0.5 * area2 * ok


def _accumulate_numpy(pts, tris, nrm, chunk):
    acc, wsum = np.zeros((len(pts), 9)), np.zeros(len(pts))
    for lo in range(0, len(tris), chunk):
        t = tris[lo:lo + chunk]
        S, w = _face_tensors_numpy(pts[t], nrm[t])
        corners = t.T.ravel()
        ws = S.reshape(len(t), 9) * w[:, None]
        for i in range(9):
            acc[:, i] += np.bincount(corners, weights=np.tile(ws[:, i], 3), minlength=len(pts))
        wsum += np.bincount(corners, weights=np.tile(w, 3), minlength=len(pts))
    return acc, wsum


@pytest.mark.parametrize("chunk", [1000, None])
def test_compiled_face_sums_are_the_numpy_sums_bit_for_bit(chunk, monkeypatch):
    # a noisy sphere with a zero-area face and a vertex shared across chunks: the same
    # (N, 9) sums and weights to the last bit, chunked or not
    from usdhair.mesh import vertex_normals
    from usdhair.stages import curvature

    pts, tris = sphere(30.0, 4)
    pts = pts + np.random.default_rng(5).normal(scale=0.2, size=pts.shape)
    tris = np.concatenate([tris, [[tris[0, 0], tris[0, 0], tris[0, 1]]]]).astype(np.int64)
    nrm = vertex_normals(pts, tris)
    if chunk is not None:
        monkeypatch.setattr(curvature, "_CHUNK", chunk)
    acc, wsum = curvature._accumulate(pts, tris, nrm)
    ref_acc, ref_wsum = _accumulate_numpy(pts, tris, nrm, chunk or curvature._CHUNK)
    np.testing.assert_array_equal(acc, ref_acc)
    np.testing.assert_array_equal(wsum, ref_wsum)
    assert wsum[tris[-1, 0]] > 0 and np.all(np.isfinite(acc))


def test_the_major_axis_is_the_larger_eigenvalues_eigenvector_without_trigonometry():
    """cos θ and sin θ of the larger eigenvalue's eigenvector of [[m11, m12], [m12, m22]]: a
    unit eigenvector with cos θ ≥ 0 (θ = ½ atan2(2 m12, m11 − m22) within rounding), also on
    diagonal matrices, on multiples of the identity (θ = 0) and where m11 − m22 < 0 and m12
    is tiny (θ near ±π/2, where cos θ is computed from sin 2θ)."""
    rng = np.random.default_rng(3)
    m11, m12, m22 = rng.normal(size=(3, 5000)) * rng.choice([1e-6, 1.0, 1e3], size=(3, 5000))
    m12[:50] = 0.0
    m11[50:100] = m22[50:100]
    m12[50:75] = 0.0
    m12[100:150] = 1e-12
    m22[100:150] = m11[100:150] + 1.0
    m12[150:160] = -1e-300
    c, s, gap = _major_axis(m11, m12, m22)
    theta = 0.5 * np.arctan2(2 * m12, m11 - m22)
    np.testing.assert_allclose(c, np.cos(theta), rtol=0, atol=4e-16)
    np.testing.assert_allclose(np.abs(s), np.abs(np.sin(theta)), rtol=0, atol=4e-16)
    assert np.all(c >= 0)
    np.testing.assert_allclose(c * c + s * s, 1.0, rtol=0, atol=4e-16)
    M = np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2)
    v = np.stack([c, s], -1)
    lam = 0.5 * (m11 + m22) + np.sqrt(0.25 * (m11 - m22) ** 2 + m12 ** 2)
    scale = np.abs(M).max(axis=(1, 2)) + 1e-300
    assert np.all(np.linalg.norm(np.einsum("nij,nj->ni", M, v) - lam[:, None] * v, axis=1) <= 1e-12 * scale)
    flat = (m11 == m22) & (m12 == 0)
    assert flat.sum() == 25 and np.all(c[flat] == 1.0) and np.all(s[flat] == 0.0)
    # the gap between the eigenvalues, λ₁ − λ₂ (0 on multiples of the identity)
    np.testing.assert_array_equal(gap, np.sqrt((m11 - m22) ** 2 + 4 * m12 ** 2))
    assert np.all(gap[flat] == 0.0)


def test_the_averaging_split_over_the_cores_gives_the_same_bits(monkeypatch):
    """The curvature stage's averaging passes with the rows of its matrix split over threads:
    each row's sum is the same arithmetic, so every output is the same to the bit as with the
    whole matrix (here three uneven parts against one)."""
    import usdhair.stages.curvature as C

    pts, tris = wavy(15.0, 1.0, step=0.5, noise=0.05)
    fields = ("gaussian", "mean", "k_min", "k_max", "dir_min", "dir_max", "normals", "flow", "flow_strength",
              "flow_coherence", "points")
    whole = vertex_curvature(pts, tris, CurvatureParams())
    n = len(pts)
    monkeypatch.setattr(C, "core_slices",
                        lambda n, least=0: [slice(0, n // 5), slice(n // 5, n // 2), slice(n // 2, n)])
    assert C._RowParts(C.umbrella(pts, tris)).parts is not None and n > 5000
    split = vertex_curvature(pts, tris, CurvatureParams())
    for f in fields:
        np.testing.assert_array_equal(getattr(split, f), getattr(whole, f), err_msg=f)


def test_umbrella_measures_each_edge_once_to_the_same_bits():
    """The averaging matrix from each edge's length measured once and mirrored, against the
    one from both directions measured (its construction before): the same entries, in the
    same order, to the bit."""
    from scipy import sparse

    from usdhair.stages.curvature import umbrella

    pts, tris = wavy(15.0, 1.0, step=0.5, noise=0.05)
    pts = pts + np.random.default_rng(3).normal(scale=0.1, size=pts.shape)
    t = np.asarray(tris, dtype=np.int64)
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    e = np.concatenate([e, e[:, ::-1]])
    w = 1.0 / np.maximum(np.linalg.norm(pts[e[:, 0]] - pts[e[:, 1]], axis=1), 1e-9)
    W = sparse.coo_matrix((w, (e[:, 0], e[:, 1])), shape=(len(pts), len(pts))).tocsr()
    W.sum_duplicates()
    want = sparse.diags(1.0 / np.maximum(np.asarray(W.sum(axis=1)).ravel(), 1e-30)) @ W
    got = umbrella(pts, tris)
    for a in ("indptr", "indices", "data"):
        np.testing.assert_array_equal(getattr(got, a), getattr(want, a))
