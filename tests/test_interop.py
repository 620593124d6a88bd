"""Groom-tool conventions, curve options, previews, reports and the Python API."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom

import usdhair
from usdhair.errors import InputError
from usdhair.geometry import MeshProximity
from usdhair.interop import parting_side, skin_binding, tapered_widths, with_point_count
from usdhair.mesh import TriangleMesh, triangulate
from usdhair.usd.validate import validation_errors
from usdhair.usd.writer import read_guides


def _quad_and_triangle():
    pts = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0], [20, 0, 0]], dtype=float)
    counts = np.array([4, 3])
    idx = np.array([0, 1, 2, 3, 1, 4, 2])
    tris, face = triangulate(counts, idx, len(pts))
    return TriangleMesh(pts, tris, face, 2, "/head", counts, idx)


def test_skin_binding_on_quads_and_triangles():
    head = _quad_and_triangle()
    prox = MeshProximity(head.points, head.triangles)
    roots = np.array([[2.5, 7.5, 0.0], [12.0, 2.0, 0.0]])
    st_vertex = (np.array([[0, 0], [1, 0], [1, 1], [0, 1], [2, 0]], dtype=float), "vertex")
    skin = skin_binding(roots, head, prox, st_vertex)
    np.testing.assert_array_equal(skin.face, [0, 1])
    np.testing.assert_allclose(skin.uv[0], [0.25, 0.75], atol=1e-9)           # bilinear on the quad
    # on the triangle (1, 4, 2): p = a + u (b - a) + v (c - a) with a=(10,0), b=(20,0), c=(10,10)
    np.testing.assert_allclose(skin.uv[1], [0.2, 0.2], atol=1e-9)
    np.testing.assert_allclose(skin.st[0], [0.25, 0.75], atol=1e-9)
    fv = (np.array([[0, 0], [1, 0], [1, 1], [0, 1], [5, 5], [6, 5], [5, 6]], dtype=float), "faceVarying")
    skin = skin_binding(roots, head, prox, fv)
    np.testing.assert_allclose(skin.st[1], [5.2, 5.2], atol=1e-9)


def test_parting_side_and_widths():
    part = np.array([[0.0, 100.0, z] for z in np.linspace(-60, 60, 13)])
    pts = np.array([[30.0, 80.0, 0.0], [-30.0, 80.0, 10.0], [5.0, 90.0, -40.0]])
    side = parting_side(pts, part, np.array([0.0, -1.0, 0.0]))
    assert side.tolist() == [1, -1, 1]
    assert parting_side(pts, None, np.array([0.0, -1.0, 0.0])).tolist() == [0, 0, 0]
    line = np.stack([np.linspace(0, 10, 6), np.zeros(6), np.zeros(6)], 1)
    w = tapered_widths([line], 0.5, 0.2)
    np.testing.assert_allclose(w, np.linspace(0.5, 0.1, 6))
    (c,) = with_point_count([line], 11)
    assert len(c) == 11 and np.allclose(np.diff(c[:, 0]), 1.0)


@pytest.fixture(scope="module")
def tiny_copy(samples_dir, tmp_path_factory):
    d = tmp_path_factory.mktemp("tiny")
    shutil.copy(samples_dir / "tiny_groove.usda", d / "tiny.usda")
    return d / "tiny.usda"


def test_houdini_and_blender_primvars(tiny_copy):
    res = usdhair.process(tiny_copy, output=tiny_copy.with_name("a.usda"))
    g = read_guides(res.output)
    n = len(g["counts"])
    skin = g["dcc_primvars"]["skinprim"]
    uv = g["dcc_primvars"]["skinprimuv"]
    assert skin.shape == (n,) and uv.shape == (n, 2) and np.all(skin >= 0)
    # the root lies on the face skinprim names, at skinprimuv
    shot = usdhair.usd.reader.read_shot(tiny_copy)
    tri_of_face = {int(f): i for i, f in enumerate(shot.head.tri_face)}
    for k in range(n):
        t = shot.head.triangles[tri_of_face[int(skin[k])]]
        a, b, c = shot.head.points[t]
        p = a + uv[k, 0] * (b - a) + uv[k, 1] * (c - a)
        assert np.linalg.norm(p - res.result.curves[k][0]) < 0.05
    region = g["primvars"]["region"][g["primvars"]["strategy"] == "shortest"]
    assert sorted(set(region.tolist())) == [-1, 1] and (region == 1).sum() == (region == -1).sum()
    assert g["widths"][0] > g["widths"][-1]  # tapering to the tip
    assert "surface_uv_coordinate" not in g["dcc_primvars"]  # the sample head has no st


@pytest.mark.parametrize("sets,check", [
    ({"output.curve_type": "bspline", "output.purpose": "guide"},
     lambda g: g["prim"] == "BasisCurves" and g["basis"] == "bspline" and g["wrap"] == "pinned"
     and g["type"] == "cubic" and g["purpose"] == "guide"),
    ({"output.curve_type": "catmullRom"}, lambda g: g["basis"] == "catmullRom" and g["wrap"] == "pinned"),
    ({"output.point_count": 12}, lambda g: set(g["counts"].tolist()) == {12} and g["type"] == "linear"),
    ({"output.curve_type": "nurbs"}, lambda g: g["prim"] == "NurbsCurves"),
])
def test_curve_options(tiny_copy, sets, check):
    res = usdhair.process(tiny_copy, output=tiny_copy.with_name("opt.usda"), sets=sets)
    g = read_guides(res.output)
    assert check(g), g
    assert validation_errors(res.output, include_warnings=True) == []
    if sets.get("output.curve_type") == "nurbs":
        stage = Usd.Stage.Open(str(res.output))
        nc = UsdGeom.NurbsCurves(stage.GetPrimAtPath(res.guides_path))
        order = list(nc.GetOrderAttr().Get())
        knots = np.asarray(nc.GetKnotsAttr().Get())
        counts = np.asarray(nc.GetCurveVertexCountsAttr().Get())
        assert set(order) == {6} and len(knots) == int((counts + 6).sum())
        # the curve starts at its root: clamped knots, first control point = root
        first = np.asarray(nc.GetPointsAttr().Get())[0]
        xf = np.asarray(UsdGeom.XformCache().GetLocalToWorldTransform(stage.GetPrimAtPath(res.guides_path).GetParent()))
        np.testing.assert_allclose((first @ xf[:3, :3] + xf[3, :3]) * 10.0, res.result.curves[0][0], atol=0.01)


def test_preview_and_report(tiny_copy, tmp_path):
    from matplotlib import image

    from usdhair.cli import main

    out = tmp_path / "r.hair.usda"
    assert main(["process", str(tiny_copy), "-o", str(out), "--preview", "--report", str(tmp_path / "r.html"),
                 "-q"]) == 0
    png = out.with_suffix(".png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    h, w = image.imread(png).shape[:2]
    assert w > 2 * h > 200
    text = (tmp_path / "r.html").read_text()
    assert "data:image/png;base64," in text and "curvature" in text and "Parameters" in text
    assert main(["process", str(tiny_copy), "-o", str(out), "--report", str(tmp_path / "r.json"), "-q"]) == 0
    data = json.loads((tmp_path / "r.json").read_text())
    assert data["guides"] == data["summary"]["guides_out"] + data["summary"]["completion"]["traced"]
    assert "scalp" in data["summary"]
    assert not any("not on the scalp" in w for w in data["warnings"])
    steered = data["summary"]["scalp"]["steered"]
    assert any(f"{steered} guide(s) needed steering" in w for w in data["warnings"]) == (steered > 0)
    assert main(["preview", str(out), "-o", str(tmp_path / "p.png"), "--colour-by", "region", "-q"]) == 0
    assert (tmp_path / "p.png").stat().st_size > 1000
    assert main(["preview", str(out), "--colour-by", "nope", "-q"]) == 2


def test_python_api_takes_a_stage(tiny_copy):
    stage = Usd.Stage.Open(str(tiny_copy))
    res = usdhair.process(stage, output=tiny_copy.with_name("api.usda"))
    assert res.result.summary["guides_out"] == 8  # from curvature analysis
    assert len(res.result.curves) == 8 + res.result.summary["completion"]["traced"]
    with pytest.raises(InputError, match="in-memory stage"):
        usdhair.process(Usd.Stage.CreateInMemory())
    stage.GetPrimAtPath("/Character").SetMetadata("comment", "unsaved")
    with pytest.raises(InputError, match="unsaved edits"):
        usdhair.process(stage)


def test_blender_imports_the_layer(tiny_copy, tmp_path):
    bpy = pytest.importorskip("bpy")
    res = usdhair.process(tiny_copy, output=tmp_path / "b.hair.usda")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.usd_import(filepath=str(res.output))
    curves = [o for o in bpy.data.objects if o.type == "CURVES"]
    assert curves and sum(len(o.data.curves) for o in curves) == len(res.result.curves)
    volumes = [o for o in bpy.data.objects if o.type == "VOLUME"]
    assert volumes
    volumes[0].data.grids.load()
    assert "flow" in [g.name for g in volumes[0].data.grids]
