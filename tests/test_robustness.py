"""Bad inputs give exit 2 with one line naming what to fix (unwritable outputs and inputs
that would need huge grids included); nothing is lost; runs are deterministic; a seeded
fuzzer never gets a traceback or a hang."""

from __future__ import annotations

import contextlib
import io
import json
import os
import random
import re
import resource
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, Vt
from scipy.spatial import cKDTree

from usdhair.cli import main
from usdhair.geometry import MeshProximity
from usdhair.usd.writer import read_guides

from . import runs
from .stagekit import make_shot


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
    code, out, err = run(["process", path, "--json"])
    assert code == 0, err
    data = json.loads(out)
    assert data["summary"]["prepare"]["defects"]["non_manifold_edges"] >= 1  # seen, and tolerated
    assert data["guides"] > 0 and (path.parent / "s.hair.usda").exists()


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
    code, _, err = run(["process", path, "--set", "completion.enabled=false"])
    assert code == 1 and "try --set" in err
    lines = [ln for ln in err.splitlines() if ln.startswith("usdhair: error:")]
    assert len(lines) == 1 and lines[0].startswith("usdhair: error: no guides: curvature kept"), err
    assert sorted(os.listdir(path.parent)) == before


def test_smooth_cap_is_covered_by_traced_guides(shot):
    path, truth = shot  # no curvature guides, but completion traces the combing field from the scalp
    code, out, err = run(["process", path, "--json"])
    assert code == 0, err
    data = json.loads(out)
    assert data["summary"]["flowfield"]["source"] == "combing (no guides)"
    assert "tracing guides from the scalp instead" in err
    written = read_guides(path.parent / "s.hair.usda")
    assert data["guides"] == len(written["counts"]) > 20
    assert set(written["primvars"]["strategy"].tolist()) == {"field"}
    # every root on the scalp the test built (exact distance to its triangles, mm world)
    xf = written["parent_to_world"]
    roots = np.array([c[0] for c in written["curves"]]) @ xf[:3, :3] + xf[3, :3]
    roots *= written["mm_per_unit"]
    _, d, _ = MeshProximity(truth["head"], truth["head_tris"][truth["scalp"]]).query(roots)
    assert d.max() <= 1.0, d.max()
    # and they cover it: the scalp's triangle centres have a root within 10 mm (the completion radius)
    centres = truth["head"][truth["head_tris"][truth["scalp"]]].mean(axis=1)
    gap, _ = cKDTree(roots).query(centres)
    assert np.percentile(gap, 90) <= 10.0, np.percentile(gap, 90)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """The session's default run of the tiny sample (its input and both outputs)."""
    res = runs.processed(tmp_path_factory)
    return res.output.parent / "tiny_groove.usda", res.output, res.vdb


def _copy_run(tiny_run, where):
    for f in tiny_run:
        shutil.copy(f, where / f.name)
    return [where / f.name for f in tiny_run]


def test_existing_output_survives_a_failed_run(tiny_run, tmp_path):
    src, layer, vdbf = _copy_run(tiny_run, tmp_path)
    good = (layer.read_bytes(), vdbf.read_bytes())
    src_bytes, src_mtime = src.read_bytes(), os.stat(src).st_mtime_ns
    code, _, err = run(["process", src, "--set", "curvature.threshold=-1", "--set", "completion.enabled=false"])
    assert code == 1 and "no guides:" in err
    assert (layer.read_bytes(), vdbf.read_bytes()) == good
    assert (src.read_bytes(), os.stat(src).st_mtime_ns) == (src_bytes, src_mtime)
    # no temporary file left behind either
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f.name for f in tiny_run)


def test_cli_over_an_existing_output_is_byte_identical(tiny_run, tmp_path):
    """The command line, writing over a previous output, writes the bytes the Python API wrote
    (in another directory, another process run): runs are deterministic."""
    src, layer, vdbf = _copy_run(tiny_run, tmp_path)
    os.utime(layer, ns=(0, 0))
    assert run(["process", src, "-q"]) == (0, "", "")
    assert os.stat(layer).st_mtime_ns > 0  # it was written again
    assert layer.read_bytes() == tiny_run[1].read_bytes()
    assert vdbf.read_bytes() == tiny_run[2].read_bytes()


def test_output_errors(shot, tmp_path):
    path, _ = shot
    for argv, message in [
        (["-o", path], "is the input file"),
        (["-o", tmp_path / "missing" / "o.usda"], f"output directory {tmp_path / 'missing'} does not exist"),
        (["-o", tmp_path / "o.abc"], "use a USD extension"),
        (["-o", tmp_path], "use a USD extension"),
    ]:
        code, _, err = run(["process", path, *argv])
        assert code == 2, (argv, err)
        lines = [ln for ln in err.splitlines() if ln.startswith("usdhair: error:")]
        assert len(lines) == 1 and message in lines[0] and "Traceback" not in err, (argv, err)
    (tmp_path / "dir.usda").mkdir()
    code, _, err = run(["process", path, "-o", tmp_path / "dir.usda"])
    assert code == 2 and f"output {tmp_path / 'dir.usda'} is a directory" in err


def _unwritable(tmp_path):
    """An output directory nobody can write, root included: a path through a regular file."""
    blocker = tmp_path / "file.txt"
    blocker.write_text("not a directory")
    return blocker, blocker / "out.usda"


def test_unwritable_output_directory_exit_2(shot, tmp_path):
    path, _ = shot
    blocker, out = _unwritable(tmp_path)
    code, _, err = run(["process", path, "-o", out])
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if ln.startswith("usdhair: error:")]
    assert lines == [f"usdhair: error: output {out}: {blocker} is a file, not a directory; choose another path"], err
    assert blocker.read_text() == "not a directory" and not (path.parent / "s.hair.usda").exists()


def _set_vertex(prim, index, value):
    def fn(s):
        attr = _points(s, prim)
        pts = list(attr.Get())
        pts[index] = Gf.Vec3f(*value)
        attr.Set(Vt.Vec3fArray(pts))
    return fn


def _limited_address_space():  # a regression that tries to allocate the grid fails, not the machine
    resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))


@pytest.mark.parametrize("prim", ["/Char/Head", "/Char/Hair"])
def test_a_far_vertex_is_refused_quickly(shot, prim):
    """One vertex at 1e38 would make the head's (or hair's) bounds, and so every grid, huge:
    the reader refuses it in one line that names the prim, before anything is allocated."""
    path, _ = shot
    edit(path, _set_vertex(prim, 5, (1e38, 0.0, 0.0)))
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "usdhair", "process", str(path)], capture_output=True, text=True,
                         timeout=60, preexec_fn=_limited_address_space)
    elapsed = time.perf_counter() - t0
    assert res.returncode == 2, res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"usdhair: error: {prim}: vertex 5 at "), res.stderr
    assert "from the origin" in lines[0] and "Traceback" not in res.stderr
    assert elapsed < 30.0, elapsed
    assert not (path.parent / "s.hair.usda").exists()


MEMORY_MESSAGE = re.compile(r"usdhair: error: the distance field of /Char/Head \(\d+ cm² at 1 mm\) would need "
                            r"(\d+\.\d) (GiB|MiB), more than the 1 MiB allowed \(--memory-limit MIB, default the memory "
                            r"available\); check the head's units and size, or raise repulsion\.voxel_size")


def test_memory_limit_stops_before_the_first_grid(shot):
    path, _ = shot
    t0 = time.perf_counter()
    code, out, err = run(["process", path, "--memory-limit", "1"])
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if ln.startswith("usdhair: error:")]
    assert len(lines) == 1 and MEMORY_MESSAGE.fullmatch(lines[0]), err
    assert "Traceback" not in err and time.perf_counter() - t0 < 30.0
    assert not (path.parent / "s.hair.usda").exists()


def test_memory_limit_message_states_a_need_above_the_limit(shot):
    path, _ = shot
    _, _, err = run(["process", path, "--memory-limit", "1"])
    m = MEMORY_MESSAGE.search(err)
    need_mib = float(m.group(1)) * (1024.0 if m.group(2) == "GiB" else 1.0)
    assert need_mib > 1.0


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
            process = i % 30 == 0  # a run takes seconds: one mutation in 30 (10 of 300) is processed
            argv = ["process", mutated, "-o", tmp_path / f"o{i}.usda"] if process else ["inspect", mutated]
            signal.alarm(60 if process else 30)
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
                assert len([ln for ln in err.splitlines() if ln.startswith("usdhair: error:")]) == 1, (i, err)
            codes.append((process, code))
    finally:
        signal.signal(signal.SIGALRM, old)
    # both kinds of outcome were exercised, by inspect and by process
    for process in (False, True):
        got = [c for p, c in codes if p == process]
        assert got.count(0) >= (10 if not process else 2) and got.count(2) >= (10 if not process else 2), (process, got)
