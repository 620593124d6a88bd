"""The command line: exit codes (0 ok, 1 failed, 2 bad input), one-line errors without
tracebacks, inspect, --json, -q, the preview picture and the report."""

from __future__ import annotations

import contextlib
import io
import json
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from usdhair.cli import main
from usdhair.guides import Guides
from usdhair.pipeline import STAGES
from usdhair.report import report_data
from usdhair.usd.writer import read_guides

from .stagekit import make_shot


def _run(argv):
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.startswith("usdhair: error:")]
    assert len(lines) == 1, err
    assert "Traceback" not in err and "internal error" not in err, err
    return lines[0]


@pytest.fixture
def tiny(tmp_path, samples_dir):
    dst = tmp_path / "tiny_groove.usda"
    shutil.copy(samples_dir / "tiny_groove.usda", dst)
    return dst


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory, samples_dir):
    """``usdhair process tiny_groove.usda --json -q --preview --report r.html``, once."""
    where = tmp_path_factory.mktemp("cli")
    src = where / "tiny_groove.usda"
    shutil.copy(samples_dir / "tiny_groove.usda", src)
    code, out, err = _run(["process", src, "--json", "-q", "--preview", "--report", where / "r.html"])
    assert code == 0, err
    return src, out, err


@pytest.fixture(scope="module")
def smooth_cap(tmp_path_factory):
    """A shot where curvature analysis finds nothing: completion traces every guide (and says so)."""
    path = tmp_path_factory.mktemp("cap") / "s.usda"
    make_shot(path)
    return path


def test_process_writes_beside_the_input(smooth_cap, capsys):
    assert main(["process", str(smooth_cap)]) == 0
    captured = capsys.readouterr()
    out = smooth_cap.parent / "s.hair.usda"
    assert out.exists() and out.with_suffix(".vdb").exists()
    n = len(read_guides(out)["counts"])
    assert re.fullmatch(rf"wrote {re.escape(str(out))} \({n} guides at /Char/Guides\) in \d+\.\d\d s\n", captured.out)
    assert "tracing guides from the scalp instead" in captured.err  # a warning, shown without -q


def test_quiet_prints_nothing_on_success(smooth_cap, tmp_path, capsys):
    # the same shot and run as above, whose warning -q silences
    assert main(["process", str(smooth_cap), "-o", str(tmp_path / "q.usda"), "-q"]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""
    assert (tmp_path / "q.usda").exists()


def test_process_json_summary(cli_run):
    src, out, err = cli_run
    assert err == ""  # -q: the JSON only, on stdout
    data = json.loads(out)
    layer = src.parent / "tiny_groove.hair.usda"
    assert data["output"] == str(layer) and data["vdb"] == str(layer.with_suffix(".vdb"))
    assert data["guides_path"] == "/Character/Guides"
    written = read_guides(layer)
    assert data["guides"] == len(written["counts"]) > 0  # what it says it wrote is what is in the file
    assert data["summary"]["guides_out"] > 0 and data["summary"]["hair_triangles"] > 0
    assert set(data["timings_s"]) == set(STAGES) | {"read", "write"}
    assert all(t >= 0 for t in data["timings_s"].values()) and data["seconds"] > 0
    assert data["peak_rss_mib"] > 0
    for stage in ("curvature", "groups", "guides", "plausibility", "direction", "connection", "scalp", "completion"):
        assert stage in data["summary"]


def _colour_masks(rgb):
    """Pixels of the shaded head (skin tone), the shaded sculpt (blue-grey), the guides
    (matplotlib's first category colour) and the black root dots (render.py's colours)."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    eps = 1e-6
    head = (r > 0.2) & (np.abs(b / (r + eps) - 0.70 / 0.93) < 0.03) & (np.abs(g / (r + eps) - 0.80 / 0.93) < 0.03)
    hair = (b > 0.2) & (np.abs(r / (b + eps) - 0.78 / 0.88) < 0.02) & (np.abs(g / (b + eps) - 0.82 / 0.88) < 0.02)
    guides = np.linalg.norm(rgb - np.array([0.122, 0.467, 0.706]), axis=-1) < 0.12
    roots = (rgb < 0.15).all(axis=-1)
    return head, hair, guides, roots


def test_preview_shows_the_head_the_sculpt_and_the_guides(cli_run):
    from matplotlib import image
    from scipy.ndimage import binary_dilation

    src, _, _ = cli_run
    png = src.parent / "tiny_groove.hair.png"
    rgb = image.imread(str(png))[..., :3].astype(np.float64)
    assert len(np.unique((rgb * 255).round().astype(int).reshape(-1, 3), axis=0)) > 1000  # shaded, not flat
    head, hair, guides, roots = _colour_masks(rgb)
    width = rgb.shape[1]
    for k, view in enumerate(("front", "side", "top")):
        cols = slice(k * width // 3, (k + 1) * width // 3)
        assert head[:, cols].sum() > 10000, view
        assert hair[:, cols].sum() > 1000, view
        assert guides[:, cols].sum() > 50, view
        assert roots[:, cols].sum() > 30, view
    # the guides are drawn over the sculpt, not somewhere else in the picture
    near_hair = binary_dilation(hair, iterations=6)
    assert near_hair[guides].mean() > 0.9


def test_report_embeds_the_preview_and_the_run(cli_run):
    src, out, _ = cli_run
    html = (src.parent / "r.html").read_text()
    assert "<img alt='preview' src='data:image/png;base64," in html
    n = json.loads(out)["guides"]
    assert f"<p>{n} guides from {src}</p>" in html
    for section in ("Stages", "Timings (s)", "Parameters", "Shot"):
        assert f"<h2>{section}</h2>" in html
    # the warnings are the written guides' own: steered ones are named, or there are none
    steered = int(read_guides(src.parent / "tiny_groove.hair.usda")["primvars"]["steered"].sum())
    if steered:
        assert f"{steered} guide(s) needed steering" in html
    else:
        assert "<p>No warnings.</p>" in html


def test_report_warns_of_steered_guides_and_roots_off_the_scalp():
    g = Guides.make([np.zeros((2, 3)), np.ones((2, 3))], "field", steered=[1, 0], rootOnScalp=[0, 1])
    data = report_data(shot_summary={}, summary={}, timings={}, params={}, primvars=g.primvars(), output="o.usda")
    assert "1 of 2 guide roots are not on the scalp" in data["warnings"]
    assert any("1 guide(s) needed steering" in w for w in data["warnings"])


def test_inspect_reports_what_it_found(samples_dir, capsys):
    assert main(["inspect", str(samples_dir / "long_groove.usdc")]) == 0
    out = capsys.readouterr().out
    assert "metersPerUnit 1 (1000 mm per unit), upAxis Z" in out
    assert "/World/Rig/LongHair_geo" in out and "/World/Rig/Head_geo" in out
    assert "primvar usdhair:scalp (uniform)" in out and "GeomSubset parting" in out
    assert "parting influence 120 mm" in out


def test_inspect_json(samples_dir, capsys):
    assert main(["inspect", str(samples_dir / "tiny_groove.usda"), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["upAxis"] == "Y" and data["metersPerUnit"] == 0.01
    assert data["hair"]["path"] == "/Character/HairSculpt"
    assert data["would_write"]["guides_path"] == "/Character/Guides"


@pytest.mark.parametrize("argv,code,message", [
    (["process", "missing.usda"], 2, "no such file"),
    (["inspect", "missing.usda"], 2, "no such file"),
    (["process", "{tiny}", "--set", "curvature.bogus=1"], 2, "unknown parameter 'curvature.bogus'"),
    (["process", "{tiny}", "--set", "curvature.threshold=x"], 2, "expected a float"),
    (["process", "{tiny}", "--set", "curvature.measure=bogus"], 2, "must be one of gaussian, mean, min_principal"),
    (["process", "{tiny}", "--set", "curvature.threshold"], 2, "expected stage.key=value"),
    (["process", "{tiny}", "--hair", "/Nope"], 2, "/Nope does not exist"),
    (["process", "{tiny}", "-o", "{tiny}"], 2, "is the input file"),
    (["process", "{tiny}", "-o", "{tmp}/o.abc"], 2, "use a USD extension"),
    (["process", "{tiny}", "-o", "{tmp}/missing/o.usda"], 2, "does not exist; create it first"),
    (["process", "{tiny}", "--config", "missing.toml"], 2, "does not exist"),
    (["process", "{tiny}", "--memory-limit", "0"], 2, "--memory-limit 0.0: must be a positive number of MiB"),
    (["process", "{tiny}", "--memory-limit", "-5"], 2, "must be a positive number of MiB"),
    (["process", "{tiny}", "--set", "curvature.threshold=-5", "--set", "completion.enabled=false"], 1,
     "no guides: curvature kept 0.00% of the triangles"),
    (["preview", "{tiny}"], 2, "expected one prim with HairGuidesAPI, found 0"),
])
def test_errors_are_one_line_with_exit_codes(tiny, tmp_path, argv, code, message):
    argv = [a.replace("{tiny}", str(tiny)).replace("{tmp}", str(tmp_path)) for a in argv]
    before = sorted(p.name for p in tmp_path.iterdir())
    got, out, err = _run(argv)
    assert got == code, err
    assert message in _one_error_line(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


@pytest.mark.parametrize("argv,message", [
    (["bogus"], "invalid choice"),
    ([], "choose a command"),
    (["process", "{tiny}", "--memory-limit", "lots"], "argument --memory-limit: invalid float value: 'lots'"),
    (["process", "{tiny}", "--frame", "abc"], "argument --frame: invalid float value: 'abc'"),
    (["batch"], "the following arguments are required: PATTERN"),
])
def test_usage_errors_exit_2(tiny, argv, message):
    got, out, err = _run([a.replace("{tiny}", str(tiny)) for a in argv])
    assert got == 2 and message in err and "Traceback" not in err, err


def test_preview_of_a_missing_or_damaged_layer_is_a_one_line_input_error(tmp_path):
    code, _, err = _run(["preview", tmp_path / "missing.hair.usda"])
    assert code == 2
    assert "missing.hair.usda does not exist" in _one_error_line(err)
    (tmp_path / "damaged.hair.usda").write_text("#usda 1.0\n(\n  garbage\n")
    code, _, err = _run(["preview", tmp_path / "damaged.hair.usda"])
    assert code == 2
    assert "damaged.hair.usda: not a USD layer" in _one_error_line(err)


def test_report_into_a_missing_directory_is_refused_before_the_run(tiny, tmp_path):
    # the run itself would fail (exit 1): a report path checked up front is an exit 2 instead
    code, _, err = _run(["process", tiny, "--report", tmp_path / "missing" / "r.html",
                         "--set", "curvature.threshold=-5", "--set", "completion.enabled=false"])
    assert code == 2
    assert "r.html" in _one_error_line(err)


def test_bad_guides_path_is_refused_before_the_run(tiny):
    # the run itself would fail (exit 1): a prim path checked up front is an exit 2 instead
    code, _, err = _run(["process", tiny, "--guides-path", "relative",
                         "--set", "curvature.threshold=-5", "--set", "completion.enabled=false"])
    assert code == 2
    assert "--guides-path 'relative': not an absolute prim path" in _one_error_line(err)


def test_verbose_shows_details(tiny, capsys):
    assert main(["process", str(tiny), "--hair", "/Nope", "-vv"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and "usdhair: error: " in err and "/Nope does not exist" in err


def test_console_script_runs(tmp_path):
    make_shot(tmp_path / "s.usda")
    res = subprocess.run([sys.executable, "-m", "usdhair", "inspect", str(tmp_path / "s.usda")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "hair     /Char/Hair" in res.stdout
    res = subprocess.run([sys.executable, "-m", "usdhair", "--version"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and res.stdout.startswith("usdhair ")
    res = subprocess.run([sys.executable, "-m", "usdhair", "process", str(tmp_path / "missing.usda")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and res.stderr.startswith("usdhair: error: ") and "Traceback" not in res.stderr


def test_console_script_ends_quickly_with_everything_written(tiny, tmp_path):
    # ``process`` ends the process without the interpreter's teardown: the JSON on stdout is
    # whole, and the layer and the VDB it names are complete files that read back
    from usdhair import vdb
    from usdhair.usd.writer import read_guides

    out = tmp_path / "tiny.out.hair.usda"
    res = subprocess.run([sys.executable, "-m", "usdhair", "process", str(tiny), "--json", "-o", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    assert data["guides"] > 0 and len(read_guides(str(out))["curves"]) == data["guides"]
    grids, _ = vdb.read_grids(out.with_suffix(".vdb"))
    assert "headSdf" in grids and all(g.activeVoxelCount() > 0 for g in grids.values())
    # under a profiler the process ends as usual, so that the profile is written
    stats = tmp_path / "inspect.prof"
    res = subprocess.run([sys.executable, "-m", "cProfile", "-o", str(stats), "-m", "usdhair", "inspect", str(tiny)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    import pstats

    assert pstats.Stats(str(stats)).total_calls > 0


@pytest.mark.parametrize("argv,message", [
    (["--strands", "-3"], "strands.count = -3: must be 0 (none) to 1000000"),
    (["--strands", "10", "--set", "strands.clump=2"], "strands.clump = 2.0: must be in [0, 1]"),
    (["--strands", "10", "--strands-path", "relative"], "--strands-path 'relative': not an absolute prim path"),
    (["--strands", "10", "--strands-path", "/Character/Head"],
     "/Character/Head already exists in the input as a Mesh; choose where the strands go with --strands-path"),
    (["--strands", "10", "--guides-path", "/Character/G", "--strands-path", "/Character/G"], "output also writes"),
])
def test_bad_strands_are_refused_before_the_run(tiny, tmp_path, argv, message):
    # the run itself would fail (exit 1): strands checked up front are an exit 2 instead
    before = sorted(p.name for p in tiny.parent.iterdir())
    code, _, err = _run(["process", tiny, *argv, "--set", "curvature.threshold=-5", "--set", "completion.enabled=false"])
    assert code == 2
    assert message in _one_error_line(err)
    assert sorted(p.name for p in tiny.parent.iterdir()) == before


def test_a_sculpt_named_hairstrands_is_never_overwritten(tmp_path):
    make_shot(tmp_path / "shot.usda", hair_name="HairStrands")
    code, _, err = _run(["process", tmp_path / "shot.usda", "--strands", "100"])
    assert code == 2
    assert ("/Char/HairStrands already exists in the input as a Mesh; choose where the strands go with "
            "--strands-path") in _one_error_line(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shot.usda"]
