"""Writing the guides layer (and its VDB file) beside the shot.

The output is a **new layer**: it sublayers the input by a relative path (unless
``overlay_only``), keeps the input's ``upAxis``, ``metersPerUnit`` and ``defaultPrim``, and
authors

* ``<hair parent>/Guides``: a ``BasisCurves`` (linear, nonperiodic, root = first point) in
  its parent's space, stage units, with ``extent``, ``widths`` and per-curve primvars;
* with strands (``strands.count`` > 0), ``<guides parent>/HairStrands``: a ``BasisCurves``
  of ``purpose = "render"``, the same curve form, widths from ``strands.root_width`` to
  ``strands.tip_width``, the skin binding and ``usdhair:guideIndices`` /
  ``usdhair:guideWeights`` (k per curve: the guides each strand follows), and a relationship
  ``usdhair:guides`` to the guides prim those indices refer to; when the output is a text
  layer (``.usda``) the strands go into a binary layer beside it, ``<output stem>.strands.usdc``,
  which the output sublayers (as the grids go into the VDB file);
* ``<hair parent>/HairFlow``: a ``Volume`` with ``field:flow`` and ``field:headSdf``, two
  ``OpenVDBAsset`` prims reading the grids of ``<output stem>.vdb``.

All files are written to temporary names in the output directory and renamed into place,
so a failed run leaves nothing behind and never clobbers a previous good output.
"""

from __future__ import annotations

import logging
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdVol, Vt

from .. import __version__
from ..errors import InputError, OutputError
from ..guides import Guides
from ..params import OutputParams, PipelineParams, StrandsParams
from ..strands import Strands
from .reader import Shot
from .schemas import HAIR_GUIDES_API

log = logging.getLogger(__name__)

USD_SUFFIXES = (".usda", ".usdc", ".usd")


@dataclass(frozen=True)
class OutputPaths:
    layer: Path
    vdb: Path | None
    guides_path: str
    volume_path: str | None
    strands_path: str | None = None
    strands_layer: Path | None = None

#: the strands prim's name, beside the guides
STRANDS_NAME = "HairStrands"
#: the relationship that marks a strands prim usdhair wrote, to the guides it follows
GUIDES_REL = "usdhair:guides"
#: a text layer's strands go into the binary layer ``<output stem><this>``, which it sublayers
STRANDS_SUFFIX = ".strands.usdc"


def default_output(shot_path: str | Path) -> Path:
    """``shot.usda`` → ``shot.hair.usda`` beside it."""
    p = Path(shot_path)
    return p.with_name(p.stem + ".hair.usda")


def check_output_path(output: str | Path, input_path: str | Path) -> Path:
    """Validate where the layer goes; raise :class:`OutputError` saying what to change."""
    out = Path(output)
    if out.suffix not in USD_SUFFIXES:
        raise OutputError(f"output {out}: use a USD extension ({', '.join(USD_SUFFIXES)})")
    if out.exists() and out.is_dir():
        raise OutputError(f"output {out} is a directory; give a file name like {out / 'shot.hair.usda'}")
    if out.resolve() == Path(input_path).resolve():
        raise OutputError(f"output {out} is the input file; usdhair never modifies its input, choose another "
                          f"name with -o")
    parent = out.resolve().parent
    if parent.exists() and not parent.is_dir():
        raise OutputError(f"output {out}: {parent} is a file, not a directory; choose another path")
    if not parent.is_dir():
        raise OutputError(f"output directory {parent} does not exist; create it first")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"output directory {parent} is not writable")
    if out.exists() and not os.access(out, os.W_OK):
        raise OutputError(f"output {out} exists and is not writable")
    return out


def guides_prim_path(shot: Shot, guides_path: str | None) -> Sdf.Path:
    """The guides prim's path: ``guides_path`` or a sibling of the hair mesh named Guides."""
    if guides_path:
        # checked first: Sdf.Path warns on stderr about an ill-formed string
        path = Sdf.Path(guides_path) if Sdf.Path.IsValidPathString(guides_path) else Sdf.Path()
        if path.isEmpty or not path.IsAbsolutePath() or not path.IsPrimPath() or path == Sdf.Path.absoluteRootPath:
            raise OutputError(f"--guides-path {guides_path!r}: not an absolute prim path like /Char/Guides")
    else:
        path = Sdf.Path(shot.hair_path).GetParentPath().AppendChild("Guides")
    if shot.stage is not None:
        existing = shot.stage.GetPrimAtPath(path)
        if existing and existing.IsDefined() and not existing.IsA(UsdGeom.BasisCurves):
            raise OutputError(f"{path} already exists in the input as a {existing.GetTypeName() or 'typeless prim'}; "
                              f"choose where the guides go with --guides-path")
    return path


def strands_prim_path(shot: Shot, strands_path: str | None, guides_path: str | None) -> Sdf.Path:
    """The strands prim's path: ``strands_path`` or a sibling of the guides named HairStrands.

    Never a path the shot already uses (but a strands prim usdhair wrote there, when the
    input is a previous output), nor the guides', the flow volume's or one inside them:
    :class:`OutputError` says so, and what to pass instead.
    """
    guides = guides_prim_path(shot, guides_path)
    if strands_path:
        path = Sdf.Path(strands_path) if Sdf.Path.IsValidPathString(strands_path) else Sdf.Path()
        if path.isEmpty or not path.IsAbsolutePath() or not path.IsPrimPath() or path == Sdf.Path.absoluteRootPath:
            raise OutputError(f"--strands-path {strands_path!r}: not an absolute prim path like /Char/HairStrands")
    else:
        path = guides.GetParentPath().AppendChild(STRANDS_NAME)
    ours = guides.GetParentPath().AppendChild("HairFlow"), guides
    for other in ours:
        if path.HasPrefix(other) or other.HasPrefix(path):
            raise OutputError(f"{path}: the strands cannot go at or around {other}, which the output also writes; "
                              f"choose another path with --strands-path")
    if shot.stage is not None:
        existing = shot.stage.GetPrimAtPath(path)
        if existing and not (existing.IsA(UsdGeom.BasisCurves) and existing.HasRelationship(GUIDES_REL)):
            raise OutputError(f"{path} already exists in the input as a {existing.GetTypeName() or 'typeless prim'}; "
                              f"choose where the strands go with --strands-path")
    return path


def _parent_to_world(shot: Shot, path: Sdf.Path) -> np.ndarray:
    """(4, 4) local-to-world matrix (stage units) of the parent that ``path`` will have."""
    if shot.stage is None:
        return shot.hair_parent_to_world
    tc = Usd.TimeCode.Default() if shot.time is None else Usd.TimeCode(shot.time)
    parent = path.GetParentPath()
    # The nearest existing ancestor decides; prims the layer creates carry no transform.
    while parent != Sdf.Path.absoluteRootPath and not shot.stage.GetPrimAtPath(parent):
        parent = parent.GetParentPath()
    if parent == Sdf.Path.absoluteRootPath:
        return np.eye(4)
    cache = UsdGeom.XformCache(tc)
    return np.asarray(cache.GetLocalToWorldTransform(shot.stage.GetPrimAtPath(parent)), dtype=np.float64)


def mm_world_to_local(shot: Shot, parent_to_world: np.ndarray) -> np.ndarray:
    """(4, 4) row-vector matrix from mm world to a prim's local space in stage units."""
    s = np.diag([1.0 / shot.mm_per_unit] * 3 + [1.0])
    return s @ np.linalg.inv(parent_to_world)


def write_output(shot: Shot, guides: Guides, *, output: str | Path | None = None,
                 grids: Mapping[str, Any] | None = None, params: PipelineParams | None = None,
                 guides_path: str | None = None, overlay_only: bool = False,
                 summary: Mapping[str, Any] | None = None, provenance: Mapping[str, Any] | None = None,
                 strands: Strands | None = None, strands_path: str | None = None) -> OutputPaths:
    """Write the guides layer and, with ``grids``, the VDB file beside it.

    Parameters
    ----------
    shot : what :func:`usdhair.usd.reader.read_shot` returned.
    guides : the guides (mm, world space) and their per-guide values.
    output : layer path; default ``<shot>.hair.usda`` beside the input.
    grids : ``{"flow": Vec3SGrid, "headSdf": FloatGrid}`` in mm world space (either optional).
    params : the run's parameters: how curves are written (``params.output``), and recorded
        in customLayerData.
    overlay_only : do not sublayer the input; write only the new opinions.
    summary : small deterministic facts (counts) recorded in customLayerData.
    provenance : more keys for customLayerData['usdhair'] (e.g. hashes of the input and the request).
    strands, strands_path : the groom preview's strands (mm, world space) and where they go
        (:func:`strands_prim_path`); beside them the guides' ``output.purpose = "auto"`` is
        ``guide``.
    """
    p = params or PipelineParams()
    out = check_output_path(output or default_output(shot.path), shot.path)
    if not len(guides):
        raise OutputError("no guide curves to write")
    gpath = guides_prim_path(shot, guides_path)
    spath = strands_prim_path(shot, strands_path, guides_path) if strands is not None and len(strands) else None
    vpath, vdb_out = (gpath.GetParentPath().AppendChild("HairFlow"), out.with_suffix(".vdb")) if grids else (None, None)
    # millions of strand points as text are slow to write and three times the size: a text
    # layer keeps them in a binary layer beside it, as it keeps the grids in a VDB file
    s_out = out.with_name(out.stem + STRANDS_SUFFIX) if spath is not None and out.suffix == ".usda" else None
    files = [(f, _temp_name(f)) for f in (vdb_out, s_out, out) if f is not None]  # the layer last
    tmp = dict(files)
    try:
        layer, stage = _new_stage(tmp[out], shot)
        s_layer, s_stage = _new_stage(tmp[s_out], shot) if s_out else (layer, stage)
        _author_prims(stage, s_stage, shot, p, (gpath, guides), (spath, strands), (vpath, grids, vdb_out, tmp.get(vdb_out)))
        layer.customLayerData = {"usdhair": _custom_data(shot, out, p, summary, provenance)}
        del stage, s_stage  # sublayers added to an open stage are composed there and then
        if s_out is not None:
            layer.subLayerPaths.append("./" + s_out.name)
        if not overlay_only:
            layer.subLayerPaths.append(_relative_asset(shot.path, out))
        for lyr, final in ((s_layer, s_out), (layer, out)):
            if final is not None and not lyr.Save():
                raise OutputError(f"cannot write {tmp[final]}")
        for final, t in files:
            os.replace(t, final)
    except OSError as exc:
        raise OutputError(f"cannot write {out}: {exc.strerror or exc}") from None
    finally:
        for _, t in files:
            if t.exists():
                t.unlink()
    for final in filter(None, (s_out, out)):
        _reload_cached(final)
    log.info("wrote %s (%d guides%s)%s", out, len(guides), f", {len(strands)} strands" if spath else "",
             f" and {vdb_out}" if vdb_out else "")
    return OutputPaths(out, vdb_out, str(gpath), str(vpath) if vpath else None, str(spath) if spath else None, s_out)


def _new_stage(path: Path, shot: Shot) -> tuple[Sdf.Layer, Usd.Stage]:
    """A new layer at ``path`` with the shot's upAxis, metersPerUnit and defaultPrim."""
    layer = Sdf.Layer.CreateNew(str(path))
    if layer is None:
        raise OutputError(f"cannot create {path}")
    stage = Usd.Stage.Open(layer)
    UsdGeom.SetStageUpAxis(stage, shot.up_axis)
    UsdGeom.SetStageMetersPerUnit(stage, shot.meters_per_unit)
    if shot.default_prim:
        layer.defaultPrim = shot.default_prim
    return layer, stage


def _author_prims(stage: Usd.Stage, strands_stage: Usd.Stage, shot: Shot, p: PipelineParams, guides: tuple,
                  strands: tuple, volume: tuple) -> None:
    """The guides (path, record), the strands (path or None, record; into ``strands_stage``)
    and the flow volume (path, grids or None, the VDB file's final and temporary names) with
    its VDB file."""
    (gpath, g), (spath, st), (vpath, grids, vdb_out, tmp_vdb) = guides, strands, volume
    parent_xf = _parent_to_world(shot, gpath)
    to_local = mm_world_to_local(shot, parent_xf)
    _author_curves(stage, gpath, shot, g, to_local, p.output, p.output.guides_purpose(spath is not None))
    if spath is not None:
        _author_strands(strands_stage, spath, shot, st, mm_world_to_local(shot, _parent_to_world(shot, spath)),
                        p.output.curve_type, p.strands, gpath)
    if grids:
        _author_volume(stage, vpath, vdb_out, grids, to_local)
        _write_vdb(tmp_vdb, grids, shot, parent_xf, to_local)


def _reload_cached(path: Path) -> None:
    """A previous run in this process may have left the old file's layer in USD's registry."""
    cached = Sdf.Layer.Find(str(path.resolve()))
    if cached is not None:
        cached.Reload(force=True)


def _write_vdb(path: Path, grids: Mapping[str, Any], shot: Shot, parent_xf: np.ndarray, to_local: np.ndarray) -> None:
    """The grids in the Volume's local space, stage units (distances and directions re-expressed)."""
    from .. import vdb as vdbmod

    scale = 1.0 / (shot.mm_per_unit * abs(np.linalg.det(parent_xf[:3, :3])) ** (1.0 / 3.0))
    lin = np.linalg.inv(parent_xf)[:3, :3]
    vdbmod.write_grids(path, list(grids.values()), world_to_file=to_local, value_scale={"headSdf": scale},
                       vector_linear={"flow": lin},
                       metadata={"usdhair_version": __version__, "meters_per_unit": float(shot.meters_per_unit),
                                 "units": "stage units of the Volume prim's local space"})


def _custom_data(shot: Shot, out: Path, params: PipelineParams, summary: Mapping[str, Any] | None,
                 provenance: Mapping[str, Any] | None) -> dict:
    data = {"version": __version__, "input": os.path.relpath(shot.path.resolve(), out.resolve().parent),
            "hair": shot.hair_path, "head": shot.head_path,
            "time": "default" if shot.time is None else float(shot.time), "params": _plain(params.to_dict())}
    if summary is not None:
        data["summary"] = _plain(summary)
    for key, value in (provenance or {}).items():
        data[key] = _plain(value)
    return data


def _temp_name(final: Path) -> Path:
    fd, name = tempfile.mkstemp(prefix=f".{final.stem}.", suffix=".tmp" + final.suffix, dir=final.resolve().parent)
    os.close(fd)
    os.unlink(name)  # Sdf.Layer.CreateNew refuses an existing file
    return Path(name)


def _relative_asset(target: Path, layer_path: Path) -> str:
    rel = os.path.relpath(target.resolve(), layer_path.resolve().parent).replace(os.sep, "/")
    return rel if rel.startswith("../") else "./" + rel


def _plain(value: Any) -> Any:
    """Convert to values customLayerData accepts (dict, str, float, int, bool, lists of those)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items() if v is not None}
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return str(value)


def _author_curves(stage: Usd.Stage, path: Sdf.Path, shot: Shot, guides: Guides, to_local: np.ndarray,
                   out: OutputParams, purpose: str) -> None:
    from ..interop import tapered_widths, with_point_count

    polylines = [np.asarray(c, dtype=np.float64) for c in guides.curves]
    if min(len(c) for c in polylines) < 2:
        raise OutputError("every guide needs at least 2 points")
    if out.point_count:
        polylines = with_point_count(polylines, out.point_count)
    to_units = 1.0 / shot.mm_per_unit
    curves, cvs = _curve_prim(stage, path, polylines, out.curve_type)
    counts = np.array([len(c) for c in cvs], dtype=np.int32)
    local = np.concatenate(cvs) @ to_local[:3, :3] + to_local[3, :3]
    curves.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(counts))
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(local.astype(np.float32)))
    widths = tapered_widths(cvs, out.width, out.tip_width) * to_units
    curves.CreateWidthsAttr(Vt.FloatArray.FromNumpy(widths.astype(np.float32)))
    curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    if purpose == "guide":
        curves.CreatePurposeAttr(UsdGeom.Tokens.guide)
    lo = local.min(axis=0) - 0.5 * out.width * to_units
    hi = local.max(axis=0) + 0.5 * out.width * to_units
    curves.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
    pv_api = UsdGeom.PrimvarsAPI(curves)
    for name, values in sorted(guides.primvars().items()):
        _author_uniform(pv_api, name, np.asarray(values), len(cvs))
    prim = curves.GetPrim()
    prim.ApplyAPI(HAIR_GUIDES_API)
    prim.CreateRelationship("usdhair:sculpt", custom=False).SetTargets([Sdf.Path(shot.hair_path)])
    prim.CreateRelationship("usdhair:head", custom=False).SetTargets([Sdf.Path(shot.head_path)])
    prim.CreateAttribute("usdhair:version", Sdf.ValueTypeNames.String, custom=False,
                         variability=Sdf.VariabilityUniform).Set(__version__)


def _curve_prim(stage: Usd.Stage, path: Sdf.Path, polylines: list[np.ndarray], curve_type: str):
    """The curves prim of the requested form, and its control points per curve."""
    from ..interop import nurbs_form

    if curve_type == "nurbs":
        form = nurbs_form(polylines, order=6)
        _define(stage, path, "NurbsCurves")
        curves = UsdGeom.NurbsCurves(stage.GetPrimAtPath(path))
        curves.CreateOrderAttr(Vt.IntArray([form.order] * len(form.points)))
        curves.CreateKnotsAttr(Vt.DoubleArray([float(k) for kn in form.knots for k in kn]))
        curves.CreateRangesAttr(Vt.Vec2dArray([Gf.Vec2d(float(kn[form.order - 1]), float(kn[-form.order]))
                                               for kn in form.knots]))
        return curves, form.points
    return _basis_curves(stage, path, curve_type), polylines


def _basis_curves(stage: Usd.Stage, path: Sdf.Path, curve_type: str) -> UsdGeom.BasisCurves:
    """A BasisCurves prim of ``curve_type`` (linear, bspline or catmullRom)."""
    _define(stage, path, "BasisCurves")
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath(path))
    if curve_type == "linear":
        curves.CreateTypeAttr(UsdGeom.Tokens.linear)
        curves.CreateWrapAttr(UsdGeom.Tokens.nonperiodic)
    else:
        # cubic curves through the guide's points as control points; pinned: they start at the
        # root and end at the tip
        curves.CreateTypeAttr(UsdGeom.Tokens.cubic)
        curves.CreateBasisAttr(UsdGeom.Tokens.bspline if curve_type == "bspline" else UsdGeom.Tokens.catmullRom)
        curves.CreateWrapAttr(UsdGeom.Tokens.pinned)
    return curves


def _author_strands(stage: Usd.Stage, path: Sdf.Path, shot: Shot, strands: Strands, to_local: np.ndarray,
                    curve_type: str, sp: StrandsParams, guides_path: Sdf.Path) -> None:
    """The strands as a render-purpose BasisCurves (see the module docstring); ``nurbs``, which
    BasisCurves cannot hold, becomes bspline (the same cubic spline family, uniform knots)."""
    from ..interop import tapered_widths_flat

    curves = _basis_curves(stage, path, "bspline" if curve_type == "nurbs" else curve_type)
    to_units = 1.0 / shot.mm_per_unit
    local = strands.points @ to_local[:3, :3] + to_local[3, :3]
    curves.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(strands.counts.astype(np.int32)))
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(local.astype(np.float32)))
    widths = tapered_widths_flat(strands.points, strands.counts, sp.root_width, sp.tip_width / sp.root_width)
    curves.CreateWidthsAttr(Vt.FloatArray.FromNumpy((widths * to_units).astype(np.float32)))
    curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    curves.CreatePurposeAttr(UsdGeom.Tokens.render)
    pad = 0.5 * sp.root_width * to_units
    lo, hi = local.min(axis=0) - pad, local.max(axis=0) + pad
    curves.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
    pv = UsdGeom.PrimvarsAPI(curves)
    uniform = UsdGeom.Tokens.uniform
    pv.CreatePrimvar("skinprim", Sdf.ValueTypeNames.IntArray, uniform).Set(
        Vt.IntArray.FromNumpy(strands.skinprim.astype(np.int32)))
    pv.CreatePrimvar("skinprimuv", Sdf.ValueTypeNames.Float2Array, uniform).Set(
        Vt.Vec2fArray.FromNumpy(strands.skinprimuv.astype(np.float32)))
    if strands.surface_uv is not None:
        pv.CreatePrimvar("surface_uv_coordinate", Sdf.ValueTypeNames.Float2Array, uniform).Set(
            Vt.Vec2fArray.FromNumpy(strands.surface_uv.astype(np.float32)))
    # k values per curve (elementSize k): the guides each strand follows and their weights
    pv.CreatePrimvar("usdhair:guideIndices", Sdf.ValueTypeNames.IntArray, uniform, strands.k).Set(
        Vt.IntArray.FromNumpy(strands.guide_indices.astype(np.int32).ravel()))
    pv.CreatePrimvar("usdhair:guideWeights", Sdf.ValueTypeNames.FloatArray, uniform, strands.k).Set(
        Vt.FloatArray.FromNumpy(strands.guide_weights.astype(np.float32).ravel()))
    prim = curves.GetPrim()
    prim.CreateRelationship(GUIDES_REL, custom=True).SetTargets([guides_path])
    prim.CreateAttribute("usdhair:version", Sdf.ValueTypeNames.String, custom=True,
                         variability=Sdf.VariabilityUniform).Set(__version__)


def _author_uniform(pv_api: UsdGeom.PrimvarsAPI, name: str, values: np.ndarray, n: int) -> None:
    """One value per curve: int, float, float2 or string."""
    if len(values) != n:
        raise OutputError(f"primvar {name}: expected {n} values (one per guide), got {len(values)}")
    if values.ndim == 2 and values.shape[1] == 2:
        tname, vt = Sdf.ValueTypeNames.Float2Array, Vt.Vec2fArray.FromNumpy(values.astype(np.float32))
    elif values.ndim != 1:
        raise OutputError(f"primvar {name}: values of shape {values.shape} are not supported")
    elif values.dtype.kind in "iub":
        tname, vt = Sdf.ValueTypeNames.IntArray, Vt.IntArray([int(v) for v in values])
    elif values.dtype.kind == "f":
        tname, vt = Sdf.ValueTypeNames.FloatArray, Vt.FloatArray([float(v) for v in values])
    else:
        tname, vt = Sdf.ValueTypeNames.StringArray, Vt.StringArray([str(v) for v in values])
    pv_api.CreatePrimvar(name, tname, UsdGeom.Tokens.uniform).Set(vt)


def _define(stage: Usd.Stage, path: Sdf.Path, type_name: str) -> None:
    """Author ``def <type> <path>`` with ``over`` ancestors (they are defined by the input)."""
    spec = Sdf.CreatePrimInLayer(stage.GetRootLayer(), path)
    spec.specifier = Sdf.SpecifierDef
    spec.typeName = type_name


def _author_volume(stage: Usd.Stage, path: Sdf.Path, vdb_path: Path, grids: Mapping[str, Any],
                   to_local: np.ndarray) -> None:
    from .. import vdb as vdbmod

    _define(stage, path, "Volume")
    volume = UsdVol.Volume(stage.GetPrimAtPath(path))
    asset = "./" + vdb_path.name
    corners = []
    for name in sorted(grids):
        grid = grids[name]
        fpath = path.AppendChild(name)
        _define(stage, fpath, "OpenVDBAsset")
        field_prim = UsdVol.OpenVDBAsset(stage.GetPrimAtPath(fpath))
        field_prim.CreateFilePathAttr(Sdf.AssetPath(asset))
        field_prim.CreateFieldNameAttr(name)
        if vdbmod.is_vector_grid(grid):
            field_prim.CreateFieldDataTypeAttr("float3")
            field_prim.CreateVectorDataRoleHintAttr("Vector")
        else:
            field_prim.CreateFieldDataTypeAttr("float")
            if vdbmod.is_level_set(grid):
                field_prim.CreateFieldClassAttr("levelSet")
        volume.CreateFieldRelationship(name, fpath)
        corners.append(vdbmod.world_bounds(grid))
    lo = np.min([c[0] for c in corners], axis=0)
    hi = np.max([c[1] for c in corners], axis=0)
    box = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    local = box @ to_local[:3, :3] + to_local[3, :3]
    volume.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, local.min(axis=0))),
                                           Gf.Vec3f(*map(float, local.max(axis=0)))]))


def recorded_provenance(path: str | Path) -> dict[str, Any]:
    """customLayerData['usdhair'] of a layer written by usdhair ({} when absent or unreadable)."""
    try:
        layer = Sdf.Layer.OpenAsAnonymous(str(path))
    except Exception:  # Tf.ErrorException on a damaged file: it is simply not an up-to-date output
        return {}
    return dict(layer.customLayerData).get("usdhair", {}) if layer is not None else {}


def read_flow_volume(path: str | Path, field_name: str = "flow") -> dict[str, Any] | None:
    """Where a written layer's flow field is: ``{"vdb": file path, "field": grid name,
    "parent_to_world": (4, 4) of the Volume prim (its local space to world, stage units),
    "mm_per_unit"}``; None when the layer has no Volume with that field."""
    stage = Usd.Stage.Open(str(path))
    for prim in stage.Traverse():
        if not prim.IsA(UsdVol.Volume):
            continue
        volume = UsdVol.Volume(prim)
        if not volume.HasFieldRelationship(field_name):
            continue
        field_prim = stage.GetPrimAtPath(volume.GetFieldPath(field_name))
        asset = UsdVol.OpenVDBAsset(field_prim)
        file_attr = asset.GetFilePathAttr().Get()
        resolved = file_attr.resolvedPath or str(Path(path).resolve().parent / file_attr.path)
        xf = np.asarray(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(Usd.TimeCode.Default()),
                        dtype=np.float64)
        return {"vdb": resolved, "field": str(asset.GetFieldNameAttr().Get()), "parent_to_world": xf,
                "mm_per_unit": 1000.0 * float(UsdGeom.GetStageMetersPerUnit(stage))}
    return None


def read_guides(path: str | Path, guides_path: str | None = None) -> dict[str, Any]:
    """Read guides back from a layer: points (stage units, parent space), counts, primvars.

    Returns ``{"path", "points" (P,3), "counts" (C,), "curves" [list of (K,3)],
    "parent_to_world" (4,4) stage units, "primvars" {name: array} (the usdhair: ones),
    "dcc_primvars", "prim", "type", "wrap", "basis", "widths", "purpose", "custom"
    (customLayerData['usdhair'])}``.
    """
    if not Path(path).is_file():
        raise InputError(f"{path} does not exist (give a layer written by usdhair process)")
    try:
        stage = Usd.Stage.Open(str(path))
    except Tf.ErrorException as exc:
        raise InputError(f"{path}: not a USD layer USD can open ({str(exc).strip().splitlines()[-1]})") from None
    if guides_path is None:
        found = [p for p in stage.Traverse() if HAIR_GUIDES_API in p.GetAppliedSchemas()]
        if not found:
            found = [p for p in Usd.PrimRange.Stage(stage, Usd.TraverseInstanceProxies(Usd.PrimAllPrimsPredicate))
                     if HAIR_GUIDES_API in p.GetAppliedSchemas()]
        if len(found) != 1:
            raise OutputError(f"{path}: expected one prim with HairGuidesAPI, found {len(found)}")
        prim = found[0]
    else:
        prim = stage.GetPrimAtPath(guides_path)
    primvars, dcc = {}, {}
    for pv in UsdGeom.PrimvarsAPI(prim).GetPrimvars():
        name = pv.GetPrimvarName()
        value = pv.Get()
        arr = np.asarray(value) if pv.GetTypeName() != Sdf.ValueTypeNames.StringArray else np.asarray(list(value))
        if name.startswith("usdhair:"):
            primvars[name[len("usdhair:"):]] = arr
        else:
            dcc[str(name)] = arr
    return {**_curves_record(stage, prim), "primvars": primvars, "dcc_primvars": dcc, "prim": prim.GetTypeName(),
            "custom": dict(stage.GetRootLayer().customLayerData).get("usdhair", {})}


def _curves_record(stage: Usd.Stage, prim: Usd.Prim) -> dict[str, Any]:
    """What :func:`read_guides` and :func:`read_strands` both return of a curves prim: its
    path, points (stage units, parent space), counts, curves, the parent's transform, mm per
    stage unit, widths and purpose; and a BasisCurves' type, basis and wrap (None otherwise)."""
    curves = UsdGeom.Curves(prim)
    pts = np.asarray(curves.GetPointsAttr().Get(), dtype=np.float64)
    counts = np.asarray(curves.GetCurveVertexCountsAttr().Get(), dtype=np.int64)
    basis = UsdGeom.BasisCurves(prim) if prim.IsA(UsdGeom.BasisCurves) else None
    parent = prim.GetParent()
    parent_xf = (np.asarray(UsdGeom.XformCache().GetLocalToWorldTransform(parent), dtype=np.float64)
                 if parent and parent.GetPath() != Sdf.Path.absoluteRootPath else np.eye(4))
    return {"path": str(prim.GetPath()), "points": pts, "counts": counts, "curves": np.split(pts, np.cumsum(counts)[:-1]),
            "parent_to_world": parent_xf, "mm_per_unit": 1000.0 * float(UsdGeom.GetStageMetersPerUnit(stage)),
            "type": basis.GetTypeAttr().Get() if basis else None, "wrap": basis.GetWrapAttr().Get() if basis else None,
            "basis": basis.GetBasisAttr().Get() if basis else None,
            "widths": np.asarray(curves.GetWidthsAttr().Get()),
            "purpose": UsdGeom.Imageable(prim).GetPurposeAttr().Get()}


def read_strands(path: str | Path, strands_path: str | None = None) -> dict[str, Any] | None:
    """Read strands back from a layer, or None when it has none.

    Returns ``{"path", "points" (P, 3) stage units, parent space, "counts" (n,), "curves",
    "parent_to_world" (4, 4), "mm_per_unit", "guide_indices" (n, k), "guide_weights" (n, k),
    "dcc_primvars" {name: array}, "guides" (the path of the guides they follow), "type",
    "basis", "wrap", "widths", "purpose"}``.
    """
    if not Path(path).is_file():
        raise InputError(f"{path} does not exist (give a layer written by usdhair process)")
    stage = Usd.Stage.Open(str(path))
    if strands_path is None:
        found = [p for p in stage.Traverse() if p.IsA(UsdGeom.BasisCurves) and p.HasRelationship(GUIDES_REL)]
        if len(found) > 1:
            raise OutputError(f"{path}: expected at most one strands prim, found {len(found)}")
        if not found:
            return None
        prim = found[0]
    else:
        prim = stage.GetPrimAtPath(strands_path)
    record = _curves_record(stage, prim)
    n = len(record["counts"])
    api = UsdGeom.PrimvarsAPI(prim)
    k = api.GetPrimvar("usdhair:guideIndices").GetElementSize()
    dcc = {str(pv.GetPrimvarName()): np.asarray(pv.Get()) for pv in api.GetPrimvars()
           if not pv.GetPrimvarName().startswith("usdhair:")}
    return {**record,
            "guide_indices": np.asarray(api.GetPrimvar("usdhair:guideIndices").Get()).reshape(n, k),
            "guide_weights": np.asarray(api.GetPrimvar("usdhair:guideWeights").Get()).reshape(n, k),
            "dcc_primvars": dcc, "guides": [str(t) for t in prim.GetRelationship(GUIDES_REL).GetTargets()]}
