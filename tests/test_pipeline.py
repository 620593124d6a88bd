"""The whole extraction on the bundled samples: quality against ground truth, determinism,
the per-sculpt attributes, and the zero-guide explanation."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from usdhair.errors import ProcessingError
from usdhair.evaluate import guide_quality
from usdhair.params import PipelineParams
from usdhair.pipeline import extract_guides, process, sculpt_params
from usdhair.usd.reader import read_shot

from .test_samples import gen

SAMPLES = ["tiny_groove.usda", "short_groove.usdc", "long_groove.usdc"]


@pytest.fixture(scope="module", params=SAMPLES)
def extracted(request, samples_dir):
    shot = read_shot(samples_dir / request.param)
    p = sculpt_params(PipelineParams(), flow=shot.flow, parting_influence=shot.parting_influence)
    res = extract_guides(shot.hair.points, shot.hair.triangles, gravity=shot.gravity,
                         parting_points=shot.hair.points[shot.parting], params=p)
    truth, _ = gen.load_truth(samples_dir / (request.param.split(".")[0] + ".truth.npz"))
    return request.param, shot, res, truth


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
    assert a.output.read_bytes() == b.output.read_bytes()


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
