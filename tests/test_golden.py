"""Golden output of the tiny sample (``pytest --update-golden`` regenerates): one for the
default strategy, one for ``guides.strategy=shortest``. What is compared, and how closely, is
in :mod:`tests.golden`; here: the goldens match, the comparison fails on real differences
(edits of the golden, another strategy's output) and passes on differences below its
tolerances, and whether a perturbation far below them (1e-4 mm on the sculpt's points) leaves
the output within them."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt

from usdhair.params import PipelineParams
from usdhair.pipeline import process

from . import runs
from .conftest import GOLDEN, SAMPLES
from .golden import check_golden, grid_differences, layer_differences, mm_per_unit, output_differences, stats_path

NAME = "tiny_groove"
DEFAULT = GOLDEN / NAME / f"{NAME}.hair.usda"
SHORTEST = GOLDEN / NAME / f"{NAME}.shortest.hair.usda"
GUIDES = "/Character/Guides"


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    return runs.processed(tmp_path_factory)


@pytest.fixture(scope="module")
def shortest_run(tmp_path_factory):
    return runs.processed(tmp_path_factory, sets={"guides.strategy": "shortest"})


def test_the_goldens_are_the_default_and_the_shortest_strategy():
    assert PipelineParams().guides.strategy == "groove"  # the default golden is the default strategy's
    assert sorted(p.name for p in (GOLDEN / NAME).iterdir() if ".actual." not in p.name) == sorted(
        [DEFAULT.name, stats_path(DEFAULT).name, SHORTEST.name, stats_path(SHORTEST).name])


def test_golden_default(default_run, update_golden):
    res = default_run
    # the run is what its name says: curvature guides of the default strategy, traced ones after
    kinds = set(res.result.extracted.kind.tolist())
    assert kinds == {"groove"}, kinds
    assert res.output.name == f"{NAME}.hair.usda" and res.vdb == res.output.with_suffix(".vdb")
    check_golden(res.output, DEFAULT, update=update_golden)


def test_golden_shortest(shortest_run, update_golden):
    res = shortest_run
    assert set(res.result.extracted.kind.tolist()) == {"shortest"}
    check_golden(res.output, SHORTEST, update=update_golden)


def _numpy_avx512() -> list[str]:
    """The AVX-512 feature groups NumPy dispatches to on this CPU (none on most CPUs but recent
    servers')."""
    try:  # NumPy 2 (with OpenVDB >= 12) moved it
        from numpy._core._multiarray_umath import __cpu_features__ as have
    except ImportError:
        from numpy.core._multiarray_umath import __cpu_features__ as have

    return [f for f, on in have.items() if f.startswith("AVX512") and on]


@pytest.mark.skipif(not _numpy_avx512(), reason="this CPU has no AVX-512: NumPy runs the same loops either way")
def test_the_output_does_not_depend_on_numpys_avx512_loops(default_run, tmp_path):
    """The default run of the golden shot, again with NumPy's AVX-512 loops turned off (as on a
    CPU without them), writes the same guides bit for bit and the same VDB file. NumPy's own
    arctan2, cos and sin (AVX-512) differ from the C library's in the last bit, and the
    curvature's principal directions were taken through them: the golden, made on a CPU
    without AVX-512, failed on one with it (2 of its 69 guides 0.7 mm off)."""
    src = tmp_path / f"{NAME}.usda"
    shutil.copy(SAMPLES / f"{NAME}.usda", src)
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=" ".join(_numpy_avx512()))
    res = subprocess.run([sys.executable, "-m", "usdhair", "process", "-q", str(src)], env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    out = src.with_name(f"{NAME}.hair.usda")
    ours, theirs = Sdf.Layer.OpenAsAnonymous(str(default_run.output)), Sdf.Layer.OpenAsAnonymous(str(out))
    for name in ("curveVertexCounts", "points"):
        a = np.asarray(ours.GetAttributeAtPath(f"{GUIDES}.{name}").default)
        b = np.asarray(theirs.GetAttributeAtPath(f"{GUIDES}.{name}").default)
        assert a.shape == b.shape and np.array_equal(a, b), (name, a.shape, b.shape)
    assert default_run.vdb.read_bytes() == out.with_suffix(".vdb").read_bytes()


# ---------------------------------------------------------------- the comparison itself
def _edited(src, dst, fn):
    """A copy of layer ``src`` at ``dst`` after ``fn(layer)``."""
    layer = Sdf.Layer.OpenAsAnonymous(str(src))
    fn(layer)
    layer.Export(str(dst))
    return dst


def _attr(layer, name):
    return layer.GetAttributeAtPath(f"{GUIDES}.{name}")


def _points(layer):
    counts = np.asarray(_attr(layer, "curveVertexCounts").default)
    pts = np.asarray(_attr(layer, "points").default, dtype=np.float64)
    return counts, pts


def _set_points(layer, pts):
    """New points, and the extent the writer gives them (half the root width beyond)."""
    _attr(layer, "points").default = Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(pts, dtype=np.float32))
    half = 0.5 * max(_attr(layer, "widths").default)
    _attr(layer, "extent").default = Vt.Vec3fArray.FromNumpy(
        np.array([pts.min(axis=0) - half, pts.max(axis=0) + half], dtype=np.float32))


def _mm(layer):
    return 1000.0 * layer.pseudoRoot.GetInfo("metersPerUnit")


def _move_curve(i, by_mm):
    def fn(layer):
        counts, pts = _points(layer)
        start = int(counts[:i].sum())
        pts[start:start + counts[i]] += np.array([by_mm, 0, 0]) / _mm(layer)
        _set_points(layer, pts)
    return fn


def _move_all(by_mm):
    def fn(layer):
        _, pts = _points(layer)
        _set_points(layer, pts + np.array([0, by_mm, 0]) / _mm(layer))
    return fn


def _reverse_curve(i):
    def fn(layer):
        counts, pts = _points(layer)
        start = int(counts[:i].sum())
        pts[start:start + counts[i]] = pts[start:start + counts[i]][::-1]
        _set_points(layer, pts)
    return fn


def _keep_curves(share):
    """Drop the last curves, everything per curve and per point consistently."""
    def fn(layer):
        counts, pts = _points(layer)
        n = int(len(counts) * share)
        npts = int(counts[:n].sum())
        _attr(layer, "curveVertexCounts").default = Vt.IntArray([int(c) for c in counts[:n]])
        _set_points(layer, pts[:npts])
        w = _attr(layer, "widths")
        w.default = Vt.FloatArray(list(w.default)[:npts])
        for spec in layer.GetPrimAtPath(GUIDES).properties:
            if isinstance(spec, Sdf.AttributeSpec) and spec.GetInfo("interpolation") == "uniform":
                spec.default = type(spec.default)(list(spec.default)[:n])
    return fn


def _set_info(path, key, value):
    def fn(layer):
        layer.GetObjectAtPath(path).SetInfo(key, value)
    return fn


def _retarget(layer):
    layer.GetRelationshipAtPath(f"{GUIDES}.usdhair:head").targetPathList.explicitItems = ["/Character/HairSculpt"]


def _drop_schema(layer):
    layer.GetPrimAtPath(GUIDES).SetInfo("apiSchemas", Sdf.TokenListOp())


def _custom(edit):
    def fn(layer):
        data = dict(layer.customLayerData)
        edit(data["usdhair"])
        layer.customLayerData = data
    return fn


def _set_param(d):
    d["params"]["plausibility"]["segment_length"] = 3.0


def _set_summary_value(d):
    d["summary"]["curvature"]["kept_triangles"] += 1000


def _drop_summary_key(d):
    del d["summary"]["curvature"]["kept_share"]


@pytest.mark.parametrize("edit,expected", [
    (_move_curve(3, 0.3), None),
    (_move_all(0.3), None),
    (_custom(_set_summary_value), None),  # run statistics are not compared
    (_move_curve(3, 1.0), "have no counterpart within 0.5 mm"),
    (_move_all(0.8), "have no counterpart within 0.5 mm"),
    (_reverse_curve(0), "have no counterpart within 0.5 mm"),
    (_keep_curves(0.7), "curves, expected"),
    (_set_info(f"{GUIDES}.primvars:usdhair:region", "interpolation", "constant"),
     "primvars:usdhair:region.interpolation"),
    (_drop_schema, "Guides.apiSchemas"),
    (_retarget, "usdhair:head.targets"),
    (_custom(_set_param), "params.plausibility.segment_length: 3.0 != 2.0"),
    (_custom(_drop_summary_key), "summary.curvature.kept_share"),
], ids=["curve+0.3mm", "all+0.3mm", "summary value", "curve+1mm", "all+0.8mm", "reversed", "30% fewer",
        "interpolation", "apiSchema", "relationship", "parameter", "summary key"])
def test_golden_comparison_fails_on_differences_beyond_its_tolerances(edit, expected, tmp_path):
    assert layer_differences(DEFAULT, DEFAULT) == []
    other = _edited(DEFAULT, tmp_path / "edited.usda", edit)
    diffs = layer_differences(other, DEFAULT)
    if expected is None:
        assert diffs == []
    else:
        assert any(expected in d for d in diffs), diffs


def test_grid_comparison_fails_on_other_grids():
    stats = json.loads(stats_path(DEFAULT).read_text())
    mm = mm_per_unit(DEFAULT)
    assert grid_differences(stats, stats, mm_per_unit=mm) == []

    def edited(fn):
        s = json.loads(json.dumps(stats))
        fn(s["grids"])
        return grid_differences(s, stats, mm_per_unit=mm)
    assert edited(lambda g: g["flow"].update(active_voxels=g["flow"]["active_voxels"] + 3)) == []
    assert any("active voxels" in d for d in edited(lambda g: g["flow"].update(
        active_voxels=int(g["flow"]["active_voxels"] * 1.2))))
    assert any("flow.mean direction" in d for d in edited(lambda g: g["flow"].update(
        mean=[-v for v in g["flow"]["mean"]])))
    assert any("headSdf.mean" in d for d in edited(lambda g: g["headSdf"].update(
        mean=g["headSdf"]["mean"] + 0.2 / mm)))
    assert any("grids" in d for d in edited(lambda g: g.pop("headSdf")))


def test_known_different_variant_fails_the_default_golden(shortest_run):
    """The shortest-path strategy's output is another output: its parameters, its curves and
    their strategies all differ from the default golden."""
    diffs = output_differences(shortest_run.output, DEFAULT)
    assert any("params.guides.strategy: 'shortest' != 'groove'" in d for d in diffs), diffs
    assert any("no counterpart" in d for d in diffs), diffs
    assert any("primvars:usdhair:strategy" in d for d in diffs), diffs


@pytest.mark.xfail(strict=True, reason="library: under the noise 3 of the 69 guides move by 0.53-0.62 mm "
                   "(tolerance 0.5 mm); see the docstring")
def test_golden_is_stable_under_tiny_noise(tmp_path):
    """Noise of 1e-4 mm on every hair point (5000 times below the tolerance) leaves the output
    within the golden's tolerances. It did not while libigl's tree answered the closest-point
    queries: of equally near triangles (round a vertex, along an edge) it named the one it met
    first, which the noise could change, and 3 or 4 of the 74 guides, traced by coverage
    completion, moved by up to 2.4 mm. The tree here names the lowest index among equal
    distances (the triangles round a vertex give its distance alike), and this passed with the
    groove trace before it was led by the sculpt's strand direction. With that trace's guides,
    5 of the 61 traced guides end one step earlier or later under the noise; with the traces
    along the sculpt's strand lines (and a closed sculpt's top side), 3 of the 69 guides move
    by 0.53-0.62 mm (0.54-0.67 mm before the principal directions were taken without
    trigonometry). The likely cause
    (not verified): where the closest point is a vertex or an edge, the hair volume's side tests
    read the normal of one of the triangles there, which noise can change; an angle-weighted
    pseudo-normal of the closest feature would not depend on it (not done: it changes which
    traces survive, and completion's stop tests would need retuning on the zoo)."""
    src = tmp_path / f"{NAME}.usda"
    shutil.copy(SAMPLES / f"{NAME}.usda", src)
    stage = Usd.Stage.Open(str(src))
    hair = UsdGeom.Mesh(stage.GetPrimAtPath("/Character/HairSculpt"))
    pts = np.asarray(hair.GetPointsAttr().Get(), dtype=np.float64)
    mm = 1000.0 * UsdGeom.GetStageMetersPerUnit(stage)
    rng = np.random.default_rng(7)
    noisy = (pts + rng.uniform(-1e-4, 1e-4, pts.shape) / mm).astype(np.float32)
    hair.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(noisy))
    stage.GetRootLayer().Save()
    del stage, hair
    # the noise survived float32: most points moved, none by much more than 1e-4 mm per axis
    stage = Usd.Stage.Open(str(src))
    written = np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath("/Character/HairSculpt")).GetPointsAttr().Get(),
                         dtype=np.float64)
    del stage
    moved = np.abs(written - pts) * mm
    if not (np.mean(moved.max(axis=1) > 1e-5) > 0.9 and moved.max() < 2e-4):  # not the expected failure
        pytest.fail(f"the noise did not survive float32: {np.mean(moved.max(axis=1) > 1e-5)}, {moved.max()}")
    res = process(src)
    diffs = output_differences(res.output, DEFAULT)
    assert diffs == [], "\n".join(diffs)
