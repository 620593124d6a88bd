"""The sculpt zoo: its generator keeps its promises, its metrics tell good from bad, and the
default pipeline keeps its figures on a few small zoo shots (floors that only rise)."""

from __future__ import annotations

import importlib.util
import sys
from collections import Counter

import numpy as np
import pytest

from usdhair.evaluate import Truth, closest, zoo_metrics
from usdhair.usd.reader import read_shot

from .conftest import ROOT, SAMPLES

TEST_TRIANGLES = 40000


def _load(name: str, path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


zoo = _load("usdhair_samples_zoo", SAMPLES / "zoo.py")
bench_zoo = _load("usdhair_bench_zoo", ROOT / "bench" / "zoo.py")


def test_validation_strata_give_every_value_to_at_least_three_shots():
    feats = [zoo.features(s) for s in range(101, 141)]
    for name, values in zoo.FEATURES.items():
        counts = Counter(f[name] for f in feats)
        for v in values:
            if name == "length" and v != "short":
                # ponytails are short: the other lengths lose those seeds
                assert counts[v] >= 3, (name, v, counts)
            else:
                assert counts[v] >= 3, (name, v, counts)
    assert sum(f["pair"] for f in feats) >= 3
    # tuning, validation and test seeds are three disjoint blocks
    assert zoo._block(20)[0] == "tuning" and zoo._block(101)[0] == "validation" and zoo._block(950)[0] == "tests"
    assert zoo._block(50) is None


class _Plane:
    """A flat chart surface (95 mm per chart unit, as the head's), the whole plane inside."""

    def __call__(self, c):
        c = np.atleast_2d(c)
        return np.stack([95.0 * c[:, 0], 95.0 * c[:, 1], np.zeros(len(c))], axis=1)

    @staticmethod
    def inside(c):
        return np.ones(len(np.atleast_2d(c)), dtype=bool)


def test_a_strand_traced_back_into_its_source_ends_there():
    """Traced back towards a parting, past its crown end, a strand reaches the end and stops
    (it used to swing across it for the rest of its 600 mm: a coil of truth in a few mm)."""
    strands = sys.modules["zoolib.strands"]
    layout = strands.Layout("part", np.array([0.0, 0.5]), np.array([0.0, -0.2]))
    seeds = np.array([[0.02, -0.45], [-0.03, -0.38], [0.1, -0.3]])
    res = strands.trace_batch(_Plane(), layout, seeds, -np.ones(len(seeds)), occupancy=strands._Occupancy(),
                              first_id=0, spacing=1e-3, step=1.0, max_length=600.0, inside=_Plane.inside)
    for seed, (path, why) in zip(seeds, res):
        p3 = _Plane()(path)
        to_end = np.linalg.norm(_Plane()(seed[None]) - _Plane()(layout.end[None]))
        assert why == "source"
        # a straight run to the end: as long as the way there, within two steps (the last
        # may swing aside past the end before the next would turn back)
        assert np.linalg.norm(np.diff(p3, axis=0), axis=1).sum() <= to_end + 2.0
        assert np.linalg.norm(p3[-1] - _Plane()(layout.end[None])[0]) <= 1.5
    # traced forwards (away from the source) nothing turns back
    fwd = strands.trace_batch(_Plane(), layout, seeds, np.ones(len(seeds)), occupancy=strands._Occupancy(),
                              first_id=0, spacing=1e-3, step=1.0, max_length=50.0, inside=_Plane.inside)
    assert [w for _, w in fwd] == ["length"] * len(seeds)


def test_a_resolution_pair_carries_the_same_grooves():
    """Both shots of a pair size their grooves for the coarser mesh (one sculpt at two
    resolutions); a shot alone sizes them for its own."""
    seed = next(s for s in range(101, 141) if zoo.features(s)["pair"])
    f = zoo.features(seed)
    area = 60000.0
    (low, low_t), (high, high_t) = zoo.shot_names(seed, f)
    assert low_t < high_t
    coarse = zoo.mesh_edges(f, area, low_t)[1]
    assert zoo.mesh_edges(f, area, high_t)[1] < coarse
    assert zoo.groove_edge(dict(f, triangles=high_t), area) == zoo.groove_edge(dict(f, triangles=low_t), area) == coarse
    alone = dict(f, triangles=high_t, pair=False)
    assert zoo.groove_edge(alone, area) == zoo.mesh_edges(f, area, high_t)[1]


#: the shot the generator tests look at (a closed wavy style with a crown whorl, quads on the
#: procedural head, Z-up centimetres, a translated rig); it is also a floor shot below
SMALL_SEED = 990


@pytest.fixture(scope="module")
def built(tmp_path_factory, shared_data):
    """seed -> (folder, stage path) of small zoo shots, each built once per module."""
    cache: dict[int, tuple] = {}

    def get(seed: int):
        if seed not in cache:
            out = tmp_path_factory.mktemp(f"zoo{seed}")
            (stage,) = zoo.build(seed, out, shared_data, {"triangles": TEST_TRIANGLES}, log=lambda *a: None)
            cache[seed] = (out, stage)
        return cache[seed]
    return get


@pytest.fixture(scope="module")
def small_shot(built):
    return built(SMALL_SEED)


def _truth(out, name):
    truth, meta = bench_zoo.load_truth(out / f"{name}.truth.npz")
    return truth, meta


def test_visible_truth_lies_on_the_sculpt_and_strands_root_on_the_scalp(small_shot):
    out, stage = small_shot
    truth, meta = _truth(out, stage.stem)
    hair = read_shot(stage).hair
    pts = np.concatenate(truth.visible)
    d, _ = closest(hair.points, hair.triangles, pts)
    assert np.median(d) <= 0.5
    assert np.percentile(d, 90) <= 1.5
    roots = np.array([w[0] for w in truth.whole])
    scalp = truth.head_triangles[truth.scalp_triangles]
    d_root, _ = closest(truth.head_points, scalp, roots)
    assert d_root.max() <= 1e-3
    # the truth is in the stage's world frame: the head it stores is the stage's head
    shot = read_shot(stage)
    assert np.allclose(np.sort(shot.head.points, axis=0), np.sort(truth.head_points, axis=0), atol=0.02)
    assert len(truth.whole) == meta["strands"] and len(truth.layer) == len(truth.whole)


def test_the_same_seed_gives_byte_identical_files(small_shot, tmp_path, shared_data):
    out, stage = small_shot
    zoo.build(SMALL_SEED, tmp_path, shared_data, {"triangles": TEST_TRIANGLES}, log=lambda *a: None)
    for suffix in (".usdc", ".truth.npz"):
        assert (tmp_path / (stage.stem + suffix)).read_bytes() == (out / (stage.stem + suffix)).read_bytes()


def test_metrics_score_the_truth_perfectly_and_known_bad_guides_badly(small_shot):
    out, stage = small_shot
    truth, _ = _truth(out, stage.stem)
    hair = read_shot(stage).hair
    kinds = np.array(["shortest"] * len(truth.whole))
    good = zoo_metrics(truth.whole, kinds, truth, hair_points=hair.points, hair_triangles=hair.triangles)
    assert good["truth_coverage_2mm_aligned"] >= 0.99
    assert good["curv_precision_2mm"] == 1.0
    assert good["flow_dir_err_deg_median"] < 1.0
    assert good["dir_reversed_frac"] == 0.0
    assert good["stray_points_5mm"] == 0 and good["off_sheet_points_8mm"] == 0
    # (a whole strand's straight root segment may cut the head's curve: the visible pieces,
    # on the sculpt, never enter it)
    vis = zoo_metrics(truth.visible, np.array(["shortest"] * len(truth.visible)), truth, hair_points=hair.points,
                      hair_triangles=hair.triangles)
    assert vis["points_inside_head"] == 0 and vis["stray_points_5mm"] == 0
    assert good["roots_on_scalp"] == 1.0
    reversed_ = zoo_metrics([w[::-1] for w in truth.whole], kinds, truth, hair_points=hair.points,
                            hair_triangles=hair.triangles)
    assert reversed_["dir_reversed_frac"] == 1.0
    assert reversed_["truth_coverage_2mm_aligned"] < 0.1
    # guides 3 mm to the side of every groove (a plain shortest path hugging a groove's edge)
    shifted = []
    for w in truth.whole:
        t = np.gradient(w, axis=0)
        side = np.cross(t, w - w.mean(axis=0))
        side /= np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-9)
        shifted.append(w + 3.0 * side)
    off = zoo_metrics(shifted, kinds, truth, hair_points=hair.points, hair_triangles=hair.triangles)
    assert off["truth_coverage_2mm_aligned"] < 0.3
    assert off["curv_precision_2mm"] < 0.3
    # a guide pushed 20 mm out of the hair is a stray; one through the head is inside it
    stray = [truth.whole[0] + np.array([0.0, 0.0, 0.0])]
    stray[0] = stray[0] + 20.0 * (stray[0] - truth.head_points.mean(axis=0)) / np.linalg.norm(
        stray[0] - truth.head_points.mean(axis=0), axis=1, keepdims=True)
    bad = zoo_metrics(stray, kinds[:1], truth, hair_points=hair.points, hair_triangles=hair.triangles)
    assert bad["stray_points_5mm"] > 0 and bad["roots_on_scalp"] == 0.0
    # one guide rooted off the head leaves all the scalp bare; the strands (rooted where their
    # grooves start, at the parting and the hairline) leave less
    assert bad["scalp_bare_15mm"] == 1.0 and good["scalp_bare_15mm"] < 0.9
    through = [np.linspace(truth.head_points.mean(axis=0) - 30, truth.head_points.mean(axis=0) + 30, 20)]
    inside = zoo_metrics(through, kinds[:1], truth, hair_points=hair.points, hair_triangles=hair.triangles)
    assert inside["points_inside_head"] > 0


def test_off_sheet_distance_is_the_depth_under_an_open_shell_beyond_the_scalp():
    # a sphere head (radius 80) with its scalp above 0.8 rad from the top, under an open cap
    # of radius 95 down to 1.2 rad: beyond the scalp a point's distance from the sheet is
    # 95 less its radius (to the cap's facets' sag); over the scalp, on the head, or under a
    # closed sculpt it is not judged (0)
    from usdhair.evaluate import OFF_SHEET, off_sheet_distances

    from .stagekit import hair_cap, polar, sphere
    hp, ht = sphere(80.0, 4)
    c = hp[ht].mean(axis=1)
    scalp = c[:, 1] / np.linalg.norm(c, axis=1) > np.cos(0.8)
    cap, quads = hair_cap(95.0, 60)
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])

    def at(theta, radius):
        return polar(theta, radius, 0.7)
    # growth from the sheet beyond the scalp straight to the scalp's edge: through the air
    fan = np.linspace(at(1.15, 94.0), at(0.8, 80.0), 40)
    q = np.array([at(1.0, 84.0), at(1.0, 90.0), at(0.4, 84.0), at(1.0, 80.5), *fan])
    off = off_sheet_distances(q, cap, tris, hp, ht, scalp)
    r = np.linalg.norm(q, axis=1)
    theta = np.arccos(q[:, 1] / r)
    # beyond the scalp (past 0.8 rad, but for the head's facets near that edge) and off the head
    judged = (theta > 0.83) & (r > 81.0)
    np.testing.assert_allclose(off[judged], 95.0 - r[judged], atol=0.3)
    assert np.all(off[theta < 0.77] == 0.0) and off[3] == 0.0
    assert off[0] > OFF_SHEET > off[1] > 0.0 and np.sum(off[4:] > OFF_SHEET) >= 5
    closed, closed_tris = sphere(95.0, 4)
    assert np.all(off_sheet_distances(q, closed, closed_tris, hp, ht, scalp) == 0.0)


def test_bare_scalp_is_the_share_of_it_under_the_hair_far_from_every_root():
    """A flat 100 mm square of scalp (a fan of four triangles of 5 to 45 % of it round (10,
    30): sampled evenly by area, not by triangle) under a sheet of hair 10 mm over its left
    50 mm: the scalp under the hair (within 25 mm of the sheet) is its left 50 + √(25² − 10²)
    mm; one root at (25, 50) leaves all of that bare but a disc of the radius (to the
    sampling's ±0.5 %)."""
    from usdhair.evaluate import UNDER_HAIR, scalp_bare_share

    head = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [100.0, 100.0, 0.0], [0.0, 100.0, 0.0],
                     [10.0, 30.0, 0.0]])
    scalp = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    sheet = np.array([[0.0, 0.0, 10.0], [50.0, 0.0, 10.0], [50.0, 100.0, 10.0], [0.0, 100.0, 10.0]])
    sheet_tris = np.array([[0, 1, 2], [0, 2, 3]])
    under = (50.0 + np.sqrt(UNDER_HAIR ** 2 - 10.0 ** 2)) * 100.0
    got = scalp_bare_share(np.array([[25.0, 50.0, 0.0]]), head, scalp, sheet, sheet_tris, radius=15.0)
    assert got == pytest.approx(1.0 - np.pi * 15.0 ** 2 / under, abs=0.005)
    narrow = scalp_bare_share(np.array([[25.0, 50.0, 0.0]]), head, scalp, sheet, sheet_tris, radius=8.0)
    assert narrow == pytest.approx(1.0 - np.pi * 8.0 ** 2 / under, abs=0.005)
    # seeded: the same share again; roots every 10 mm leave nothing bare; none leave it all,
    # but no scalp under the hair is no share at all
    assert scalp_bare_share(np.array([[25.0, 50.0, 0.0]]), head, scalp, sheet, sheet_tris, radius=15.0) == got
    grid = np.stack(np.meshgrid(np.arange(0.0, 101.0, 10.0), np.arange(0.0, 101.0, 10.0), [0.0]), -1).reshape(-1, 3)
    assert scalp_bare_share(grid, head, scalp, sheet, sheet_tris, radius=15.0) == 0.0
    assert scalp_bare_share(np.zeros((0, 3)), head, scalp, sheet, sheet_tris, radius=15.0) == 1.0
    far = sheet + np.array([0.0, 0.0, 100.0])
    assert np.isnan(scalp_bare_share(grid, head, scalp, far, sheet_tris, radius=15.0))
    assert np.isnan(scalp_bare_share(np.zeros((0, 3)), head, scalp, far, sheet_tris, radius=15.0))


def test_is_a_truth_record():
    assert {f for f in Truth.__dataclass_fields__} == {"visible", "whole", "layer", "head_points",
                                                       "head_triangles", "scalp_triangles"}


#: today's figures of the default run on small zoo shots (40k triangles), as floors that only
#: rise: (seed, features in words, {metric: floor}); a floor is a bound the metric must not
#: fall below (coverage, precision, roots) or rise above (errors, counts)
FLOORS = [
    # zoo911's precision floor was 0.76 (0.766), then 0.74: the snap that takes a tilted base
    # plane out kept this curly sculpt's traces in their grooves (coverage 0.903 -> 0.916) as
    # more fragments, each with a root segment grown to the scalp from mid-groove (0.748);
    # grafting such roots onto the guide beside them took it to 0.826 (coverage 0.930); the
    # written VDB from the sculpt's own directions took its median error 6.45 -> 5.88; joins
    # traced along the sculpt's lines (connection.trace) precision 0.824 -> 0.829. The groove
    # trace led by the sculpt's strand direction, its moves scaled by the bottom's curvature
    # (chosen on the tuning seeds; on the 44 validation shots coverage better on 28, precision
    # on 30, the flow median on 37) took its coverage 0.926 -> 0.914 and precision 0.850 ->
    # 0.837; zoo990's coverage 0.808 -> 0.789 and flow median 18.0 -> 19.2 (within the spread
    # of 0.778-0.799 that small changes of the trace give it). A 12 mm guides.groove_gap
    # (instead of 20) took zoo911's coverage to 0.910 (precision 0.850), zoo990's to 0.790
    # (precision 0.698 -> 0.719, flow median 19.0). The written VDB on 2 mm voxels took the
    # VDB medians 5.88 -> 5.69 (zoo911) and 5.90 -> 5.98 (zoo990), the guides unchanged.
    # Holding an open shell's hair to its sheet beyond the scalp (containment.sheet_depth), its
    # growths climbing back up the sheet instead of crossing the air under the bob's flare,
    # took zoo911's farthest guide point off the sheet 23.0 -> 15.1 mm (the new floor) and its
    # coverage 0.928 -> 0.933, its precision 0.839 -> 0.833 (the climbs run between grooves)
    (911, "open curly bob, centre part, ICT head, n-gons", {
        "truth_coverage_2mm_aligned": 0.90, "curv_precision_2mm": 0.83, "flow_dir_err_deg_median": 19.0,
        "vdb_flow_dir_err_deg_median": 5.9, "dir_reversed_frac": 0.01, "stray_points_5mm": 0,
        "max_off_sheet_mm": 16.0, "roots_on_scalp": 1.0, "points_inside_head": 0}),
    (990, "closed wavy short, crown whorl, procedural head, quads, Z-up cm", {
        "truth_coverage_2mm_aligned": 0.78, "curv_precision_2mm": 0.71, "flow_dir_err_deg_median": 19.5,
        "vdb_flow_dir_err_deg_median": 6.2, "dir_reversed_frac": 0.01, "stray_points_5mm": 0,
        "roots_on_scalp": 1.0, "points_inside_head": 0}),
]
HIGHER_IS_BETTER = {"truth_coverage_2mm_aligned", "curv_precision_2mm", "roots_on_scalp"}


@pytest.mark.parametrize("seed,what,floors", FLOORS, ids=[str(f[0]) for f in FLOORS])
def test_default_run_keeps_its_figures_on_small_zoo_shots(seed, what, floors, built, tmp_path):
    from usdhair.evaluate import score_layer
    from usdhair.pipeline import process

    out, stage = built(seed)
    res = process(stage, output=tmp_path / "out.hair.usda")
    truth, _ = _truth(out, stage.stem)
    hair = read_shot(stage).hair
    m = score_layer(str(res.output), truth, hair_points=hair.points, hair_triangles=hair.triangles)
    worse = {k: (m[k], v) for k, v in floors.items()
             if (m[k] < v if k in HIGHER_IS_BETTER else m[k] > v) or m[k] != m[k]}
    assert not worse, f"zoo{seed} ({what}): metric (value, floor) {worse}"


def test_the_tracer_follows_the_small_shots_grooves(small_shot):
    """``bench/follow.py``: traces seeded on the visible truth follow their own groove (the
    small shot's wavy grooves: half of them for 25 mm or more; 33 mm when written)."""
    follow = _load("usdhair_bench_follow", ROOT / "bench" / "follow.py")
    out, stage = small_shot
    r = follow.follow(out, stage.stem, 30.0)
    assert r["traces"] >= 10
    assert r["followed_mm_median"] >= 25.0 and r["followed_mm_p25"] <= r["followed_mm_median"]
    assert 0.0 <= r["followed_80pct_share"] <= 1.0 and 0.0 <= r["went_on_share"] <= 1.0


def test_docs_keep_what_was_written_by_hand(tmp_path):
    """``--docs`` replaces the figures, never the notes above them (``docs/zoo.md``), and
    adds a strands run as a new section instead of writing over the runs before it."""
    table = "| metric | target |\n|---|---|\n| `x` | 1 |\n"
    page = tmp_path / "zoo.md"
    bench_zoo.write_docs(page, "44 shots from seeds 101-140, 9 s\n\n" + table)
    assert page.read_text(encoding="utf-8") == ("# Sculpt zoo: validation figures\n\n"
                                                "44 shots from seeds 101-140, 9 s\n\n" + table)
    page.write_text("# Sculpt zoo\n\nMeasured at abc1234, by hand.\n\n" + table + "\nold misses\n", encoding="utf-8")
    bench_zoo.write_docs(page, "44 shots, 9 s\n\n" + table.replace("| 1 |", "| 2 |"))
    kept = "# Sculpt zoo\n\nMeasured at abc1234, by hand.\n\n"
    assert page.read_text(encoding="utf-8") == kept + table.replace("| 1 |", "| 2 |")
    page.write_text("# Sculpt zoo\n\nNotes, no table yet.\n", encoding="utf-8")
    bench_zoo.write_docs(page, "44 shots, 9 s\n\n" + table)
    assert page.read_text(encoding="utf-8") == "# Sculpt zoo\n\nNotes, no table yet.\n\n" + table
    strands = _load("usdhair_bench_strands", ROOT / "bench" / "strands.py")
    doc = tmp_path / "strands.md"
    doc.write_text("# Groom preview\n\nEarlier runs, with notes.\n", encoding="utf-8")
    strands.append_docs(doc, table, "c41a608")
    strands.append_docs(doc, table.replace("| 1 |", "| 2 |"), "ddf9ba3")
    text = doc.read_text(encoding="utf-8")
    assert text.startswith("# Groom preview\n\nEarlier runs, with notes.\n\n## Run at c41a608\n\n" + table)
    assert text.endswith("## Run at ddf9ba3\n\n" + table.replace("| 1 |", "| 2 |"))
