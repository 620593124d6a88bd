"""Golden-file comparison of usdhair's output: the layer and its VDB file.

What must match, and how closely:

* **structure, exactly**: layer metadata (upAxis, metersPerUnit, defaultPrim, subLayers),
  every spec path (prims and properties), prim specifiers, types and applied schemas,
  attribute types, variability and interpolations, relationship targets, the key tree of
  ``customLayerData`` and its values (the parameters above all), except the values that say
  nothing of the output (the version, the two hashes, and the run's ``summary`` statistics,
  whose keys are compared but not their counts);
* **curves**, in mm (the layer's points times its metersPerUnit): the curve count within a
  band (``COUNT_BAND``); each curve matched one to one to a curve of the other layer by
  symmetric Hausdorff distance between the densely resampled polylines (at most ``tol_mm``,
  0.5 mm), with its root within ``tol_mm`` of the other's (a reversed curve does not match),
  every curve but those a layer has more than the other; per-curve categorical primvars
  (strategy, flags, region) with the same values on matched curves (but ``MISMATCH_BAND``)
  and the count of each value within ``COUNT_BAND``; the widest and narrowest widths within
  1 %; within each layer, counts, points, widths, per-curve values, guide ids and extent
  consistent with one another;
* **grids**, by statistics (the golden stores ``<layer stem>.vdb.json``, not the 3 MB VDB
  file): type, class, voxel size and file metadata exactly; active voxel count within
  ``VOXEL_BAND``; active bounding box within one voxel; mean, spread and extremes of the
  distance values within 0.05 mm; the mean flow direction within 0.05.

Anything else (tokens, strings, asset paths, ints) compares exactly; other floats within
``tol_mm`` in stage units.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
from pxr import Sdf
from scipy.spatial import cKDTree

#: default tolerance on curve points (mm)
TOL_MM = 0.5
#: a count may differ by this share of the expected count or this many, whichever is larger
COUNT_BAND = (0.15, 2)
#: matched curves whose per-curve category (strategy, a flag, the region) differs: at most
#: this share of the curves or this many, whichever is larger
MISMATCH_BAND = (0.05, 2)
#: an active voxel count may differ by this share or this many voxels, whichever is larger
VOXEL_BAND = (0.05, 8)
#: tolerance on the statistics of distance values (mm) and of unit directions
SDF_TOL_MM = 0.05
DIRECTION_TOL = 0.05
#: customLayerData['usdhair'] keys whose values are not compared (only their presence)
VALUE_FREE = {"version", "input_sha256", "request_sha256", "summary"}
#: dense resampling step for the Hausdorff distance (mm): its own error is at most half of it
DENSE_STEP_MM = 0.1
#: attributes of a curves prim compared by :func:`curve_differences`, not one by one
CURVE_ATTRIBUTES = {"points", "curveVertexCounts", "widths", "extent"}
#: per-curve primvars with one value per face or point, not categories
NOT_CATEGORICAL = {"primvars:usdhair:guideId", "primvars:skinprim", "primvars:skinprimuv",
                   "primvars:surface_uv_coordinate"}


def within_band(actual: int, expected: int, band: tuple[float, int] = COUNT_BAND) -> bool:
    return abs(actual - expected) <= max(band[0] * expected, band[1])


def band_allowance(expected: int, band: tuple[float, int] = COUNT_BAND) -> int:
    return int(max(band[0] * expected, band[1]))


# ------------------------------------------------------------------------ values
def _plain(v: Any) -> Any:
    """Vt arrays and Gf vectors as NumPy arrays; list ops and paths as strings."""
    name = type(v).__name__
    if name.endswith("Array") or name.startswith("Vec") or name.startswith("Matrix"):
        if "String" in name or "Token" in name or "Asset" in name or "Path" in name:
            return np.asarray([str(x) for x in v])
        return np.asarray(v)
    if isinstance(v, Sdf.AssetPath):
        return v.path
    return v


def _compare(a: Any, b: Any, where: str, atol: float, errors: list[str]) -> None:
    a, b = _plain(a), _plain(b)
    if isinstance(a, dict) or isinstance(b, dict):
        if not (isinstance(a, dict) and isinstance(b, dict)):
            errors.append(f"{where}: {type(a).__name__} != {type(b).__name__}")
            return
        if set(a) != set(b):
            errors.append(f"{where}: keys {sorted(set(a) ^ set(b))} are in one layer only")
        for k in sorted(set(a) & set(b)):
            _compare(a[k], b[k], f"{where}.{k}", atol, errors)
        return
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape:
            errors.append(f"{where}: shape {a.shape} != {b.shape}")
        elif a.dtype.kind in "fc" or b.dtype.kind in "fc":
            if not np.allclose(a, b, atol=atol, rtol=0, equal_nan=True):
                errors.append(f"{where}: max difference {np.nanmax(np.abs(a - b)):.3g} > {atol:.3g}")
        elif not np.array_equal(a, b):
            errors.append(f"{where}: values differ")
        return
    if isinstance(a, bool) or isinstance(b, bool):
        if a is not b:
            errors.append(f"{where}: {a!r} != {b!r}")
        return
    if isinstance(a, float) or isinstance(b, float):
        if not (isinstance(a, (int, float)) and isinstance(b, (int, float))
                and abs(a - b) <= atol + 1e-9 * max(abs(a), abs(b))):
            errors.append(f"{where}: {a!r} != {b!r}")
        return
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            errors.append(f"{where}: {len(a)} items != {len(b)}")
        for i, (x, y) in enumerate(zip(a, b)):
            _compare(x, y, f"{where}[{i}]", atol, errors)
        return
    if a != b:
        errors.append(f"{where}: {a!r} != {b!r}")


def _key_tree(d: Any, prefix: str = "") -> set[str]:
    if not isinstance(d, dict):
        return set()
    out = set()
    for k, v in d.items():
        out.add(prefix + k)
        out |= _key_tree(v, prefix + k + ".")
    return out


def _custom_differences(ca: dict, ce: dict, atol: float, errors: list[str]) -> None:
    ka, ke = _key_tree(ca), _key_tree(ce)
    if ka != ke:
        errors.append(f"customLayerData: keys {sorted(ka ^ ke)} are in one layer only")
    ua, ue = ca.get("usdhair", {}), ce.get("usdhair", {})
    for key in ("input_sha256", "request_sha256"):
        for which, d in (("actual", ua), ("expected", ue)):
            v = d.get(key)
            if v is not None and not (isinstance(v, str) and len(v) == 64 and all(c in "0123456789abcdef" for c in v)):
                errors.append(f"customLayerData.usdhair.{key} ({which}): {v!r} is not a SHA-256 digest")
    strip = lambda d: {k: v for k, v in d.items() if k not in VALUE_FREE}  # noqa: E731
    # key trees were compared above; compare values but report nothing twice
    values: list[str] = []
    _compare(strip(ua), strip(ue), "customLayerData.usdhair", atol, values)
    errors += [e for e in values if "are in one layer only" not in e]
    others_a = {k: v for k, v in ca.items() if k != "usdhair"}
    others_e = {k: v for k, v in ce.items() if k != "usdhair"}
    values = []
    _compare(others_a, others_e, "customLayerData", atol, values)
    errors += [e for e in values if "are in one layer only" not in e]


# ------------------------------------------------------------------------ curves
def _dense(curve: np.ndarray, step: float = DENSE_STEP_MM) -> np.ndarray:
    """The polyline's points with points every ``step`` mm or less between them."""
    seg = np.diff(curve, axis=0)
    n = np.maximum(np.ceil(np.linalg.norm(seg, axis=1) / step).astype(np.int64), 1)
    owner = np.repeat(np.arange(len(seg)), n)
    t = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
    return np.concatenate([curve[owner] + t[:, None] * seg[owner], curve[-1:]])


def _read_curves(layer: Sdf.Layer, prim: Sdf.Path, mm_per_unit: float) -> dict[str, Any]:
    def value(name: str) -> Any:
        spec = layer.GetAttributeAtPath(prim.AppendProperty(name))
        return None if spec is None else spec.default
    counts = np.asarray(value("curveVertexCounts"), dtype=np.int64)
    points = np.asarray(value("points"), dtype=np.float64).reshape(-1, 3) * mm_per_unit
    widths = value("widths")
    curves = np.split(points, np.cumsum(counts)[:-1]) if len(counts) else []
    primvars = {}
    for spec in layer.GetPrimAtPath(prim).properties:
        if isinstance(spec, Sdf.AttributeSpec) and spec.name.startswith("primvars:") and \
                spec.GetInfo("interpolation") == "uniform":
            primvars[spec.name] = np.asarray(_plain(spec.default))
    return {"counts": counts, "points": points, "curves": curves, "primvars": primvars,
            "widths": None if widths is None else np.asarray(widths, dtype=np.float64) * mm_per_unit,
            "extent": value("extent")}


def _consistency(c: dict[str, Any], which: str, where: str, mm_per_unit: float, errors: list[str]) -> None:
    """What must hold within one layer."""
    n = len(c["counts"])
    if n == 0:
        errors.append(f"{where} ({which}): no curves")
        return
    if c["counts"].min() < 2 or c["counts"].sum() != len(c["points"]):
        errors.append(f"{where} ({which}): curveVertexCounts (sum {c['counts'].sum()}, min {c['counts'].min()}) "
                      f"do not describe the {len(c['points'])} points")
    if not np.all(np.isfinite(c["points"])):
        errors.append(f"{where} ({which}): points are not all finite")
    if c["widths"] is not None and len(c["widths"]) != len(c["points"]):
        errors.append(f"{where} ({which}): {len(c['widths'])} widths for {len(c['points'])} points")
    for name, v in c["primvars"].items():
        if len(v) != n:
            errors.append(f"{where}.{name} ({which}): {len(v)} values for {n} curves")
    gid = c["primvars"].get("primvars:usdhair:guideId")
    if gid is not None and not np.array_equal(gid, np.arange(n)):
        errors.append(f"{where}.primvars:usdhair:guideId ({which}): not 0 .. {n - 1} in order")
    if c["extent"] is not None and len(c["points"]):
        ext = np.asarray(c["extent"], dtype=np.float64) * mm_per_unit
        half = 0.5 * (c["widths"].max() if c["widths"] is not None else 0.0)
        lo, hi = c["points"].min(axis=0), c["points"].max(axis=0)
        if not (np.all(ext[0] <= lo + 1e-3) and np.all(ext[1] >= hi - 1e-3)
                and np.all(ext[0] >= lo - half - 1e-3) and np.all(ext[1] <= hi + half + 1e-3)):
            errors.append(f"{where}.extent ({which}): {ext.tolist()} does not bound the points "
                          f"({lo.tolist()} .. {hi.tolist()}) by half a width")


def match_curves(a: list[np.ndarray], e: list[np.ndarray], tol_mm: float) -> tuple[list[tuple[int, int, float]], dict]:
    """One-to-one matching of curves within ``tol_mm`` (symmetric Hausdorff of the dense
    polylines, roots within ``tol_mm`` too), greedily, closest first.

    Returns
    -------
    pairs : (index in a, index in e, Hausdorff mm), and facts: ``hausdorff_mm`` (the whole
    sets'), ``worst_a``, ``worst_e``: each unmatched curve's distance to the other set.
    """
    da = [_dense(c) for c in a]
    de = [_dense(c) for c in e]
    pa, pe = np.concatenate(da), np.concatenate(de)
    own_a = np.repeat(np.arange(len(da)), [len(d) for d in da])
    own_e = np.repeat(np.arange(len(de)), [len(d) for d in de])
    ta, te = cKDTree(pa), cKDTree(pe)
    d_ae, _ = te.query(pa)   # every dense point of a to the e set, and back
    d_ea, _ = ta.query(pe)
    trees_e: dict[int, cKDTree] = {}
    candidates = []
    for i in range(len(da)):
        # every e curve within tol of a's points (about every millimetre) may be its counterpart
        near = te.query_ball_point(da[i][::10], tol_mm)
        js = np.unique(own_e[np.concatenate([np.asarray(n, dtype=np.int64) for n in near])]) if len(near) else []
        tree_a = cKDTree(da[i])
        for j in js:
            j = int(j)
            if np.linalg.norm(a[i][0] - e[j][0]) > tol_mm:
                continue  # a reversed or shifted root is no counterpart
            if j not in trees_e:
                trees_e[j] = cKDTree(de[j])
            h1 = trees_e[j].query(da[i], distance_upper_bound=2 * tol_mm)[0].max()
            if h1 > tol_mm:
                continue
            h = max(h1, tree_a.query(de[j], distance_upper_bound=2 * tol_mm)[0].max())
            if h <= tol_mm:
                candidates.append((h, i, j))
    pairs, used_a, used_e = [], set(), set()
    for h, i, j in sorted(candidates):
        if i not in used_a and j not in used_e:
            pairs.append((i, j, h))
            used_a.add(i)
            used_e.add(j)
    facts = {"hausdorff_mm": float(max(d_ae.max(), d_ea.max())),
             "worst_a": {i: float(d_ae[own_a == i].max()) for i in range(len(da)) if i not in used_a},
             "worst_e": {j: float(d_ea[own_e == j].max()) for j in range(len(de)) if j not in used_e}}
    return pairs, facts


def curve_differences(actual: dict[str, Any], expected: dict[str, Any], where: str, tol_mm: float,
                      errors: list[str]) -> None:
    na, ne = len(actual["counts"]), len(expected["counts"])
    if not within_band(na, ne):
        errors.append(f"{where}: {na} curves, expected {ne} (band ±{band_allowance(ne)})")
    if na == 0 or ne == 0:
        return
    pairs, facts = match_curves(actual["curves"], expected["curves"], tol_mm)
    # Only the curves one layer has more than the other (within the count band) may lack a
    # counterpart: every other curve must lie within tol_mm of one of the other layer.
    for which, worst, total, extra in (("actual", facts["worst_a"], na, max(0, na - ne)),
                                       ("expected", facts["worst_e"], ne, max(0, ne - na))):
        if len(worst) > extra:
            shown = ", ".join(f"#{k} ({v:.2f} mm)" for k, v in sorted(worst.items(), key=lambda kv: -kv[1])[:5])
            errors.append(f"{where}: {len(worst)} of {total} {which} curves have no counterpart within "
                          f"{tol_mm:g} mm (Hausdorff, roots included; allowed {extra}): {shown}; "
                          f"whole-set Hausdorff {facts['hausdorff_mm']:.3f} mm")
    allowed = band_allowance(ne, MISMATCH_BAND)
    for name in sorted(set(actual["primvars"]) | set(expected["primvars"])):
        if name in NOT_CATEGORICAL or name not in actual["primvars"] or name not in expected["primvars"]:
            continue  # presence is compared with the spec paths
        va, ve = actual["primvars"][name], expected["primvars"][name]
        if va.dtype.kind == "f":
            continue
        differ = [(i, j) for i, j, _ in pairs if va[i] != ve[j]]
        if len(differ) > allowed:
            i, j = differ[0]
            errors.append(f"{where}.{name}: {len(differ)} matched curves have other values "
                          f"(allowed {allowed}), e.g. actual #{i} {va[i]!r} != expected #{j} {ve[j]!r}")
        for v in sorted(set(va.tolist()) | set(ve.tolist())):
            ca, ce = int(np.sum(va == v)), int(np.sum(ve == v))
            if not within_band(ca, ce):
                errors.append(f"{where}.{name}: {ca} curves with {v!r}, expected {ce} (band ±{band_allowance(ce)})")
    if (actual["widths"] is None) != (expected["widths"] is None):
        errors.append(f"{where}.widths: in one layer only")
    elif actual["widths"] is not None:
        for what, f in (("widest", np.max), ("narrowest", np.min)):
            wa, we = float(f(actual["widths"])), float(f(expected["widths"]))
            if abs(wa - we) > 0.01 * we:
                errors.append(f"{where}.widths: {what} {wa:.4g} mm, expected {we:.4g} mm")


# ------------------------------------------------------------------------ layers
def _targets(rel: Sdf.RelationshipSpec) -> list[str]:
    op = rel.targetPathList
    return [f"{how} {t}" for how, items in (("explicit", op.explicitItems), ("prepend", op.prependedItems),
                                             ("append", op.appendedItems), ("delete", op.deletedItems))
            for t in items]


def _specs(layer: Sdf.Layer) -> dict[Sdf.Path, Any]:
    out: dict[Sdf.Path, Any] = {}
    layer.Traverse(Sdf.Path.absoluteRootPath, lambda p: out.setdefault(p, layer.GetObjectAtPath(p)))
    return out


def layer_differences(actual: str | Path, expected: str | Path, *, tol_mm: float = TOL_MM) -> list[str]:
    """Human-readable differences between two output layers (empty when they match)."""
    la, le = Sdf.Layer.OpenAsAnonymous(str(actual)), Sdf.Layer.OpenAsAnonymous(str(expected))
    errors: list[str] = []
    for key in ("upAxis", "metersPerUnit", "defaultPrim"):
        _compare(la.pseudoRoot.GetInfo(key), le.pseudoRoot.GetInfo(key), key, 0.0, errors)
    _compare(list(la.subLayerPaths), list(le.subLayerPaths), "subLayers", 0.0, errors)
    mm_per_unit = 1000.0 * float(le.pseudoRoot.GetInfo("metersPerUnit"))
    atol_units = tol_mm / mm_per_unit
    _custom_differences(dict(la.customLayerData), dict(le.customLayerData), 1e-9, errors)
    specs_a, specs_e = _specs(la), _specs(le)
    if set(specs_a) != set(specs_e):
        errors.append(f"spec paths in one layer only: {sorted(str(p) for p in set(specs_a) ^ set(specs_e))}")
    curve_prims = []
    for path in sorted(set(specs_a) & set(specs_e), key=str):
        sa, se = specs_a[path], specs_e[path]
        if type(sa) is not type(se):
            errors.append(f"{path}: {type(sa).__name__} != {type(se).__name__}")
        elif isinstance(sa, Sdf.PrimSpec):
            for key in ("specifier", "typeName", "kind", "active"):
                _compare(sa.GetInfo(key) if sa.HasInfo(key) else None, se.GetInfo(key) if se.HasInfo(key) else None,
                         f"{path}.{key}", 0.0, errors)
            _compare(str(sa.GetInfo("apiSchemas")), str(se.GetInfo("apiSchemas")), f"{path}.apiSchemas", 0.0, errors)
            if sa.typeName in ("BasisCurves", "NurbsCurves"):
                curve_prims.append(path)
        elif isinstance(sa, Sdf.AttributeSpec):
            _compare(str(sa.typeName), str(se.typeName), f"{path}.typeName", 0.0, errors)
            for key in ("variability", "custom", "interpolation", "elementSize"):
                _compare(sa.GetInfo(key) if sa.HasInfo(key) else None, se.GetInfo(key) if se.HasInfo(key) else None,
                         f"{path}.{key}", 0.0, errors)
            owner = specs_e.get(path.GetPrimPath())
            per_curve = isinstance(owner, Sdf.PrimSpec) and owner.typeName in ("BasisCurves", "NurbsCurves") and (
                path.name in CURVE_ATTRIBUTES or se.GetInfo("interpolation") in ("uniform", "vertex", "varying"))
            if path.name == "usdhair:version":
                continue
            if not per_curve:
                # the Volume's extent bounds the grids' active voxels: one flow voxel (3 mm) of slack
                tol = atol_units if path.name != "extent" else (3.0 + tol_mm) / mm_per_unit
                _compare(sa.default, se.default, str(path), tol, errors)
            elif not path.name.startswith("primvars:") and path.name not in CURVE_ATTRIBUTES:
                _compare(sa.default, se.default, str(path), atol_units, errors)
        elif isinstance(sa, Sdf.RelationshipSpec):
            _compare(_targets(sa), _targets(se), f"{path}.targets", 0.0, errors)
            _compare(sa.custom, se.custom, f"{path}.custom", 0.0, errors)
    for path in curve_prims:
        ca, ce = _read_curves(la, path, mm_per_unit), _read_curves(le, path, mm_per_unit)
        _consistency(ca, "actual", str(path), mm_per_unit, errors)
        _consistency(ce, "expected", str(path), mm_per_unit, errors)
        curve_differences(ca, ce, str(path), tol_mm, errors)
    return errors


# ------------------------------------------------------------------------ grids
def grid_statistics(vdb_path: str | Path) -> dict[str, Any]:
    """What the golden keeps of a VDB file: per grid its type, class, voxel size (file units),
    active voxel count and index bounds, and value statistics; the file's metadata."""
    from usdhair import vdb

    grids, meta = vdb.read_grids(vdb_path)
    out: dict[str, Any] = {"metadata": {k: (v if isinstance(v, (str, int, float, bool)) else str(v))
                                        for k, v in sorted(meta.items())}, "grids": {}}
    for name, g in sorted(grids.items()):
        dense, lo = vdb.grid_to_dense(g)
        lo_b, hi_b = g.evalActiveVoxelBoundingBox()
        s: dict[str, Any] = {"type": type(g).__name__, "class": str(g.gridClass),
                             "voxel_size": [float(v) for v in g.transform.voxelSize()],
                             "active_voxels": int(g.activeVoxelCount()),
                             "bbox": [[int(v) for v in lo_b], [int(v) for v in hi_b]]}
        if vdb.is_vector_grid(g):
            v = dense.reshape(-1, 3).astype(np.float64)
            v = v[np.linalg.norm(v, axis=1) > 1e-6]
            s.update(set_voxels=int(len(v)), mean=v.mean(axis=0).tolist(), mean_abs=np.abs(v).mean(axis=0).tolist(),
                     mean_norm=float(np.linalg.norm(v, axis=1).mean()))
        else:
            bg = float(g.background)
            v = dense.ravel().astype(np.float64)
            band = v[np.abs(v) < abs(bg) * (1 - 1e-6)]
            s.update(background=bg, band_voxels=int(len(band)), mean=float(band.mean()), std=float(band.std()),
                     min=float(band.min()), max=float(band.max()), inside_share=float(np.mean(band < 0)))
        out["grids"][name] = s
    return out


def grid_differences(actual: dict[str, Any], expected: dict[str, Any], *, mm_per_unit: float) -> list[str]:
    errors: list[str] = []
    ma = {k: v for k, v in actual["metadata"].items() if k != "usdhair_version"}
    me = {k: v for k, v in expected["metadata"].items() if k != "usdhair_version"}
    _compare(ma, me, "vdb metadata", 1e-9, errors)
    if set(actual["metadata"]) != set(expected["metadata"]):
        errors.append(f"vdb metadata: keys {sorted(set(actual['metadata']) ^ set(expected['metadata']))} differ")
    if set(actual["grids"]) != set(expected["grids"]):
        errors.append(f"vdb grids: {sorted(actual['grids'])} != {sorted(expected['grids'])}")
    tol = SDF_TOL_MM / mm_per_unit
    for name in sorted(set(actual["grids"]) & set(expected["grids"])):
        a, e = actual["grids"][name], expected["grids"][name]
        where = f"vdb grid {name}"
        for key in ("type", "class"):
            _compare(a[key], e[key], f"{where}.{key}", 0.0, errors)
        _compare(np.asarray(a["voxel_size"]), np.asarray(e["voxel_size"]), f"{where}.voxel_size",
                 1e-6 * max(e["voxel_size"]), errors)
        for key in ("active_voxels", "set_voxels", "band_voxels"):
            if key in e and not within_band(a.get(key, -1), e[key], VOXEL_BAND):
                errors.append(f"{where}: {a.get(key)} {key.replace('_', ' ')}, expected {e[key]} "
                              f"(band ±{band_allowance(e[key], VOXEL_BAND)})")
        if np.abs(np.asarray(a["bbox"]) - np.asarray(e["bbox"])).max() > 1:
            errors.append(f"{where}: active bounds {a['bbox']} != {e['bbox']} (by more than one voxel)")
        if e["type"] == "Vec3SGrid":
            for key in ("mean", "mean_abs"):
                _compare(np.asarray(a[key]), np.asarray(e[key]), f"{where}.{key} direction", DIRECTION_TOL, errors)
            _compare(a["mean_norm"], e["mean_norm"], f"{where}.mean_norm", 1e-3, errors)
        else:
            _compare(a["background"], e["background"], f"{where}.background", 1e-6, errors)
            for key in ("mean", "std", "min", "max"):
                _compare(a[key], e[key], f"{where}.{key}", tol, errors)
            _compare(a["inside_share"], e["inside_share"], f"{where}.inside_share", 0.01, errors)
    return errors


# ------------------------------------------------------------------------ golden files
def mm_per_unit(layer_path: str | Path) -> float:
    layer = Sdf.Layer.OpenAsAnonymous(str(layer_path))
    return 1000.0 * float(layer.pseudoRoot.GetInfo("metersPerUnit"))


def stats_path(golden_layer: Path) -> Path:
    return golden_layer.with_suffix(".vdb.json")


def output_differences(actual_layer: Path, expected_layer: Path, *, tol_mm: float = TOL_MM) -> list[str]:
    """Differences of a layer and its VDB file from a golden layer and its grid statistics."""
    errors = layer_differences(actual_layer, expected_layer, tol_mm=tol_mm)
    stats = stats_path(expected_layer)
    vdb_file = actual_layer.with_suffix(".vdb")
    if stats.exists() or vdb_file.exists():
        if not vdb_file.exists():
            errors.append(f"{vdb_file} is missing")
        elif not stats.exists():
            errors.append(f"{stats} is missing")
        else:
            errors += grid_differences(grid_statistics(vdb_file), json.loads(stats.read_text()),
                                       mm_per_unit=mm_per_unit(expected_layer))
    return errors


def check_golden(actual: Path, expected: Path, *, update: bool, tol_mm: float = TOL_MM) -> None:
    """Compare a written layer (and the VDB beside it) with the golden ones, or with
    ``update`` replace the golden layer and grid statistics. On failure the actual layer is
    kept beside the golden one as ``<name>.actual<suffix>``."""
    actual, expected = Path(actual), Path(expected)
    missing = not expected.exists()
    if update or missing:
        expected.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(actual, expected)
        vdb_file = actual.with_suffix(".vdb")
        if vdb_file.exists():
            stats_path(expected).write_text(json.dumps(grid_statistics(vdb_file), indent=1, sort_keys=True) + "\n")
        if missing and not update:
            raise AssertionError(f"{expected} did not exist; written now, rerun to compare")
        return
    diffs = output_differences(actual, expected, tol_mm=tol_mm)
    keep = expected.with_name(expected.stem + ".actual" + expected.suffix)
    if diffs:
        shutil.copy(actual, keep)
        raise AssertionError(f"{actual} differs from {expected} (kept as {keep}; pytest --update-golden "
                             f"regenerates):\n  " + "\n  ".join(diffs[:25]))
    if keep.exists():
        keep.unlink()
