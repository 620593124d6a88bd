"""The whole extraction on the bundled samples: quality against ground truth, determinism,
the per-sculpt attributes, and the zero-guide explanation."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from usdhair.errors import ProcessingError
from usdhair.evaluate import guide_quality
from usdhair.params import PipelineParams
from usdhair.pipeline import GuideResult, extract_guides, process, sculpt_params
from usdhair.usd.reader import read_shot

from .test_samples import gen

SAMPLES = ["tiny_groove.usda", "short_groove.usdc", "long_groove.usdc"]


@pytest.fixture(scope="module", params=SAMPLES)
def processed(request, samples_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("out") / (request.param.split(".")[0] + ".hair.usda")
    res = process(samples_dir / request.param, output=out)
    shot = read_shot(samples_dir / request.param)
    truth, _ = gen.load_truth(samples_dir / (request.param.split(".")[0] + ".truth.npz"))
    return request.param, shot, res, truth


@pytest.fixture(scope="module")
def extracted(processed):
    name, shot, res, truth = processed
    n = len(res.result.extracted)  # the extracted guides come first, the traced ones after
    pv = {k: v[:n] for k, v in res.result.primvars.items()}
    return name, shot, GuideResult(res.result.extracted, pv, res.result.summary, params=res.result.params), truth


def test_quality_targets(extracted):
    name, _, res, truth = extracted
    q = guide_quality(res.curves, truth)
    assert q["coverage"] >= 0.9, q
    assert q["precision"] >= 0.9, q
    assert q["direction_median_deg"] <= 10.0, q
    assert q["reversed_share"] <= 0.02, q


def test_guide_invariants(extracted):
    _, shot, res, _ = extracted
    p = res.params
    for c in res.curves:
        seg = np.linalg.norm(np.diff(c, axis=0), axis=1)
        assert len(c) >= 2 and seg.max() <= p.plausibility.segment_length + 1e-6
        assert seg.sum() >= p.plausibility.min_guide_length - 1e-6
        assert np.all(np.isfinite(c))
    n = len(res.curves)
    assert all(len(v) == n for v in res.primvars.values())
    np.testing.assert_array_equal(res.primvars["guideId"], np.arange(n))
    # Roots come first: with the parting painted, the root is the end nearest the parting.
    part = shot.hair.points[shot.parting]
    from scipy.spatial import cKDTree
    tree = cKDTree(part)
    d_root, _ = tree.query(np.array([c[0] for c in res.curves]))
    d_tip, _ = tree.query(np.array([c[-1] for c in res.curves]))
    assert np.all(d_root < d_tip)


def test_sculpt_attributes_apply_unless_set_explicitly():
    base = PipelineParams()
    p = sculpt_params(base, flow="rising", parting_influence=150.0)
    assert p.direction.flow == "rising" and p.direction.parting_influence == 150.0
    p = sculpt_params(base, flow="rising", parting_influence=150.0, explicit={"direction.flow": "falling"})
    assert p.direction.flow == "falling" and p.direction.parting_influence == 150.0


def test_process_is_deterministic(samples_dir, tmp_path):
    src = tmp_path / "tiny_groove.usda"
    shutil.copy(samples_dir / "tiny_groove.usda", src)
    a = process(src, output=tmp_path / "a.hair.usda")
    b = process(src, output=tmp_path / "b.hair.usda")
    # identical but for the name of the VDB file each layer points to
    assert a.output.read_bytes().replace(b"a.hair.vdb", b"X") == b.output.read_bytes().replace(b"b.hair.vdb", b"X")
    assert a.vdb.read_bytes() == b.vdb.read_bytes()
    c = process(src, output=tmp_path / "a.hair.usda")  # again, over the first output
    assert tmp_path.joinpath("a.hair.usda").read_bytes().replace(b"a.hair.vdb", b"X") == \
        b.output.read_bytes().replace(b"b.hair.vdb", b"X")


def test_rising_flow_reverses_every_guide(samples_dir):
    shot = read_shot(samples_dir / "tiny_groove.usda")
    falling = extract_guides(shot.hair.points, shot.hair.triangles, gravity=shot.gravity)
    rising = extract_guides(shot.hair.points, shot.hair.triangles, gravity=shot.gravity,
                            params=PipelineParams().replace({"direction.flow": "rising"}))
    for f, r in zip(falling.curves, rising.curves):
        np.testing.assert_allclose(f[::-1], r, atol=1e-9)


def test_zero_guides_explains_which_stage(samples_dir):
    shot = read_shot(samples_dir / "tiny_groove.usda")
    with pytest.raises(ProcessingError, match="curvature kept 0.00% of the triangles"):
        extract_guides(shot.hair.points, shot.hair.triangles, gravity=shot.gravity,
                       params=PipelineParams().replace({"curvature.threshold": -1.0}))
    # A threshold above every curvature keeps the whole sculpt: two sheets, both too wide.
    with pytest.raises(ProcessingError, match="all 2 groups are wider than 20 mm"):
        extract_guides(shot.hair.points, shot.hair.triangles, gravity=shot.gravity,
                       params=PipelineParams().replace({"curvature.threshold": 1.0}))


def test_completion_adds_traced_guides_only_where_roots_are_missing(processed):
    from scipy.spatial import cKDTree

    name, shot, res, _ = processed
    strat = res.result.primvars["strategy"]
    traced = strat == "field"
    assert traced.sum() == res.result.summary["completion"]["traced"]
    assert list(strat[: len(strat) - traced.sum()]) == ["shortest"] * int(len(strat) - traced.sum())
    roots = np.array([c[0] for c in res.result.curves])
    # every traced root is at least the completion radius from every curvature-guide root
    d, _ = cKDTree(roots[~traced]).query(roots[traced])
    assert np.all(d > res.result.params.guides.complete_radius)
    np.testing.assert_array_equal(res.result.primvars["guideId"], np.arange(len(roots)))


def test_roots_on_scalp_and_nothing_inside_the_head(processed):
    name, shot, res, truth = processed
    head = res.head
    sdf = head.sdf
    from usdhair.geometry import MeshProximity

    roots = np.array([c[0] for c in res.result.curves])
    scalp = np.concatenate([shot.head.face_mask_to_triangles(shot.scalp_faces),
                            np.zeros(len(sdf.triangles) - len(shot.head.triangles), dtype=bool)])
    _, d, _ = MeshProximity(sdf.points, sdf.triangles[scalp]).query(roots)
    on = d <= 1.0  # within 1 mm of the scalp surface
    assert on.mean() >= 0.98, (name, on.mean())
    assert res.result.primvars["rootOnScalp"].mean() >= 0.98
    body = np.concatenate([c[1:] for c in res.result.curves])
    assert sdf.distance(body).min() >= 0.0
    assert res.result.summary["clearance"]["points_inside_after"] == 0
    for c in res.result.curves:
        assert np.linalg.norm(np.diff(c, axis=0), axis=1).max() <= 2.0 + 1e-6


def test_flow_field_follows_the_true_strands(processed):
    from usdhair.curves import resample

    name, _, res, truth = processed
    pts = np.concatenate([resample(t, 1.0) for t in truth])
    tan = np.concatenate([np.gradient(resample(t, 1.0), axis=0) for t in truth])
    tan /= np.linalg.norm(tan, axis=1, keepdims=True)
    h = res.head.flow.sample(pts)
    ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", h, tan), -1, 1)))
    assert np.median(ang) <= 15.0, (name, np.median(ang))


def test_vdb_output(processed):
    import shutil
    import subprocess

    from pxr import Usd, UsdVol

    from usdhair import vdb

    name, shot, res, _ = processed
    assert res.vdb is not None and res.vdb.exists()
    grids, meta = vdb.read_grids(res.vdb)
    assert set(grids) == {"flow", "headSdf"} and meta["usdhair_version"]
    assert vdb.is_vector_grid(grids["flow"]) and vdb.is_level_set(grids["headSdf"])
    # voxel sizes in the Volume's local space, stage units: 3 mm and 1 mm
    xf = shot.hair_parent_to_world
    scale = np.cbrt(abs(np.linalg.det(xf[:3, :3]))) * shot.mm_per_unit
    assert grids["flow"].transform.voxelSize()[0] * scale == pytest.approx(3.0, rel=1e-6)
    assert grids["headSdf"].transform.voxelSize()[0] * scale == pytest.approx(1.0, rel=1e-6)
    # the head SDF is ~0 on the head surface, in local stage units
    dense, lo = vdb.grid_to_dense(grids["headSdf"])
    w2i = np.linalg.inv(vdb.grid_index_to_world(grids["headSdf"]))
    inv = np.linalg.inv(xf)
    local = (shot.head.points[::97] / shot.mm_per_unit) @ inv[:3, :3] + inv[3, :3]
    vals = vdb.sample_trilinear(dense, lo, w2i, local)
    assert np.nanmax(np.abs(vals)) * scale < 0.2
    stage = Usd.Stage.Open(str(res.output))
    vol = UsdVol.Volume(stage.GetPrimAtPath(str(res.output and res.guides_path).rsplit("/", 1)[0] + "/HairFlow"))
    assert set(vol.GetFieldPaths()) == {"flow", "headSdf"}
    if shutil.which("vdb_print"):
        out = subprocess.run(["vdb_print", str(res.vdb)], capture_output=True, text=True, check=True).stdout
        assert "flow" in out and "headSdf" in out
