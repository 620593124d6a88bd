"""usdhair batch: local pool and a Dask LocalCluster; manifest, bad shots, incremental runs.

Pipeline runs are few (the tiny sample, a handful of times): what is checked is the
orchestration, and that a shot's output is byte for byte what ``usdhair process`` writes.
"""

from __future__ import annotations

import json
import shutil

import pytest

from usdhair.batch import batch, find_shots, output_for, plan
from usdhair.cli import main
from usdhair.pipeline import process

GOOD = ("charA/tiny_groove.usda", "charB/tiny_groove.usda")
BROKEN = "charB/broken.usda"


def _make_assets(root, samples_dir):
    for sub in ("charA", "charB"):
        (root / sub).mkdir(parents=True)
        shutil.copy(samples_dir / "tiny_groove.usda", root / sub / "tiny_groove.usda")
    (root / BROKEN).write_text('#usda 1.0\ndef Mesh "x" {\n')
    return root


@pytest.fixture
def assets(tmp_path, samples_dir):
    return _make_assets(tmp_path / "assets", samples_dir)


@pytest.fixture(scope="module")
def reference(samples_dir, tmp_path_factory):
    """What `usdhair process` writes for the tiny sample, to a place as far from its input as a
    batch output under out/ is: (layer bytes, vdb bytes, number of guides)."""
    root = tmp_path_factory.mktemp("ref")
    assets = _make_assets(root / "assets", samples_dir)
    out = root / "out" / "charA" / "tiny_groove.hair.usda"
    out.parent.mkdir(parents=True)
    res = process(assets / "charA" / "tiny_groove.usda", output=out)
    return res.output.read_bytes(), res.vdb.read_bytes(), len(res.result.guides)


def _manifest(path):
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    m = {line["input"].split("assets/")[1]: line for line in lines}
    assert len(m) == len(lines)  # one line per shot
    return m


def _statuses(results):
    return {r.input.split("assets/")[1]: r.status for r in results}


def _same_as_reference(got, reference, folder):
    """The layer and VDB are those `usdhair process` writes; the layer names its input by a
    relative path, which differs only in the shot's folder."""
    layer = reference[0].replace(b"/charA/", f"/{folder}/".encode())
    assert got.read_bytes() == layer
    assert got.with_suffix(".vdb").read_bytes() == reference[1]


def _check_ok(m, out, reference, shots=GOOD):
    for key in shots:
        ok = m[key]
        assert ok["status"] == "ok" and ok["exit_code"] == 0 and ok["message"] == ""
        assert ok["guides"] == reference[2] and ok["seconds"] > 0 and ok["peak_rss_mib"] > 0
        got = out / key.replace(".usda", ".hair.usda")
        assert ok["output"] == str(got)
        _same_as_reference(got, reference, key.split("/")[0])


def _check_broken(m):
    bad = m[BROKEN]
    assert bad["status"] == "failed" and bad["exit_code"] == 2 and "not a readable USD file" in bad["message"]
    assert bad["guides"] is None


def test_local_pool(assets, tmp_path, reference):
    out = tmp_path / "out"
    pattern = [str(assets / "**" / "*.usda")]
    results, manifest = batch(pattern, out_dir=out, jobs=2)
    assert manifest == out / "usdhair-batch.jsonl"
    assert [r.input for r in results] == sorted(r.input for r in results)  # input order
    m = _manifest(manifest)
    assert set(m) == {*GOOD, BROKEN}
    _check_ok(m, out, reference)
    _check_broken(m)
    assert not list(out.rglob("*.tmp"))  # the manifest was written whole
    # again: nothing changed, both good shots are skipped, and the manifest says why
    results, manifest = batch(pattern, out_dir=out, jobs=2)
    assert _statuses(results) == {GOOD[0]: "skipped", GOOD[1]: "skipped", BROKEN: "failed"}
    assert "up to date" in _manifest(manifest)[GOOD[0]]["message"]
    # what makes a shot out of date: its bytes, the parameters, a missing VDB
    (assets / GOOD[0]).write_text((assets / GOOD[0]).read_text() + "\n")
    jobs, skipped = plan(pattern, out_dir=out)
    assert [j.input.split("assets/")[1] for j in jobs] == [GOOD[0], BROKEN]
    assert [s.input.split("assets/")[1] for s in skipped] == [GOOD[1]]
    jobs, skipped = plan(pattern, out_dir=out, sets=["curvature.threshold=-0.02"])
    assert len(jobs) == 3 and not skipped
    assert all(j.argv[-2:] == ["--set", "curvature.threshold=-0.02"] for j in jobs)
    # ... but not the same parameters said another way (a renamed key, at its default value)
    jobs, skipped = plan(pattern, out_dir=out, sets=["guides.complete=true"])
    assert [s.input.split("assets/")[1] for s in skipped] == [GOOD[1]]
    # force plans up-to-date shots too
    jobs, skipped = plan(pattern, out_dir=out, force=True)
    assert len(jobs) == 3 and not skipped
    # an output without its VDB is not up to date
    (out / "charB" / "tiny_groove.hair.vdb").unlink()
    jobs, skipped = plan(pattern, out_dir=out)
    assert len(jobs) == 3 and not skipped


def test_dask_local_cluster(assets, tmp_path, reference):
    """Dask's workers run with OMP_NUM_THREADS=1 and the like; the shots they run still write
    the bytes `usdhair process` writes here."""
    distributed = pytest.importorskip("distributed")
    out = tmp_path / "out"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                                  processes=True, silence_logs=40) as cluster:
        results, manifest = batch([str(assets / "charA" / "*.usda"), str(assets / BROKEN)], out_dir=out,
                                  scheduler=cluster.scheduler_address)
    m = _manifest(manifest)
    assert set(m) == {GOOD[0], BROKEN}
    _check_ok(m, out, reference, shots=GOOD[:1])
    _check_broken(m)
    assert all(r.worker for r in results)


def test_timeout_and_cli_exit_code(assets, tmp_path, capsys):
    code = main(["batch", str(assets / "**" / "*.usda"), "--out-dir", str(tmp_path / "o"), "--timeout", "0.01", "-q"])
    assert code == 1
    m = _manifest(tmp_path / "o" / "usdhair-batch.jsonl")
    assert {v["status"] for v in m.values()} == {"timeout"}
    assert "no result after" in m[GOOD[0]]["message"]
    assert not (tmp_path / "o" / "charA" / "tiny_groove.hair.usda").exists()
    assert main(["batch", str(assets / BROKEN), "--jobs", "0"]) == 2


def test_memory_limit_is_contained(assets, tmp_path, monkeypatch):
    # whatever BLAS threading the caller has: under an address-space limit OpenBLAS's thread
    # server used to spin at exit, and the shot never ended (hence the timeout, a safety net)
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    results, _ = batch([str(assets / "charA" / "*.usda")], out_dir=tmp_path / "o", memory_limit_mib=150, timeout=30)
    (r,) = results
    assert r.status in ("crashed", "failed") and r.exit_code not in (0, None), r
    assert r.seconds < 30
    assert not (tmp_path / "o" / "tiny_groove.hair.usda").exists()


def test_discovery_skips_outputs_and_keeps_folders(assets, tmp_path):
    (assets / "charA" / "tiny_groove.hair.usda").write_text("#usda 1.0\n")
    (assets / "charA" / "notes.txt").write_text("x")
    shots = find_shots([str(assets / "**" / "*.usda")])
    assert [s.name for s in shots] == ["tiny_groove.usda", "broken.usda", "tiny_groove.usda"]
    # the same shot matched twice is one shot; a plain path works as a pattern
    assert find_shots([str(assets / "charA" / "*.usda"), str(assets / "charA" / "tiny_groove.usda")]) == shots[:1]
    assert find_shots([str(assets / "**" / "*.usda")], exclude_dir=assets / "charB") == shots[:1]
    assert output_for(shots[0], shots, tmp_path / "o") == tmp_path / "o" / "charA" / "tiny_groove.hair.usda"
    assert output_for(shots[2], shots, tmp_path / "o") == tmp_path / "o" / "charB" / "tiny_groove.hair.usda"
    assert output_for(shots[0], shots, None) == shots[0].with_name("tiny_groove.hair.usda")
    assert main(["batch", str(tmp_path / "nothing*.usda")]) == 2
