"""The output layer: round trip, conventions, validators, VDB fields, atomicity."""

from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdVol

from usdhair import vdb
from usdhair.errors import InputError, OutputError
from usdhair.guides import Guides
from usdhair.params import PipelineParams
from usdhair.strands import Strands
from usdhair.usd.reader import read_shot
from usdhair.usd.validate import validation_errors
from usdhair.usd.writer import (default_output, read_flow_volume, read_guides, read_strands, strands_prim_path,
                                write_output)

from ..stagekit import make_shot, sphere


def _curves(n=5):
    """Arcs over the cap (mm, world), root first, at different lengths."""
    out = []
    for i in range(n):
        t = np.linspace(0.05, 0.8 + 0.05 * i, 20 + i)
        phi = 2 * np.pi * i / n
        out.append(np.stack([105 * np.sin(t) * np.cos(phi), 105 * np.cos(t), 105 * np.sin(t) * np.sin(phi)], 1))
    return out


def _guides(n=5, kind="shortest", **attrs):
    return Guides.make(_curves(n), kind, **attrs)


def _to_world_mm(back, points):
    xf = back["parent_to_world"]
    return (points @ xf[:3, :3] + xf[3, :3]) * back["mm_per_unit"]


@pytest.fixture
def shot(tmp_path):
    make_shot(tmp_path / "shot.usda", meters_per_unit=0.01, parent_xform=((2.0, 150.0, 1.0), 30.0, 1.5))
    return read_shot(tmp_path / "shot.usda")


def _grids():
    pts, tris = sphere(90.0, 3)
    sdf = vdb.level_set_from_mesh(pts, tris, voxel_size=2.0, half_width=3.0, name="headSdf")
    vals = np.zeros((6, 5, 4, 3), dtype=np.float32)
    vals[..., 0] = 1.0
    flow = vdb.grid_from_dense(vals, index_origin=(-3, 30, -2), index_to_world=vdb.index_to_world_matrix(3.0),
                               name="flow")
    return {"flow": flow, "headSdf": sdf}


def test_round_trip_points_in_parent_space_and_stage_units(shot, tmp_path):
    curves = _curves()
    guides = Guides.make(curves, ["shortest", "skeleton", "groove", "field", "shortest"],
                         connected=[0, 1, 0, 0, 1], skinprim=[4, 3, 2, 1, 0],
                         skinprimuv=[[0.1, 0.2], [0.3, 0.4], [0.5, 0.25], [0.0, 1.0], [0.6, 0.1]],
                         rootDistance=[0.1, 0.2, 0.3, 0.4, 0.5], group=[7, 7, 8, 8, 9])
    out = write_output(shot, guides, params=PipelineParams())
    assert out.layer == tmp_path / "shot.hair.usda" == default_output(tmp_path / "shot.usda")
    back = read_guides(out.layer)
    assert back["path"] == "/Char/Guides" and back["type"] == "linear" and back["wrap"] == "nonperiodic"
    assert back["mm_per_unit"] == pytest.approx(shot.mm_per_unit)
    np.testing.assert_allclose(back["parent_to_world"], shot.hair_parent_to_world, atol=1e-9)
    np.testing.assert_array_equal(back["counts"], [len(c) for c in curves])
    # Back to mm world through the parent transform: equal within float32 precision, root first.
    np.testing.assert_allclose(_to_world_mm(back, back["points"]), np.concatenate(curves), atol=2e-3)
    for got, want in zip(back["curves"], curves):
        np.testing.assert_allclose(_to_world_mm(back, got[0]), want[0], atol=2e-3)
    # The record's kind and attributes become per-curve primvars under their declared names.
    pv, dcc = back["primvars"], back["dcc_primvars"]
    assert list(pv["strategy"]) == ["shortest", "skeleton", "groove", "field", "shortest"]
    np.testing.assert_array_equal(pv["guideId"], np.arange(5))
    np.testing.assert_array_equal(pv["connected"], [0, 1, 0, 0, 1])
    np.testing.assert_array_equal(dcc["skinprim"], [4, 3, 2, 1, 0])
    np.testing.assert_allclose(dcc["skinprimuv"], guides.get("skinprimuv"), atol=1e-7)
    # provenance-only attributes are not written
    assert "group" not in pv and "rootDistance" not in pv and "group" not in dcc
    assert back["custom"]["hair"] == "/Char/Hair" and back["custom"]["head"] == "/Char/Head"


def test_custom_layer_data_records_the_params_used(shot, tmp_path):
    p = PipelineParams().replace({"curvature.threshold": -0.07, "connection.end_points": 12,
                                  "completion.enabled": False, "guides.strategy": "skeleton",
                                  "output.width": 0.3, "output.tip_width": 0.5})
    out = write_output(shot, _guides(), params=p)
    recorded = read_guides(out.layer)["custom"]["params"]
    flat = {f"{s}.{k}": v for s, kv in recorded.items() for k, v in kv.items()}
    assert sorted(flat) == PipelineParams.valid_keys()
    assert PipelineParams().replace(flat) == p
    # ... and the curves are written as those params say: root width 0.3 mm, tip 0.5 of it
    widths = read_guides(out.layer)["widths"] * shot.mm_per_unit
    n0 = len(_curves()[0])
    assert widths[0] == pytest.approx(0.3, rel=1e-6) and widths[n0 - 1] == pytest.approx(0.15, rel=1e-6)


def test_layer_conventions_and_composition(shot, tmp_path):
    out = write_output(shot, _guides())
    layer = Sdf.Layer.FindOrOpen(str(out.layer))
    assert list(layer.subLayerPaths) == ["./shot.usda"]
    assert layer.defaultPrim == "Char"
    assert layer.pseudoRoot.GetInfo("upAxis") == "Y" and layer.pseudoRoot.GetInfo("metersPerUnit") == 0.01
    assert layer.GetPrimAtPath("/Char").specifier == Sdf.SpecifierOver
    spec = layer.GetPrimAtPath("/Char/Guides")
    assert spec.specifier == Sdf.SpecifierDef and spec.typeName == "BasisCurves"
    stage = Usd.Stage.Open(str(out.layer))
    # Opening the layer alone shows sculpt, head and guides.
    assert stage.GetPrimAtPath("/Char/Hair").IsA(UsdGeom.Mesh)
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/Char/Guides"))
    assert "HairGuidesAPI" in curves.GetPrim().GetAppliedSchemas()
    assert curves.GetPrim().GetRelationship("usdhair:head").GetTargets() == [Sdf.Path("/Char/Head")]
    assert curves.GetPrim().GetRelationship("usdhair:sculpt").GetTargets() == [Sdf.Path("/Char/Hair")]
    ext = np.asarray(curves.GetExtentAttr().Get())
    pts = np.asarray(curves.GetPointsAttr().Get())
    assert np.all(ext[0] <= pts.min(axis=0)) and np.all(ext[1] >= pts.max(axis=0))
    computed = np.asarray(UsdGeom.Boundable.ComputeExtentFromPlugins(curves, Usd.TimeCode.Default()))
    np.testing.assert_allclose(ext, computed, atol=1e-5)
    assert validation_errors(out.layer, include_warnings=True) == []


def test_validators_do_report_errors(tmp_path):
    broken = tmp_path / "broken.usda"
    broken.write_text('#usda 1.0\n(\n    subLayers = [@./missing.usda@]\n)\n')
    assert validation_errors(broken)


def test_overlay_only_writes_only_new_opinions(shot):
    out = write_output(shot, _guides(), overlay_only=True)
    layer = Sdf.Layer.FindOrOpen(str(out.layer))
    assert list(layer.subLayerPaths) == []
    assert [p.name for p in layer.rootPrims] == ["Char"]
    assert [c.name for c in layer.GetPrimAtPath("/Char").nameChildren] == ["Guides"]


def test_input_is_never_modified(shot, tmp_path):
    src = tmp_path / "shot.usda"
    before = (src.read_bytes(), os.stat(src).st_mtime_ns)
    write_output(shot, _guides(), grids=_grids())
    assert (src.read_bytes(), os.stat(src).st_mtime_ns) == before


def test_output_path_checks(shot, tmp_path):
    with pytest.raises(OutputError, match="is the input file"):
        write_output(shot, _guides(), output=tmp_path / "shot.usda")
    with pytest.raises(OutputError, match="does not exist"):
        write_output(shot, _guides(), output=tmp_path / "nope" / "out.usda")
    with pytest.raises(OutputError, match="USD extension"):
        write_output(shot, _guides(), output=tmp_path / "out.txt")
    with pytest.raises(OutputError, match="already exists in the input as a Mesh"):
        write_output(shot, _guides(), guides_path="/Char/Hair")
    with pytest.raises(OutputError, match="not an absolute prim path"):
        write_output(shot, _guides(), guides_path="Guides")
    with pytest.raises(OutputError, match="no guide curves"):
        write_output(shot, Guides())
    with pytest.raises(OutputError, match="at least 2 points"):
        write_output(shot, Guides.make([np.zeros((1, 3))], "field"))
    assert not list(tmp_path.glob("*.hair.*")) and not list(tmp_path.glob(".*tmp*"))


def test_guides_path_elsewhere_gets_that_parents_transform(shot, tmp_path):
    curves = _curves()
    out = write_output(shot, Guides.make(curves, "groove"), guides_path="/Groom/Guides")
    back = read_guides(out.layer)
    assert back["path"] == "/Groom/Guides"
    np.testing.assert_allclose(back["parent_to_world"], np.eye(4))
    np.testing.assert_allclose(_to_world_mm(back, back["points"]), np.concatenate(curves), atol=2e-3)


def test_unwritable_directory(shot, tmp_path):
    # a directory nobody can write into, root included (CI runs as root): a path through a file
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="is a file, not a directory"):
        write_output(shot, _guides(), output=blocker / "out.usda")
    assert blocker.read_text() == "x"
    if os.geteuid() != 0:  # and a read-only directory, where permissions bind
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        with pytest.raises(OutputError, match="not writable"):
            write_output(shot, _guides(), output=ro / "out.usda")


def test_failed_write_leaves_previous_output_and_no_temp_files(shot, tmp_path, monkeypatch):
    good = write_output(shot, _guides(), grids=_grids())
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    def boom(*a, **k):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(vdb, "write_grids", boom)
    with pytest.raises(OutputError, match="No space left"):
        write_output(shot, _guides(3), grids=_grids())
    after = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert after == before
    assert good.layer.exists() and good.vdb.exists()


def test_volume_fields_reference_the_vdb(shot, tmp_path):
    grids = _grids()
    out = write_output(shot, _guides(), grids=grids)
    assert out.vdb == tmp_path / "shot.hair.vdb" and out.volume_path == "/Char/HairFlow"
    stage = Usd.Stage.Open(str(out.layer))
    vol = UsdVol.Volume(stage.GetPrimAtPath("/Char/HairFlow"))
    fields = vol.GetFieldPaths()
    assert set(fields) == {"flow", "headSdf"}
    flow = UsdVol.OpenVDBAsset(stage.GetPrimAtPath(fields["flow"]))
    assert flow.GetFieldNameAttr().Get() == "flow"
    assert flow.GetFieldDataTypeAttr().Get() == "float3"
    assert flow.GetVectorDataRoleHintAttr().Get() == "Vector"
    assert flow.GetFilePathAttr().Get().path == "./shot.hair.vdb"
    sdf = UsdVol.OpenVDBAsset(stage.GetPrimAtPath(fields["headSdf"]))
    assert sdf.GetFieldDataTypeAttr().Get() == "float" and sdf.GetFieldClassAttr().Get() == "levelSet"
    assert validation_errors(out.layer, include_warnings=True) == []
    # The grids, read back: transforms in the Volume's local space (stage units).
    back, meta = vdb.read_grids(out.vdb)
    assert set(back) == {"flow", "headSdf"} and meta["usdhair_version"]
    xf = shot.hair_parent_to_world
    m_file = vdb.grid_index_to_world(back["headSdf"])
    m_mm = vdb.grid_index_to_world(grids["headSdf"])
    # index -> local (stage units) -> world (stage units) -> mm equals index -> mm
    np.testing.assert_allclose(m_file @ xf @ np.diag([10, 10, 10, 1.0]), m_mm, atol=1e-6)
    # Distances are in stage units of the local space: 2 mm voxels, band of 3 voxels, scale 1.5, cm.
    assert back["headSdf"].background == pytest.approx(6.0 / 10.0 / 1.5, rel=1e-6)
    # Flow directions are re-expressed in the local frame: world +x seen from a parent rotated
    # 30 degrees about y, as Gf computes it.
    arr, _ = vdb.grid_to_dense(back["flow"])
    local_x = Gf.Matrix4d().SetRotate(Gf.Rotation(Gf.Vec3d(0, 1, 0), 30.0)).GetInverse().TransformDir(Gf.Vec3d(1, 0, 0))
    np.testing.assert_allclose(arr.reshape(-1, 3), np.tile(np.array(local_x), (arr.size // 3, 1)), atol=1e-6)


def test_read_flow_volume_locates_the_field_and_its_frame(shot, tmp_path):
    out = write_output(shot, _guides(), grids=_grids())
    where = read_flow_volume(out.layer)
    assert os.path.samefile(where["vdb"], out.vdb) and where["field"] == "flow"
    assert where["mm_per_unit"] == pytest.approx(10.0)
    np.testing.assert_allclose(where["parent_to_world"], shot.hair_parent_to_world, atol=1e-9)
    # What it says is enough to get the field back in mm world: the flow was world +x at
    # world (mm) positions -9..6 mm in x, 90..102 in y (index origin (-3, 30, -2), 3 mm voxels).
    grids, _ = vdb.read_grids(where["vdb"])
    grid = grids[where["field"]]
    arr, origin = vdb.grid_to_dense(grid)
    xf = where["parent_to_world"]
    dirs = arr.reshape(-1, 3) @ xf[:3, :3]
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    np.testing.assert_allclose(dirs, np.tile([1.0, 0.0, 0.0], (len(dirs), 1)), atol=1e-6)
    m = vdb.grid_index_to_world(grid) @ xf @ np.diag([where["mm_per_unit"]] * 3 + [1.0])
    corner = np.append(np.asarray(origin, dtype=float), 1.0) @ m
    np.testing.assert_allclose(corner[:3], [-9.0, 90.0, -6.0], atol=1e-4)
    # the headSdf field too; a layer without grids has none
    assert read_flow_volume(out.layer, "headSdf")["field"] == "headSdf"
    assert read_flow_volume(out.layer, "nope") is None
    plain = write_output(shot, _guides(), output=tmp_path / "plain.usda")
    assert read_flow_volume(plain.layer) is None


def test_reading_back_a_missing_or_damaged_layer_is_an_input_error(shot, tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        read_guides(tmp_path / "missing.usda")
    bad = tmp_path / "bad.usda"
    bad.write_text('#usda 1.0\ndef BasisCurves "x" {\n')
    with pytest.raises(InputError, match="not a USD layer"):
        read_guides(bad)
    with pytest.raises(OutputError, match="expected one prim with HairGuidesAPI, found 0"):
        read_guides(tmp_path / "shot.usda")


@pytest.mark.skipif(shutil.which("vdb_print") is None, reason="vdb_print (libopenvdb-tools) not installed")
def test_vdb_print_reads_the_file(shot):
    out = write_output(shot, _guides(), grids=_grids())
    res = subprocess.run(["vdb_print", "-l", str(out.vdb)], capture_output=True, text=True, check=True)
    assert "Name: flow" in res.stdout and "Name: headSdf" in res.stdout
    assert "vec3s" in res.stdout and "level set" in res.stdout.lower()


def test_same_input_gives_identical_files(shot, tmp_path):
    a = write_output(shot, _guides(), output=tmp_path / "a.usda", grids=_grids())
    b = write_output(shot, _guides(), output=tmp_path / "b.usda", grids=_grids())
    assert a.vdb.read_bytes() == b.vdb.read_bytes()
    assert a.layer.read_text().replace("./a.vdb", "X") == b.layer.read_text().replace("./b.vdb", "X")


@pytest.mark.parametrize("scale", [0.1, 2.54])
def test_a_level_sets_values_scaled_for_the_file_are_those_of_a_callback_per_voxel(tmp_path, scale):
    # the dense rebuild (vdb._scale_values) against OpenVDB's mapAll: the same active voxels,
    # values, background and inside/outside signs, and the same bytes on disk
    pts, tris = sphere(90.0, 3)
    sdf = vdb.level_set_from_mesh(pts, tris, voxel_size=2.0, half_width=3.0, name="headSdf")
    before = vdb.grid_to_dense(sdf)[0]
    ref = sdf.deepCopy()
    ref.mapAll(lambda v: v * scale)
    ref.background = sdf.background * scale
    vdb.write_grids(tmp_path / "a.vdb", [ref])
    vdb.write_grids(tmp_path / "b.vdb", [sdf], value_scale={"headSdf": scale})
    back = vdb.read_grids(tmp_path / "b.vdb")[0]["headSdf"]
    assert back.activeVoxelCount() == sdf.activeVoxelCount() == ref.activeVoxelCount()
    assert back.background == pytest.approx(3.0 * 2.0 * scale) and vdb.is_level_set(back)
    a, lo_a = vdb.grid_to_dense(ref)
    b, lo_b = vdb.grid_to_dense(back)
    np.testing.assert_array_equal(lo_a, lo_b)
    np.testing.assert_array_equal(a, b)
    acc = back.getConstAccessor()
    assert acc.getValue((0, 0, 0)) == -back.background and acc.getValue((200, 0, 0)) == back.background
    assert (tmp_path / "a.vdb").read_bytes() == (tmp_path / "b.vdb").read_bytes()
    # and the grid handed in is not changed
    np.testing.assert_array_equal(vdb.grid_to_dense(sdf)[0], before)


# ---------------------------------------------------------------------------- strands
def _strands(k=3):
    """Strands over the cap (mm, world): 8 points each, every one following guides 0..k-1."""
    curves = [c[:8] + [0.5 * i, 0.0, 0.3 * i] for i, c in enumerate(_curves(6))]
    n = len(curves)
    idx = np.tile(np.arange(k), (n, 1))
    w = np.tile(np.linspace(2.0, 1.0, k) / np.linspace(2.0, 1.0, k).sum(), (n, 1))
    return Strands(np.concatenate(curves), np.full(n, 8), idx, w, np.ones(n), np.arange(n),
                   skinprim=np.arange(n) + 10, skinprimuv=np.full((n, 2), 0.25), surface_uv=np.full((n, 2), 0.5))


@pytest.mark.parametrize("curve_type,basis", [("linear", None), ("catmullRom", "catmullRom"), ("nurbs", "bspline")])
def test_strands_round_trip_beside_the_guides(shot, curve_type, basis):
    st = _strands()
    p = PipelineParams().replace({"output.curve_type": curve_type, "strands.root_width": 0.08,
                                  "strands.tip_width": 0.02})
    out = write_output(shot, _guides(), params=p, strands=st)
    assert out.strands_path == "/Char/HairStrands"
    assert validation_errors(out.layer, include_warnings=True) == []
    back = read_strands(out.layer)
    assert back["path"] == out.strands_path and back["guides"] == [out.guides_path]
    assert back["purpose"] == "render"
    assert (back["type"], back["wrap"]) == (("linear", "nonperiodic") if basis is None else ("cubic", "pinned"))
    assert basis is None or back["basis"] == basis
    np.testing.assert_array_equal(back["counts"], st.counts)
    np.testing.assert_allclose(_to_world_mm(back, back["points"]), st.points, atol=2e-3)
    np.testing.assert_array_equal(back["guide_indices"], st.guide_indices)
    np.testing.assert_allclose(back["guide_weights"], st.guide_weights, atol=1e-7)
    dcc = back["dcc_primvars"]
    np.testing.assert_array_equal(dcc["skinprim"], st.skinprim)
    np.testing.assert_allclose(dcc["skinprimuv"], st.skinprimuv, atol=1e-7)
    np.testing.assert_allclose(dcc["surface_uv_coordinate"], st.surface_uv, atol=1e-7)
    # widths in mm, from the root's to the tip's
    w = back["widths"] * back["mm_per_unit"]
    assert w[0] == pytest.approx(0.08, rel=1e-6) and w[7] == pytest.approx(0.02, rel=1e-5)
    # the guides of a layer with strands are guides for viewports, hidden from renders
    assert read_guides(out.layer)["purpose"] == "guide"
    stage = Usd.Stage.Open(str(out.layer))
    pv = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath(out.strands_path)).GetPrimvar("usdhair:guideIndices")
    assert pv.GetElementSize() == 3 and pv.GetInterpolation() == UsdGeom.Tokens.uniform


def test_a_text_layers_strands_go_into_a_binary_layer_beside_it(shot, tmp_path):
    out = write_output(shot, _guides(), strands=_strands())
    assert out.strands_layer == tmp_path / "shot.hair.strands.usdc" and out.strands_layer.exists()
    layer = Sdf.Layer.FindOrOpen(str(out.layer))
    assert list(layer.subLayerPaths) == ["./shot.hair.strands.usdc", "./shot.usda"]
    assert layer.GetPrimAtPath("/Char/HairStrands") is None
    side = Sdf.Layer.FindOrOpen(str(out.strands_layer))
    assert side.GetFileFormat().formatId == "usdc" and side.GetPrimAtPath("/Char/HairStrands").typeName == "BasisCurves"
    assert side.GetPrimAtPath("/Char").specifier == Sdf.SpecifierOver
    # only the new opinions: the strands layer still, the input no more
    over = write_output(shot, _guides(), strands=_strands(), output=tmp_path / "over.usda", overlay_only=True)
    assert list(Sdf.Layer.FindOrOpen(str(over.layer)).subLayerPaths) == ["./over.strands.usdc"]
    # a binary output holds its strands itself
    binary = write_output(shot, _guides(), strands=_strands(), output=tmp_path / "b.usdc")
    assert binary.strands_layer is None and not (tmp_path / "b.strands.usdc").exists()
    assert len(read_strands(binary.layer)["counts"]) == len(_strands())
    assert validation_errors(binary.layer, include_warnings=True) == []


def test_guides_keep_an_explicit_purpose_beside_strands(shot):
    out = write_output(shot, _guides(), params=PipelineParams().replace({"output.purpose": "default"}),
                       strands=_strands())
    assert read_guides(out.layer)["purpose"] == "default" and read_strands(out.layer)["purpose"] == "render"
    # and without strands the automatic purpose is the default one, and there is no strands prim
    out = write_output(shot, _guides())
    assert read_guides(out.layer)["purpose"] == "default" and read_strands(out.layer) is None


def test_strands_never_take_a_path_the_shot_uses(tmp_path):
    make_shot(tmp_path / "shot.usda", hair_name="HairStrands")
    shot = read_shot(tmp_path / "shot.usda")
    with pytest.raises(OutputError, match=r"/Char/HairStrands already exists in the input as a Mesh.*--strands-path"):
        write_output(shot, _guides(), strands=_strands())
    for taken, what in (("/Char/Head", "already exists in the input as a Mesh"), ("/Char/Guides", "output also"),
                        ("/Char/Guides/Tips", "output also"), ("/Char/HairFlow", "output also"),
                        ("Char/Strands", "not an absolute prim path")):
        with pytest.raises(OutputError, match=what):
            strands_prim_path(shot, taken, None)
    assert not (tmp_path / "shot.hair.usda").exists()
    # elsewhere they are written, and the sculpt named HairStrands is still the input's mesh
    source = Usd.Stage.Open(str(tmp_path / "shot.usda"))
    before = np.asarray(UsdGeom.Mesh(source.GetPrimAtPath("/Char/HairStrands")).GetPointsAttr().Get())
    out = write_output(shot, _guides(), strands=_strands(), strands_path="/Char/Groom/Strands")
    stage = Usd.Stage.Open(str(out.layer))
    assert out.strands_path == "/Char/Groom/Strands" and stage.GetPrimAtPath(out.strands_path).IsA(UsdGeom.BasisCurves)
    sculpt = stage.GetPrimAtPath("/Char/HairStrands")
    assert sculpt.IsA(UsdGeom.Mesh)
    np.testing.assert_array_equal(np.asarray(UsdGeom.Mesh(sculpt).GetPointsAttr().Get()), before)
    for written in (out.layer, out.strands_layer):
        assert Sdf.Layer.FindOrOpen(str(written)).GetPrimAtPath("/Char/HairStrands") is None
    assert validation_errors(out.layer, include_warnings=True) == []
