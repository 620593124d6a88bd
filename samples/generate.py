#!/usr/bin/env python3
"""Deterministic generator of usdhair's sample shots, with ground truth.

Synthetic shots (checked in under samples/):

* ``tiny_groove.usda`` (4 grooves a side, small enough for golden files) and
  ``short_groove.usdc``: Y-up, centimetres, a transform on the ancestor ``/Character``; the
  hair carries ``HairSculptAPI`` with its ``usdhair:head`` relationship, the scalp is a
  GeomSubset, the parting a painted vertex primvar.
* ``long_groove.usdc``: Z-up, metres, a scaled and rotated ancestor ``/World/Rig`` and a
  translate on the hair itself; the hair and head are found by name, the scalp is a uniform
  primvar, the parting a GeomSubset, and ``usdhair:partingInfluence`` is authored. It falls
  below the head, curling inwards like a bob.

Each hair is a sculpted *volume* on a spherical head (radius 90 mm), centre-parted: two closed
halves, one each side of a 4 mm parting along the top (x = 0). Each half has an outer shell
with strand grooves (16 a side, 12 mm apart, 2 mm deep), an inner shell 3 mm above the scalp,
and a rounded fold joining them along the hairline and the parting; the grooves fill up over
the fold's first 25 degrees, so each ends in a rounded cap and the fold beyond stays convex,
separating the grooves from each other and from the inner shell, as in a real sculpt. (Both
matter: a fold where the grooves merely fade, or along a hem that curves within the surface,
has saddle bands that join every groove to the inner shell into one sheet.) ``<shot>.truth.npz`` holds, in mm and the stage's world frame, the
groove centre lines (the lines the paper's method tracks), root (parting end) first, 1 mm apart.

Stages from the real meshes in ``../shared/data`` (never copied into the repo) are built on
demand with ``generate.py real --data ../shared/data --out DIR``.

Usage::

    python samples/generate.py synthetic [--out samples]
    python samples/generate.py real --data ../shared/data --out /tmp/real
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

import usdhair  # noqa: F401  (registers HairSculptAPI, which the shots apply)

import sys  # noqa: E402
sys.path.insert(0, str(Path(__file__).resolve().parent))
from zoolib.heads import read_obj  # noqa: E402  (one OBJ reader for both generators)

HEAD_RADIUS = 90.0      # mm
INNER_GAP = 3.0         # inner shell above the scalp, mm
THICKNESS = 6.0         # hair volume thickness (inner shell to outer base), mm
WALL_RINGS = 23         # rings of vertices across the rounded hairline fold
FILL_ANGLE = math.radians(25.0)  # the grooves fill up over this much of the fold
GROOVE_DEPTH = 2.0      # amplitude of the groove profile, mm
GROOVE_SPACING = 12.0   # distance between neighbouring grooves, mm
GROOVES = 16            # grooves per side of the short and long styles
ALPHA_CENTRE = math.radians(-12.0)  # the hair band is centred a little behind the top
PARTING_GAP = 2.0       # half-width of the parting: the halves stop this far from x = 0, mm
# Hem curvature relative to the small-angle geodesic estimate sin(bend) / rho: the estimate
# ignores how the surface turns across the band; 1.7 lies mid-way in the range (1.3 to 2.2)
# where all grooves of the long style stay apart at every mesh resolution tried (0.5 to 1.4 mm).
HEM_FACTOR = 1.7
HANG_RADIUS = 180.0     # the long style curls inward below the head (a bob), radius mm


@dataclass
class Style:
    name: str
    grooves: int          # grooves per side
    psi_end: float        # polar angle where the sphere part of a strand ends (rad, right side)
    hang: float           # extra length below the head (mm), 0 for short hair
    along_step: float     # target spacing along strands (mm)
    across_step: float    # spacing across strands (mm)


SHORT = Style("short_groove", GROOVES, math.radians(12.0), 0.0, 1.6, 1.0)
LONG = Style("long_groove", GROOVES, 0.0, 140.0, 1.6, 1.0)
TINY = Style("tiny_groove", 4, math.radians(40.0), 0.0, 2.0, 1.0)


# ----------------------------------------------------------------------------- geometry
def _base(style: Style, alpha: np.ndarray, s: np.ndarray, rho: float) -> np.ndarray:
    """Points of the outer base surface (no grooves), Y-up, mm.

    alpha : latitude of the slice plane about the z axis (z = rho sin alpha).
    s : signed arc length along the strand from the parting (> 0 towards +x).
    """
    r = rho * np.cos(alpha)                          # radius of the slice circle
    sphere_len = r * (math.pi / 2 - style.psi_end)   # arc from the top to the end of the sphere part
    a = np.abs(s)
    psi = math.pi / 2 - np.minimum(a, sphere_len) / r
    x = r * np.cos(psi)
    y = r * np.sin(psi)
    if style.hang > 0:
        # Beyond the sphere part, continue tangentially on a circle of radius HANG_RADIUS that
        # bends towards the head, so the strand stays convex along its length.
        extra = np.maximum(a - sphere_len, 0.0)
        phi = extra / HANG_RADIUS
        pe = style.psi_end
        tx, ty = math.sin(pe), -math.cos(pe)         # unit tangent at the end of the sphere part
        nx, ny = -math.cos(pe), -math.sin(pe)        # towards the slice centre
        x = x + HANG_RADIUS * (np.sin(phi) * tx + (1 - np.cos(phi)) * nx)
        y = y + HANG_RADIUS * (np.sin(phi) * ty + (1 - np.cos(phi)) * ny)
    x = np.where(s < 0, -x, x)
    z = np.broadcast_to(rho * np.sin(alpha), x.shape)
    return np.stack([x, y, z], axis=-1)


def _strand_length(style: Style, alpha: np.ndarray, rho: float) -> np.ndarray:
    sphere_part = rho * np.cos(alpha) * (math.pi / 2 - style.psi_end)
    if style.hang <= 0:
        return sphere_part
    # A curved hem: a hang of the same length everywhere would end on a line that curves
    # within the surface (the hair bends inwards), and the fold along it would not be convex
    # enough to end the grooves. Strands at the middle of the band hang longer, by the amount
    # that makes the hem a geodesic of the surface.
    bend = style.hang / HANG_RADIUS
    v = (np.asarray(alpha) - ALPHA_CENTRE) * rho
    return sphere_part + style.hang + HEM_FACTOR * math.sin(bend) / (2 * rho) * (v_max(style) ** 2 - v ** 2)


def _smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3 - 2 * t)


def _profile(v: np.ndarray, grooves: int) -> np.ndarray:
    """Height of the outer shell above its base: a groove every GROOVE_SPACING across strands,
    ridges on the band's edges."""
    return GROOVE_DEPTH * np.cos(2 * math.pi * (v - v_min(grooves)) / GROOVE_SPACING)


def v_max(style: Style) -> float:
    return -v_min(style.grooves)


def v_min(grooves: int) -> float:
    """Across-strand coordinate of the hair band's back edge (mm); the band is centred on 0."""
    return -grooves * GROOVE_SPACING / 2


def _normals(p: np.ndarray) -> np.ndarray:
    """Unit normals of a grid surface p[i, j] (i across, j along), pointing away from the head."""
    du = np.gradient(p, axis=0)
    dv = np.gradient(p, axis=1)
    n = np.cross(dv, du)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    flip = np.sum(n * p, axis=-1) < 0
    n[flip] *= -1
    return n


def build_hair(style: Style) -> dict:
    """Closed hair volume (quads), Y-up, mm: two closed halves, one each side of the parting.

    Returns points, quads, the painted parting weight per point, the signed arc length from
    the parting per face of the outer shells (NaN elsewhere) and the truth curves.
    """
    rho = HEAD_RADIUS + INNER_GAP + THICKNESS
    parts = [_build_side(style, rho, side) for side in (1.0, -1.0)]
    offset = len(parts[0]["points"])
    return {
        "points": np.concatenate([p["points"] for p in parts]),
        "quads": np.concatenate([parts[0]["quads"], parts[1]["quads"] + offset]),
        "parting": np.concatenate([p["parting"] for p in parts]),
        "face_s": np.concatenate([p["face_s"] for p in parts]),
        "truth": _truth(style, rho),
    }


def _build_side(style: Style, rho: float, side: float) -> dict:
    width = style.grooves * GROOVE_SPACING
    nu = int(round(width / style.across_step)) + 1
    v = np.linspace(v_min(style.grooves), -v_min(style.grooves), nu)
    alpha = ALPHA_CENTRE + v / rho
    length = float(_strand_length(style, np.array(0.0), rho)) - PARTING_GAP
    nv = int(round(length / style.along_step)) + 1
    t = np.linspace(0.0, 1.0, nv)
    A, T = np.meshgrid(alpha, t, indexing="ij")
    V = np.broadcast_to(v[:, None], A.shape)
    S = side * (PARTING_GAP + T * (_strand_length(style, A, rho) - PARTING_GAP))
    base = _base(style, A, S, rho)
    n = _normals(base)
    h = _profile(V, style.grooves)
    outer = base + n * h[..., None]
    inner = base - n * THICKNESS
    # Rounded wall joining the shells along the hairline and the parting: a half circle about
    # a centre line midway through the volume. Over its first FILL_ANGLE the grooves fill up
    # to the ridges' height, so each groove ends in a rounded cap (as a sculptor's groove
    # does) and the fold beyond is convex and the same all along; the wall sinks back to the
    # inner shell on its inner half, which the width filter removes with the inner shell.
    ring = _boundary_ring(nu, nv)
    tangent = _outward_in_surface(base, ring)
    b = base[ring[:, 0], ring[:, 1]]
    nb = n[ring[:, 0], ring[:, 1]]
    hb = h[ring[:, 0], ring[:, 1]][:, None]
    centre = b - nb * (THICKNESS / 2)
    walls = []
    for th in np.linspace(0, math.pi, WALL_RINGS + 2)[1:-1]:
        fill = _smoothstep(np.array(th / FILL_ANGLE))
        sink = _smoothstep(np.array((th - math.pi / 2) / (math.pi / 2)))
        radius = THICKNESS / 2 + GROOVE_DEPTH - (GROOVE_DEPTH - hb) * (1 - fill) - GROOVE_DEPTH * sink
        walls.append(centre + radius * (nb * math.cos(th) + tangent * math.sin(th)))
    points = np.concatenate([outer.reshape(-1, 3), inner.reshape(-1, 3)] + walls)
    grid = np.arange(nu * nv).reshape(nu, nv)
    q_outer = _grid_quads(grid)
    q_inner = _grid_quads(grid + nu * nv)[:, ::-1]
    loops = [grid[ring[:, 0], ring[:, 1]]]
    off = 2 * nu * nv
    for _ in walls:
        loops.append(np.arange(off, off + len(ring)))
        off += len(ring)
    loops.append(grid[ring[:, 0], ring[:, 1]] + nu * nv)
    q_walls = [np.stack([a, np.roll(a, -1), np.roll(b, -1), b], axis=1) for a, b in zip(loops[:-1], loops[1:])]
    quads = np.concatenate([q_outer, q_inner] + q_walls)
    quads = _orient_outward(points, quads)
    # Parting: painted on the outer shell and the fold along the parting edge, 1 at the edge.
    d_part = np.abs(S) - PARTING_GAP
    w_grid = np.exp(-(d_part / 4.0) ** 2)
    w_ring = w_grid[ring[:, 0], ring[:, 1]] * (np.abs(S[ring[:, 0], ring[:, 1]]) < PARTING_GAP + 1e-6)
    weights = np.concatenate([w_grid.ravel(), np.zeros(nu * nv)] + [w_ring] * len(walls))
    face_s = np.full(len(quads), np.nan)
    face_s[: len(q_outer)] = 0.25 * (S[:-1, :-1] + S[1:, :-1] + S[1:, 1:] + S[:-1, 1:]).ravel()
    return {"points": points, "quads": quads, "parting": weights, "face_s": face_s}


def _grid_quads(grid: np.ndarray) -> np.ndarray:
    a = grid[:-1, :-1].ravel()
    b = grid[1:, :-1].ravel()
    c = grid[1:, 1:].ravel()
    d = grid[:-1, 1:].ravel()
    return np.stack([a, b, c, d], axis=1)


def _boundary_ring(nu: int, nv: int) -> np.ndarray:
    """(i, j) of the grid boundary, walked once around."""
    top = [(0, j) for j in range(nv - 1)]
    right = [(i, nv - 1) for i in range(nu - 1)]
    bottom = [(nu - 1, j) for j in range(nv - 1, 0, -1)]
    left = [(i, 0) for i in range(nu - 1, 0, -1)]
    return np.array(top + right + bottom + left)


def _outward_in_surface(p: np.ndarray, ring: np.ndarray) -> np.ndarray:
    nu, nv = p.shape[:2]
    out = np.zeros((len(ring), 3))
    for k, (i, j) in enumerate(ring):
        d = np.zeros(3)
        if i == 0:
            d += p[0, j] - p[1, j]
        if i == nu - 1:
            d += p[nu - 1, j] - p[nu - 2, j]
        if j == 0:
            d += p[i, 0] - p[i, 1]
        if j == nv - 1:
            d += p[i, nv - 1] - p[i, nv - 2]
        out[k] = d / np.linalg.norm(d)
    return out


def _orient_outward(points: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """Flip the whole mesh if its signed volume is negative (normals must point outwards)."""
    p = points[quads]
    tri1 = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2]))
    tri2 = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 2], p[:, 3]))
    return quads if (tri1 + tri2).sum() > 0 else quads[:, ::-1].copy()


def _truth(style: Style, rho: float) -> list[np.ndarray]:
    """Groove centre lines on the outer shell, root (parting end) first, 1 mm apart."""
    curves = []
    s_start = PARTING_GAP + 1.0
    for k in range(style.grooves):
        v = v_min(style.grooves) + (k + 0.5) * GROOVE_SPACING
        alpha = ALPHA_CENTRE + v / rho
        length = float(_strand_length(style, np.array(alpha), rho))
        for side in (1.0, -1.0):
            s = side * np.arange(s_start, length + 1e-9, 1.0)
            a = np.full_like(s, alpha)
            base = _base(style, a, s, rho)
            # Normals of the base at the truth points, by the same finite differences.
            d = 0.05
            ds = _base(style, a, s + d, rho) - _base(style, a, s - d, rho)
            dv = _base(style, a + d / rho, s, rho) - _base(style, a - d / rho, s, rho)
            n = np.cross(ds, dv)
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            n[np.sum(n * base, axis=1) < 0] *= -1
            h = _profile(np.full_like(s, v), style.grooves)
            curves.append(base + n * h[:, None])
    return curves


def build_head(subdivisions: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Icosphere of radius HEAD_RADIUS (Y-up, mm) as triangles."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=HEAD_RADIUS)
    return np.asarray(sphere.vertices, dtype=np.float64), np.asarray(sphere.faces, dtype=np.int64)


def scalp_faces(points: np.ndarray, faces: np.ndarray, style: Style) -> np.ndarray:
    """Head faces under the hair band and above the end of the strands' sphere part."""
    rho = HEAD_RADIUS + INNER_GAP + THICKNESS
    c = points[faces].mean(axis=1)
    d = c / np.linalg.norm(c, axis=1, keepdims=True)
    alpha = np.arcsin(d[:, 2])
    psi = np.arctan2(d[:, 1], np.abs(d[:, 0]))
    a_lo = ALPHA_CENTRE + v_min(style.grooves) / rho + math.radians(4)
    a_hi = ALPHA_CENTRE - v_min(style.grooves) / rho - math.radians(4)
    return (alpha > a_lo) & (alpha < a_hi) & (psi > max(style.psi_end, math.radians(12)) + math.radians(8))


# ----------------------------------------------------------------------------- writing
def _vec3f(a: np.ndarray, decimals: int | None = None) -> Vt.Vec3fArray:
    if decimals is not None:
        a = np.round(a, decimals)
    return Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(a, dtype=np.float32))


def _new_stage(path: Path) -> Usd.Stage:
    if path.exists():
        path.unlink()
    return Usd.Stage.CreateNew(str(path))


def _define_mesh(stage: Usd.Stage, path: str, points: np.ndarray, faces: np.ndarray,
                 decimals: int | None = None) -> UsdGeom.Mesh:
    """A Mesh prim; ``decimals`` rounds the points (in file units) to keep text files small."""
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(_vec3f(points, decimals))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(faces), faces.shape[1], dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(faces.astype(np.int32).ravel()))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    lo, hi = points.min(axis=0), points.max(axis=0)
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
    return mesh


def _to_file(world: np.ndarray, local_to_world: np.ndarray) -> np.ndarray:
    inv = np.linalg.inv(local_to_world)
    return world @ inv[:3, :3] + inv[3, :3]


def _save_truth(path: Path, curves: list[np.ndarray], meta: dict) -> None:
    np.savez_compressed(path, points=np.concatenate(curves), counts=np.array([len(c) for c in curves]),
                        meta=np.array(json.dumps(meta, sort_keys=True)))


def load_truth(path: str | Path) -> tuple[list[np.ndarray], dict]:
    """Truth curves (list of (K, 3) mm world, root first) and metadata from a .truth.npz."""
    with np.load(path) as z:
        pts, counts, meta = z["points"], z["counts"], json.loads(str(z["meta"]))
    return np.split(pts, np.cumsum(counts)[:-1]), meta


def write_yup(style: Style, out: Path, suffix: str = ".usda") -> Path:
    """A Y-up, centimetre shot with HairSculptAPI, a scalp subset and a painted parting."""
    hair = build_hair(style)
    head_pts, head_tris = build_head()
    offset = np.array([0.0, 1600.0, 0.0])  # mm, the /Character translate
    stage_path = out / f"{style.name}{suffix}"
    stage = _new_stage(stage_path)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    char = UsdGeom.Xform.Define(stage, "/Character")
    char.AddTranslateOp().Set(Gf.Vec3d(*(offset / 10.0)))
    stage.SetDefaultPrim(char.GetPrim())
    xf = np.eye(4)
    xf[3, :3] = offset / 10.0
    to_cm = lambda p: _to_file((p + offset) / 10.0, xf)  # noqa: E731
    head = _define_mesh(stage, "/Character/Head", to_cm(head_pts), head_tris)
    scalp = scalp_faces(head_pts, head_tris, style)
    UsdGeom.Subset.CreateGeomSubset(head, "scalp", UsdGeom.Tokens.face,
                                    Vt.IntArray.FromNumpy(np.flatnonzero(scalp).astype(np.int32)))
    # 1e-3 cm = 0.01 mm: far below any feature, and a third fewer characters in .usda.
    mesh = _define_mesh(stage, "/Character/HairSculpt", to_cm(hair["points"]), hair["quads"], decimals=3)
    prim = mesh.GetPrim()
    prim.ApplyAPI("HairSculptAPI")
    prim.CreateRelationship("usdhair:head", custom=False).SetTargets([head.GetPath()])
    pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("usdhair:parting", Sdf.ValueTypeNames.FloatArray,
                                                 UsdGeom.Tokens.vertex)
    pv.Set(Vt.FloatArray.FromNumpy(hair["parting"].astype(np.float32)))
    stage.GetRootLayer().Save()
    truth = [c + offset for c in hair["truth"]]
    _save_truth(out / f"{style.name}.truth.npz", truth,
                {"shot": stage_path.name, "units": "mm", "frame": "stage world", "up": "Y",
                 "grooves_per_side": style.grooves, "groove_spacing_mm": GROOVE_SPACING})
    return stage_path


def write_long(out: Path) -> Path:
    """A Z-up, metre shot found by names, with a scaled and rotated rig and a parting subset."""
    style = LONG
    hair = build_hair(style)
    head_pts, head_tris = build_head()
    # Y-up construction to Z-up world: +90 degrees about x takes +y to +z.
    yz = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    rig_scale, rig_rot, rig_t = 0.5, 30.0, np.array([0.2, 0.1, 1.5])   # metres
    hair_t = np.array([0.0, 0.0, 0.004])                               # metres, on the hair prim
    stage_path = out / "long_groove.usdc"
    stage = _new_stage(stage_path)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    rig = UsdGeom.Xform.Define(stage, "/World/Rig")
    rig.AddTranslateOp().Set(Gf.Vec3d(*rig_t))
    rig.AddRotateZOp().Set(rig_rot)
    rig.AddScaleOp().Set(Gf.Vec3f(rig_scale, rig_scale, rig_scale))
    rig_xf = np.asarray(rig.ComputeLocalToWorldTransform(Usd.TimeCode.Default()))
    hair_xf = np.eye(4)
    hair_xf[3, :3] = hair_t
    hair_xf = hair_xf @ rig_xf
    to_world_m = lambda p: (p @ yz.T) / 1000.0  # noqa: E731  (mm Y-up -> m Z-up, before the rig)
    placed = lambda p: to_world_m(p) + rig_t  # noqa: E731  (real size in the world; the rig undoes its scale)
    head = _define_mesh(stage, "/World/Rig/Head_geo", _to_file(placed(head_pts), rig_xf), head_tris)
    scalp = scalp_faces(head_pts, head_tris, style)
    pv = UsdGeom.PrimvarsAPI(head).CreatePrimvar("usdhair:scalp", Sdf.ValueTypeNames.FloatArray,
                                                 UsdGeom.Tokens.uniform)
    pv.Set(Vt.FloatArray.FromNumpy(scalp.astype(np.float32)))
    mesh = _define_mesh(stage, "/World/Rig/LongHair_geo", _to_file(placed(hair["points"]), hair_xf), hair["quads"])
    mesh.AddTranslateOp().Set(Gf.Vec3d(*hair_t))
    outer_parting = np.flatnonzero(np.abs(hair["face_s"]) < PARTING_GAP + 3.0)
    UsdGeom.Subset.CreateGeomSubset(mesh, "parting", UsdGeom.Tokens.face,
                                    Vt.IntArray.FromNumpy(outer_parting.astype(np.int32)))
    mesh.GetPrim().CreateAttribute("usdhair:partingInfluence", Sdf.ValueTypeNames.Float, custom=True,
                                   variability=Sdf.VariabilityUniform).Set(120.0)
    stage.GetRootLayer().Save()
    truth = [placed(c) * 1000.0 for c in hair["truth"]]
    _save_truth(out / "long_groove.truth.npz", truth,
                {"shot": stage_path.name, "units": "mm", "frame": "stage world", "up": "Z",
                 "grooves_per_side": style.grooves, "groove_spacing_mm": GROOVE_SPACING})
    return stage_path


# ----------------------------------------------------------------------------- real meshes
def _define_poly_mesh(stage: Usd.Stage, path: str, points: np.ndarray, faces: list[list[int]]) -> UsdGeom.Mesh:
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(_vec3f(points))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([len(f) for f in faces]))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([i for f in faces for i in f]))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    return mesh


REAL_PAIRS = {
    # name: (head obj, hair obj, metersPerUnit)
    "makehuman_short02": ("makehuman/head_crop.obj", "makehuman/hair_short02.obj", 0.1),
    "makehuman_short03": ("makehuman/head_crop.obj", "makehuman/hair_short03.obj", 0.1),
    "valid_white_f1": ("valid/White_F_1_head_crop.obj", "valid/White_F_1_wig.obj", 1.0),
}


def write_real(data: Path, out: Path, name: str) -> Path:
    """A stage from two real OBJ meshes; the scalp is the head region the hair covers."""
    from scipy.spatial import cKDTree

    head_rel, hair_rel, mpu = REAL_PAIRS[name]
    head_pts, head_faces = read_obj(data / head_rel)
    hair_pts, hair_faces = read_obj(data / hair_rel)
    stage_path = out / f"{name}.usda"
    stage = _new_stage(stage_path)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    root = UsdGeom.Xform.Define(stage, "/Asset")
    stage.SetDefaultPrim(root.GetPrim())
    head = _define_poly_mesh(stage, "/Asset/head", head_pts, head_faces)
    hair = _define_poly_mesh(stage, "/Asset/hair", hair_pts, hair_faces)
    mm = mpu * 1000.0
    centres = np.array([head_pts[f].mean(axis=0) for f in head_faces]) * mm
    dist, _ = cKDTree(hair_pts * mm).query(centres)
    top = centres[:, 1] > np.percentile(head_pts[:, 1] * mm, 40)
    scalp = (dist < 25.0) & top
    UsdGeom.Subset.CreateGeomSubset(head, "scalp", UsdGeom.Tokens.face,
                                    Vt.IntArray([int(i) for i in np.flatnonzero(scalp)]))
    hair.GetPrim().ApplyAPI("HairSculptAPI")
    hair.GetPrim().CreateRelationship("usdhair:head", custom=False).SetTargets([head.GetPath()])
    stage.GetRootLayer().Save()
    return stage_path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="cmd", required=True)
    syn = sub.add_parser("synthetic", help="write the synthetic groove samples and their truth")
    syn.add_argument("--out", type=Path, default=Path(__file__).resolve().parent)
    real = sub.add_parser("real", help="build stages from ../shared/data meshes")
    real.add_argument("--data", type=Path, required=True)
    real.add_argument("--out", type=Path, required=True)
    real.add_argument("--name", choices=sorted(REAL_PAIRS), action="append")
    args = parser.parse_args(argv)

    if args.cmd == "synthetic":
        args.out.mkdir(parents=True, exist_ok=True)
        for path in (write_yup(TINY, args.out), write_yup(SHORT, args.out, ".usdc"), write_long(args.out)):
            print(path)
    else:
        args.out.mkdir(parents=True, exist_ok=True)
        for name in args.name or sorted(REAL_PAIRS):
            print(write_real(args.data, args.out, name))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
