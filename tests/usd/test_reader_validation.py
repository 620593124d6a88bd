"""The reader refuses damaged geometry and transforms before anything is sized from them:
each case raises a typed :class:`~usdhair.errors.InputError` (exit code 2) naming the prim."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, Vt

from usdhair.cli import main
from usdhair.errors import InputError, MeshError, StageError, UsdhairError
from usdhair.usd.reader import _folded_share, read_shot

from ..stagekit import make_shot, sphere


@pytest.fixture
def stage_path(tmp_path):
    path = tmp_path / "s.usda"
    make_shot(path, meters_per_unit=0.01)
    return path


def _edit(path, fn):
    stage = Usd.Stage.Open(str(path))
    fn(stage)
    stage.GetRootLayer().Save()


def _set_point(prim_path, index, value):
    def fn(stage):
        attr = UsdGeom.Mesh(stage.GetPrimAtPath(prim_path)).GetPointsAttr()
        pts = np.asarray(attr.Get(), dtype=np.float32).copy()
        pts[index] = value
        attr.Set(Vt.Vec3fArray.FromNumpy(pts))
    return fn


def _raises(path, error, prim, *extra):
    """read_shot raises exactly ``error`` (a typed InputError), naming ``prim``; the CLI
    turns it into exit code 2 with the same message on one line."""
    with pytest.raises(error) as info:
        read_shot(path)
    msg = str(info.value)
    assert isinstance(info.value, InputError) and isinstance(info.value, UsdhairError)
    assert info.value.exit_code == 2
    assert re.search(rf"{re.escape(prim)}\b", msg), msg
    for pattern in extra:
        assert re.search(pattern, msg), (pattern, msg)
    return msg


def test_the_undamaged_stage_reads(stage_path):
    shot = read_shot(stage_path)
    assert shot.hair_path == "/Char/Hair" and shot.head_path == "/Char/Head"


@pytest.mark.parametrize("prim", ["/Char/Head", "/Char/Hair"])
def test_a_vertex_at_1e38_is_refused(stage_path, prim):
    _edit(stage_path, _set_point(prim, 17, (1e38, 0.0, 0.0)))
    # 1e38 cm = 1e33 km away: the message says which vertex, where it is in the file, and how far
    _raises(stage_path, MeshError, prim, r"vertex 17 at \(9\.99999\d*e\+37, 0\.0, 0\.0\)", r"1e\+33 km from the origin")


def test_a_vertex_just_past_a_kilometre_is_refused_with_its_index(stage_path):
    _edit(stage_path, _set_point("/Char/Head", 5, (0.0, 0.0, -1.2e5)))  # 1.2 km in cm
    _raises(stage_path, MeshError, "/Char/Head", r"vertex 5\b", r"1\.2 km")


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("prim", ["/Char/Head", "/Char/Hair"])
def test_nan_or_infinite_points_are_refused(stage_path, prim, value):
    def fn(stage):
        _set_point(prim, 3, (0.0, value, 0.0))(stage)
        _set_point(prim, 4, (value, 0.0, 0.0))(stage)
    _edit(stage_path, fn)
    _raises(stage_path, MeshError, prim, r"\b2 point\(s\) are NaN or infinite")


def _scale(prim_path, value, *, double=False):
    def fn(stage):
        xf = UsdGeom.Xformable(stage.GetPrimAtPath(prim_path))
        if double:
            xf.AddScaleOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*value))
        else:
            xf.AddScaleOp().Set(Gf.Vec3f(*value))
    return fn


def _matrix(prim_path, rows):
    def fn(stage):
        UsdGeom.Xformable(stage.GetPrimAtPath(prim_path)).AddTransformOp().Set(Gf.Matrix4d(*rows))
    return fn


# Transforms on /Char (the parent of both meshes): the hair, read first, is the one named.
PARENT_CASES = {
    "zero scale": (_scale("/Char", (0.0, 0.0, 0.0)), "singular"),
    "one zero axis": (_scale("/Char", (1.0, 0.0, 1.0)), "singular"),
    "nan scale": (_scale("/Char", (math.nan, 1.0, 1.0)), "NaN or infinite"),
    "infinite scale": (_scale("/Char", (math.inf, 1.0, 1.0), double=True), "NaN or infinite"),
    # a rank-2 matrix: the z axis maps onto the x axis, the mesh is flattened into a plane
    "rank-deficient matrix": (_matrix("/Char", ((1, 0, 0, 0), (0, 1, 0, 0), (1, 0, 0, 0), (0, 0, 0, 1))), "singular"),
    # a projective matrix (found by bench/fuzz.py: it was an internal error, exit 1)
    "projective matrix": (_matrix("/Char", ((1, 0, 0, 0.5), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1))), "not affine"),
}


@pytest.mark.parametrize("axis", ["X", "", "W"])
def test_an_up_axis_usd_does_not_allow_is_refused(stage_path, axis):
    # found by bench/fuzz.py: it was USD's own error spam and exit 1 when the layer was written
    _edit(stage_path, lambda stage: stage.SetMetadata("upAxis", axis))
    _raises(stage_path, StageError, "s.usda", r"upAxis = ", r'only "Y" or "Z"')


@pytest.mark.parametrize("case", sorted(PARENT_CASES))
def test_degenerate_parent_transform_is_refused(stage_path, case):
    edit, what = PARENT_CASES[case]
    _edit(stage_path, edit)
    _raises(stage_path, MeshError, "/Char/Hair", re.escape(what), r"xformOps")


def test_the_mesh_whose_own_transform_is_singular_is_named(stage_path):
    _edit(stage_path, _scale("/Char/Head", (1.0, 1.0, 0.0)))
    _raises(stage_path, MeshError, "/Char/Head", "singular")


def test_a_mirroring_transform_is_regular(stage_path, tmp_path):
    truth = make_shot(tmp_path / "m.usda")
    _edit(tmp_path / "m.usda", _scale("/Char", (-1.0, 1.0, 1.0)))
    shot = read_shot(tmp_path / "m.usda")
    np.testing.assert_allclose(shot.hair.points, truth["hair"] * [-1.0, 1.0, 1.0], atol=1e-3)


def test_a_tiny_but_regular_scale_is_a_units_problem_not_a_singular_one(stage_path):
    # a uniform 1e-6 scale is invertible: the size check speaks (0.27 um of hair), naming the hair
    _edit(stage_path, _scale("/Char", (1e-6, 1e-6, 1e-6), double=True))
    msg = _raises(stage_path, StageError, "/Char/Hair", r"Are the units right")
    assert "singular" not in msg


@pytest.mark.parametrize("factor,ok", [(4.0, True), (5.0, False), (50.0, False)])
def test_a_head_far_bigger_than_the_hair_is_refused(stage_path, factor, ok):
    # bounding-box diagonals: the hair's is 271 mm, the head's (a 180 mm sphere) 312 mm; scaled
    # 4x it is 1247 mm (4.6 times the hair, accepted), 5x 1559 mm (5.75 times, refused)
    _edit(stage_path, _scale("/Char/Head", (factor,) * 3))
    if ok:
        assert read_shot(stage_path).head_path == "/Char/Head"
    else:
        _raises(stage_path, StageError, "/Char/Head", r"more than 5 times the hair", r"--head")


def test_one_damaged_head_vertex_far_away_is_pointed_at(stage_path):
    # 200 m away: inside the 1 km limit, but it makes the head a thousand times the hair
    _edit(stage_path, _set_point("/Char/Head", 42, (2.0e4, 0.0, 0.0)))
    _raises(stage_path, StageError, "/Char/Head", r"its vertex 42\b", r"Is that vertex damaged")


def test_hair_and_head_apart_are_refused(stage_path):
    def fn(stage):
        UsdGeom.Xformable(stage.GetPrimAtPath("/Char/Head")).AddTranslateOp().Set(Gf.Vec3d(100.0, 0, 0))  # 1 m
    _edit(stage_path, fn)
    _raises(stage_path, StageError, "/Char/Hair", r"/Char/Head", r"do not overlap")


def test_cli_reports_the_typed_error_with_exit_code_2(stage_path, capsys):
    _edit(stage_path, _set_point("/Char/Head", 17, (1e38, 0.0, 0.0)))
    assert main(["inspect", str(stage_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("usdhair: error: ") and "/Char/Head" in err and "vertex 17" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("prim", ["/Char/Head", "/Char/Hair"])
def test_scrambled_points_are_refused(stage_path, prim):
    # noise far larger than the mesh's edges: no surface left to analyse (a fuzzed shot spent
    # minutes subdividing one)
    def fn(stage):
        attr = UsdGeom.Mesh(stage.GetPrimAtPath(prim)).GetPointsAttr()
        pts = np.asarray(attr.Get(), dtype=np.float64)
        pts += np.random.default_rng(0).normal(0.0, 5.0, pts.shape)  # 5 cm in stage units (cm)
        attr.Set(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    _edit(stage_path, fn)
    _raises(stage_path, MeshError, prim, r"median edge", r"do not make a surface")


@pytest.mark.parametrize("prim", ["/Char/Head", "/Char/Hair"])
def test_noise_larger_than_the_edges_is_refused(stage_path, prim):
    # 1 cm of noise on every point (bench/fuzz.py: such runs went on for minutes on garbage)
    def fn(stage):
        attr = UsdGeom.Mesh(stage.GetPrimAtPath(prim)).GetPointsAttr()
        pts = np.asarray(attr.Get(), dtype=np.float64)
        pts += np.random.default_rng(1).normal(0.0, 1.0, pts.shape)
        attr.Set(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    _edit(stage_path, fn)
    _raises(stage_path, MeshError, prim, r"folds back on itself")



def test_the_surface_tests_of_a_large_mesh_read_a_sample_that_agrees_with_the_whole():
    # a sphere whose upper half is noise larger than its edges: the share of folded edges
    # read on one edge in 7 (both faces of each) is that of all of them, within 0.02; the
    # unfolded sphere reads 0 either way
    pts, tris = sphere(50.0, subdivisions=5)
    assert _folded_share(pts, tris) == _folded_share(pts, tris, 7) == 0.0
    noisy = pts + np.where(pts[:, 2:] > 0, np.random.default_rng(4).normal(0.0, 3.0, pts.shape), 0.0)
    whole, sample = _folded_share(noisy, tris), _folded_share(noisy, tris, 7)
    assert 0.1 < whole < 0.4 and abs(sample - whole) < 0.02
