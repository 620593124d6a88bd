"""§3.5 connection: circles connect, crossings do not, direction is respected; the ``flow``
test (the default, beyond the paper) on lines, offsets, angles and the flow's direction."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from usdhair.curves import resample
from usdhair.errors import ParamError
from usdhair.guides import Guides
from usdhair.params import ConnectionParams
from usdhair.stages.connection import circle_fit_rms, connect_guides, graft_roots
from usdhair.stages.flowfield import SculptLines

CIRCLE = ConnectionParams(method="circle")
FLOW = ConnectionParams(method="flow")


def arc(a0, a1, r=80.0, centre=(0.0, 0.0, 0.0)):
    a = np.linspace(a0, a1, 200)
    return resample(np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)], 1) + centre, 2.0)


def line(a, b):
    return resample(np.array([a, b], dtype=float), 2.0)


def connect(curves, params, **kw):
    """The stage on curves whose ``group`` attribute is their input index (to follow them)."""
    guides = Guides.make(list(curves), "shortest", group=np.arange(len(curves)))
    out, summary = connect_guides(guides, params, segment_length=2.0, order=6, smoothing=0.5, **kw)
    return out, summary


def test_circle_fit_is_exact_on_a_circle_and_a_line():
    a = np.linspace(0, 1, 20)
    pts = np.stack([30 * np.cos(a), 30 * np.sin(a), np.zeros(20)], 1)
    assert circle_fit_rms(pts) < 1e-9
    assert circle_fit_rms(np.stack([a * 40, 2 * a, 3 * a], 1)) < 1e-9
    # a point 1 mm off the circle gives an RMS of about 1/sqrt(20) (the fit shares the error)
    off = pts.copy()
    off[10] *= 31.0 / 30.0
    assert 0.05 < circle_fit_rms(off) < 1.0 / np.sqrt(20) + 1e-9


@pytest.mark.parametrize("params", [CIRCLE, FLOW], ids=["circle", "flow"])
def test_two_arcs_of_one_circle_connect(params):
    first, second = arc(np.pi / 2, np.pi / 4), arc(np.pi / 4 - 0.15, 0.0)  # a 12 mm gap
    before = [first.copy(), second.copy()]
    out, summary = connect([first, second], params)
    assert summary["connections"] == 1 and len(out) == 1
    (joined,) = out.curves
    np.testing.assert_allclose(joined[0], first[0], atol=0.5)
    np.testing.assert_allclose(joined[-1], second[-1], atol=0.5)
    r = np.linalg.norm(joined[:, :2], axis=1)
    assert np.max(np.abs(r - 80.0)) < 0.5  # the refitted guide follows the circle over the gap
    seg = np.linalg.norm(np.diff(joined, axis=0), axis=1)
    assert seg.max() <= 2.0 + 1e-9
    assert out.get("connected").tolist() == [1]
    assert out.get("group").tolist() == [0]  # the chain keeps its first member's attributes
    np.testing.assert_array_equal(first, before[0])  # inputs untouched
    np.testing.assert_array_equal(second, before[1])


@pytest.mark.parametrize("params", [CIRCLE, FLOW], ids=["circle", "flow"])
def test_crossing_lines_do_not_connect(params):
    a = line([0, 0, 0], [40, 0, 0])
    b = line([45, -20, 0], [45, 20, 0])
    out, summary = connect([a, b], params)
    assert summary["connections"] == 0 and len(out) == 2
    assert out.get("connected").tolist() == [0, 0]
    np.testing.assert_array_equal(out.curves[0], a)  # unconnected guides are passed through
    np.testing.assert_array_equal(out.curves[1], b)


@pytest.mark.parametrize("params", [CIRCLE, FLOW], ids=["circle", "flow"])
def test_tip_joins_root_only(params):
    first, second = arc(np.pi / 2, np.pi / 4), arc(np.pi / 4 - 0.15, 0.0)
    # second reversed: its root is now far away, its tip meets first's tip
    _, summary = connect([first, second[::-1]], params)
    assert summary["connections"] == 0
    # and the other way round: second's tip 12 mm before first's root (first reversed)
    _, summary = connect([first[::-1], second], params)
    assert summary["connections"] == 0


@pytest.mark.parametrize("params", [CIRCLE, FLOW], ids=["circle", "flow"])
def test_greedy_order_and_no_double_use(params):
    first = arc(np.pi / 2, np.pi / 4)
    good = arc(np.pi / 4 - 0.1, 0.0)
    worse = arc(np.pi / 4 - 0.1, 0.0, r=81.0)
    out, summary = connect([first, good, worse], params)
    assert summary["connections"] == 1 and summary["candidates"] >= 2
    assert out.get("group").tolist() == [0, 2] and out.get("connected").tolist() == [1, 0]
    np.testing.assert_allclose(out.curves[0][-1], good[-1], atol=0.5)  # it took the better one
    np.testing.assert_array_equal(out.curves[1], worse)


@pytest.mark.parametrize("params", [CIRCLE, FLOW], ids=["circle", "flow"])
def test_a_closed_chain_never_loops(params):
    # a whole circle in four arcs with 7 mm gaps: every tip may join the next root, but the
    # fourth link would close a loop
    step = np.pi / 2
    arcs = [arc(k * step + 0.045, (k + 1) * step - 0.045) for k in range(4)]
    out, summary = connect(arcs, params)
    assert summary["candidates"] == 4
    assert summary["connections"] == 3 and len(out) == 1 and out.get("connected").tolist() == [1]
    r = np.linalg.norm(out.curves[0][:, :2], axis=1)
    assert np.max(np.abs(r - 80.0)) < 0.5


@pytest.mark.parametrize("n", [0, 1])
@pytest.mark.parametrize("params", [CIRCLE, FLOW], ids=["circle", "flow"])
def test_trivial_inputs(n, params):
    out, summary = connect([arc(0, 1)] * n, params)
    assert summary["connections"] == 0 and len(out) == n


def test_flow_joins_a_straight_continuation_and_respects_the_reach():
    a = line([0, 0, 0], [40, 0, 0])
    b = line([60, 0, 0], [100, 0, 0])  # a 20 mm gap straight ahead
    out, summary = connect([a, b], FLOW)
    assert summary["connections"] == 1
    (joined,) = out.curves
    np.testing.assert_allclose(joined[[0, -1]], [[0, 0, 0], [100, 0, 0]], atol=0.5)
    assert np.abs(joined[:, 1:]).max() < 0.5
    _, summary = connect([a, b], ConnectionParams(method="flow", max_end_distance=15.0))
    assert summary["connections"] == 0


def test_flow_limits_the_sideways_offset():
    a = line([0, 0, 0], [40, 0, 0])
    b = line([50, 5, 0], [90, 5, 0])  # parallel, 10 mm on and 5 mm to the side
    # the gap turns atan(5/10) = 27° from the tangents (under 30°) but is 5 mm to the side of
    # the tip's line: more than max_offset + 10 % of the gap (2.5 + 1.1 mm)
    assert connect([a, b], FLOW)[1]["connections"] == 0
    assert connect([a, b], ConnectionParams(method="flow", max_offset=4.0))[1]["connections"] == 1


def test_flow_limits_the_angle_between_the_ends():
    a = line([0, 0, 0], [40, 0, 0])
    for turn, joins in ((40.0, 1), (55.0, 1), (65.0, 0)):      # after a 4 mm gap (the default 60°)
        t = np.radians(turn)
        b = line([44, 0, 0], [44 + 40 * np.cos(t), 40 * np.sin(t), 0])
        assert connect([a, b], FLOW)[1]["connections"] == joins
    t = np.radians(40.0)
    b = line([44, 0, 0], [44 + 40 * np.cos(t), 40 * np.sin(t), 0])
    assert connect([a, b], ConnectionParams(method="flow", max_angle=30.0))[1]["connections"] == 0
    assert connect([a, b], ConnectionParams(method="flow", max_angle=45.0))[1]["connections"] == 1


def test_a_chain_the_flow_test_joins_keeps_its_pieces_points():
    # a groove that turns 50° where its trace broke: the joined guide runs through both pieces
    # and the 2 mm gap between them, corner and all (one spline through the chain rounded the
    # corner off its groove); the paper's circle test still refits
    a = line([0, 0, 0], [40, 0, 0])
    t = np.radians(50.0)
    b = line([42, 0, 0], [42 + 40 * np.cos(t), 40 * np.sin(t), 0])
    out, summary = connect([a, b], FLOW)
    assert summary["connections"] == 1
    (joined,) = out.curves
    path = resample(np.concatenate([a, b]), 0.01)
    off = cKDTree(path).query(joined)[0]
    assert off.max() < 0.02
    np.testing.assert_allclose(joined[[0, -1]], [a[0], b[-1]], atol=1e-9)
    steps = np.linalg.norm(np.diff(joined, axis=0), axis=1)
    assert steps.max() <= 2.0 + 1e-9 and steps[:-1].min() > 1.5     # resampled at 2 mm
    from usdhair.curves import fit_spline
    fit = fit_spline(np.concatenate([a, b]), order=6, smoothing=0.5).to_polyline(2.0)
    assert cKDTree(path).query(fit)[0].max() > 0.3                 # what the refit did
    out, _ = connect([a, b], ConnectionParams(method="circle", max_rms=100.0))
    assert cKDTree(path).query(out.curves[0])[0].max() > 0.3


def test_flow_direction_must_agree_with_the_ends():
    a = line([0, 0, 0], [40, 0, 0])
    b = line([50, 0, 0], [90, 0, 0])

    def along(q):
        return np.tile([-1.0, 0.0, 0.0], (len(q), 1))  # a line field: its sign does not matter

    def across(q):
        return np.tile([0.0, 1.0, 0.0], (len(q), 1))
    assert connect([a, b], FLOW, flow_direction=along)[1]["connections"] == 1
    assert connect([a, b], FLOW, flow_direction=across)[1]["connections"] == 0
    # the paper's circle test ignores the flow
    assert connect([a, b], CIRCLE, flow_direction=across)[1]["connections"] == 1


# --------------------------------------------------------------------------- grafting
def _height(p):
    """Distance to a flat scalp, the plane z = 0."""
    return np.abs(np.atleast_2d(p)[:, 2])


def _line(a, b, step=0.5):
    return resample(np.array([a, b], dtype=np.float64), step)


def _graft(curves, **kw):
    params = ConnectionParams(**kw)
    return graft_roots(Guides.make(curves, "groove"), params, scalp_distance=_height, segment_length=0.5)


def test_a_root_beside_another_guide_is_carried_back_along_it_to_its_root():
    trunk = _line([0, 0, 0], [0, 0, 60])                     # rooted on the scalp
    branch = _line([2, 0, 30], [12, 0, 70])                  # rooted mid-air beside it, heading up
    out, res = _graft([trunk, branch])
    assert res == {"grafted": 1, "walked": 0}
    np.testing.assert_array_equal(out.curves[0], trunk)     # the other guide is left as it was
    g = out.curves[1]
    np.testing.assert_allclose(g[0], trunk[0])               # its root is now the trunk's
    np.testing.assert_allclose(g[-1], branch[-1])            # its tip is its own
    # it runs along the trunk to the junction (the trunk's point nearest its old root), across
    # to its old root, then along itself: on that polyline, and all along it
    _assert_along(g, [[0, 0, 0], [0, 0, 30], [2, 0, 30], [12, 0, 70]])
    assert out.get("connected").tolist() == [0, 1]


def _assert_along(g, corners):
    """``g`` lies on the polyline through ``corners`` and all along it, resampled every 0.5 mm."""
    path = resample(np.array(corners, dtype=np.float64), 0.01)
    d_out, _ = cKDTree(path).query(g)
    d_back, _ = cKDTree(g).query(path)
    assert d_out.max() < 0.01 and d_back.max() < 0.26
    assert np.linalg.norm(np.diff(g, axis=0), axis=1).max() <= 0.5 + 1e-9


def test_the_graft_angle_bounds_how_far_a_root_may_turn_from_the_guide_it_joins():
    # a branch leaving the trunk at 45°: grafted within 60°, not within 30°; the angle is the
    # graft's own, not the joins' ``max_angle``
    trunk = _line([0, 0, 0], [0, 0, 60])
    branch = _line([2, 0, 30], [42, 0, 70])
    assert _graft([trunk, branch], graft_angle=30.0)[1] == {"grafted": 0, "walked": 0}
    assert _graft([trunk, branch], graft_angle=60.0, graft_line_angle=60.0, max_angle=10.0)[1] == {"grafted": 1, "walked": 0}
    assert _graft([trunk, branch], graft_angle=40.0, graft_line_angle=90.0, max_angle=90.0)[1] == {"grafted": 0, "walked": 0}
    for key in ("graft_angle", "graft_line_angle"):
        for bad in (0.0, -5.0, 181.0):
            with pytest.raises(ParamError, match=f"connection.{key}"):
                ConnectionParams(**{key: bad})


def _lines_along(direction, strength=0.05):
    """The sculpt's strand lines on a grid round the junction, all along ``direction``."""
    g = np.stack(np.meshgrid(np.arange(-10.0, 11.0), [0.0], np.arange(20.0, 41.0), indexing="ij"), -1).reshape(-1, 3)
    d = np.tile(np.asarray(direction, dtype=np.float64) / np.linalg.norm(direction), (len(g), 1))
    return SculptLines(g, d, np.full(len(g), strength))


def test_a_graft_wider_than_the_line_angle_needs_the_sculpt_to_show_the_other_guide_there():
    # the 45° branch of the test above, graft_angle 60°, graft_line_angle 30°: grafted only where
    # the sculpt shows a line within 30° of the trunk at the junction (an unsigned line: either
    # way along it), not across it, not too faint to be shown, not without lines
    trunk = _line([0, 0, 0], [0, 0, 60])
    branch = _line([2, 0, 30], [42, 0, 70])
    params = ConnectionParams(graft_angle=60.0, graft_line_angle=30.0)

    def grafted(lines):
        return graft_roots(Guides.make([trunk, branch], "groove"), params, scalp_distance=_height,
                           segment_length=0.5, lines=lines)[1]["grafted"]
    assert grafted(_lines_along([0, 0, 1])) == 1
    assert grafted(_lines_along([0, 0, -1])) == 1
    assert grafted(_lines_along([np.sin(np.radians(25)), 0, np.cos(np.radians(25))])) == 1
    assert grafted(_lines_along([np.sin(np.radians(35)), 0, np.cos(np.radians(35))])) == 0
    assert grafted(_lines_along([1, 0, 0])) == 0
    assert grafted(_lines_along([0, 0, 1], strength=0.01)) == 0
    assert grafted(None) == 0
    # within graft_line_angle no line is asked for: a branch 20° off the trunk
    near = _line([2, 0, 30], [2 + 40 * np.tan(np.radians(20)), 0, 70])
    assert graft_roots(Guides.make([trunk, near], "groove"), params, scalp_distance=_height,
                       segment_length=0.5, lines=None)[1]["grafted"] == 1


@pytest.mark.parametrize("case", ["opposite", "on the scalp", "too far", "off", "at the tip"])
def test_a_root_is_not_grafted_where_it_does_not_continue_the_other_guide(case):
    trunk = _line([0, 0, 0], [0, 0, 60])
    branch, kw = {
        "opposite": (_line([2, 0, 30], [12, 0, 0.5]), {}),    # heading down, against the trunk
        "on the scalp": (_line([2, 0, 1.0], [12, 0, 60]), {}),  # rooted where hair grows already
        "too far": (_line([3.5, 0, 30], [12, 0, 70]), {}),
        "off": (_line([2, 0, 30], [12, 0, 70]), {"graft_distance": 0.0}),
        # beside the trunk's tip: a join's, not a graft's (a walk back, below, takes it)
        "at the tip": (_line([1, 0, 61], [12, 0, 90]), {"graft_walk": 0.0}),
    }[case]
    out, res = _graft([trunk, branch], **kw)
    assert res == {"grafted": 0, "walked": 0}
    for a, b in zip(out.curves, [trunk, branch]):
        np.testing.assert_array_equal(a, b)


def test_a_fragment_walks_back_against_the_flow_to_the_tip_of_its_strand_and_is_grafted_there():
    # a groove's fragment whose root lies 8 mm past the trunk's tip, 1.5 mm to its side: no guide
    # within graft_distance of the root, so no direct graft; the walk back against the trunk's
    # flow meets the trunk's tip at its fifth step (3.35 mm off it, within WALK_REACH)
    trunk = _line([0, 0, 0], [0, 0, 60])
    fragment = _line([1.5, 0, 68], [1.5, 0, 120])
    out, res = _graft([trunk, fragment])
    assert res == {"grafted": 1, "walked": 1}
    np.testing.assert_array_equal(out.curves[0], trunk)
    g = out.curves[1]
    np.testing.assert_allclose(g[0], trunk[0])
    np.testing.assert_allclose(g[-1], fragment[-1])
    # the trunk to its tip, across to the walk's fourth step, then the walk back up to the old
    # root and the fragment: on that polyline and all along it
    _assert_along(g, [[0, 0, 0], [0, 0, 60], [1.5, 0, 64], [1.5, 0, 120]])
    assert out.get("connected").tolist() == [0, 1]
    # the walk follows the trunk's flow, not its own heading: a fragment whose first 8 mm leave
    # at 50° to the trunk's line would walk back diagonally past the tip, 5.2 mm off it at best
    knee = [1.5 + 8 * np.sin(np.radians(50)), 0, 68 + 8 * np.cos(np.radians(50))]
    bent = np.concatenate([_line([1.5, 0, 68], knee), _line(knee, [knee[0], 0, 120])[1:]])
    assert _graft([trunk, bent])[1] == {"grafted": 1, "walked": 1}
    # the walk goes at most graft_walk mm: from 40 mm past the tip it needs 37 steps
    far = _line([1.5, 0, 100], [1.5, 0, 150])
    assert _graft([trunk, far])[1] == {"grafted": 0, "walked": 0}
    assert _graft([trunk, far], graft_walk=45.0)[1] == {"grafted": 1, "walked": 1}
    assert _graft([trunk, fragment], graft_walk=0.0)[1] == {"grafted": 0, "walked": 0}
    assert _graft([trunk, fragment], graft_distance=0.0)[1] == {"grafted": 0, "walked": 0}
    with pytest.raises(ParamError, match="connection.graft_walk"):
        ConnectionParams(graft_walk=-1.0)


@pytest.mark.parametrize("case", ["against the flow", "beside the middle"])
def test_a_walk_back_is_grafted_only_onto_a_tip_running_its_way(case):
    if case == "against the flow":
        # the other guide's tip lies where the walk goes, but it runs down where the walk goes
        # down: it is not where this hair came from
        other = _line([0, 0, 100], [0, 0, 60])
        fragment = _line([1.5, 0, 68], [1.5, 0, 120])
    else:
        # a branch 45° off the trunk beside its middle (a wide graft, and no lines to allow it):
        # its walk turns down along the trunk, beside its middle all the way, and is not grafted
        # (a fragment's walk that meets a guide's middle came from beside it)
        other = _line([0, 0, 0], [0, 0, 100])
        fragment = _line([2.5, 0, 50], [32.5, 0, 80])
    out, res = _graft([other, fragment])
    assert res == {"grafted": 0, "walked": 0}
    np.testing.assert_array_equal(out.curves[1], fragment)


def test_a_walk_ends_where_the_other_guides_disagree():
    # the fragment of the walk test above, its way back crossed by two guides running across it
    # both ways, 3.5 mm to either side of it (strands crossing, or converging at a tie): their
    # flow there adds up to nearly nothing, and the walk ends before the trunk's tip
    trunk = _line([0, 0, 0], [0, 0, 60])
    fragment = _line([1.5, 0, 68], [1.5, 0, 120])
    one_way = _line([5, -10, 65], [5, 10, 65])
    other_way = _line([-2, 10, 65], [-2, -10, 65])
    out, res = _graft([trunk, fragment, one_way, other_way])
    assert res == {"grafted": 0, "walked": 0}
    np.testing.assert_array_equal(out.curves[1], fragment)
    # with the crossing guides agreeing, the walk goes on (straight: their way is across its
    # own) and is grafted
    agreeing = _line([-2, -10, 65], [-2, 10, 65])
    assert _graft([trunk, fragment, one_way, agreeing])[1] == {"grafted": 1, "walked": 1}


def test_walks_round_a_ring_are_cut_where_they_would_loop():
    # four arcs round a circle in the air (z = 50 mm, off the scalp), each rooted 8.4 mm past the
    # one before it: every root walks back to the tip before it, and the ring of walk grafts is
    # cut at its first guide, as a ring of direct grafts is (below)
    def arc(k):
        a = np.radians(np.linspace(90 * k + 6, 90 * k + 84, 120))
        return resample(np.stack([40 * np.cos(a), 40 * np.sin(a), np.full_like(a, 50.0)], axis=1), 0.5)
    arcs = [arc(k) for k in range(4)]
    out, res = _graft(arcs)
    assert res == {"grafted": 3, "walked": 3}
    np.testing.assert_array_equal(out.curves[0], arcs[0])
    for k in (1, 2, 3):
        np.testing.assert_allclose(out.curves[k][0], arcs[0][0])
        np.testing.assert_allclose(out.curves[k][-1], arcs[k][-1])


def test_grafts_follow_chains_and_never_loop():
    a = _line([0, 0, 0], [0, 0, 60])
    b = _line([2, 0, 20], [2, 0, 80])     # beside a
    c = _line([4, 0, 50], [4, 0, 100])    # beside b (a is 4 mm away)
    out, res = _graft([a, b, c])
    assert res == {"grafted": 2, "walked": 0}
    for g in out.curves:
        np.testing.assert_allclose(g[0], a[0])
    assert out.curves[2][-1].tolist() == c[-1].tolist()
    # a whorl: four arcs round a circle, each rooted beside the one before it, the last beside
    # the first; the grafts go round until they would close the loop
    def arc(k):
        a = np.radians(np.linspace(90 * k, 90 * k + 120, 200))
        r = 30.0 + 1.5 * (k % 2)
        return resample(np.stack([r * np.cos(a), r * np.sin(a), np.full_like(a, 20.0)], 1), 0.5)
    arcs = [arc(k) for k in range(4)]
    out, res = _graft(arcs)
    assert res == {"grafted": 3, "walked": 0}
    # a guide rooted beside the loop (1.5 mm outside the second arc, heading its way) keeps
    # its graft: it runs into the loop without being part of it
    a = np.radians(150.0)
    root = np.array([33.0 * np.cos(a), 33.0 * np.sin(a), 20.0])
    spur = _line(root, root + 30.0 * np.array([-np.sin(a), np.cos(a), 0.0]))
    out, res = _graft([spur] + arcs)
    assert res == {"grafted": 4, "walked": 0}
    np.testing.assert_allclose(out.curves[0][0], arcs[0][0])  # the loop is cut at its first guide
    out, res = _graft(arcs)
    kept = [k for k in range(4) if len(out.curves[k]) == len(arcs[k]) and np.array_equal(out.curves[k], arcs[k])]
    assert len(kept) == 1
    for g in out.curves:
        np.testing.assert_allclose(g[0], arcs[kept[0]][0])


def whorl_lines(strength=0.1, spacing=0.7, extent=40.0):
    """A plane's strand lines turning round the origin (a crown whorl), unsigned."""
    from usdhair.stages.flowfield import SculptLines

    g = np.arange(-extent, extent + 1e-9, spacing)
    x, y = np.meshgrid(g, g)
    pts = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    d = np.stack([-pts[:, 1], pts[:, 0], np.zeros(len(pts))], 1)
    d /= np.maximum(np.linalg.norm(d, axis=1), 1e-9)[:, None]
    return SculptLines(pts, d, np.full(len(pts), strength))


def test_a_traced_join_follows_a_whorl_where_straight_tangents_disagree():
    # one strand round a 15 mm whorl, broken over 50 degrees of its turn (a 12.7 mm chord):
    # its ends' tangents differ by 50 degrees, more than the straight test's 30
    first, second = arc(0.0, np.radians(120), r=15.0), arc(np.radians(170), np.radians(280), r=15.0)
    lines = whorl_lines()
    straight, _ = connect([first, second], ConnectionParams(trace=0.0), lines=lines)
    assert len(straight) == 2
    traced, summary = connect([first, second], ConnectionParams(trace=2.0), lines=lines)
    # the second's tip walks on round to the first's root too: that join would close a loop
    assert summary["traced_candidates"] == 2 and summary["connections"] == 1 and len(traced) == 1
    (joined,) = traced.curves
    np.testing.assert_allclose(joined[0], first[0], atol=0.5)
    np.testing.assert_allclose(joined[-1], second[-1], atol=0.5)
    # the joined guide goes round the whorl over the gap instead of cutting its chord (which
    # comes 3.5 mm inside the circle), and never jumps
    r = np.linalg.norm(joined[:, :2], axis=1)
    assert np.max(np.abs(r - 15.0)) < 1.0
    assert np.linalg.norm(np.diff(joined, axis=0), axis=1).max() <= 2.0 + 1e-9


def test_a_traced_join_refuses_a_root_off_the_walk_against_it_or_where_no_line_shows():
    first = arc(0.0, np.radians(120), r=15.0)
    lines = whorl_lines()
    p = ConnectionParams(trace=2.0)
    # the next turn out, 4 mm off the walk round the whorl
    off, _ = connect([first, arc(np.radians(170), np.radians(280), r=19.0)], p, lines=lines)
    assert len(off) == 2
    # on the walk, but running back against it
    back, _ = connect([first, arc(np.radians(200), np.radians(170), r=15.0)], p, lines=lines)
    assert len(back) == 2
    # where the sculpt shows no line the walk goes straight on, off the circle
    flat, summary = connect([first, arc(np.radians(170), np.radians(280), r=15.0)], p,
                            lines=whorl_lines(strength=0.0))
    assert len(flat) == 2 and summary["traced_candidates"] == 0
