"""Writing a zoo shot: the USD stage (with its conventions) and the truth file.

Both are deterministic: the same shot gives byte-identical files (the truth is a zip whose
entries carry a fixed date; USD's crate writer is deterministic for the same content).
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

UNITS = {"mm": 0.001, "cm": 0.01, "m": 1.0}
#: where the character stands in the world, mm (Y-up): a standing person's head height
PLACEMENT = np.array([0.0, 1620.0, 0.0])


@dataclass
class Conventions:
    """How a shot is authored."""

    up: str = "Y"              # Y or Z
    units: str = "cm"          # mm, cm or m
    xform: str = "translate"   # none, translate (on the ancestor) or rotate_scale
    scalp: str = "subset"      # subset or primvar
    parting: str = "primvar"   # primvar or subset
    discovery: str = "schema"  # schema (HairSculptAPI + relationship) or names


def world_matrix(conv: Conventions) -> np.ndarray:
    """(4, 4) row-vector matrix from the canonical frame (mm, Y up, head at the origin) to the
    stage's world frame in mm."""
    m = np.eye(4)
    m[3, :3] = PLACEMENT
    if conv.up == "Z":
        r = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # row-vector: +y -> +z, +z -> -y
        m = m @ _block(r)
    return m


def _block(r: np.ndarray) -> np.ndarray:
    b = np.eye(4)
    b[:3, :3] = r
    return b


def to_world(p: np.ndarray, conv: Conventions) -> np.ndarray:
    m = world_matrix(conv)
    # einsum's own loop, not BLAS: BLAS kernels depend on memory alignment and can differ in
    # the last bit from run to run, and the truth must be byte-identical
    return np.einsum("ij,jk->ik", p, m[:3, :3]) + m[3, :3]


def write_truth(path: Path, arrays: dict[str, np.ndarray], meta: dict) -> None:
    """A .npz with fixed entry dates (numpy's own savez stamps the current time). Floats are
    rounded to 1e-6 mm: multi-threaded BLAS may sum in another order from run to run."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for name in sorted(arrays):
            buf = io.BytesIO()
            a = np.ascontiguousarray(arrays[name])
            if a.dtype.kind == "f":
                a = np.round(a, 6)
            np.lib.format.write_array(buf, a, allow_pickle=False)
            info = zipfile.ZipInfo(name + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, buf.getvalue())
        info = zipfile.ZipInfo("meta.json", date_time=(1980, 1, 1, 0, 0, 0))
        info.compress_type = zipfile.ZIP_DEFLATED
        info.external_attr = 0o644 << 16
        z.writestr(info, json.dumps(meta, sort_keys=True, indent=1))


def write_stage(path: Path, conv: Conventions, *, hair_points: np.ndarray, hair_faces: list[np.ndarray],
                head_points: np.ndarray, head_faces: list[list[int]], scalp: np.ndarray,
                parting_weight: np.ndarray | None, parting_faces: np.ndarray | None, rng: np.random.Generator) -> dict:
    """Author the shot. Points are canonical mm; the stage gets them in its units, frame and
    under its transforms. Returns what was authored (prim paths, transforms) for the truth."""
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt

    import usdhair  # noqa: F401  (registers HairSculptAPI, which the shots apply)

    if path.exists():
        path.unlink()
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if conv.up == "Z" else UsdGeom.Tokens.y)
    mpu = UNITS[conv.units]
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    root = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(root.GetPrim())
    char = UsdGeom.Xform.Define(stage, "/World/Character")
    to_units = 1.0 / (mpu * 1000.0)
    wm = world_matrix(conv)
    if conv.xform == "translate":
        # the character's root at the head's centre: the meshes are authored around it
        char.AddTranslateOp().Set(Gf.Vec3d(*(wm[3, :3] * to_units)))
    elif conv.xform == "rotate_scale":
        t = wm[3, :3] * to_units
        char.AddTranslateOp().Set(Gf.Vec3d(*t))
        axis = "Z" if conv.up == "Z" else "Y"
        op = char.AddRotateZOp() if axis == "Z" else char.AddRotateYOp()
        op.Set(float(rng.uniform(-40.0, 40.0)))
        char.AddScaleOp().Set(Gf.Vec3f(0.5, 0.5, 0.5))
    char_xf = np.asarray(char.ComputeLocalToWorldTransform(Usd.TimeCode.Default()), dtype=np.float64)

    def local(p_canonical: np.ndarray) -> np.ndarray:
        world_units = (p_canonical @ wm[:3, :3] + wm[3, :3]) * to_units
        inv = np.linalg.inv(char_xf)
        return world_units @ inv[:3, :3] + inv[3, :3]

    hair_name = "HairSculpt" if conv.discovery == "schema" else "hair_geo"
    head_name = "HeadMesh" if conv.discovery == "schema" else "head_geo"
    head = _mesh(stage, f"/World/Character/{head_name}", local(head_points),
                 [len(f) for f in head_faces], [i for f in head_faces for i in f])
    if conv.scalp == "subset":
        UsdGeom.Subset.CreateGeomSubset(head, "scalp", UsdGeom.Tokens.face,
                                        Vt.IntArray.FromNumpy(np.flatnonzero(scalp).astype(np.int32)))
    else:
        pv = UsdGeom.PrimvarsAPI(head).CreatePrimvar("usdhair:scalp", Sdf.ValueTypeNames.FloatArray,
                                                     UsdGeom.Tokens.uniform)
        pv.Set(Vt.FloatArray.FromNumpy(scalp.astype(np.float32)))
    counts = np.concatenate([np.full(len(f), f.shape[1], dtype=np.int32) for f in hair_faces])
    indices = np.concatenate([f.ravel() for f in hair_faces]).astype(np.int32)
    hair = _mesh(stage, f"/World/Character/{hair_name}", local(hair_points), counts, indices)
    if conv.discovery == "schema":
        hair.GetPrim().ApplyAPI("HairSculptAPI")
        hair.GetPrim().CreateRelationship("usdhair:head", custom=False).SetTargets([head.GetPath()])
    if parting_weight is not None:
        if conv.parting == "primvar":
            pv = UsdGeom.PrimvarsAPI(hair).CreatePrimvar("usdhair:parting", Sdf.ValueTypeNames.FloatArray,
                                                         UsdGeom.Tokens.vertex)
            pv.Set(Vt.FloatArray.FromNumpy(parting_weight.astype(np.float32)))
        else:
            UsdGeom.Subset.CreateGeomSubset(hair, "parting", UsdGeom.Tokens.face,
                                            Vt.IntArray.FromNumpy(parting_faces.astype(np.int32)))
    stage.GetRootLayer().Save()
    return {"hair": str(hair.GetPath()), "head": str(head.GetPath()), "metersPerUnit": mpu, "upAxis": conv.up}


def _mesh(stage, path: str, points: np.ndarray, counts, indices):
    from pxr import Gf, UsdGeom, Vt

    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(points, dtype=np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.asarray(counts, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.asarray(indices, dtype=np.int32)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    lo, hi = points.min(axis=0), points.max(axis=0)
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
    return mesh
