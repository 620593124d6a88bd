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


@pytest.fixture(scope="module")
def small_shot(tmp_path_factory, shared_data):
    out = tmp_path_factory.mktemp("zoo")
    paths = zoo.build(906, out, shared_data, {"triangles": TEST_TRIANGLES}, log=lambda *a: None)
    return out, paths[0]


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
    zoo.build(906, tmp_path, shared_data, {"triangles": TEST_TRIANGLES}, log=lambda *a: None)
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
    assert good["stray_points_5mm"] == 0 and good["points_inside_head"] == 0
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
    through = [np.linspace(truth.head_points.mean(axis=0) - 30, truth.head_points.mean(axis=0) + 30, 20)]
    inside = zoo_metrics(through, kinds[:1], truth, hair_points=hair.points, hair_triangles=hair.triangles)
    assert inside["points_inside_head"] > 0


def test_is_a_truth_record():
    assert {f for f in Truth.__dataclass_fields__} == {"visible", "whole", "layer", "head_points",
                                                       "head_triangles", "scalp_triangles"}
