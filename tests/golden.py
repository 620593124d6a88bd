"""Golden-file comparison of USD layers: structure exactly, numbers within tolerances.

Structure: layer metadata, prim paths, specifiers, types, applied schemas, property names,
types, interpolations, relationship targets, and every integer, string and token value
(topology arrays included). Numbers: float values and arrays within ``atol``. Opinions are
compared on the root layer only (not the composed stage).
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
from pxr import Sdf

IGNORED_CUSTOM = {("usdhair", "version")}


def _value(v: Any) -> Any:
    if hasattr(v, "__len__") and not isinstance(v, (str, bytes, dict)) and type(v).__name__.endswith("Array"):
        return np.asarray(list(v) if "String" in type(v).__name__ or "Token" in type(v).__name__ else v)
    return v


def _compare(a: Any, b: Any, where: str, atol: float, errors: list[str]) -> None:
    a, b = _value(a), _value(b)
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            errors.append(f"{where}: keys {sorted(set(a) ^ set(b))} differ")
        for k in sorted(set(a) & set(b)):
            _compare(a[k], b[k], f"{where}.{k}", atol, errors)
        return
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape:
            errors.append(f"{where}: shape {a.shape} != {b.shape}")
        elif a.dtype.kind in "fc":
            if not np.allclose(a, b, atol=atol, rtol=0):
                errors.append(f"{where}: max difference {np.max(np.abs(a - b)):.3g} > {atol}")
        elif not np.array_equal(a, b):
            errors.append(f"{where}: values differ")
        return
    if isinstance(a, float) or isinstance(b, float):
        if not (isinstance(a, (int, float)) and isinstance(b, (int, float)) and abs(a - b) <= atol):
            errors.append(f"{where}: {a!r} != {b!r}")
        return
    if hasattr(a, "__len__") and hasattr(b, "__len__") and not isinstance(a, str) and len(a) == len(b) \
            and len(a) and isinstance(a[0], (float, int)):
        _compare(np.asarray(a, dtype=float), np.asarray(b, dtype=float), where, atol, errors)
        return
    if a != b:
        errors.append(f"{where}: {a!r} != {b!r}")


def layer_differences(actual: Path, expected: Path, *, atol: float) -> list[str]:
    """Human-readable differences between two layers (empty when they match)."""
    la, le = Sdf.Layer.OpenAsAnonymous(str(actual)), Sdf.Layer.OpenAsAnonymous(str(expected))
    errors: list[str] = []
    for key in ("upAxis", "metersPerUnit", "defaultPrim"):
        _compare(la.pseudoRoot.GetInfo(key), le.pseudoRoot.GetInfo(key), key, atol, errors)
    _compare(list(la.subLayerPaths), list(le.subLayerPaths), "subLayers", atol, errors)
    ca, ce = dict(la.customLayerData), dict(le.customLayerData)
    for outer, inner in IGNORED_CUSTOM:
        ca.get(outer, {}).pop(inner, None)
        ce.get(outer, {}).pop(inner, None)
    _compare(ca, ce, "customLayerData", atol, errors)
    specs_a, specs_e = {}, {}
    la.Traverse(Sdf.Path.absoluteRootPath, lambda p: specs_a.setdefault(p, la.GetObjectAtPath(p)))
    le.Traverse(Sdf.Path.absoluteRootPath, lambda p: specs_e.setdefault(p, le.GetObjectAtPath(p)))
    if set(specs_a) != set(specs_e):
        errors.append(f"spec paths differ: {sorted(str(p) for p in set(specs_a) ^ set(specs_e))}")
    for path in sorted(set(specs_a) & set(specs_e), key=str):
        sa, se = specs_a[path], specs_e[path]
        if isinstance(sa, Sdf.PrimSpec):
            for key in ("specifier", "typeName"):
                _compare(getattr(sa, key), getattr(se, key), f"{path}.{key}", atol, errors)
            _compare(str(sa.GetInfo("apiSchemas")), str(se.GetInfo("apiSchemas")), f"{path}.apiSchemas", atol, errors)
        elif isinstance(sa, Sdf.AttributeSpec):
            _compare(str(sa.typeName), str(se.typeName), f"{path}.typeName", atol, errors)
            _compare(sa.GetInfo("interpolation") if sa.HasInfo("interpolation") else None,
                     se.GetInfo("interpolation") if se.HasInfo("interpolation") else None,
                     f"{path}.interpolation", atol, errors)
            _compare(sa.default, se.default, f"{path}", atol, errors)
        elif isinstance(sa, Sdf.RelationshipSpec):
            _compare([str(t) for t in sa.targetPathList.explicitItems],
                     [str(t) for t in se.targetPathList.explicitItems], f"{path}.targets", atol, errors)
    return errors


def check_golden(actual: Path, expected: Path, *, update: bool, atol: float) -> None:
    """Compare, or with ``update`` copy ``actual`` over ``expected``. On failure the actual
    file is kept beside the expected one as ``<name>.actual<suffix>``."""
    if update or not expected.exists():
        expected.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(actual, expected)
        if not update:
            raise AssertionError(f"{expected} did not exist; written now, rerun to compare")
        return
    diffs = layer_differences(actual, expected, atol=atol)
    keep = expected.with_name(expected.stem + ".actual" + expected.suffix)
    if diffs:
        shutil.copy(actual, keep)
        raise AssertionError(f"{actual} differs from {expected} (kept as {keep}; pytest --update-golden "
                             f"regenerates):\n  " + "\n  ".join(diffs[:20]))
    if keep.exists():
        keep.unlink()
