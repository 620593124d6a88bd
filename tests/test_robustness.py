"""Bad inputs give exit 2 with one line naming what to fix; nothing is lost; runs are
deterministic; a seeded fuzzer never gets a traceback or a hang."""

from __future__ import annotations

import contextlib
import io
import json
import os
import random
import re
import shutil
import signal

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

from usdhair.cli import main

from .stagekit import define_mesh, make_shot


def run(argv):
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


@pytest.fixture
def shot(tmp_path):
    truth = make_shot(tmp_path / "s.usda")
    return tmp_path / "s.usda", truth


def edit(path, fn):
    stage = Usd.Stage.Open(str(path))
    fn(stage)
    stage.GetRootLayer().Save()


def _points(stage, prim):
    return UsdGeom.Mesh(stage.GetPrimAtPath(prim)).GetPointsAttr()


CASES = {
    "empty mesh": (lambda s: (_points(s, "/Char/Hair").Set(Vt.Vec3fArray()),), "/Char/Hair: the mesh has no points"),
    "nan point": (lambda s: _points(s, "/Char/Hair").Set(Vt.Vec3fArray(
        [Gf.Vec3f(float("nan"), 0, 0)] + list(_points(s, "/Char/Hair").Get())[1:])), "NaN or infinite"),
    "index out of range": (lambda s: UsdGeom.Mesh(s.GetPrimAtPath("/Char/Head")).GetFaceVertexIndicesAttr().Set(
        Vt.IntArray([99999] + list(UsdGeom.Mesh(s.GetPrimAtPath("/Char/Head")).GetFaceVertexIndicesAttr().Get())[1:])),
        "reference vertex 99999"),
    "hair not a mesh": (lambda s: s.GetPrimAtPath("/Char/Hair").SetTypeName("Xform"), "is a Xform, not a Mesh"),
    "scalp empty": (lambda s: UsdGeom.Subset(s.GetPrimAtPath("/Char/Head/scalp")).GetIndicesAttr().Set(Vt.IntArray()),
                    "the scalp GeomSubset is empty"),
    "scalp out of range": (lambda s: UsdGeom.Subset(s.GetPrimAtPath("/Char/Head/scalp")).GetIndicesAttr().Set(
        Vt.IntArray([0, 5000000])), "wrong mesh"),
    "scalp every face": (lambda s: UsdGeom.Subset(s.GetPrimAtPath("/Char/Head/scalp")).GetIndicesAttr().Set(
        Vt.IntArray(list(range(1280)))), "marks every face"),
    "scalp on the hair": (lambda s: (s.GetPrimAtPath("/Char/Head/scalp").SetActive(False),
                                     UsdGeom.Subset.CreateGeomSubset(UsdGeom.Mesh(s.GetPrimAtPath("/Char/Hair")), "scalp",
                                                                     UsdGeom.Tokens.face, Vt.IntArray([0, 1]))),
                          "it belongs on the head"),
    "parting wrong length": (lambda s: UsdGeom.PrimvarsAPI(s.GetPrimAtPath("/Char/Hair")).GetPrimvar(
        "usdhair:parting").Set(Vt.FloatArray([1.0, 0.0])), "primvar usdhair:parting is vertex with 2 values"),
    "parting faceVarying": (lambda s: UsdGeom.PrimvarsAPI(s.GetPrimAtPath("/Char/Hair")).GetPrimvar(
        "usdhair:parting").SetInterpolation(UsdGeom.Tokens.faceVarying), "interpolation 'faceVarying'"),
    "hair far from head": (lambda s: UsdGeom.Xformable(s.GetPrimAtPath("/Char/Hair")).AddTranslateOp().Set(
        Gf.Vec3d(500, 0, 0)), "do not overlap"),
    "flow token": (lambda s: s.GetPrimAtPath("/Char/Hair").GetAttribute("usdhair:flow").Set("upwards"),
                   "must be 'falling' or 'rising'"),
    "no mesh at all": (lambda s: [s.RemovePrim(p) for p in ("/Char/Hair", "/Char/Head")], "has no Mesh prims"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_exit_2_with_one_line(shot, case):
    path, _ = shot
    fn, message = CASES[case]
    edit(path, fn)
    code, out, err = run(["process", path])
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if ln.startswith("usdhair: error:")]
    assert len(lines) == 1 and message in lines[0], err
    assert "Traceback" not in err
    assert not (path.parent / "s.hair.usda").exists()


def test_degenerate_faces_and_several_shells_are_tolerated(shot, caplog):
    path, truth = shot

    def add(s):
        hair = UsdGeom.Mesh(s.GetPrimAtPath("/Char/Hair"))
        pts = list(hair.GetPointsAttr().Get())
        counts = list(hair.GetFaceVertexCountsAttr().Get())
        idx = list(hair.GetFaceVertexIndicesAttr().Get())
        n = len(pts)
        pts += [pts[0], pts[0], pts[0]]            # a zero-area triangle
        counts.append(3)
        idx += [n, n + 1, n + 2]
        hair.GetPointsAttr().Set(Vt.Vec3fArray(pts))
        hair.GetFaceVertexCountsAttr().Set(Vt.IntArray(counts))
        hair.GetFaceVertexIndicesAttr().Set(Vt.IntArray(idx))
        UsdGeom.PrimvarsAPI(hair).GetPrimvar("usdhair:parting").Set(Vt.FloatArray([0.0] * len(pts)))
    edit(path, add)
    code, out, err = run(["inspect", path])
    assert code == 0, err
    assert "zero-area triangle" in err


def test_non_manifold_edges_are_tolerated(shot):
    path, _ = shot

    def fin(s):
        # a fin: a third and fourth triangle on one edge of the hair (an edge with four faces)
        hair = UsdGeom.Mesh(s.GetPrimAtPath("/Char/Hair"))
        pts = list(hair.GetPointsAttr().Get())
        counts = list(hair.GetFaceVertexCountsAttr().Get())
        idx = list(hair.GetFaceVertexIndicesAttr().Get())
        a, b = idx[0], idx[1]
        n = len(pts)
        pts += [pts[a] + Gf.Vec3f(0, 0.5, 0), pts[b] + Gf.Vec3f(0, -0.5, 0)]
        counts += [3, 3]
        idx += [a, b, n, b, a, n + 1]
        hair.GetPointsAttr().Set(Vt.Vec3fArray(pts))
        hair.GetFaceVertexCountsAttr().Set(Vt.IntArray(counts))
        hair.GetFaceVertexIndicesAttr().Set(Vt.IntArray(idx))
        UsdGeom.PrimvarsAPI(hair).GetPrimvar("usdhair:parting").Set(Vt.FloatArray([0.0] * len(pts)))
    edit(path, fin)
    code, out, err = run(["process", path, "-q"])
    assert code == 0, err
    assert (path.parent / "s.hair.usda").exists()


def test_time_sampled_points_need_a_frame(shot):
    path, _ = shot

    def sample(s):
        attr = _points(s, "/Char/Hair")
        pts = attr.Get()
        attr.Clear()
        attr.Set(pts, 1.0)
        attr.Set(pts, 2.0)
    edit(path, sample)
    code, _, err = run(["inspect", path])
    assert code == 2 and "--frame" in err
    assert run(["inspect", path, "--frame", "2"])[0] == 0


def test_zero_guides_exit_1_explains_and_writes_nothing(shot):
    path, _ = shot  # a smooth cap: curvature analysis finds no strands
    before = sorted(os.listdir(path.parent))
    code, _, err = run(["process", path, "--set", "guides.complete=false"])
    assert code == 1 and "no guides:" in err and "try --set" in err
    assert sorted(os.listdir(path.parent)) == before


def test_smooth_cap_is_covered_by_traced_guides(shot):
    path, _ = shot  # no curvature guides, but completion traces the combing field from the scalp
    code, out, err = run(["process", path, "--json"])
    assert code == 0, err
    data = json.loads(out)
    assert data["summary"]["flowfield"]["source"] == "combing (no guides)"
    assert data["guides"] == data["summary"]["completion"]["traced"] > 20
    assert "tracing guides from the scalp instead" in err


def test_existing_output_survives_a_failed_run(samples_dir, tmp_path):
    src = tmp_path / "tiny.usda"
    shutil.copy(samples_dir / "tiny_groove.usda", src)
    assert run(["process", src])[0] == 0
    layer, vdbf = tmp_path / "tiny.hair.usda", tmp_path / "tiny.hair.vdb"
    good = (layer.read_bytes(), vdbf.read_bytes())
    src_bytes, src_mtime = src.read_bytes(), os.stat(src).st_mtime_ns
    code, _, _ = run(["process", src, "--set", "curvature.threshold=-1", "--set", "guides.complete=false"])
    assert code == 1
    assert (layer.read_bytes(), vdbf.read_bytes()) == good
    assert (src.read_bytes(), os.stat(src).st_mtime_ns) == (src_bytes, src_mtime)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.hair.usda", "tiny.hair.vdb", "tiny.usda"]


def test_cli_twice_is_byte_identical(samples_dir, tmp_path):
    src = tmp_path / "tiny.usda"
    shutil.copy(samples_dir / "tiny_groove.usda", src)
    assert run(["process", src, "-q"])[0] == 0
    first = ((tmp_path / "tiny.hair.usda").read_bytes(), (tmp_path / "tiny.hair.vdb").read_bytes())
    assert run(["process", src, "-q"])[0] == 0
    assert ((tmp_path / "tiny.hair.usda").read_bytes(), (tmp_path / "tiny.hair.vdb").read_bytes()) == first


def test_output_errors(shot, tmp_path):
    path, _ = shot
    assert "is the input file" in run(["process", path, "-o", path])[2]
    assert "does not exist" in run(["process", path, "-o", tmp_path / "missing" / "o.usda"])[2]
    assert "USD extension" in run(["process", path, "-o", tmp_path / "o.abc"])[2]


# ------------------------------------------------------------------------------- fuzzing
class _Hang(BaseException):
    pass


def _mutate(text: str, rng: random.Random) -> str:
    kind = rng.randrange(7)
    lines = text.splitlines(keepends=True)
    numbers = [m.span() for m in re.finditer(r"-?\d+(\.\d+)?(e-?\d+)?", text)]
    if kind == 0:
        return text[: rng.randrange(len(text))]
    if kind == 1 and len(lines) > 2:
        del lines[rng.randrange(len(lines))]
        return "".join(lines)
    if kind == 2 and len(numbers) > 2:
        (a0, a1), (b0, b1) = sorted(rng.sample(numbers, 2))
        return text[:a0] + text[b0:b1] + text[a1:b0] + text[a0:a1] + text[b1:]
    if kind == 3 and numbers:
        a0, a1 = rng.choice(numbers)
        return text[:a0] + rng.choice(["nan", "inf", "-1", "1e30", "0", "99999999", "-2147483648", "1e-30"]) + text[a1:]
    if kind == 4 and lines:
        i = rng.randrange(len(lines))
        lines.insert(i, lines[i])
        return "".join(lines)
    if kind == 5:
        i = rng.randrange(len(text))
        return text[:i] + "".join(chr(rng.randrange(32, 127)) for _ in range(rng.randrange(1, 8))) + text[i + 1:]
    words = ["Mesh", "Xform", "GeomSubset", "face", "vertex", "uniform", "float[]", "int[]", "point3f[]", "def", "over"]
    w = rng.choice(words)
    pos = [m.start() for m in re.finditer(re.escape(w), text)]
    if pos:
        p = rng.choice(pos)
        return text[:p] + rng.choice(words) + text[p + len(w):]
    return text + "garbage"


def test_fuzzed_shots_never_crash_or_hang(tmp_path):
    seed_path = tmp_path / "seed.usda"
    make_shot(seed_path, parting="vertex")
    text = seed_path.read_text()
    rng = random.Random(1234)

    def alarm(*_):
        raise _Hang()
    old = signal.signal(signal.SIGALRM, alarm)
    codes = []
    try:
        for i in range(300):
            mutated = tmp_path / f"m{i}.usda"
            mutated.write_text(_mutate(text, rng))
            argv = ["inspect", mutated] if i % 12 else ["process", mutated, "-o", tmp_path / f"o{i}.usda"]
            signal.alarm(30)
            try:
                code, out, err = run(argv)
            except _Hang:
                pytest.fail(f"case {i} hung: {mutated}")
            finally:
                signal.alarm(0)
            assert code in (0, 1, 2), (i, code, err)
            assert "Traceback" not in err and "internal error" not in err, (i, err)
            if code != 0:
                assert err.strip(), i
            codes.append(code)
    finally:
        signal.signal(signal.SIGALRM, old)
    assert codes.count(0) > 10 and codes.count(2) > 10  # both kinds of outcome were exercised
