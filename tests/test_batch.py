"""usdhair batch: local pool and a Dask LocalCluster; manifest, bad shots, incremental runs."""

from __future__ import annotations

import json
import shutil

import pytest

from usdhair.batch import batch, find_shots, output_for
from usdhair.cli import main
from usdhair.pipeline import process


@pytest.fixture
def assets(tmp_path, samples_dir):
    root = tmp_path / "assets"
    for sub in ("charA", "charB"):
        (root / sub).mkdir(parents=True)
        shutil.copy(samples_dir / "tiny_groove.usda", root / sub / "tiny_groove.usda")
    (root / "charB" / "broken.usda").write_text('#usda 1.0\ndef Mesh "x" {\n')
    return root


def _manifest(path):
    return {json.loads(line)["input"].split("assets/")[1]: json.loads(line) for line in path.read_text().splitlines()}


def _check(results, manifest, out, assets):
    m = _manifest(manifest)
    assert set(m) == {"charA/tiny_groove.usda", "charB/tiny_groove.usda", "charB/broken.usda"}
    bad = m["charB/broken.usda"]
    assert bad["status"] == "failed" and bad["exit_code"] == 2 and "not a readable USD file" in bad["message"]
    for key in ("charA/tiny_groove.usda", "charB/tiny_groove.usda"):
        ok = m[key]
        assert ok["status"] == "ok" and ok["exit_code"] == 0 and ok["guides"] > 8  # 8 extracted + traced
        assert ok["seconds"] > 0 and ok["peak_rss_mib"] > 0
    # the same bytes as `usdhair process` writes to a place as far from the input
    ref_out = out.parent / "ref" / "charA" / "tiny_groove.hair.usda"
    ref_out.parent.mkdir(parents=True, exist_ok=True)
    ref = process(assets / "charA" / "tiny_groove.usda", output=ref_out)
    got = out / "charA" / "tiny_groove.hair.usda"
    assert got.read_bytes() == ref.output.read_bytes()
    assert got.with_suffix(".vdb").read_bytes() == ref.vdb.read_bytes()


def test_local_pool(assets, tmp_path):
    out = tmp_path / "out"
    results, manifest = batch([str(assets / "**" / "*.usda")], out_dir=out, jobs=2)
    assert [r.status for r in results].count("ok") == 2
    _check(results, manifest, out, assets)
    # again: nothing changed, both good shots are skipped; --force runs them again
    results, _ = batch([str(assets / "**" / "*.usda")], out_dir=out, jobs=2)
    assert sorted(r.status for r in results) == ["failed", "skipped", "skipped"]
    (assets / "charA" / "tiny_groove.usda").write_text((assets / "charA" / "tiny_groove.usda").read_text() + "\n")
    results, _ = batch([str(assets / "**" / "*.usda")], out_dir=out, jobs=2)
    assert sorted(r.status for r in results) == ["failed", "ok", "skipped"]
    results, _ = batch([str(assets / "**" / "*.usda")], out_dir=out, jobs=1, force=True)
    assert sorted(r.status for r in results) == ["failed", "ok", "ok"]
    results, _ = batch([str(assets / "**" / "*.usda")], out_dir=out, sets=["curvature.threshold=0.002"])
    assert sorted(r.status for r in results) == ["failed", "ok", "ok"]  # new parameters: not up to date


def test_dask_local_cluster(assets, tmp_path):
    distributed = pytest.importorskip("distributed")
    out = tmp_path / "out"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                                  processes=True, silence_logs=40) as cluster:
        results, manifest = batch([str(assets / "**" / "*.usda")], out_dir=out, scheduler=cluster.scheduler_address)
    _check(results, manifest, out, assets)


def test_timeout_and_cli_exit_code(assets, tmp_path, capsys):
    code = main(["batch", str(assets / "**" / "*.usda"), "--out-dir", str(tmp_path / "o"), "--timeout", "0.01", "-q"])
    assert code == 1
    m = _manifest(tmp_path / "o" / "usdhair-batch.jsonl")
    assert {v["status"] for v in m.values()} == {"timeout"}
    assert "no result after" in m["charA/tiny_groove.usda"]["message"]


def test_memory_limit_is_contained(assets, tmp_path):
    results, _ = batch([str(assets / "charA" / "*.usda")], out_dir=tmp_path / "o", memory_limit_mib=150)
    (r,) = results
    assert r.status in ("crashed", "failed") and r.exit_code != 0


def test_discovery_skips_outputs_and_keeps_folders(assets, tmp_path):
    (assets / "charA" / "tiny_groove.hair.usda").write_text("#usda 1.0\n")
    shots = find_shots([str(assets / "**" / "*.usda")])
    assert [s.name for s in shots] == ["tiny_groove.usda", "broken.usda", "tiny_groove.usda"]
    assert output_for(shots[0], shots, tmp_path / "o") == tmp_path / "o" / "charA" / "tiny_groove.hair.usda"
    assert output_for(shots[0], shots, None) == shots[0].with_name("tiny_groove.hair.usda")
    assert main(["batch", str(tmp_path / "nothing*.usda")]) == 2
