"""Reading shots: units, up axis, transforms, triangulation, scalp and parting, discovery."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

from usdhair.errors import MeshError, StageError
from usdhair.mesh import vertex_normals
from usdhair.usd.reader import read_shot

from ..stagekit import define_mesh, make_shot


@pytest.mark.parametrize("mpu", [0.01, 1.0, 0.001, 0.1])
@pytest.mark.parametrize("up", ["Y", "Z"])
def test_units_and_up_axis_give_millimetres_world(tmp_path, mpu, up):
    truth = make_shot(tmp_path / "s.usda", up=up, meters_per_unit=mpu)
    shot = read_shot(tmp_path / "s.usda")
    assert shot.meters_per_unit == mpu and shot.up_axis == up
    # float32 storage in stage units: relative precision ~1e-7 of the largest coordinate
    np.testing.assert_allclose(shot.hair.points, truth["hair"], atol=1e-3)
    np.testing.assert_allclose(shot.head.points, truth["head"], atol=1e-3)
    expected_gravity = [0, -1, 0] if up == "Y" else [0, 0, -1]
    np.testing.assert_array_equal(shot.gravity, expected_gravity)


def test_ancestor_transform_with_rotation_and_scale(tmp_path):
    truth = make_shot(tmp_path / "s.usda", meters_per_unit=0.01, parent_xform=((5.0, 150.0, -3.0), 37.0, 2.5))
    shot = read_shot(tmp_path / "s.usda")
    np.testing.assert_allclose(shot.hair.points, truth["hair"], atol=2e-3)
    assert not np.allclose(shot.hair_parent_to_world, np.eye(4))


def test_quads_are_fan_triangulated_with_face_map(tmp_path):
    truth = make_shot(tmp_path / "s.usda")
    shot = read_shot(tmp_path / "s.usda")
    nq = len(truth["hair_quads"])
    assert shot.hair.face_count == nq and len(shot.hair.triangles) == 2 * nq
    np.testing.assert_array_equal(shot.hair.tri_face, np.repeat(np.arange(nq), 2))
    q = truth["hair_quads"]
    np.testing.assert_array_equal(shot.hair.triangles[0::2], q[:, [0, 1, 2]])
    np.testing.assert_array_equal(shot.hair.triangles[1::2], q[:, [0, 2, 3]])


def _outward_share(points, tris):
    n = vertex_normals(points, tris)
    c = points - points.mean(axis=0)
    return float(np.mean(np.einsum("ij,ij->i", n, c) > 0))


@pytest.mark.parametrize("left_handed,mirror", [(False, False), (True, False), (False, True), (True, True)])
def test_orientation_and_mirroring_transform_give_outward_triangles(tmp_path, left_handed, mirror):
    from ..stagekit import sphere

    pts, tris = sphere(90.0, 2)
    stage = Usd.Stage.CreateNew(str(tmp_path / "o.usda"))
    UsdGeom.SetStageMetersPerUnit(stage, 0.001)
    root = UsdGeom.Xform.Define(stage, "/Root")
    if mirror:
        root.AddScaleOp().Set(Gf.Vec3f(-1, 1, 1))
        pts = pts * np.array([-1, 1, 1])
    faces = tris[:, ::-1] if left_handed != mirror else tris
    head = define_mesh(stage, "/Root/Head", pts, faces)
    if left_handed:
        head.CreateOrientationAttr(UsdGeom.Tokens.leftHanded)
    hair = define_mesh(stage, "/Root/Hair", pts * 1.1, tris)
    UsdGeom.Subset.CreateGeomSubset(head, "scalp", UsdGeom.Tokens.face, Vt.IntArray([0, 1, 2]))
    stage.GetRootLayer().Save()
    shot = read_shot(tmp_path / "o.usda")
    assert _outward_share(shot.head.points, shot.head.triangles) == 1.0


@pytest.mark.parametrize("kind", ["subset", "uniform", "vertex"])
def test_scalp_from_subset_or_primvar(tmp_path, kind):
    truth = make_shot(tmp_path / "s.usda", scalp=kind)
    shot = read_shot(tmp_path / "s.usda")
    np.testing.assert_array_equal(shot.scalp_faces, truth["scalp"])
    assert {"subset": "GeomSubset", "uniform": "(uniform)", "vertex": "(vertex)"}[kind] in shot.scalp_source


@pytest.mark.parametrize("kind", ["vertex", "uniform", "subset"])
def test_parting_from_primvar_or_subset(tmp_path, kind):
    truth = make_shot(tmp_path / "s.usda", parting=kind)
    shot = read_shot(tmp_path / "s.usda")
    np.testing.assert_array_equal(shot.parting, truth["parting"])


def test_no_parting_is_none(tmp_path):
    make_shot(tmp_path / "s.usda", parting=None)
    shot = read_shot(tmp_path / "s.usda")
    assert shot.parting is None and shot.parting_source is None


def test_missing_scalp_says_how_to_mark_it(tmp_path):
    make_shot(tmp_path / "s.usda", scalp="none")
    with pytest.raises(StageError, match="GeomSubset named 'scalp'"):
        read_shot(tmp_path / "s.usda")


def test_discovery_by_name_without_schema(tmp_path):
    make_shot(tmp_path / "s.usda", schema=False, hair_name="LongHair_geo", head_name="Head_geo")
    shot = read_shot(tmp_path / "s.usda")
    assert shot.hair_path == "/Char/LongHair_geo" and shot.head_path == "/Char/Head_geo"


def test_discovery_failures_list_candidates(tmp_path):
    make_shot(tmp_path / "s.usda", schema=False, hair_name="Strands", head_name="Skull")
    with pytest.raises(StageError, match=r"no hair mesh found.*/Char/Skull.*/Char/Strands|no hair mesh found.*/Char/Strands"):
        read_shot(tmp_path / "s.usda")
    shot = read_shot(tmp_path / "s.usda", hair="/Char/Strands", head="/Char/Skull")
    assert shot.hair_path == "/Char/Strands"


def test_several_hair_candidates(tmp_path):
    truth = make_shot(tmp_path / "s.usda", schema=False)
    stage = truth["stage"]
    define_mesh(stage, "/Char/HairBack", truth["hair"] / 10.0, truth["hair_quads"])
    stage.GetRootLayer().Save()
    with pytest.raises(StageError, match="several meshes could be the hair.*/Char/Hair.*/Char/HairBack"):
        read_shot(tmp_path / "s.usda")
    assert read_shot(tmp_path / "s.usda", hair="/Char/Hair").hair_path == "/Char/Hair"


def test_flag_errors(tmp_path):
    make_shot(tmp_path / "s.usda")
    with pytest.raises(StageError, match="does not exist"):
        read_shot(tmp_path / "s.usda", hair="/Char/Nope")
    with pytest.raises(StageError, match="is a Xform, not a Mesh"):
        read_shot(tmp_path / "s.usda", head="/Char")
    with pytest.raises(StageError, match="not an absolute prim path"):
        read_shot(tmp_path / "s.usda", hair="Hair")


def test_head_relationship_wins_over_names(tmp_path):
    truth = make_shot(tmp_path / "s.usda")
    stage = truth["stage"]
    define_mesh(stage, "/Char/OtherHead", truth["head"] / 10.0, truth["head_tris"])
    stage.GetRootLayer().Save()
    assert read_shot(tmp_path / "s.usda").head_path == "/Char/Head"


def test_file_errors(tmp_path):
    with pytest.raises(StageError, match="no such file"):
        read_shot(tmp_path / "missing.usda")
    bad = tmp_path / "bad.usda"
    bad.write_text("#usda 1.0\ndef Mesh \"x\" {\n")
    with pytest.raises(StageError, match="not a readable USD file"):
        read_shot(bad)
    txt = tmp_path / "notes.txt"
    txt.write_text("hello")
    with pytest.raises(StageError, match="not a USD file extension"):
        read_shot(txt)


def test_holes_and_bad_topology_are_rejected(tmp_path):
    truth = make_shot(tmp_path / "s.usda")
    stage = truth["stage"]
    hair = UsdGeom.Mesh(stage.GetPrimAtPath("/Char/Hair"))
    hair.CreateHoleIndicesAttr(Vt.IntArray([3]))
    stage.GetRootLayer().Save()
    with pytest.raises(MeshError, match="holeIndices"):
        read_shot(tmp_path / "s.usda")
    hair.GetHoleIndicesAttr().Clear()
    counts = list(hair.GetFaceVertexCountsAttr().Get())
    counts[0] = 5
    hair.GetFaceVertexCountsAttr().Set(Vt.IntArray(counts))
    stage.GetRootLayer().Save()
    with pytest.raises(MeshError, match="inconsistent"):
        read_shot(tmp_path / "s.usda")


def test_missing_meters_per_unit_warns_and_uses_fallback(tmp_path):
    make_shot(tmp_path / "s.usda", meters_per_unit=None)
    shot = read_shot(tmp_path / "s.usda")
    assert shot.meters_per_unit == 0.01
    assert any("metersPerUnit" in w for w in shot.warnings)


def test_absurd_units_suggest_the_right_one(tmp_path):
    truth = make_shot(tmp_path / "s.usda", meters_per_unit=0.01)  # written in centimetres
    stage = truth["stage"]
    UsdGeom.SetStageMetersPerUnit(stage, 10.0)  # ... but labelled decametres: 2 km of hair
    stage.GetRootLayer().Save()
    with pytest.raises(StageError, match=r"Are the units right\? metersPerUnit = 0\.01 \(centimetres\) would"):
        read_shot(tmp_path / "s.usda")
    UsdGeom.SetStageMetersPerUnit(stage, 1e-6)  # 0.02 mm of hair
    stage.GetRootLayer().Save()
    with pytest.raises(StageError, match=r"metersPerUnit = 0\.01 \(centimetres\) would"):
        read_shot(tmp_path / "s.usda")


def test_time_sampled_points(tmp_path):
    truth = make_shot(tmp_path / "s.usda")
    stage = truth["stage"]
    attr = UsdGeom.Mesh(stage.GetPrimAtPath("/Char/Hair")).GetPointsAttr()
    pts = np.asarray(attr.Get())
    attr.Clear()
    attr.Set(Vt.Vec3fArray.FromNumpy(pts), 1.0)
    attr.Set(Vt.Vec3fArray.FromNumpy(pts + np.float32(1.0)), 10.0)
    stage.GetRootLayer().Save()
    with pytest.raises(StageError, match="--frame"):
        read_shot(tmp_path / "s.usda")
    shot = read_shot(tmp_path / "s.usda", frame=10.0)
    np.testing.assert_allclose(shot.hair.points, truth["hair"] + 10.0, atol=1e-3)
    stage.SetStartTimeCode(1.0)
    stage.SetEndTimeCode(10.0)
    stage.GetRootLayer().Save()
    shot = read_shot(tmp_path / "s.usda")
    assert shot.time == 1.0
    np.testing.assert_allclose(shot.hair.points, truth["hair"], atol=1e-3)


def test_summary_reports_sizes_in_mm(tmp_path):
    make_shot(tmp_path / "s.usda", meters_per_unit=1.0)
    info = read_shot(tmp_path / "s.usda").summary()
    assert info["head"]["size_mm"] == pytest.approx([180.0, 180.0, 180.0], abs=0.01)
    assert info["scalp"]["faces"] > 0 and info["parting"]["vertices"] > 0
