"""The command line: exit codes, one-line errors, inspect, --json."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from usdhair.cli import main

from .stagekit import make_shot


@pytest.fixture
def tiny(tmp_path, samples_dir):
    dst = tmp_path / "tiny_groove.usda"
    shutil.copy(samples_dir / "tiny_groove.usda", dst)
    return dst


def test_process_writes_beside_the_input(tiny, capsys):
    assert main(["process", str(tiny)]) == 0
    out = capsys.readouterr().out
    assert "tiny_groove.hair.usda" in out and "guides at /Character/Guides" in out
    assert (tiny.parent / "tiny_groove.hair.usda").exists()


def test_process_json_summary(tiny, tmp_path, capsys):
    assert main(["process", str(tiny), "-o", str(tmp_path / "o.usda"), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["output"].endswith("o.usda") and data["summary"]["guides_out"] > 0
    assert data["guides"] == data["summary"]["guides_out"] + data["summary"]["completion"]["traced"]
    for stage in ("curvature", "groups", "guides", "plausibility", "direction", "connection"):
        assert stage in data["summary"] and stage in data["timings_s"]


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
    (["process", "{tiny}", "--set", "curvature.bogus=1"], 2, "unknown parameter 'curvature.bogus'"),
    (["process", "{tiny}", "--set", "curvature.threshold=x"], 2, "expected a float"),
    (["process", "{tiny}", "--hair", "/Nope"], 2, "/Nope does not exist"),
    (["process", "{tiny}", "-o", "{tiny}"], 2, "is the input file"),
    (["process", "{tiny}", "--config", "missing.toml"], 2, "does not exist"),
    (["process", "{tiny}", "--set", "curvature.threshold=-5", "--set", "guides.complete=false"], 1,
     "no guides: curvature kept"),
    (["bogus"], 2, "invalid choice"),
    ([], 2, "choose a command"),
])
def test_errors_are_one_line_with_exit_codes(tiny, capsys, argv, code, message):
    argv = [a.replace("{tiny}", str(tiny)) for a in argv]
    assert main(argv) == code
    err = capsys.readouterr().err
    assert message in err
    assert "Traceback" not in err


def test_verbose_shows_details(tiny, capsys):
    assert main(["process", str(tiny), "--set", "curvature.threshold=-5", "--set", "guides.complete=false",
                 "-vv"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "no guides" in err


def test_quiet_prints_nothing_on_success(tiny, capsys):
    assert main(["process", str(tiny), "-q"]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""


def test_console_script_runs(tmp_path):
    make_shot(tmp_path / "s.usda")
    res = subprocess.run([sys.executable, "-m", "usdhair", "inspect", str(tmp_path / "s.usda")],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "hair     /Char/Hair" in res.stdout
    res = subprocess.run([sys.executable, "-m", "usdhair", "--version"], capture_output=True, text=True)
    assert res.returncode == 0 and res.stdout.startswith("usdhair ")
