"""The whole pipeline on the bundled samples: quality against their ground truth, what the
written guides and grids promise (roots on the scalp by the exact query, nothing inside the
head, coverage completion, the flow field), determinism, the per-sculpt settings, the flow
direction, and the zero-guide explanation."""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdVol
from scipy.spatial import cKDTree

from usdhair import vdb
from usdhair.curves import length, resample
from usdhair.errors import ProcessingError
from usdhair.evaluate import guide_quality
from usdhair.geometry import MeshProximity
from usdhair.mesh import vertex_normals
from usdhair.params import PipelineParams, load_params, with_sculpt_settings
from usdhair.pipeline import Sculpt, _Timer, extract, process, run, why_empty
from usdhair.stages.scalp import Scalp
from usdhair.usd.reader import read_shot
from usdhair.usd.writer import read_guides

from . import runs
from .conftest import SAMPLES
from .test_samples import gen

# long_groove takes 100 s (the zoo benchmark runs it); short_groove 20 s, tiny_groove 5 s
PROCESSED = ["tiny_groove.usda", "short_groove.usdc"]


def _processed(tmp_path_factory, name):
    res = runs.processed(tmp_path_factory, name)
    shot = read_shot(res.output.parent / name)
    truth, _ = gen.load_truth(SAMPLES / (name.split(".")[0] + ".truth.npz"))
    assert len(res.result.guides) and len(res.result.extracted) and truth
    return name, shot, res, truth


@pytest.fixture(scope="module", params=PROCESSED)
def processed(request, tmp_path_factory):
    return _processed(tmp_path_factory, request.param)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return _processed(tmp_path_factory, "tiny_groove.usda")


def test_quality_targets(processed):
    name, _, res, truth = processed
    q = guide_quality(list(res.result.extracted.curves), truth)
    assert q["coverage"] >= 0.9, q
    assert q["precision"] >= 0.9, q
    assert q["direction_median_deg"] <= 10.0, q
    assert q["reversed_share"] <= 0.02, q
    # the final guides (grown to the scalp, completed) still cover the truth and run its way
    q = guide_quality(list(res.result.guides.curves), truth)
    assert q["coverage"] >= 0.9, q
    assert q["direction_median_deg"] <= 10.0, q
    assert q["reversed_share"] <= 0.02, q


def test_guide_invariants(processed):
    _, shot, res, _ = processed
    g, p = res.result.guides, res.result.params
    assert len(g)
    shortest_kept = min(p.plausibility.min_guide_length, p.completion.min_length)
    for c in g.curves:
        assert len(c) >= 2 and np.all(np.isfinite(c))
        seg = np.linalg.norm(np.diff(c, axis=0), axis=1)
        assert seg.max() <= p.plausibility.segment_length + 1e-6
        assert seg.min() > 1e-6  # no repeated points
        assert length(c) >= shortest_kept - 1e-6
    assert set(g.kind.tolist()) <= {p.guides.strategy, "field"}
    for name, values in g.attrs.items():
        assert len(values) == len(g), name
    # the traced guides come after the curvature ones, so that guideId orders them so too
    kinds = g.kind.tolist()
    first_field = kinds.index("field") if "field" in kinds else len(kinds)
    assert set(kinds[first_field:]) <= {"field"}


def test_written_layer_holds_the_guides(processed):
    _, shot, res, _ = processed
    g = res.result.guides
    written = read_guides(res.output)
    assert written["path"] == res.guides_path and written["prim"] == "BasisCurves"
    assert list(written["counts"]) == [len(c) for c in g.curves]
    xf = written["parent_to_world"]
    world_mm = (written["points"] @ xf[:3, :3] + xf[3, :3]) * written["mm_per_unit"]
    np.testing.assert_allclose(world_mm, g.points, atol=1e-3)  # float32 in stage units
    assert list(written["primvars"]["strategy"]) == g.kind.tolist()
    np.testing.assert_array_equal(written["primvars"]["guideId"], np.arange(len(g)))
    np.testing.assert_array_equal(written["primvars"]["rootOnScalp"], g.get("rootOnScalp"))


def test_sculpt_settings_apply_unless_set_explicitly(tmp_path):
    sculpt = {"direction.flow": "rising", "direction.parting_influence": 150.0}
    p = with_sculpt_settings(PipelineParams(), sculpt)
    assert p.direction.flow == "rising" and p.direction.parting_influence == 150.0
    p = with_sculpt_settings(PipelineParams(), sculpt, {"direction.flow": "falling"})
    assert p.direction.flow == "falling" and p.direction.parting_influence == 150.0
    # None (not authored on the prim) changes nothing
    assert with_sculpt_settings(PipelineParams(), {"direction.flow": None}) == PipelineParams()
    # the loader's precedence: defaults < TOML < the prim's settings < --set
    cfg = tmp_path / "c.toml"
    cfg.write_text('[direction]\nflow = "rising"\nparting_influence = 90.0\n[curvature]\nthreshold = -0.05\n')
    p, explicit = load_params(cfg, ["direction.parting_influence=70"], {"direction.flow": "falling",
                                                                         "direction.parting_influence": 150.0})
    assert (p.direction.flow, p.direction.parting_influence, p.curvature.threshold) == ("falling", 70.0, -0.05)
    assert explicit == {"direction.parting_influence": "70"}


def test_process_is_deterministic(tiny, tmp_path):
    name, _, a, _ = tiny
    src = tmp_path / name
    shutil.copy(SAMPLES / name, src)
    b = process(src)
    assert b.output.name == a.output.name and b.output.parent != a.output.parent
    assert b.output.read_bytes() == a.output.read_bytes()
    assert b.vdb.read_bytes() == a.vdb.read_bytes()


def test_the_written_field_is_the_sculpts_and_the_guides_trace_the_guides_field(tiny, tmp_path):
    """By default the VDB carries the sculpt's field on 2 mm voxels while the guides are those
    traced through the guides' field at 3 mm (bit for bit those of ``written=source``, whose
    VDB is that field). At the traced field's voxel size (``written_voxel_size = 0``) the VDB
    is bit for bit the field ``source=sculpt`` traces through, and the guides are the same."""
    name, _, default, _ = tiny
    assert default.result.params.flowfield.written == "sculpt"

    def run_with(sub, sets):
        folder = tmp_path / sub
        folder.mkdir()
        shutil.copy(SAMPLES / name, folder / name)
        return process(folder / name, sets=sets)

    same = run_with("same", {"flowfield.written": "source"})
    coarse = run_with("coarse", {"flowfield.written_voxel_size": 0})
    sculpt = run_with("sculpt", {"flowfield.source": "sculpt", "flowfield.written": "source"})
    for other in (same, coarse):
        for a, b in zip(default.result.guides.curves, other.result.guides.curves, strict=True):
            np.testing.assert_array_equal(a, b)
    assert default.result.flow.voxel_size == 2.0 and same.result.flow.voxel_size == 3.0
    assert len(default.result.flow.index) > 2 * len(same.result.flow.index)
    np.testing.assert_array_equal(coarse.result.flow.index, sculpt.result.flow.index)
    np.testing.assert_array_equal(coarse.result.flow.directions, sculpt.result.flow.directions)
    np.testing.assert_array_equal(coarse.result.flow.index, same.result.flow.index)
    assert not np.array_equal(coarse.result.flow.directions, same.result.flow.directions)
    assert default.result.summary["flowfield"]["written"] == "sculpt"
    assert same.result.summary["flowfield"]["written"] == "guides"


@pytest.fixture(scope="module")
def extraction(tiny):
    """What ``extract`` needs, from the shared run: the sculpt, the head's field, the scalp."""
    _, shot, res, _ = tiny
    sdf = res.result.sdf
    scalp = Scalp.build(sdf, shot.head.face_mask_to_triangles(shot.scalp_faces),
                        res.result.params.scalp.max_triangle_area)
    parting = shot.hair.points[shot.parting] if shot.parting is not None else None
    return Sculpt(shot.hair.points, shot.hair.triangles, shot.gravity, parting), sdf, scalp, res


def _extract(extraction, sets):
    sculpt, sdf, scalp, res = extraction
    p = res.result.params.replace(sets) if sets else res.result.params
    summary: dict = {}
    guides, _ = extract(sculpt, p, _Timer(None), summary, sdf=sdf, scalp=scalp)
    return guides, summary, p


def test_extract_repeats_the_runs_extraction(extraction):
    guides, _, _ = _extract(extraction, {})
    run_guides = extraction[3].result.extracted
    assert len(guides) == len(run_guides) > 0
    for a, b in zip(guides.curves, run_guides.curves):
        np.testing.assert_array_equal(a, b)


def test_rising_flow_reverses_every_guide(extraction):
    """``direction.flow=rising`` roots every guide at the other end of the same path. Only
    falling guides have their roots carried on towards the parting (``guides.extend``): a
    rising guide is its falling twin reversed, less that extension. Grafting is off: it carries
    roots back along other guides, and which end is the root decides where it does."""
    falling, _, p = _extract(extraction, {"connection.graft_distance": 0.0})
    rising, summary, _ = _extract(extraction, {"direction.flow": "rising", "connection.graft_distance": 0.0})
    assert summary["direction"]["flow"] == "rising"
    assert len(falling) == len(rising) > 0
    for f, r in zip(falling.curves, rising.curves):
        np.testing.assert_allclose(r[0], f[-1], atol=1e-9)  # the falling tip is the rising root
        # every rising point lies on the falling path (within the chords of resampling)
        d, _ = cKDTree(_dense(f)).query(r)
        assert d.max() <= 0.05, d.max()
        extra = length(f) - length(r)
        assert -0.05 <= extra <= p.guides.extend + 0.05, extra
        if extra > 0.05:  # the falling twin goes on beyond the rising tip: at its root, to the parting
            parting = cKDTree(extraction[0].parting_points)
            assert parting.query(f[0])[0] < parting.query(r[-1])[0]


def _dense(curve, step=0.05):
    return np.concatenate([np.linspace(a, b, max(2, int(np.ceil(np.linalg.norm(b - a) / step))), endpoint=False)
                           for a, b in zip(curve[:-1], curve[1:])] + [curve[-1:]])


def test_zero_guides_explains_which_stage(tiny, extraction):
    _, shot, res, _ = tiny
    p = res.result.params.replace({"curvature.threshold": -1.0, "completion.enabled": False})
    with pytest.raises(ProcessingError, match=r"no guides: curvature kept 0\.00% of the triangles"):
        run(shot, p)
    # A threshold above every curvature keeps the whole outer shell: sheets far too wide for a strand.
    guides, summary, p = _extract(extraction, {"curvature.threshold": 1.0, "guides.strategy": "shortest"})
    assert len(guides) == 0
    assert re.search(r"no guides: all \d+ groups are wider than 20 mm", why_empty(summary, p))


def _summary(kept_share, groups_found, groups_narrow):
    return {"curvature": {"kept_triangles": int(kept_share * 1000), "kept_share": kept_share},
            "groups": {"found": groups_found, "after_size_filter": groups_found, "after_width_filter": groups_narrow},
            "guides": {"count": 0}}


def test_zero_guide_advice_for_the_paper_measure():
    """With the paper's Gaussian measure (kept below a small positive threshold) the advice
    moves the threshold the right way: up when nothing was kept, down when groups merge."""
    p = PipelineParams().replace({"curvature.measure": "gaussian", "curvature.threshold": 0.001})
    assert "--set curvature.threshold=0.003 " in why_empty(_summary(0.0, 0, 0), p)
    assert "--set curvature.threshold=0.000333333," in why_empty(_summary(0.5, 2, 0), p)
    assert "are wider than 20 mm" in why_empty(_summary(0.5, 2, 0), p)


@pytest.mark.parametrize("case", ["nothing kept", "groups too wide"])
def test_zero_guide_advice_moves_a_negative_threshold_the_right_way(case):
    p = PipelineParams()
    assert p.curvature.measure == "min_principal" and p.curvature.threshold < 0
    summary = _summary(0.0, 0, 0) if case == "nothing kept" else _summary(0.5, 2, 0)
    suggested = float(re.search(r"--set curvature\.threshold=(-?[0-9.e+-]*[0-9])", why_empty(summary, p)).group(1))
    # a triangle is kept where the measure is below the threshold: a larger one keeps more
    if case == "nothing kept":
        assert suggested > p.curvature.threshold
    else:
        assert suggested < p.curvature.threshold


def test_completion_adds_traced_guides_only_where_roots_are_missing(processed):
    _, shot, res, _ = processed
    g, p = res.result.guides, res.result.params
    traced = g.kind == "field"
    assert traced.any() and (~traced).any()
    roots = g.roots
    # every traced root is at least the completion radius from every curvature-guide root
    d, _ = cKDTree(roots[~traced]).query(roots[traced])
    assert np.all(d > p.completion.radius), d.min()
    # and the scalp under the hair is covered: most of it has a root within the radius, all of
    # it within radius + 2 spacings (the curvature guides alone leave 25 mm gaps on the tiny
    # sample). Not radius + spacing: a seed whose trace comes out too short (where the hair
    # past a hairline is short) is dropped and leaves its ring to the seeds beyond; on the
    # short sample a 24 mm trace at the nape was dropped so when the groove guides above it
    # changed a little (4253b03), and the largest gap went 13.0 -> 16.4 mm
    scalp = shot.head.triangles[shot.head.face_mask_to_triangles(shot.scalp_faces)]
    centres = shot.head.points[scalp].mean(axis=1)
    under = MeshProximity(shot.hair.points, shot.hair.triangles).query(centres)[1] <= 30.0
    assert under.sum() > 20
    gap, _ = cKDTree(roots).query(centres[under])
    assert np.percentile(gap, 90) <= p.completion.radius, np.percentile(gap, 90)
    assert gap.max() <= p.completion.radius + 2 * p.completion.spacing, gap.max()


def test_roots_on_scalp_and_nothing_inside_the_head(processed):
    name, shot, res, _ = processed
    g, p = res.result.guides, res.result.params
    # the exact distance from every root to the scalp's own triangles (not the written flag)
    scalp = shot.head.triangles[shot.head.face_mask_to_triangles(shot.scalp_faces)]
    _, d, _ = MeshProximity(shot.head.points, scalp).query(g.roots)
    assert np.all(d <= p.scalp.attach_distance), (name, d.max())
    # the flag written on each guide says the same
    np.testing.assert_array_equal(g.get("rootOnScalp"), (d <= p.scalp.attach_distance).astype(int))
    # no point after the root is inside the head: exact distance, signed by the winding number
    body = np.concatenate([c[1:] for c in g.curves])
    head = MeshProximity(res.result.sdf.points, res.result.sdf.triangles)
    assert not head.is_inside(body).any()
    _, dist, _ = head.query(body)
    assert dist.min() > 0.0


def test_flow_field_follows_the_true_strands(processed):
    name, shot, res, truth = processed
    pts = np.concatenate([resample(t, 1.0) for t in truth])
    tan = np.concatenate([np.gradient(resample(t, 1.0), axis=0) for t in truth])
    tan /= np.linalg.norm(tan, axis=1, keepdims=True)
    h = res.result.flow.sample(pts)
    ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", h, tan), -1, 1)))
    assert np.median(ang) <= 15.0, (name, np.median(ang))
    # the written grid says the same, read back from the file in its own frame (stage units)
    grids, _ = vdb.read_grids(res.vdb)
    dense, lo = vdb.grid_to_dense(grids["flow"])
    w2i = np.linalg.inv(vdb.grid_index_to_world(grids["flow"]))
    inv = np.linalg.inv(shot.hair_parent_to_world)
    local = (pts / shot.mm_per_unit) @ inv[:3, :3] + inv[3, :3]
    v = vdb.sample_trilinear(dense, lo, w2i, local, outside=0.0)
    v = v @ shot.hair_parent_to_world[:3, :3]  # directions back to world
    n = np.linalg.norm(v, axis=1)
    ok = n > 0.5  # inside the grid's active voxels
    assert ok.mean() >= 0.9, ok.mean()
    cos = np.einsum("ij,ij->i", v[ok] / n[ok, None], tan[ok])
    assert np.median(np.degrees(np.arccos(np.clip(cos, -1, 1)))) <= 15.0


def test_vdb_output(processed):
    name, shot, res, _ = processed
    assert res.vdb is not None and res.vdb.exists()
    grids, meta = vdb.read_grids(res.vdb)
    assert set(grids) == {"flow", "headSdf"} and meta["usdhair_version"]
    assert vdb.is_vector_grid(grids["flow"]) and vdb.is_level_set(grids["headSdf"])
    assert grids["flow"].activeVoxelCount() > 0 and grids["headSdf"].activeVoxelCount() > 0
    # voxel sizes in the Volume's local space, stage units: the parameters' 2 mm (the written
    # field's, finer than the 3 mm traced one) and 1 mm
    xf = shot.hair_parent_to_world
    scale = np.cbrt(abs(np.linalg.det(xf[:3, :3]))) * shot.mm_per_unit
    p = res.result.params
    assert p.flowfield.written_voxel_size == 2.0 and p.flowfield.voxel_size == 3.0
    assert grids["flow"].transform.voxelSize()[0] * scale == pytest.approx(p.flowfield.written_voxel_size, rel=1e-6)
    assert res.result.summary["flowfield"]["written_voxel_size"] == p.flowfield.written_voxel_size
    assert grids["flow"].activeVoxelCount() == res.result.summary["flowfield"]["written_voxels"]
    assert grids["headSdf"].transform.voxelSize()[0] * scale == pytest.approx(p.repulsion.voxel_size, rel=1e-6)
    # the head SDF is ~0 on the head surface, in local stage units
    dense, lo = vdb.grid_to_dense(grids["headSdf"])
    w2i = np.linalg.inv(vdb.grid_index_to_world(grids["headSdf"]))
    inv = np.linalg.inv(xf)
    local = (shot.head.points[::97] / shot.mm_per_unit) @ inv[:3, :3] + inv[3, :3]
    vals = vdb.sample_trilinear(dense, lo, w2i, local)
    assert np.all(np.isfinite(vals)) and np.max(np.abs(vals)) * scale < 0.2
    # ... and negative 2 mm inside, positive 2 mm outside
    normals = vertex_normals(shot.head.points, shot.head.triangles)[::97]
    for sign in (-1, 1):
        q = (shot.head.points[::97] + sign * 2.0 * normals) / shot.mm_per_unit @ inv[:3, :3] + inv[3, :3]
        assert np.mean(np.sign(vdb.sample_trilinear(dense, lo, w2i, q)) == sign) > 0.95
    stage = Usd.Stage.Open(str(res.output))
    vol = UsdVol.Volume(stage.GetPrimAtPath(Sdf.Path(res.guides_path).GetParentPath().AppendChild("HairFlow")))
    assert vol and set(vol.GetFieldPaths()) == {"flow", "headSdf"}
    for field in ("flow", "headSdf"):
        asset = UsdVol.OpenVDBAsset(stage.GetPrimAtPath(vol.GetFieldPath(field)))
        assert asset.GetFieldNameAttr().Get() == field
        assert asset.GetFilePathAttr().Get().path == "./" + res.vdb.name
    if shutil.which("vdb_print"):
        import subprocess

        out = subprocess.run(["vdb_print", str(res.vdb)], capture_output=True, text=True, check=True).stdout
        assert "flow" in out and "headSdf" in out


def test_a_guide_containment_would_cut_is_grown_again_inside_the_hair_first(tiny, tmp_path, monkeypatch):
    """Where containment's test finds a guide leaving the hair after clearance (here: told so
    of a guide the scalp stage grew, at its second point, as on tuning shot zoo001, where a
    resampled root path's point lay 0.17 mm past the margin), the pipeline grows that guide
    alone to the scalp again, inside the hair. On this sample that growth leaves the sheet too
    (the unit test in ``test_scalp`` has one that does not), so the guide is not kept grown
    again, and containment cuts it where it was found leaving, without judging it again:
    dropped, with no other guide changed."""
    from usdhair.stages import containment, scalp

    name, _, default, _ = tiny
    n = len(default.result.extracted)
    # a guide the scalp stage grew (its root was off the scalp)
    grown = [length(a) - length(b) for a, b in zip(default.result.guides.curves[:n], default.result.extracted.curves)]
    k = int(np.argmax(grown))
    assert grown[k] > 5.0
    real, grow = containment.first_outside, scalp.connect_to_scalp
    judged, asked = [], []

    def first_outside(curves, volume, margin):
        out = real(curves, volume, margin)
        if not judged:
            out[k] = 1
        judged.append(len(curves))
        return out

    def connect_to_scalp(guides, **kw):
        out = grow(guides, **kw)
        asked.append((len(guides), kw.get("in_hair", False), out[1].regrown.tolist()))
        return out
    monkeypatch.setattr(containment, "first_outside", first_outside)
    monkeypatch.setattr(scalp, "connect_to_scalp", connect_to_scalp)
    src = tmp_path / name
    shutil.copy(SAMPLES / name, src)
    res = process(src)
    assert asked[:2] == [(n, False, [False] * n), (1, True, [False])]
    assert judged[:2] == [n, 1]
    summary, before = res.result.summary, default.result.summary
    assert summary["scalp"]["regrown_for_containment"] == 0
    assert summary["containment"]["dropped"] == before["containment"]["dropped"] + 1
    got, was = res.result.guides.curves, default.result.guides.curves
    for a, b in zip(got[:n - 1], [c for i, c in enumerate(was[:n]) if i != k], strict=True):
        np.testing.assert_array_equal(a, b)
