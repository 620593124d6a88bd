"""§3.4 root choice. The paper's rule (``method = paper``): parting first, else the highest
end; rising reverses. The ``flow`` rule (the default, beyond the paper): the scalp, the reach,
the parting and gravity as evidence, and neighbours running side by side agreeing."""

from __future__ import annotations

import numpy as np
import pytest

from usdhair.guides import Guides
from usdhair.params import DirectionParams
from usdhair.stages.direction import orient_guides

G = np.array([0.0, -1.0, 0.0])
PAPER = DirectionParams(method="paper")


def line(a, b, n=20):
    return np.linspace(a, b, n)


def record(curves):
    return Guides.make(curves, "shortest", group=np.arange(len(curves)))


def test_gravity_roots_at_the_highest_end():
    guides = record([line([0, 0, 0], [0, 50, 0]), line([5, 80, 0], [5, 10, 0])])
    out, summary = orient_guides(guides, G, PAPER)
    assert out.curves[0][0][1] == 50 and out.curves[1][0][1] == 80
    assert not out.get("byParting").any()
    assert summary["reversed"] == 1 and summary["rooted_by_gravity"] == 2
    assert guides.curves[0][0][1] == 0  # inputs untouched
    assert out.get("group").tolist() == [0, 1]  # attributes stay with their guides
    np.testing.assert_array_equal(out.curves[0], guides.curves[0][::-1])  # reversed, not changed


def test_parting_roots_at_the_end_nearest_the_line():
    parting = np.array([[0.0, 0.0, z] for z in np.linspace(-50, 50, 21)])
    # A guide rising away from the parting (hair combed up and over): root at its low end.
    near = line([10, 0, 0], [60, 40, 0])
    far = line([400, 300, 0], [400, 100, 0])
    out, summary = orient_guides(record([near, far]), G, PAPER, parting_points=parting)
    np.testing.assert_allclose(out.curves[0][0], [10, 0, 0])
    assert out.get("byParting").tolist() == [1, 0] and summary["rooted_by_parting"] == 1
    np.testing.assert_allclose(out.curves[1][0], [400, 300, 0])  # out of reach: gravity decides


def test_influence_distance_is_respected():
    parting = np.array([[0.0, 0.0, 0.0]])
    g = record([line([120, 0, 0], [120, 50, 0])])
    out, _ = orient_guides(g, G, DirectionParams(method="paper", parting_influence=110.0), parting_points=parting)
    assert not out.get("byParting")[0]
    out, _ = orient_guides(g, G, DirectionParams(method="paper", parting_influence=130.0), parting_points=parting)
    assert out.get("byParting")[0] and out.curves[0][0][1] == 0  # rooted at the end nearest the part


def test_rising_reverses_and_ignores_the_parting():
    parting = np.array([[0.0, 50.0, 0.0]])
    out, _ = orient_guides(record([line([0, 50, 0], [0, 0, 0])]), G, DirectionParams(method="paper", flow="rising"),
                           parting_points=parting)
    assert out.curves[0][0][1] == 0 and not out.get("byParting").any()


def test_flow_without_a_scalp_is_the_papers_rule():
    guides = record([line([0, 0, 0], [0, 50, 0]), line([5, 80, 0], [5, 10, 0])])
    a, _ = orient_guides(guides, G, DirectionParams(method="flow"))
    b, _ = orient_guides(guides, G, PAPER)
    for x, y in zip(a.curves, b.curves):
        np.testing.assert_array_equal(x, y)


# ------------------------------------------------------------------ the flow rule
R = 90.0


def to_sphere(q):
    """Distance (mm) to a sphere "scalp" of radius R about the origin."""
    return np.abs(np.linalg.norm(np.atleast_2d(q), axis=1) - R)


def test_flow_roots_hair_rising_to_a_tie_at_the_scalp():
    # a strand pulled up from the nape (on the scalp) to a tie 40 mm off the head, 30 mm higher:
    # gravity says root at the top, the scalp says root at the nape
    nape = np.array([0.0, -40.0, -np.sqrt(R ** 2 - 40.0 ** 2)])
    tie = np.array([0.0, -10.0, -R - 40.0])
    guides = record([line(tie, nape)])
    paper, _ = orient_guides(guides, G, PAPER)
    np.testing.assert_allclose(paper.curves[0][0], tie)
    flow, summary = orient_guides(guides, G, DirectionParams(method="flow"), scalp_distance=to_sphere)
    np.testing.assert_allclose(flow.curves[0][0], nape)
    assert summary["method"] == "flow" and summary["reversed"] == 1
    # rising hair reverses every hint: the root is then where the scalp is far
    rising, _ = orient_guides(guides, G, DirectionParams(method="flow", flow="rising"), scalp_distance=to_sphere)
    np.testing.assert_allclose(rising.curves[0][0], tie)


def test_flow_reach_outweighs_the_scalp_and_gravity():
    # a strand lying on the head, its two ends as near the scalp; the reach potential rises
    # towards +x (where the hair gathers far from the scalp): the tip is at +x
    guides = record([line([40, 10, 0], [-40, 30, 0])])   # first end lower
    zero = lambda q: np.zeros(len(np.atleast_2d(q)))  # noqa: E731
    reach = lambda q: np.atleast_2d(q)[:, 0] / 10.0  # noqa: E731
    no_reach, _ = orient_guides(guides, G, DirectionParams(method="flow"), scalp_distance=zero)
    np.testing.assert_allclose(no_reach.curves[0][0], [-40, 30, 0])  # gravity alone: the high end
    out, _ = orient_guides(guides, G, DirectionParams(method="flow"), scalp_distance=zero, reach=reach)
    np.testing.assert_allclose(out.curves[0][0], [-40, 30, 0])
    out, _ = orient_guides(guides, G, DirectionParams(method="flow"), scalp_distance=zero,
                           reach=lambda q: -reach(q))
    np.testing.assert_allclose(out.curves[0][0], [40, 10, 0])  # tip towards -x: the low end is the root


def test_flow_parting_roots_at_the_end_nearest_the_part():
    parting = np.array([[0.0, 100.0, z] for z in np.linspace(-50, 50, 21)])
    # both ends equally far from the scalp; the end nearer the part (41 mm, the other 81 mm)
    # is the lower one (hair combed up and over): the parting outweighs gravity
    guides = record([line([80, 90, 0], [10, 60, 0])])
    zero = lambda q: np.zeros(len(np.atleast_2d(q)))  # noqa: E731
    alone, _ = orient_guides(guides, G, DirectionParams(method="flow"), scalp_distance=zero)
    np.testing.assert_allclose(alone.curves[0][0], [80, 90, 0])  # gravity alone: the high end
    out, summary = orient_guides(guides, G, DirectionParams(method="flow"), scalp_distance=zero,
                                 parting_points=parting)
    np.testing.assert_allclose(out.curves[0][0], [10, 60, 0])
    assert summary["rooted_by_parting"] == 1 and out.get("byParting").tolist() == [1]
    # out of the parting's influence, gravity decides again
    far, summary = orient_guides(guides, G, DirectionParams(method="flow", parting_influence=30.0),
                                 scalp_distance=zero, parting_points=parting)
    np.testing.assert_allclose(far.curves[0][0], [80, 90, 0])
    assert summary["rooted_by_parting"] == 0


def test_flow_parting_is_as_clear_for_a_short_piece_running_away_from_it():
    # a 15 mm piece beside the part (4 mm from it, its other end 19 mm): the scalp and the
    # reach both lean weakly towards rooting it at its far end (-0.5 and -1.17); the parting's
    # evidence is weighed by how far the ends' distances differ against half the piece's
    # chord, so it roots the piece at the part (against 30 mm, 0.5 of the parting's weight,
    # it lost to them)
    parting = np.array([[0.0, 100.0, z] for z in np.linspace(-50, 50, 21)])
    scalp = lambda q: 30.0 - np.atleast_2d(q)[:, 0] * (10.0 / 15.0)  # noqa: E731
    reach = lambda q: -np.atleast_2d(q)[:, 0] * (0.6 / 15.0)  # noqa: E731
    flow = DirectionParams(method="flow")
    short = record([line([4, 100, 0], [19, 100, 0])])
    out, summary = orient_guides(short, G, flow, scalp_distance=scalp, reach=reach, parting_points=parting)
    np.testing.assert_allclose(out.curves[0][0], [4, 100, 0])
    assert summary["rooted_by_parting"] == 1
    alone, _ = orient_guides(short, G, flow, scalp_distance=scalp, reach=reach)
    np.testing.assert_allclose(alone.curves[0][0], [19, 100, 0])  # the weak hints alone
    # along the part (both ends 4 mm from it) the parting says nothing
    along = record([line([4, 100, -10], [4, 100, 10])])
    out, _ = orient_guides(along, G, flow, scalp_distance=lambda q: np.atleast_2d(q)[:, 2] + 50.0,
                           parting_points=parting)
    np.testing.assert_allclose(out.curves[0][0], [4, 100, -10])  # nearer the scalp: the root


@pytest.mark.parametrize("with_neighbours", [False, True])
def test_flow_neighbours_side_by_side_agree(with_neighbours):
    # horizontal strands along x (gravity says nothing); the scalp is near x = 0 for the first
    # four (clear evidence: root at x = 0), while the last one's weak evidence points the other
    # way. Alone it is reversed; beside the others (5 mm apart) it agrees with them.
    zs = [0.0, 5.0, 10.0, 15.0, 20.0] if with_neighbours else [20.0]

    def scalp(q):
        q = np.atleast_2d(q)
        return np.where(q[:, 2] < 17.5, q[:, 0], 0.1 * (60.0 - q[:, 0]))
    guides = record([line([0, 0, z], [60, 0, z], n=31) for z in zs])
    out, summary = orient_guides(guides, G, DirectionParams(method="flow"), scalp_distance=scalp)
    last = out.curves[-1]
    if with_neighbours:
        assert all(c[0][0] == 0.0 for c in out.curves)
        assert summary["overruled_evidence"] == 1
    else:
        assert last[0][0] == 60.0 and summary["overruled_evidence"] == 0


def test_two_neighbours_on_weak_opposite_evidence_settle_together():
    # two strands side by side along x, 5 mm apart, each with weak evidence from the scalp and
    # the two opposed (+0.35: root at x = 0; -0.3: root at x = 60), coupled more strongly than
    # either: updated both at once, each took the other's orientation at every step and they
    # ended opposed. The orientation that raises the energy most is the weaker one following
    # the surer: both rooted at x = 0, a state no single flip improves.
    from usdhair.stages.direction import AGREEMENT, neighbour_graph

    def scalp(q):
        q = np.atleast_2d(q)
        return np.where(q[:, 2] < 2.5, 0.35 * 20.0 / 60.0 * q[:, 0], 0.1 * (60.0 - q[:, 0]))
    guides = record([line([0, 0, z], [60, 0, z], n=31) for z in (0.0, 5.0)])
    out, summary = orient_guides(guides, G, DirectionParams(method="flow"), scalp_distance=scalp)
    assert [c[0][0] for c in out.curves] == [0.0, 0.0]
    assert summary["overruled_evidence"] == 1 and summary["reversed"] == 0
    score = np.array([0.35, -0.3])
    W = neighbour_graph(guides).toarray()
    assert W[0, 1] * AGREEMENT > 0.35  # the coupling outweighs either guide's evidence
    x = np.ones(2)
    field = score + AGREEMENT * W @ x
    assert np.all(x * field > 0)  # no single flip raises the energy


@pytest.mark.parametrize("seed", [*range(20), 27, 123])
def test_agreement_ends_at_a_state_no_single_flip_improves(seed):
    # a row of strands 4 mm apart with random weak evidence and two strong opposed ones: the
    # orientations found are a local maximum of score·x + (λ/2) xᵀWx, and never lower than
    # the evidence alone (updated all at once, seeds 14, 16 and 19 ended off one)
    from usdhair.stages.direction import AGREEMENT, _agree, neighbour_graph

    rng = np.random.default_rng(seed)
    guides = record([line([0, 0, 4.0 * k], [60, 0, 4.0 * k], n=31) for k in range(12)])
    score = rng.uniform(-0.6, 0.6, 12)
    score[[2, 9]] = [2.5, -2.5]
    x = np.where(_agree(guides, score), 1.0, -1.0)
    W = neighbour_graph(guides).toarray()
    field = score + AGREEMENT * W @ x
    assert np.all(x * field >= 0)

    def energy(v):
        return score @ v + 0.5 * AGREEMENT * v @ W @ v
    assert energy(x) >= energy(np.where(score >= 0, 1.0, -1.0))
    # never below where updating every guide at once settles, when it does (single flips from
    # the evidence alone end lower on seeds 27 and 123: 25.4 against 31.0, 23.0 against 29.6)
    y = np.where(score >= 0, 1.0, -1.0)
    for _ in range(30):
        new = np.where(score + AGREEMENT * W @ y >= 0, 1.0, -1.0)
        if np.array_equal(new, y):
            assert energy(x) >= energy(y) - 1e-9
            break
        y = new


def test_empty_input():
    out, summary = orient_guides(Guides(), G, DirectionParams())
    assert len(out) == 0 and summary["reversed"] == 0


def _tail():
    """Hair lying on a flat head (y = 0 is the scalp, up is +y) 5 mm up, and a tail hung from
    a tie 60 mm out from the head: it leans back towards the head as it falls, so its tip is
    nearer the scalp than its top (1 mm samples)."""
    xs, zs = np.meshgrid(np.arange(-60.0, 60.5), np.arange(-60.0, 60.5))
    lying = np.stack([xs.ravel(), np.full(xs.size, 5.0), zs.ravel()], axis=1)
    t, b = np.meshgrid(np.linspace(0.0, 1.0, 120), np.linspace(0.0, 2 * np.pi, 40, endpoint=False))
    axis = np.stack([np.zeros(t.size), 60.0 - 20.0 * t.ravel(), -100.0 * t.ravel()], axis=1)
    tail = axis + 8.0 * np.stack([np.cos(b.ravel()), np.sin(b.ravel()), np.zeros(t.size)], axis=1)
    return np.concatenate([lying, tail])


def test_a_hanging_tail_is_rooted_at_its_top():
    # the tail's top is farther from the scalp than its tip (the reach and the scalp say the
    # top is the tip); off the head at both ends, the guide hangs: the top is its root
    from usdhair.stages.direction import sculpt_reach

    pts = _tail()
    scalp_distance = lambda q: np.abs(np.atleast_2d(q)[:, 1])  # noqa: E731
    reach = sculpt_reach(pts, scalp_distance)
    top, tip = np.array([0.0, 68.0, -5.0]), np.array([0.0, 48.0, -95.0])
    assert reach.off_head(np.array([top, tip])).all()
    assert not reach.off_head(np.array([[10.0, 5.0, 10.0]])).any()
    assert reach(top[None])[0] > reach(tip[None])[0]            # the potential alone misleads
    guides = record([line(tip, top), line(top, tip)])
    out, _ = orient_guides(guides, G, DirectionParams(method="flow"), scalp_distance=scalp_distance, reach=reach)
    for c in out.curves:
        np.testing.assert_allclose(c[0], top)
    # without the off-head test (a bare potential), the same evidence roots it at the tip
    bare, _ = orient_guides(guides, G, DirectionParams(method="flow"), scalp_distance=scalp_distance,
                            reach=lambda q: reach(q))
    for c in bare.curves:
        np.testing.assert_allclose(c[0], tip)



def _pulled_back(hem: bool, *, fall: float = 0.0, nape: float = -80.0):
    """The back of a head (the scalp is z = 0, up is +y) with hair lying 5 mm out down to
    y = ``nape``, pulled to a tie at the origin: a column 8 mm round out to z = 50 and a tail
    hanging from it to y = -120, its axis falling back ``fall`` mm towards the head by its end
    (a parabola); optionally a thick hem 20 mm out along the nape's hairline (1 mm samples)."""
    xs, ys = np.meshgrid(np.arange(-60.0, 60.5), np.arange(nape, 60.5))
    parts = [np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, 5.0)], axis=1)]
    b = np.linspace(0.0, 2 * np.pi, 50, endpoint=False)
    z, bb = np.meshgrid(np.arange(5.0, 50.5), b)
    parts.append(np.stack([8 * np.cos(bb.ravel()), 8 * np.sin(bb.ravel()), z.ravel()], axis=1))
    y, bb = np.meshgrid(np.arange(-120.0, 0.5), b)
    axis_z = 50.0 - fall * (y.ravel() / -120.0) ** 2
    parts.append(np.stack([8 * np.cos(bb.ravel()), y.ravel(), axis_z + 8 * np.sin(bb.ravel())], axis=1))
    if hem:
        hx, hy = np.meshgrid(np.arange(-60.0, 60.5), np.arange(-80.0, -71.5))
        parts.append(np.stack([hx.ravel(), hy.ravel(), np.full(hx.size, 20.0)], axis=1))
    return np.concatenate(parts)


@pytest.mark.parametrize("hem", [False, True])
def test_hair_pulled_back_to_a_tie_is_rooted_away_from_it(hem):
    # hair from the nape's hairline rises to the tie, from the top comes down to it: the
    # root is the end away from the tie either way, whatever gravity says; the tail itself
    # still hangs from its top. Before, the nape's guides were rooted at their top (the
    # higher end), and a thick hem there made its end look like a hanging hem's tips.
    from usdhair.stages.direction import sculpt_reach

    pts = _pulled_back(hem)
    scalp_distance = lambda q: np.abs(np.atleast_2d(q)[:, 2])  # noqa: E731
    reach = sculpt_reach(pts, scalp_distance)
    nape_root, nape_tip = np.array([20.0, -70.0, 5.0]), np.array([20.0, -12.0, 5.0])
    top_root, top_tip = np.array([-20.0, 55.0, 5.0]), np.array([-20.0, 12.0, 5.0])
    tail_top, tail_tip = np.array([0.0, -10.0, 58.0]), np.array([0.0, -110.0, 58.0])
    guides = record([line(nape_tip, nape_root), line(top_root, top_tip), line(tail_tip, tail_top)])
    out, _ = orient_guides(guides, G, DirectionParams(method="flow"), scalp_distance=scalp_distance, reach=reach)
    np.testing.assert_allclose(out.curves[0][0], nape_root)
    np.testing.assert_allclose(out.curves[1][0], top_root)
    np.testing.assert_allclose(out.curves[2][0], tail_top)
    # where the tail leaves the lying hair: round the tie's column
    assert reach.attachment_distance(nape_tip[None])[0] < 40.0


def test_a_tail_hanging_down_to_the_nape_is_rooted_at_its_top_and_hair_rising_to_a_bun_is_not():
    """The back of a head (scalp z = 0, up +y) with hair lying 5 mm out, and a tail hung from a
    tie column 50 mm out that falls back towards the head, its end's side 8 mm from the lying
    hair at the nape. A guide down the tail stands off the head over most of its length and runs
    within 37° of straight down: it hangs, and its top is its root, though its end lies as
    near the head as the lying hair does (the reach alone roots it there, as before). A guide
    rising from the lying hair up a bun's flank at a slant (61° from straight down), off the
    head over most of its length too, keeps the reach: its lying end is its root."""
    from usdhair.stages.direction import HANG_SHARE, sculpt_reach

    # the tail's axis falls back to z = 12 by its end; a bun's flank beside the tie: a sheet
    # rising from the lying hair to 50 mm out at a slant
    u, v = np.meshgrid(np.arange(15.0, 40.5), np.linspace(0.0, 1.0, 52))
    flank = np.stack([u.ravel(), -40.0 + 25.0 * v.ravel(), 5.0 + 45.0 * v.ravel()], axis=1)
    pts = np.concatenate([_pulled_back(False, fall=38.0, nape=-140.0), flank])
    scalp_distance = lambda q: np.abs(np.atleast_2d(q)[:, 2])  # noqa: E731
    reach = sculpt_reach(pts, scalp_distance)
    yy = np.linspace(-118.0, -4.0, 58)
    down_tail = np.stack([np.full_like(yy, 8.0), yy, 50.0 - 38.0 * (yy / -120.0) ** 2], axis=1)  # its side, tip first
    top, tip = down_tail[-1], down_tail[0]
    assert not reach.off_head(tip[None])[0] and reach.off_head(top[None])[0]
    assert np.mean(reach.off_head(down_tail)) >= HANG_SHARE
    rising = line(np.array([25.0, -40.0, 5.0]), np.array([25.0, -15.0, 50.0]), 26)           # root first
    assert np.mean(reach.off_head(rising)) >= HANG_SHARE
    guides = record([down_tail, rising[::-1].copy()])
    out, _ = orient_guides(guides, G, DirectionParams(method="flow"), scalp_distance=scalp_distance, reach=reach)
    np.testing.assert_allclose(out.curves[0][0], top)
    np.testing.assert_allclose(out.curves[1][0], rising[0])


def test_a_bump_of_the_hem_beside_the_nape_does_not_turn_the_hair_rising_to_the_tie():
    """Hair pulled back to a tie, with a wall of hem along part of the nape's hairline rising
    to 36 mm off the scalp: its top 6 mm stand beyond :data:`TAIL` (hanging, by the distance to
    the scalp) over about 120 mm². The area hanging in all holds hair the lying hair flows into;
    this piece of it does not (:data:`PIECE_AREA`): the nape's hair still rises to the tie, and
    is rooted at the hairline. Before, the bump's edge, 8 mm from the nape guide's root, took
    the hanging hair's part and rooted the guide at the tie."""
    from usdhair.stages.direction import PIECE_AREA, TAIL, sculpt_reach

    wx, wz = np.meshgrid(np.arange(10.0, 30.5), np.arange(5.0, 36.5))
    wall = np.stack([wx.ravel(), np.full(wx.size, -81.0), wz.ravel()], axis=1)
    pts = np.concatenate([_pulled_back(False), wall])
    scalp_distance = lambda q: np.abs(np.atleast_2d(q)[:, 2])  # noqa: E731
    reach = sculpt_reach(pts, scalp_distance)
    bump = wall[wall[:, 2] > 33.0]
    assert reach.hangs(bump).all() and not reach.held(bump).any()
    assert 0 < (reach.excess > TAIL).sum() * 9.0 and reach.held(np.array([[0.0, -60.0, 58.0]]))[0]
    piece = (reach.excess > TAIL) & (np.abs(reach.samples[:, 1] + 81.0) < 1.0)
    assert 0 < piece.sum() * 9.0 < PIECE_AREA
    nape_root, nape_tip = np.array([20.0, -73.0, 5.0]), np.array([20.0, -12.0, 5.0])
    guides = record([line(nape_tip, nape_root)])
    out, _ = orient_guides(guides, G, DirectionParams(method="flow"), scalp_distance=scalp_distance, reach=reach)
    np.testing.assert_allclose(out.curves[0][0], nape_root)


def test_the_reach_potential_is_the_maximum_over_every_far_sample_bit_for_bit():
    """At each point, the max over the samples more than 1 mm farther from the scalp than the
    lying hair, within 4 REACH_RADIUS, of e(s) exp(-|q - s| / REACH_RADIUS), each term taken
    as written (the distance from the components): the screen passes over none that could be
    the maximum, at a head's coordinates, at a sample itself and beyond the cut."""
    from usdhair.stages.direction import REACH_RADIUS, SculptReach

    rng = np.random.default_rng(11)
    samples = rng.uniform(-120.0, 120.0, (3000, 3)) + np.array([0.0, 1650.0, 20.0])
    excess = np.where(rng.random(3000) < 0.5, rng.exponential(15.0, 3000), 0.0)
    reach = SculptReach(samples, excess)
    far = excess > 1.0
    q = np.concatenate([samples[rng.choice(3000, 200)] + rng.normal(0.0, 4.0, (200, 3)),
                        samples[far][:20], samples[far][:5] + 1e-7,
                        rng.uniform(-600.0, 600.0, (40, 3)) + np.array([0.0, 1650.0, 20.0])])
    d = np.sqrt(((samples[far][None, :, :] - q[:, None, :]) ** 2).sum(axis=2))
    oracle = np.max(np.where(d <= 4.0 * REACH_RADIUS, excess[far][None, :] * np.exp(-d / REACH_RADIUS), 0.0),
                    axis=1)
    got = reach(q)
    assert (oracle == 0).sum() >= 5 and (oracle > 0).sum() >= 200       # some points beyond every cut
    np.testing.assert_array_equal(got, oracle)
    # and on a stage placed 1,000 km away (the screen works about the samples' centre)
    far_off = np.array([1.0e9, -3.0e8, 5.0e8])
    d = np.sqrt((((samples[far] + far_off)[None, :, :] - (q + far_off)[:, None, :]) ** 2).sum(axis=2))
    oracle = np.max(np.where(d <= 4.0 * REACH_RADIUS, excess[far][None, :] * np.exp(-d / REACH_RADIUS), 0.0),
                    axis=1)
    np.testing.assert_array_equal(SculptReach(samples + far_off, excess)(q + far_off), oracle)


def test_a_stray_lock_off_the_head_orients_nothing():
    # 150 mm² of hair hanging is a lock, not where the lying hair flows (TAIL_AREA)
    from usdhair.stages.direction import TAIL_AREA, sculpt_reach

    xs, ys = np.meshgrid(np.arange(-60.0, 60.5), np.arange(-80.0, 60.5))
    lying = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, 5.0)], axis=1)
    lock = np.stack([np.zeros(30), np.full(30, -40.0), np.linspace(35.0, 64.0, 30)], axis=1)
    reach = sculpt_reach(np.concatenate([lying, lock]), lambda q: np.abs(np.atleast_2d(q)[:, 2]))
    assert reach.hangs(lock).any() and reach.hangs(lock).sum() * 9.0 < TAIL_AREA
    assert reach.attachment_distance(lying[:3]) is None
    tied = sculpt_reach(_pulled_back(False), lambda q: np.abs(np.atleast_2d(q)[:, 2]))
    assert tied.attachment_distance(lying[:3]) is not None
