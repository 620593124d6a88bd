"""The cache of the head's distance field (usdhair/cache.py, usdhair/stages/headsdf.py): where
it lives, that what it gives back is the grid a build gives to the bit, that a run's outputs
do not depend on it, and that a damaged or stale file is rebuilt, not an error."""

from __future__ import annotations

import numpy as np

from usdhair import cache, vdb
from usdhair.limits import MemoryBudget
from usdhair.params import RepulsionParams
from usdhair.stages.headsdf import HeadSDF

from .stagekit import sphere

REGION = np.array([[-120.0, -120.0, -120.0], [120.0, 120.0, 120.0]])


def _head(**kw) -> HeadSDF:
    pts, tris = sphere(90.0, subdivisions=3)
    return HeadSDF(pts, tris, region=REGION, params=RepulsionParams(), budget=MemoryBudget(), **kw)


def _dense(grid) -> np.ndarray:
    lo, hi = (np.array(v) for v in grid.evalActiveVoxelBoundingBox())
    a = np.zeros(tuple(int(x) for x in hi - lo + 1), dtype=np.float32)
    grid.copyToArray(a, ijk=tuple(int(v) for v in lo))
    return a


def test_where_the_cache_lives(monkeypatch, tmp_path):
    monkeypatch.setenv(cache.ENV, str(tmp_path / "c"))
    assert cache.directory() == tmp_path / "c"
    for off in ("off", "0", "none", "OFF", ""):
        monkeypatch.setenv(cache.ENV, off)
        assert cache.directory() is None and cache.path_for("headsdf", "k", ".vdb") is None
    monkeypatch.delenv(cache.ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.directory() == tmp_path / "xdg" / "usdhair"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.directory() == tmp_path / "home" / ".cache" / "usdhair"


def test_the_digest_tells_every_input_apart():
    assert cache.digest(b"ab", b"c") != cache.digest(b"a", b"bc")   # not by concatenation
    assert cache.digest(b"ab", "c") == cache.digest(b"ab", b"c")
    assert len({cache.digest(b"x", repr(v)) for v in (1.0, 1.0000001, 2.0)}) == 3
    a = np.arange(12.0).reshape(4, 3)
    assert cache.digest(a) == cache.digest(a.tobytes()) == cache.digest(np.asfortranarray(a))
    assert cache.digest(a) != cache.digest(a[::-1])


def test_a_cached_head_field_is_the_built_one_to_the_bit(monkeypatch, tmp_path):
    monkeypatch.setenv(cache.ENV, str(tmp_path))
    built = _head()
    files = list(tmp_path.glob("headsdf-*.vdb"))
    assert len(files) == 1

    def no_build(*a, **k):
        raise AssertionError("built again instead of read from the cache")

    monkeypatch.setattr(vdb, "level_set_from_mesh", no_build)
    read = _head()
    assert read.grid.activeVoxelCount() == built.grid.activeVoxelCount() > 0
    np.testing.assert_array_equal(_dense(read.grid), _dense(built.grid))
    assert dict(read.grid.metadata) == dict(built.grid.metadata)
    np.testing.assert_array_equal(vdb.grid_index_to_world(read.grid), vdb.grid_index_to_world(built.grid))
    # written out as the output layer writes it, the same bytes
    xf = np.diag([0.1, 0.1, 0.1, 1.0])
    vdb.write_grids(tmp_path / "a.vdb", [built.grid], world_to_file=xf, value_scale={"headSdf": 0.1})
    vdb.write_grids(tmp_path / "b.vdb", [read.grid], world_to_file=xf, value_scale={"headSdf": 0.1})
    assert (tmp_path / "a.vdb").read_bytes() == (tmp_path / "b.vdb").read_bytes()
    # another band is another field
    monkeypatch.undo()
    monkeypatch.setenv(cache.ENV, str(tmp_path))
    pts, tris = sphere(90.0, subdivisions=3)
    HeadSDF(pts, tris, region=REGION, params=RepulsionParams(half_width=4), budget=MemoryBudget())
    assert len(list(tmp_path.glob("headsdf-*.vdb"))) == 2


def test_a_damaged_cache_file_is_built_again(monkeypatch, tmp_path, caplog):
    monkeypatch.setenv(cache.ENV, str(tmp_path))
    want = _dense(_head().grid)
    (path,) = tmp_path.glob("headsdf-*.vdb")
    path.write_bytes(b"not a vdb file")
    calls = []
    real = vdb.level_set_from_mesh
    monkeypatch.setattr(vdb, "level_set_from_mesh", lambda *a, **k: calls.append(1) or real(*a, **k))
    with caplog.at_level("WARNING"):
        got = _head()
    assert calls == [1] and "building the head's distance field again" in caplog.text
    np.testing.assert_array_equal(_dense(got.grid), want)
    assert vdb.read_grid(path, "headSdf").activeVoxelCount() == got.grid.activeVoxelCount()


def test_without_a_cache_nothing_is_written(monkeypatch, tmp_path):
    monkeypatch.setenv(cache.ENV, "off")
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    _head()
    assert not any(tmp_path.rglob("*"))


def test_an_unwritable_cache_is_passed_over(monkeypatch, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv(cache.ENV, str(blocker / "sub"))        # a directory that cannot be made
    assert _head().grid.activeVoxelCount() > 0


def test_each_kind_keeps_its_newest_files(monkeypatch, tmp_path):
    import os

    monkeypatch.setenv(cache.ENV, str(tmp_path))
    monkeypatch.setattr(cache, "MAX_FILES", 2)
    other = tmp_path / "other-1.vdb"
    other.write_bytes(b"x")
    for i in range(4):
        p = cache.path_for("headsdf", f"k{i}", ".vdb")
        assert cache.store(p, lambda tmp: tmp.write_bytes(b"%d" % i))
        os.utime(p, (1000.0 + i, 1000.0 + i))
    assert sorted(p.name for p in tmp_path.glob("headsdf-*")) == ["headsdf-k2.vdb", "headsdf-k3.vdb"]
    assert other.exists() and not list(tmp_path.glob("*.tmp"))


def test_a_runs_outputs_do_not_depend_on_the_cache(monkeypatch, tmp_path, samples_dir):
    """The tiny sample processed with the cache off, then twice with it (building, then
    reading the head's field): the same layer and the same VDB, byte for byte."""
    from usdhair import pipeline

    outs = []
    for name, setting in (("off", "off"), ("cold", str(tmp_path / "c")), ("warm", str(tmp_path / "c"))):
        monkeypatch.setenv(cache.ENV, setting)
        out = tmp_path / name / "tiny.hair.usda"
        out.parent.mkdir()
        pipeline.process(samples_dir / "tiny_groove.usda", output=out)
        outs.append((out.read_bytes(), out.with_suffix(".vdb").read_bytes()))
    assert len(list((tmp_path / "c").glob("headsdf-*.vdb"))) == 1
    assert outs[0] == outs[1] == outs[2]
