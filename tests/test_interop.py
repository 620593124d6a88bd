"""Groom-tool conventions, curve options, previews, reports and the Python API."""

from __future__ import annotations

import json
import shutil
from types import SimpleNamespace

import numpy as np
import pytest
from pxr import Usd, UsdGeom

import usdhair
from usdhair.errors import InputError
from usdhair.evaluate import part_crossings
from usdhair.geometry import MeshProximity
from usdhair.guides import Guides
from usdhair.interop import parting_side, skin_binding, tapered_widths, with_point_count
from usdhair.mesh import TriangleMesh, triangulate
from usdhair.params import PipelineParams, load_params
from usdhair.report import report_data, write_report
from usdhair.usd.reader import read_shot
from usdhair.usd.validate import validation_errors
from usdhair.usd.writer import read_guides, read_strands, write_output


# ---------------------------------------------------------------------------- skin binding
def point_on_face(head: TriangleMesh, face: int, uv) -> np.ndarray | None:
    """Where (u, v) on the head's authored polygon ``face`` is, by the convention groom tools
    read: barycentric on triangles (weights of corners 1 and 2), bilinear on quads; None on
    larger polygons (whose (u, v) depend on the fan triangle)."""
    counts, idx = head.face_counts, head.face_indices
    start = int(np.concatenate([[0], np.cumsum(counts)[:-1]])[face])
    n = int(counts[face])
    c = head.points[idx[start:start + n]]
    u, v = float(uv[0]), float(uv[1])
    if n == 3:
        return c[0] + u * (c[1] - c[0]) + v * (c[2] - c[0])
    if n == 4:
        return (1 - u) * (1 - v) * c[0] + u * (1 - v) * c[1] + u * v * c[2] + (1 - u) * v * c[3]
    return None


def check_binding(roots: np.ndarray, head: TriangleMesh, face: np.ndarray, uv: np.ndarray, tol: float) -> np.ndarray:
    """Every root binds to an authored face of the head, and (u, v) on it is the point of the
    head closest to the root. Returns the roots' distances to the head."""
    face = np.asarray(face)
    assert face.shape == (len(roots),) and uv.shape == (len(roots), 2)
    assert np.issubdtype(face.dtype, np.integer)
    assert face.min() >= 0 and face.max() < head.face_count, (face.min(), face.max(), head.face_count)
    _, dist, _ = MeshProximity(head.points, head.triangles).query(roots)
    checked = 0
    for k, root in enumerate(roots):
        p = point_on_face(head, int(face[k]), uv[k])
        if p is None:
            continue
        checked += 1
        # p is on the face: it is the closest point exactly when it is as far as the head
        assert abs(np.linalg.norm(p - root) - dist[k]) <= tol, (k, np.linalg.norm(p - root), dist[k])
    assert checked == len(roots) or np.any(head.face_counts > 4)
    return dist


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
    skin = skin_binding(roots, head, st_vertex, proximity=prox)
    np.testing.assert_array_equal(skin.face, [0, 1])
    np.testing.assert_allclose(skin.uv[0], [0.25, 0.75], atol=1e-9)           # bilinear on the quad
    # on the triangle (1, 4, 2): p = a + u (b - a) + v (c - a) with a=(10,0), b=(20,0), c=(10,10)
    np.testing.assert_allclose(skin.uv[1], [0.2, 0.2], atol=1e-9)
    np.testing.assert_allclose(skin.st[0], [0.25, 0.75], atol=1e-9)
    np.testing.assert_allclose(skin.st[1], [1.2, 0.2], atol=1e-9)
    fv = (np.array([[0, 0], [1, 0], [1, 1], [0, 1], [5, 5], [6, 5], [5, 6]], dtype=float), "faceVarying")
    skin = skin_binding(roots, head, fv, proximity=prox)
    np.testing.assert_allclose(skin.st[1], [5.2, 5.2], atol=1e-9)
    # without a proximity query it builds its own, with the same answer; without st, no st
    again = skin_binding(roots, head)
    np.testing.assert_array_equal(again.face, skin.face)
    np.testing.assert_allclose(again.uv, skin.uv, atol=1e-12)
    assert again.st is None


def _mixed_planar_head(left_handed: bool) -> TriangleMesh:
    """A strip of a triangle, an irregular quad, a pentagon and a hexagon in z = 0 (mm)."""
    polys = [
        [(0, 0), (8, 0), (3, 7)],
        [(8, 0), (17, 1), (15, 9), (7, 6)],
        [(17, 1), (26, 0), (29, 6), (23, 11), (15, 9)],
        [(26, 0), (34, -2), (40, 3), (38, 10), (32, 12), (29, 6)],
    ]
    pts, idx, counts = [], [], []
    for poly in polys:
        ring = poly[::-1] if left_handed else poly  # authored clockwise when left-handed
        for xy in ring:
            pts.append((*xy, 0.0))
            idx.append(len(pts) - 1)
        counts.append(len(ring))
    pts, idx, counts = np.array(pts, dtype=float), np.array(idx), np.array(counts)
    tris, face = triangulate(counts, idx, len(pts), left_handed=left_handed)
    return TriangleMesh(pts, tris, face, len(counts), "/head", counts, idx)


def _roots_inside_faces(head: TriangleMesh, n: int, seed: int = 0):
    """Random points strictly inside random faces, lifted 0.5 mm off the plane, and their faces
    (drawn from the triangles of non-zero area: the hexagon's fan has one whose corners are
    collinear, on the edge it shares with the pentagon, where either face is as near)."""
    rng = np.random.default_rng(seed)
    tri = head.points[head.triangles]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    tri_ids = rng.choice(np.flatnonzero(area > 1e-9), n)
    w = rng.dirichlet([2.0, 2.0, 2.0], n)
    on = np.einsum("nk,nkd->nd", w, head.points[head.triangles[tri_ids]])
    return on + [0.0, 0.0, 0.5], on, head.tri_face[tri_ids]


@pytest.mark.parametrize("left_handed", [False, True])
def test_skin_binding_reproduces_roots_on_every_polygon_kind(left_handed):
    head = _mixed_planar_head(left_handed)
    roots, on_surface, faces = _roots_inside_faces(head, 200)
    # st an affine function of the position: interpolation on any polygon reproduces it exactly
    A, b = np.array([[0.02, 0.01], [-0.01, 0.03]]), np.array([0.1, 0.2])
    st = head.points[:, :2] @ A + b
    skin = skin_binding(roots, head, (st, "vertex"))
    np.testing.assert_array_equal(skin.face, faces)
    dist = check_binding(roots, head, skin.face, skin.uv, tol=1e-9)
    np.testing.assert_allclose(dist, 0.5, atol=1e-9)
    np.testing.assert_allclose(skin.st, on_surface[:, :2] @ A + b, atol=1e-9)
    # the same values as faceVarying (one per face corner) give the same coordinates
    skin_fv = skin_binding(roots, head, (st[head.face_indices], "faceVarying"))
    np.testing.assert_allclose(skin_fv.st, skin.st, atol=1e-9)
    # (u, v) refer to the corners in their authored order, whatever the winding (check_binding
    # rebuilt the points from that order); roots on every polygon kind were checked
    tq = np.isin(skin.face, [0, 1])
    assert tq.sum() > 20 and (~tq).sum() > 20
    assert np.all((skin.uv[tq] >= -1e-9) & (skin.uv[tq] <= 1 + 1e-9))


@pytest.mark.parametrize("left_handed", [False, True])
def test_skinprimuv_on_larger_polygons_is_the_fan_triangles(left_handed):
    """On polygons of 5+ corners (u, v) are barycentric in the fan triangle (v0, v_k, v_k+1)
    of the authored corners that holds the root."""
    head = _mixed_planar_head(left_handed)
    roots, on_surface, faces = _roots_inside_faces(head, 200, seed=1)
    keep = head.face_counts[faces] >= 5
    roots, on_surface = roots[keep], on_surface[keep]
    skin = skin_binding(roots, head)
    starts = np.concatenate([[0], np.cumsum(head.face_counts)[:-1]])
    for k, (f, uv) in enumerate(zip(skin.face, skin.uv)):
        c = head.points[head.face_indices[starts[f]:starts[f] + head.face_counts[f]]]
        fans = [c[0] + uv[0] * (c[j] - c[0]) + uv[1] * (c[j + 1] - c[0]) for j in range(1, len(c) - 1)]
        assert min(np.linalg.norm(q - on_surface[k]) for q in fans) < 1e-9, (k, uv)


def test_skin_binding_in_bulk_equals_one_root_at_a_time():
    head = _mixed_planar_head(False)
    roots, _, _ = _roots_inside_faces(head, 60, seed=3)
    roots[:, 2] = np.random.default_rng(4).normal(scale=2.0, size=len(roots))  # above and below
    st = (head.points[:, :2] * 0.05, "vertex")
    bulk = skin_binding(roots, head, st)
    for k in range(len(roots)):
        one = skin_binding(roots[k:k + 1], head, st)
        assert one.face[0] == bulk.face[k]
        np.testing.assert_allclose(one.uv[0], bulk.uv[k], atol=1e-12)
        np.testing.assert_allclose(one.st[0], bulk.st[k], atol=1e-12)
    check_binding(roots, head, bulk.face, bulk.uv, tol=1e-9)
    empty = skin_binding(np.zeros((0, 3)), head, st)
    assert empty.face.shape == (0,) and empty.uv.shape == (0, 2)


def _holed_grid() -> TriangleMesh:
    """A 6 x 6 grid of 10 mm quads in z = 0 without its middle 2 x 2 (a hole 20..40 mm)."""
    n = 7
    g = np.arange(n * n).reshape(n, n)
    quads = np.stack([g[:-1, :-1].ravel(), g[1:, :-1].ravel(), g[1:, 1:].ravel(), g[:-1, 1:].ravel()], 1)
    keep = [i for i in range(len(quads)) if not (2 <= i // 6 <= 3 and 2 <= i % 6 <= 3)]
    quads = quads[keep]
    x, y = np.meshgrid(np.arange(n) * 10.0, np.arange(n) * 10.0, indexing="ij")
    pts = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], 1)
    counts = np.full(len(quads), 4)
    tris, face = triangulate(counts, quads.ravel(), len(pts))
    return TriangleMesh(pts, tris, face, len(quads), "/head", counts, quads.ravel())


def test_skin_binding_over_a_hole_binds_to_an_authored_face():
    # a root above the hole binds to a rim face (the head as authored), never to a patch
    # closing the hole, never to -1
    head = _holed_grid()
    roots = np.array([[30.0, 30.0, 1.0], [29.0, 31.0, -2.0], [25.0, 30.0, 0.0], [5.0, 5.0, 0.3]])
    skin = skin_binding(roots, head)
    assert skin.face.min() >= 0 and skin.face.max() < head.face_count
    corners = head.points[head.face_indices.reshape(-1, 4)[skin.face]]
    # the bound face is one nearest the root: a rim face beside the hole for the first three
    _, dist, _ = MeshProximity(head.points, head.triangles).query(roots)
    np.testing.assert_allclose(dist, [np.hypot(10, 1), np.hypot(9, 2), 5.0, 0.3], atol=1e-9)
    for k, root in enumerate(roots):
        lo, hi = corners[k].min(axis=0), corners[k].max(axis=0)
        nearest = np.clip(root, lo, hi)
        assert np.linalg.norm(nearest - root) == pytest.approx(dist[k], abs=1e-9)


def test_skinprimuv_of_a_root_beside_its_face_is_its_closest_point():
    # (u, v) of the closest point on the face, never coordinates outside it that would put
    # the root back over the hole or past the edge
    head = _holed_grid()
    roots = np.array([[30.0, 30.0, 1.0], [25.0, 30.0, 0.0], [-3.0, 12.0, 0.5]])
    skin = skin_binding(roots, head)
    assert np.all((skin.uv >= -1e-9) & (skin.uv <= 1 + 1e-9)), skin.uv
    check_binding(roots, head, skin.face, skin.uv, tol=1e-6)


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


# ---------------------------------------------------------------------------- one run, many checks
SETS = {"output.width": "0.4", "strands.count": "3000"}


@pytest.fixture(scope="module")
def tiny(samples_dir, tmp_path_factory):
    """tiny_groove through the Python API, given an opened stage (one pipeline run for the module)."""
    d = tmp_path_factory.mktemp("tiny")
    path = d / "tiny.usda"
    shutil.copy(samples_dir / "tiny_groove.usda", path)
    stage = Usd.Stage.Open(str(path))
    res = usdhair.process(stage, output=d / "api.hair.usda", sets=SETS)
    return SimpleNamespace(path=path, stage=stage, res=res, shot=read_shot(path), layer=read_guides(res.output))


def test_houdini_and_blender_primvars(tiny):
    g, guides, shot = tiny.layer, tiny.res.result.guides, tiny.shot
    n = len(g["counts"])
    assert n == len(guides)
    skin = g["dcc_primvars"]["skinprim"]
    uv = g["dcc_primvars"]["skinprimuv"]
    assert skin.shape == (n,) and uv.shape == (n, 2)
    # every root binds to one of the head's own faces, and skinprimuv puts it there
    np.testing.assert_array_equal(skin, guides.get("skinprim"))
    dist = check_binding(guides.roots, shot.head, skin, uv.astype(np.float64), tol=2e-3)
    on_scalp = g["primvars"]["rootOnScalp"] == 1
    assert on_scalp.mean() >= 0.9
    assert np.all(dist[on_scalp] <= tiny.res.result.params.scalp.attach_distance + 1e-6)
    # region: the side of the part each guide lies on. The sample is parted along world x = 0
    # (its truth grooves lie at x = +-38 mm): one region value for every guide on each side.
    region = g["primvars"]["region"]
    side = np.sign([c[:, 0].mean() for c in guides.curves])
    clear = np.abs([c[:, 0].mean() for c in guides.curves]) > 2.0
    assert set(np.unique(region).tolist()) == {-1, 1}
    flip = region[clear][0] * side[clear][0]
    np.testing.assert_array_equal(region[clear], flip * side[clear])
    extracted = g["primvars"]["strategy"] != "field"
    assert {-1, 1} <= set(region[extracted].tolist())  # grooves found on both sides
    # widths taper from the root (0.4 mm, as set) to the tip; stage units are cm
    first = g["widths"][: g["counts"][0]] * g["mm_per_unit"]
    assert first[0] == pytest.approx(0.4, rel=1e-6) and first[-1] == pytest.approx(0.4 * 0.2, rel=1e-5)
    assert np.all(np.diff(first) < 0)
    assert "surface_uv_coordinate" not in g["dcc_primvars"]  # the sample head has no st


def test_strands_follow_their_sides_guides_and_bind_to_the_head(tiny):
    res, shot = tiny.res, tiny.shot
    st, guides = res.result.strands, res.result.guides
    back = read_strands(res.output)
    assert len(st) == 3000 == len(back["counts"]) and back["path"] == res.strands_path == "/Character/HairStrands"
    assert back["purpose"] == "render" and tiny.layer["purpose"] == "guide" and back["guides"] == [res.guides_path]
    # the roots bind to the head's own faces, where skinprimuv puts them
    check_binding(st.roots, shot.head, back["dcc_primvars"]["skinprim"],
                  back["dcc_primvars"]["skinprimuv"].astype(np.float64), tol=2e-3)
    # each strand follows guides of its own side of the part, and none crosses it
    idx, w = back["guide_indices"], back["guide_weights"]
    assert idx.shape == (3000, 4) and idx.max() < len(guides) and np.all((idx >= 0) | (w == 0))
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-5)
    region = guides.get("region")[np.maximum(idx, 0)]
    assert set(np.unique(st.side).tolist()) == {-1, 1}
    assert np.all((region == st.side[:, None]) | (w == 0))
    pts = st.points.reshape(len(st), -1, 3)
    assert not part_crossings(pts, shot.hair.points[shot.parting], shot.gravity, inset=0.0).any()
    # what was written is what was grown: mm world through the parent's transform
    xf = back["parent_to_world"]
    np.testing.assert_allclose((back["points"] @ xf[:3, :3] + xf[3, :3]) * back["mm_per_unit"], st.points, atol=2e-3)
    assert tiny.layer["custom"]["summary"]["strands"]["count"] == 3000


def test_params_recorded_in_the_layer_are_the_ones_used(tiny):
    used = tiny.res.result.params
    want, _ = load_params(None, SETS, {"direction.flow": tiny.shot.flow,
                                       "direction.parting_influence": tiny.shot.parting_influence})
    assert used == want and used.output.width == 0.4
    recorded = tiny.layer["custom"]["params"]
    back = PipelineParams().replace({f"{s}.{k}": v for s, kv in recorded.items() for k, v in kv.items()})
    assert back == used
    assert tiny.layer["custom"]["summary"]["guides_out"] == tiny.res.result.summary["guides_out"]


@pytest.mark.parametrize("output,check", [
    ({"output.curve_type": "bspline", "output.purpose": "guide"},
     lambda g: g["prim"] == "BasisCurves" and g["basis"] == "bspline" and g["wrap"] == "pinned"
     and g["type"] == "cubic" and g["purpose"] == "guide"),
    ({"output.curve_type": "catmullRom"}, lambda g: g["basis"] == "catmullRom" and g["wrap"] == "pinned"),
    ({"output.point_count": 12}, lambda g: set(g["counts"].tolist()) == {12} and g["type"] == "linear"),
    ({"output.curve_type": "nurbs"}, lambda g: g["prim"] == "NurbsCurves"),
])
def test_curve_options(tiny, tmp_path, output, check):
    """The run's guides written in each form (the writer alone: the pipeline does not depend
    on the output form)."""
    guides = tiny.res.result.guides
    p = tiny.res.result.params.replace(output)
    out = write_output(tiny.shot, guides, output=tmp_path / "opt.usda", params=p)
    g = read_guides(out.layer)
    assert check(g), g
    assert len(g["counts"]) == len(guides)
    assert validation_errors(out.layer, include_warnings=True) == []
    stage = Usd.Stage.Open(str(out.layer))
    prim = stage.GetPrimAtPath(out.guides_path)
    xf = g["parent_to_world"]
    first = (np.asarray(UsdGeom.Curves(prim).GetPointsAttr().Get())[0] @ xf[:3, :3] + xf[3, :3]) * g["mm_per_unit"]
    # every form starts at the root: pinned cubics and clamped NURBS start at their first point
    np.testing.assert_allclose(first, guides.curves[0][0], atol=0.01)
    if output.get("output.curve_type") == "nurbs":
        nc = UsdGeom.NurbsCurves(prim)
        order = list(nc.GetOrderAttr().Get())
        knots = np.asarray(nc.GetKnotsAttr().Get())
        counts = np.asarray(nc.GetCurveVertexCountsAttr().Get())
        assert set(order) == {6} and len(knots) == int((counts + 6).sum())
        assert len(nc.GetRangesAttr().Get()) == len(counts)


def test_python_api_takes_a_stage(tiny):
    res = tiny.res
    kind = res.result.guides.kind
    # the guides from curvature analysis come first, then those traced from the scalp
    n = res.result.summary["guides_out"]
    assert n == len(res.result.extracted) > 0
    assert np.all(kind[:n] != "field") and np.all(kind[n:] == "field")
    assert len(kind) == n + res.result.summary["completion"]["traced"]
    assert res.output == tiny.path.with_name("api.hair.usda") and res.vdb.exists()
    with pytest.raises(InputError, match="in-memory stage"):
        usdhair.process(Usd.Stage.CreateInMemory())
    tiny.stage.GetPrimAtPath("/Character").SetMetadata("comment", "unsaved")
    try:
        with pytest.raises(InputError, match="unsaved edits"):
            usdhair.process(tiny.stage)
    finally:
        tiny.stage.GetRootLayer().Reload(force=True)


def test_preview_and_report(tiny, tmp_path):
    from matplotlib import image

    from usdhair.cli import main

    out = tmp_path / "r.hair.usda"
    assert main(["process", str(tiny.path), "-o", str(out), "--preview", "--report", str(tmp_path / "r.json"),
                 "--set", "output.point_count=12", "--strands", "500", "-q"]) == 0
    assert set(read_guides(out)["counts"].tolist()) == {12}  # --set reaches the writer
    png = out.with_suffix(".png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    h, w = image.imread(png).shape[:2]
    assert w > 2 * h > 200
    data = json.loads((tmp_path / "r.json").read_text())
    assert data["guides"] == data["summary"]["guides_out"] + data["summary"]["completion"]["traced"]
    assert data["strands"] == data["summary"]["strands"]["count"] == 500 and "strands" in data["timings_s"]
    assert data["params"]["output"]["point_count"] == 12
    assert "scalp" in data["summary"]
    off = data["guides"] - data["summary"]["scalp"]["roots_on_scalp"]
    off_warning = f"{off} of {data['guides']} guide roots are not on the scalp"
    assert any(off_warning in w for w in data["warnings"]) == (off > 0)
    steered = data["summary"]["scalp"]["steered"]
    assert any(f"{steered} guide(s) needed steering" in w for w in data["warnings"]) == (steered > 0)
    html = write_report(tmp_path / "r.html", data, png.read_bytes()).read_text()
    assert "data:image/png;base64," in html and "curvature" in html and "Parameters" in html
    assert f"{data['guides']} guides and 500 strands" in html
    assert main(["preview", str(out), "-o", str(tmp_path / "p.png"), "--colour-by", "region", "-q"]) == 0
    assert (tmp_path / "p.png").stat().st_size > 1000
    assert main(["preview", str(out), "--colour-by", "nope", "-q"]) == 2


def test_report_warns_about_roots_off_the_scalp_and_steered_guides():
    line = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 10.0]])
    g = Guides.make([line] * 3, "field", rootOnScalp=[0, 0, 1], steered=[1, 1, 0])
    # the primvars as the CLI passes them (Guides.primvars(): the written names)
    data = report_data(shot_summary={"warnings": ["from the reader"]}, summary={}, timings={}, params={},
                       primvars=g.primvars(), output="x")
    assert data["guides"] == 3
    assert data["warnings"] == ["2 of 3 guide roots are not on the scalp",
                                "2 guide(s) needed steering to reach the scalp (flagged usdhair:steered)",
                                "from the reader"]
    clean = Guides.make([line] * 2, "groove", rootOnScalp=[1, 1], steered=[0, 0])
    assert report_data(shot_summary={}, summary={}, timings={}, params={}, primvars=clean.primvars(),
                       output="x")["warnings"] == []


def test_blender_imports_the_layer(tiny):
    bpy = pytest.importorskip("bpy")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    # the guides have purpose "guide" beside strands: Blender imports those when asked
    bpy.ops.wm.usd_import(filepath=str(tiny.res.output), import_guide=True)
    curves = {o.name: len(o.data.curves) for o in bpy.data.objects if o.type == "CURVES"}
    # both curve prims: the guides and the strands
    assert sorted(curves.values()) == sorted([len(tiny.res.result.guides), len(tiny.res.result.strands)]), curves
    volumes = [o for o in bpy.data.objects if o.type == "VOLUME"]
    assert volumes
    volumes[0].data.grids.load()
    assert "flow" in [g.name for g in volumes[0].data.grids]
