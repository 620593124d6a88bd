"""Small synthetic stages for tests: a sphere head with a scalp cap and a hair mesh.

Geometry is made in mm, Y-up, then written in whatever convention a test asks for, so that a
test can state exactly what the reader must recover.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from pxr import Gf, Sdf, Usd, UsdGeom, Vt


def sphere(radius: float, subdivisions: int = 3, centre=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(s.vertices) + np.asarray(centre, dtype=float), np.asarray(s.faces, dtype=np.int64)


def grid_quads(nu: int, nv: int) -> np.ndarray:
    g = np.arange(nu * nv).reshape(nu, nv)
    return np.stack([g[:-1, :-1].ravel(), g[1:, :-1].ravel(), g[1:, 1:].ravel(), g[:-1, 1:].ravel()], axis=1)


def polar(theta, radius=1.0, phi=0.0) -> np.ndarray:
    """(..., 3) points at polar angle ``theta`` from +y (rad), ``radius`` (mm) and azimuth
    ``phi`` from +x towards +z (rad), the three broadcast together: the sphere heads' frame."""
    theta, radius, phi = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (theta, radius, phi)))
    return np.stack([radius * np.sin(theta) * np.cos(phi), radius * np.cos(theta),
                     radius * np.sin(theta) * np.sin(phi)], axis=-1)


def hair_cap(radius: float = 100.0, n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """An open spherical cap of quads over the top of the head (y > 0), mm."""
    th = np.linspace(0.1, 1.2, n)
    ph = np.linspace(0, 2 * np.pi, n, endpoint=False)
    T, P = np.meshgrid(th, ph, indexing="ij")
    pts = polar(T, radius, P).reshape(-1, 3)
    g = np.arange(n * n).reshape(n, n)
    quads = np.stack([g[:-1, :].ravel(), g[:-1, :][:, list(range(1, n)) + [0]].ravel(),
                      g[1:, :][:, list(range(1, n)) + [0]].ravel(), g[1:, :].ravel()], axis=1)
    return pts, quads


def to_up(points_yup_mm: np.ndarray, up: str) -> np.ndarray:
    """Y-up construction to the stage's up axis (+90° about x for Z-up)."""
    if up == "Y":
        return points_yup_mm.copy()
    x, y, z = points_yup_mm.T
    return np.stack([x, -z, y], axis=1)


def define_mesh(stage: Usd.Stage, path: str, points: np.ndarray, faces: np.ndarray) -> UsdGeom.Mesh:
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(points, dtype=np.float32)))
    faces = np.asarray(faces)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([faces.shape[1]] * len(faces)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([int(i) for i in faces.ravel()]))
    return mesh


def make_shot(path: Path, *, up: str = "Y", meters_per_unit: float | None = 0.01,
              parent_xform: tuple[tuple[float, float, float], float, float] | None = None,
              hair_name: str = "Hair", head_name: str = "Head", schema: bool = True,
              scalp: str = "subset", parting: str | None = "vertex") -> dict:
    """Write a shot: head sphere r=90 mm, hair cap r=100 mm over the top.

    parent_xform : (translate, rotateY degrees, uniform scale) on /Char, in stage units.
    scalp : "subset", "uniform", "vertex" or "none".
    parting : "vertex", "uniform", "subset" or None (a band of the cap near the top).
    Returns the world-space truth in mm: head and hair points, scalp face mask, parting mask.
    """
    head_pts, head_tris = sphere(90.0)
    hair_pts, hair_quads = hair_cap()
    world_head, world_hair = to_up(head_pts, up), to_up(hair_pts, up)
    mpu = 0.01 if meters_per_unit is None else meters_per_unit
    mm = mpu * 1000.0
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, up)
    if meters_per_unit is not None:
        UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    char = UsdGeom.Xform.Define(stage, "/Char")
    stage.SetDefaultPrim(char.GetPrim())
    xf = np.eye(4)
    if parent_xform is not None:
        t, rot, s = parent_xform
        char.AddTranslateOp().Set(Gf.Vec3d(*t))
        char.AddRotateYOp().Set(rot)
        char.AddScaleOp().Set(Gf.Vec3f(s, s, s))
        xf = np.asarray(char.ComputeLocalToWorldTransform(Usd.TimeCode.Default()))
    inv = np.linalg.inv(xf)
    to_file = lambda p: (p / mm) @ inv[:3, :3] + inv[3, :3]  # noqa: E731
    head = define_mesh(stage, f"/Char/{head_name}", to_file(world_head), head_tris)
    hair = define_mesh(stage, f"/Char/{hair_name}", to_file(world_hair), hair_quads)
    scalp_mask = head_pts[head_tris].mean(axis=1)[:, 1] > 40.0
    if scalp == "subset":
        UsdGeom.Subset.CreateGeomSubset(head, "scalp", UsdGeom.Tokens.face,
                                        Vt.IntArray([int(i) for i in np.flatnonzero(scalp_mask)]))
    elif scalp == "uniform":
        UsdGeom.PrimvarsAPI(head).CreatePrimvar("usdhair:scalp", Sdf.ValueTypeNames.FloatArray,
                                                UsdGeom.Tokens.uniform).Set(Vt.FloatArray([float(v) for v in scalp_mask]))
    elif scalp == "vertex":
        vmask = np.zeros(len(head_pts))
        vmask[np.unique(head_tris[scalp_mask].ravel())] = 1.0
        # Faces count as scalp when their corners average above 0.5: the face set differs from
        # the subset at the border, so return what the reader must find.
        scalp_mask = vmask[head_tris].mean(axis=1) > 0.5
        UsdGeom.PrimvarsAPI(head).CreatePrimvar("usdhair:scalp", Sdf.ValueTypeNames.FloatArray,
                                                UsdGeom.Tokens.vertex).Set(Vt.FloatArray([float(v) for v in vmask]))
    part_faces = hair_pts[hair_quads].mean(axis=1)[:, 1] > 97.0
    part_verts = np.zeros(len(hair_pts), dtype=bool)
    if parting == "vertex":
        part_verts = hair_pts[:, 1] > 97.0
        UsdGeom.PrimvarsAPI(hair).CreatePrimvar("usdhair:parting", Sdf.ValueTypeNames.FloatArray,
                                                UsdGeom.Tokens.vertex).Set(Vt.FloatArray([float(v) for v in part_verts]))
    elif parting in ("uniform", "subset"):
        part_verts[np.unique(hair_quads[part_faces].ravel())] = True
        if parting == "uniform":
            UsdGeom.PrimvarsAPI(hair).CreatePrimvar("usdhair:parting", Sdf.ValueTypeNames.FloatArray,
                                                    UsdGeom.Tokens.uniform).Set(Vt.FloatArray([float(v) for v in part_faces]))
        else:
            UsdGeom.Subset.CreateGeomSubset(hair, "parting", UsdGeom.Tokens.face,
                                            Vt.IntArray([int(i) for i in np.flatnonzero(part_faces)]))
    if schema:
        hair.GetPrim().ApplyAPI("HairSculptAPI")
        hair.GetPrim().CreateRelationship("usdhair:head", custom=False).SetTargets([head.GetPath()])
    stage.GetRootLayer().Save()
    return {"head": world_head, "hair": world_hair, "scalp": scalp_mask,
            "parting": part_verts if parting else None, "hair_quads": hair_quads, "head_tris": head_tris,
            "stage": stage}
