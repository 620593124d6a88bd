"""usdhair.kernels: what happens where the compiled loops cannot be cached (the kernels
themselves are tested against NumPy and brute force where they are used: the flow field in
tests/stages/test_head.py, the grid's neighbours in tests/test_geometry.py)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from usdhair import kernels


def test_without_a_writable_cache_the_loops_are_compiled_in_the_process(monkeypatch, caplog):
    # numba raises at decoration when neither the module's folder nor a user cache directory
    # can hold the cache (a read-only install run by an account without a home)
    real = kernels.njit

    def njit(signature, **options):
        if options.get("cache"):
            raise RuntimeError("cannot cache function 'f': no locator available for file 'kernels.py'")
        return real(signature, **options)
    monkeypatch.setattr(kernels, "njit", njit)
    monkeypatch.setattr(kernels, "_uncached", [])

    def add(a, out):  # pragma: no cover - compiled
        for i in range(a.shape[0]):
            out[i] = a[i] + 1.0
    with caplog.at_level(logging.WARNING, logger="usdhair.kernels"):
        f = kernels._compiled("void(f8[::1], f8[::1])")(add)
        g = kernels._compiled("void(f8[::1], f8[::1])")(add)
    out = np.zeros(3)
    f(np.arange(3.0), out)
    np.testing.assert_array_equal(out, [1.0, 2.0, 3.0])
    g(np.arange(3.0), out)
    assert kernels._uncached == ["add", "add"]
    assert len([r for r in caplog.records if "NUMBA_CACHE_DIR" in r.getMessage()]) == 1  # warned once

    def broken(signature, **options):
        raise RuntimeError("something else")
    monkeypatch.setattr(kernels, "njit", broken)
    with pytest.raises(RuntimeError, match="something else"):
        kernels._compiled("void(f8[::1], f8[::1])")(add)
