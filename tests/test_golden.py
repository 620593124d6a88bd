"""Golden output layers for the small samples (``pytest --update-golden`` regenerates)."""

from __future__ import annotations

import shutil

import pytest

from usdhair.pipeline import process

from .conftest import GOLDEN
from .golden import check_golden, layer_differences


@pytest.mark.parametrize("strategy", ["shortest", "skeleton"])
def test_golden_layer(strategy, samples_dir, tmp_path, update_golden):
    """One golden layer per strategy (both with the field-traced completion)."""
    sample = "tiny_groove.usda"
    src = tmp_path / sample
    shutil.copy(samples_dir / sample, src)
    res = process(src, sets={"guides.strategy": strategy})
    name = sample.split(".")[0]
    suffix = "" if strategy == "shortest" else f".{strategy}"
    check_golden(res.output, GOLDEN / name / f"{name}{suffix}.hair.usda", update=update_golden, atol=1e-3)


def test_golden_comparison_can_fail(samples_dir, tmp_path):
    src = tmp_path / "tiny_groove.usda"
    shutil.copy(samples_dir / "tiny_groove.usda", src)
    a = process(src, output=tmp_path / "a.usda").output
    b = process(src, output=tmp_path / "b.usda", sets={"plausibility.segment_length": 3.0}).output
    assert layer_differences(a, a, atol=1e-6) == []
    diffs = layer_differences(b, a, atol=1e-3)
    assert any("curveVertexCounts" in d for d in diffs)
    assert any("segment_length" in d for d in diffs)
