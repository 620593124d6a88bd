"""Pipeline runs that several test modules read, made once per test session.

A run of the tiny sample takes seconds; test_pipeline, test_golden, test_cli and
test_robustness all read the same default one. Its files are the golden comparison's input,
so they are written as ``usdhair process`` writes them: ``<dir>/tiny_groove.usda`` copied from
the samples, and the default ``tiny_groove.hair.usda`` and ``.vdb`` beside it.

Tests must not modify what these return: copy the files first.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any, Mapping

from usdhair.pipeline import ProcessResult, process

from .conftest import SAMPLES

_CACHE: dict[Any, ProcessResult] = {}


def processed(tmp_path_factory, sample: str = "tiny_groove.usda",
              sets: Mapping[str, Any] | None = None) -> ProcessResult:
    """``process`` of a copy of ``samples/<sample>`` with ``sets``, once per session."""
    key = (sample, tuple(sorted((sets or {}).items())))
    if key not in _CACHE:
        where = tmp_path_factory.mktemp(Path(sample).stem)
        src = where / sample
        shutil.copy(SAMPLES / sample, src)
        _CACHE[key] = process(src, sets=dict(sets or {}))
    return _CACHE[key]
