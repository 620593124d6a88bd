"""The ``groove`` strategy (beyond the paper; usdhair/stages/grooves.py) and the extension of
guides along their grooves, on surfaces with parallel sinusoidal grooves of known spacing:
a plane z = -a cos(2πx/λ) (valleys along y at x = kλ) and a sector of a cylinder whose
radius dips the same way around it (valleys along its axis)."""

from __future__ import annotations

import numpy as np
import pytest

from usdhair.geometry import MeshProximity
from usdhair.params import CurvatureParams, GuidesParams
from usdhair.stages.curvature import vertex_curvature
from usdhair.stages.grooves import PARTING_CLEAR, groove_guides
from usdhair.stages.guides import extend_along_grooves, generate_guides

from ..stagekit import grid_quads
from .test_curvature import wavy

LAM, AMP = 8.0, 0.6           # groove spacing and depth (mm)
HALF = (2.5 * LAM, 30.0)       # the plane's half extents: its x borders on crests
CURV = CurvatureParams()
UP = lambda q: np.tile([0.0, 0.0, 1.0], (len(q), 1))  # noqa: E731
DOWN = lambda q: np.tile([0.0, 0.0, -1.0], (len(q), 1))  # noqa: E731


@pytest.fixture(scope="module")
def grooved():
    pts, tris = wavy(LAM, AMP, step=0.5, half=HALF)
    curv = vertex_curvature(pts, tris, CURV, outward=UP)
    guides = groove_guides(pts, tris, curv, GuidesParams(), threshold=CURV.threshold)
    return pts, tris, curv, guides


def valley_offset(x, lam=LAM):
    """Signed distance (mm) across the grooves to the nearest valley line."""
    return np.mod(x + lam / 2, lam) - lam / 2


def test_guides_lie_on_the_valleys_and_run_along_them(grooved):
    pts, tris, _, guides = grooved
    assert len(guides) >= 5 and set(guides.kind.tolist()) == {"groove"}
    prox = MeshProximity(pts, tris)
    for c in guides.curves:
        assert np.abs(valley_offset(c[:, 0])).max() < 0.5          # on a valley line (within 0.5 mm)
        assert np.ptp(c[:, 0]) < 0.5                                # one valley, all along
        t = np.diff(c, axis=0)
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        assert np.abs(t[:, 1]).min() > 0.98                         # along it (y), not across
        inside = np.abs(c[:, 1]) < HALF[1] - 0.5
        _, d, _ = prox.query(c)
        assert d[inside].max() < 0.1                                # on the surface, at the bottom
        np.testing.assert_allclose(c[inside, 2], -AMP, atol=0.1)
        # past the mesh's end a trace runs on until it has no surface under it (3 mm)
        assert d.max() <= 3.0


def test_every_valley_is_covered_once(grooved):
    _, _, _, guides = grooved
    valleys = np.arange(-2, 3) * LAM   # the five valleys between the crests at x = ±2.5 λ
    ys = np.linspace(-HALF[1] + 1.0, HALF[1] - 1.0, 117)
    for v in valleys:
        on = [c for c in guides.curves if abs(np.mean(c[:, 0]) - v) < 1.0]
        assert on, f"no guide along the valley x = {v}"
        # each y of the valley is reached by exactly one guide (pieces meet, 1.2 mm apart at
        # most, where one trace reaches another: grooves meet in a Y)
        cover = np.array([[c[:, 1].min() <= y <= c[:, 1].max() for y in ys] for c in on])
        assert cover.any(axis=0).mean() > 0.97
        overlap = [min(a[:, 1].max(), b[:, 1].max()) - max(a[:, 1].min(), b[:, 1].min())
                   for i, a in enumerate(on) for b in on[i + 1:]]
        assert all(o < 2.5 for o in overlap), overlap
    # nothing along the crests
    assert all(abs(abs(valley_offset(np.mean(c[:, 0]))) - LAM / 2) > 1.0 for c in guides.curves)


def test_seen_from_the_other_side_the_crests_are_the_grooves():
    pts, tris = wavy(LAM, AMP, step=0.5, half=HALF)
    curv = vertex_curvature(pts, tris[:, ::-1], CURV, outward=DOWN)
    guides = groove_guides(pts, tris[:, ::-1], curv, GuidesParams(), threshold=CURV.threshold)
    assert len(guides) >= 4
    for c in guides.curves:
        assert np.abs(np.abs(valley_offset(c[:, 0])) - LAM / 2).max() < 0.5  # the former crests
    # and a surface turned towards the head (no outer vertex) has no groove to trace
    inner = vertex_curvature(pts, tris, CURV, outward=DOWN)
    assert not inner.outer.any()
    assert len(groove_guides(pts, tris, inner, GuidesParams(), threshold=CURV.threshold)) == 0


def test_no_grooves_no_guides_and_min_length(grooved):
    pts, tris, curv, guides = grooved
    flat, ftris = wavy(LAM, 0.0, step=0.5, half=(10.0, 10.0))
    fc = vertex_curvature(flat, ftris, CURV, outward=UP)
    assert len(groove_guides(flat, ftris, fc, GuidesParams(), threshold=CURV.threshold)) == 0
    # groove_min_length is what a trace must have run in a valley: none is 100 mm long here
    assert len(groove_guides(pts, tris, curv, GuidesParams(groove_min_length=100.0), threshold=CURV.threshold)) == 0
    # generate_guides runs the strategy by name
    again = generate_guides(pts, tris, None, GuidesParams(strategy="groove"), curvature=curv,
                            threshold=CURV.threshold)
    assert len(again) == len(guides)
    for a, b in zip(again.curves, guides.curves):
        np.testing.assert_allclose(a, b)


def test_grooves_round_a_cylinder():
    # a 60° sector of a cylinder of radius 60 mm, 48 grooves around it (7.85 mm apart), 50 mm long
    r0, n = 60.0, 48
    th = np.arange(-np.pi / 6, np.pi / 6 + 1e-9, 0.5 / r0)
    z = np.arange(-25.0, 25.0 + 1e-9, 0.5)
    T, Z = np.meshgrid(th, z, indexing="ij")
    r = r0 - AMP * np.cos(n * T)
    pts = np.stack([r * np.cos(T), r * np.sin(T), Z], -1).reshape(-1, 3)
    q = grid_quads(*T.shape)
    tris = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])

    def radial(p):
        return np.column_stack([p[:, :2], np.zeros(len(p))]) / np.linalg.norm(p[:, :2], axis=1)[:, None]
    curv = vertex_curvature(pts, tris, CURV, outward=radial)
    guides = groove_guides(pts, tris, curv, GuidesParams(), threshold=CURV.threshold)
    spacing = 2 * np.pi / n
    valleys = set()
    for c in guides.curves:
        a = np.arctan2(c[:, 1], c[:, 0])
        off = (np.mod(a / spacing + 0.5, 1.0) - 0.5) * spacing * r0   # mm around, to the valley
        assert np.abs(off).max() < 0.5
        np.testing.assert_allclose(np.linalg.norm(c[:, :2], axis=1), r0 - AMP, atol=0.1)
        t = np.diff(c, axis=0)
        assert np.all(np.abs(t[:, 2]) / np.linalg.norm(t, axis=1) > 0.98)  # along the axis
        valleys.add(int(np.round(np.mean(a) / spacing)))
    # every valley away from the sector's sides has its guide
    assert valleys >= set(range(-3, 4))


def test_extension_carries_a_guide_on_along_its_groove(grooved):
    pts, tris, curv, _ = grooved
    from usdhair.guides import Guides

    middle = np.stack([np.zeros(41), np.linspace(-10.0, 10.0, 41), np.full(41, -AMP)], 1)
    along, _ = curv.along()
    rec = Guides.make([middle], "shortest", group=[3])
    out, added = extend_along_grooves(rec, pts, tris, curv.k_min, along, outer=curv.outer, threshold=CURV.threshold,
                                      length=12.0)
    (c,) = out.curves
    # 12 mm at each end, along the valley, on the surface
    assert c[:, 1].min() == pytest.approx(-22.0, abs=1.0) and c[:, 1].max() == pytest.approx(22.0, abs=1.0)
    assert added == pytest.approx(24.0, abs=1.5)
    assert np.abs(c[:, 0]).max() < 0.5 and out.get("group").tolist() == [3]
    np.testing.assert_array_equal(rec.curves[0], middle)  # the input is untouched
    # it stops short of a painted parting that crosses the groove
    parting = np.stack([np.linspace(-4, 4, 17), np.full(17, 18.0), np.full(17, -AMP)], 1)
    out, _ = extend_along_grooves(rec, pts, tris, curv.k_min, along, outer=curv.outer, threshold=CURV.threshold,
                                  length=12.0, parting_points=parting)
    (c,) = out.curves
    assert c[:, 1].max() <= 18.0 - PARTING_CLEAR + 0.5 and c[:, 1].min() == pytest.approx(-22.0, abs=1.0)
    # and where the groove fades: across a crest there is nothing to follow
    across = np.stack([np.linspace(-3.0, 3.0, 13), np.zeros(13), np.full(13, -AMP)], 1)
    out, added = extend_along_grooves(Guides.make([across], "shortest"), pts, tris, curv.k_min, along,
                                      outer=curv.outer, threshold=CURV.threshold, length=12.0)
    assert added == 0


def test_inputs_are_not_mutated():
    pts, tris = wavy(LAM, AMP, step=0.5, half=(1.5 * LAM, 15.0))
    curv = vertex_curvature(pts, tris, CURV, outward=UP)
    before = [a.copy() for a in (pts, tris, curv.k_min, curv.points, curv.normals, curv.outer)]
    guides = groove_guides(pts, tris, curv, GuidesParams(), threshold=CURV.threshold)
    assert len(guides) >= 1
    for a, b in zip((pts, tris, curv.k_min, curv.points, curv.normals, curv.outer), before):
        np.testing.assert_array_equal(a, b)


def test_the_partings_crease_is_not_traced(grooved):
    pts, tris, curv, _ = grooved
    # a parting painted along the valley x = 0: its crease must not become a guide
    parting = np.stack([np.zeros(61), np.linspace(-30.0, 30.0, 61), np.full(61, -AMP)], 1)
    guides = groove_guides(pts, tris, curv, GuidesParams(), threshold=CURV.threshold,
                           parting_points=parting)
    assert len(guides) > 0
    for c in guides.curves:
        assert np.abs(c[:, 0]).min() > PARTING_CLEAR - 1.0


def test_the_parting_keeps_exactly_the_vertices_within_its_clearance(grooved):
    from scipy.spatial import cKDTree

    from usdhair.stages.grooves import SurfaceQuery

    _, _, curv, _ = grooved
    parting = np.stack([np.zeros(61), np.linspace(-30.0, 30.0, 61), np.full(61, -AMP)], 1)
    # one parting point exactly PARTING_CLEAR from a vertex: the bounded query must not
    # change the strict test there
    parting = np.concatenate([parting, curv.points[:1] + [PARTING_CLEAR, 0.0, 0.0]])
    q = SurfaceQuery(curv, parting)
    d, _ = cKDTree(parting).query(curv.points)  # unbounded
    expected = (curv.outer if curv.outer is not None else True) & (d > PARTING_CLEAR)
    np.testing.assert_array_equal(q.usable, expected)
    assert not q.usable[0] and (~q.usable).sum() > 100 and q.usable.sum() > 100


class _Profile:
    """A stand-in for :class:`~usdhair.stages.grooves.SurfaceQuery` whose surface height over
    any plane is ``profile(s)``, s the signed distance along x from the plane's origin."""

    def __init__(self, profile):
        self.profile = profile

    def height(self, x, origin, normal):
        return self.profile(x[:, 0] - origin[:, 0])


def test_the_snap_finds_a_valley_on_a_tilted_base():
    from usdhair.stages.grooves import SNAP_HALF, SNAP_MOVE, TILT_DEPTH, _snap

    x, n, b = np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]])

    def valley(s, s0=1.0, width=2.0, depth=0.8):
        u = np.clip(np.abs(s - s0) / width, 0.0, 1.0)
        return -depth * np.cos(0.5 * np.pi * u) ** 2

    # the base plane tilted more than the walls rise: the lowest sample of the profile is its
    # far left end (-1.2 mm against the bottom's -0.4), the valley's bottom is 1 mm to the right
    tilted = _Profile(lambda s: valley(s) + 0.4 * s)
    assert tilted.profile(np.array([-SNAP_HALF])) < tilted.profile(np.array([1.0]))
    assert _snap(tilted, x, n, b)[0] == pytest.approx(SNAP_MOVE)     # towards the bottom, not downhill
    # with the bottom within one move, the snap lands on the valley's own bottom: the tilt (a
    # line) is all that was taken out
    near = _Profile(lambda s: valley(s, s0=0.3) + 0.4 * s)
    assert _snap(near, x, n, b)[0] == pytest.approx(0.3, abs=0.02)
    # a tilt over a dip shallower than TILT_DEPTH (a noisy sculpt's flat part) is read as it
    # is: the trace goes down the slope
    noise = _Profile(lambda s: valley(s, depth=0.5 * TILT_DEPTH) + 0.4 * s)
    assert _snap(noise, x, n, b)[0] == pytest.approx(-SNAP_MOVE)
    # a profile whose lowest sample lies inside is read as it is: a wide valley's wall (its
    # bottom 2 mm away, past a move) sends the trace down it; taking the line through the
    # segment's ends out of this parabola would have put its vertex at the middle, no move
    wall = _Profile(lambda s: 0.1 * (s - 2.0) ** 2)
    assert _snap(wall, x, n, b)[0] == pytest.approx(SNAP_MOVE)
    assert _snap(_Profile(lambda s: 0.1 * (s + 2.0) ** 2), x, n, b)[0] == pytest.approx(-SNAP_MOVE)


def test_traces_stay_in_narrow_curly_grooves_of_uneven_depth():
    """Valleys 6 mm apart, alternately 0.4 and 1.2 mm deep, curling 5 mm to either side every
    25 mm (in the plane): the base normal's disc takes in more of the deeper neighbour than of
    the shallower one, and tilts; before the snap took the tilt out, a third of the guide
    points lay more than 1 mm off their valley (0.69 within 1 mm, 0.60 within 0.5 mm)."""
    lam, amp, curl, period = 6.0, 0.8, 5.0, 25.0
    half = (2.5 * lam, 50.0)
    x, y = np.arange(-half[0], half[0] + 1e-9, 0.5), np.arange(-half[1], half[1] + 1e-9, 0.5)
    X, Y = np.meshgrid(x, y, indexing="ij")
    phase = (X - curl * np.sin(2 * np.pi * Y / period)).ravel()
    depth = amp * (1.0 + 0.5 * np.cos(np.pi * phase / lam))
    pts = np.stack([X.ravel(), Y.ravel(), -depth * np.cos(2 * np.pi * phase / lam)], 1)
    q = grid_quads(*X.shape)
    tris = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    curv = vertex_curvature(pts, tris, CURV, outward=UP)
    guides = groove_guides(pts, tris, curv, GuidesParams(), threshold=CURV.threshold)
    p = np.concatenate(guides.curves)
    p = p[np.abs(p[:, 1]) < half[1] - 2.0]
    off = np.abs(valley_offset(p[:, 0] - curl * np.sin(2 * np.pi * p[:, 1] / period), lam))
    assert len(guides) >= 10
    assert np.mean(off < 1.0) >= 0.85 and np.mean(off < 0.5) >= 0.8
