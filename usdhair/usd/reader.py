"""Reading a shot: find the hair, head, scalp and parting in a USD stage and convert them to
millimetres, world space.

Discovery rules (explicit flags win over what the stage says, so a TD can always override):

* hair: ``--hair PATH``, else the one Mesh with the applied ``HairSculptAPI``, else the one
  Mesh whose name contains "hair" (case-insensitive);
* head: ``--head PATH``, else the hair prim's ``usdhair:head`` relationship, else the one
  Mesh whose name contains "head";
* scalp: a ``GeomSubset`` named ``scalp`` (elementType face) on the head, else a primvar
  ``usdhair:scalp`` (uniform or vertex, > 0.5 is scalp);
* parting: a primvar ``usdhair:parting`` on the hair (vertex or uniform, > 0.5 on the line),
  else a ``GeomSubset`` named ``parting``; absent means no parting.
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom

from ..errors import MeshError, StageError
from ..mesh import TriangleMesh, referenced_points, triangulate
from .schemas import HAIR_SCULPT_API

log = logging.getLogger(__name__)

#: no coordinate may lie farther than this from the origin (mm): a kilometre
MAX_COORDINATE_MM = 1e6
#: the head's bounding box may be at most this many times the hair's (diagonals)
MAX_HEAD_TO_HAIR = 5.0
#: USD's fallback when a stage authors no metersPerUnit (centimetres).
FALLBACK_METERS_PER_UNIT = 0.01
#: Plausible width of a hair sculpt's bounding box, mm; outside it the units are suspect.
PLAUSIBLE_SIZE_MM = (20.0, 5000.0)


@dataclass(frozen=True, eq=False)
class Shot:
    """Everything the pipeline needs from a stage, in millimetres, world space.

    Attributes
    ----------
    path : the stage's root layer file.
    meters_per_unit, up_axis : the stage's metadata (up_axis "Y" or "Z").
    gravity : (3,) unit vector, minus the up axis.
    time : the time code read (``None`` = default time).
    hair, head : triangulated meshes, mm, world space.
    hair_path, head_path : prim paths.
    scalp_faces : (head.face_count,) bool, the head polygons that are scalp.
    parting : (hair.vertex_count,) bool vertices on the painted parting line, or None.
    flow, parting_influence : per-sculpt settings authored on the hair prim, or None.
    hair_parent_to_world : (4, 4) row-vector matrix of the hair's parent, stage units.
    default_prim : the stage's defaultPrim name, or None.
    """

    path: Path
    meters_per_unit: float
    up_axis: str
    gravity: np.ndarray
    time: float | None
    hair: TriangleMesh
    hair_path: str
    head: TriangleMesh
    head_path: str
    scalp_faces: np.ndarray
    scalp_source: str
    parting: np.ndarray | None
    parting_source: str | None
    flow: str | None
    parting_influence: float | None
    hair_parent_to_world: np.ndarray
    default_prim: str | None
    stage: Usd.Stage | None = None
    head_st: tuple[np.ndarray, str] | None = None
    warnings: list[str] = field(default_factory=list)

    @property
    def mm_per_unit(self) -> float:
        return self.meters_per_unit * 1000.0

    def summary(self) -> dict:
        """Plain-dict description for ``usdhair inspect`` (sizes in mm)."""
        def mesh_info(mesh: TriangleMesh, path: str) -> dict:
            lo, hi = mesh.bounds()
            return {"path": path, "points": mesh.vertex_count, "faces": mesh.face_count,
                    "triangles": len(mesh.triangles),
                    "size_mm": [round(float(v), 3) for v in hi - lo],
                    "bounds_mm": [[round(float(v), 3) for v in lo], [round(float(v), 3) for v in hi]]}
        scalp_tris = self.head.face_mask_to_triangles(self.scalp_faces)
        info = {
            "stage": str(self.path),
            "metersPerUnit": self.meters_per_unit,
            "upAxis": self.up_axis,
            "time": "default" if self.time is None else self.time,
            "hair": mesh_info(self.hair, self.hair_path),
            "head": mesh_info(self.head, self.head_path),
            "scalp": {"source": self.scalp_source, "faces": int(self.scalp_faces.sum()),
                      "area_mm2": round(float(self.head.triangle_areas()[scalp_tris].sum()), 3)},
            "parting": None if self.parting is None else {
                "source": self.parting_source, "vertices": int(self.parting.sum())},
            "flow": self.flow,
            "partingInfluence_mm": self.parting_influence,
            "warnings": list(self.warnings),
        }
        return info


def open_stage(path: str | Path) -> Usd.Stage:
    """Open a USD file, turning every failure into a :class:`StageError` naming the file."""
    path = Path(path)
    if not path.exists():
        raise StageError(f"{path}: no such file")
    if path.is_dir():
        raise StageError(f"{path}: is a directory, expected a USD file (.usd, .usda, .usdc)")
    try:
        with open(path, "rb"):
            pass
    except OSError as exc:
        raise StageError(f"{path}: cannot be read ({exc.strerror})") from None
    if Sdf.FileFormat.FindByExtension(path.suffix.lstrip(".")) is None:
        raise StageError(f"{path}: '{path.suffix}' is not a USD file extension (use .usd, .usda or .usdc)")
    try:
        stage = Usd.Stage.Open(str(path.resolve()), Usd.Stage.LoadAll)
    except Tf.ErrorException as exc:
        raise StageError(f"{path}: not a readable USD file: {_first_line(exc)}") from None
    if stage is None:
        raise StageError(f"{path}: not a readable USD file")
    errors = stage.GetCompositionErrors() if hasattr(stage, "GetCompositionErrors") else []
    for err in errors[:5]:
        log.warning("%s: composition error: %s", path, err.GetMessage() if hasattr(err, "GetMessage") else err)
    return stage


def read_shot(path: str | Path, *, hair: str | None = None, head: str | None = None,
              frame: float | None = None) -> Shot:
    """Read a shot for processing.

    Parameters
    ----------
    path : the shot's USD file.
    hair, head : prim paths that override discovery.
    frame : time code to read; default: the default time, or the start frame when the points
        are only time-sampled.
    """
    path = Path(path)
    stage = open_stage(path)
    warnings: list[str] = []

    if UsdGeom.StageHasAuthoredMetersPerUnit(stage):
        mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
        if not (math.isfinite(mpu) and mpu > 0):
            raise StageError(f"{path}: metersPerUnit = {mpu} is not a positive number")
    else:
        mpu = FALLBACK_METERS_PER_UNIT
        warnings.append(f"{path.name} authors no metersPerUnit; assuming USD's fallback "
                        f"{FALLBACK_METERS_PER_UNIT} (centimetres)")
    up_axis = _up_axis(stage, path)
    gravity = np.array([0.0, 0.0, -1.0]) if up_axis == "Z" else np.array([0.0, -1.0, 0.0])

    hair_prim = _find_hair(stage, hair, path)
    head_prim = _find_head(stage, hair_prim, head, path)
    time = _choose_time(stage, [hair_prim, head_prim], frame, path)
    tc = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)

    mm = mpu * 1000.0
    hair_mesh, hair_counts = _read_mesh(hair_prim, tc, mm)
    head_mesh, _ = _read_mesh(head_prim, tc, mm)
    scalp, scalp_source = _read_scalp(head_prim, head_mesh, tc)
    parting, parting_source = _read_parting(hair_prim, hair_mesh, hair_counts, tc)

    _check_sizes(path, hair_prim, head_prim, hair_mesh, head_mesh, mpu, mm)

    flow, influence = _read_sculpt_settings(hair_prim)
    head_st = _read_st(head_prim, head_mesh, tc)
    parent = hair_prim.GetParent()
    parent_xf = (np.asarray(UsdGeom.Xformable(parent).ComputeLocalToWorldTransform(tc), dtype=np.float64)
                 if parent.IsA(UsdGeom.Xformable) else np.eye(4))
    default_prim = stage.GetDefaultPrim()
    for w in warnings:
        log.warning(w)
    return Shot(
        path=path, meters_per_unit=mpu, up_axis=up_axis, gravity=gravity, time=time,
        hair=hair_mesh, hair_path=str(hair_prim.GetPath()),
        head=head_mesh, head_path=str(head_prim.GetPath()),
        scalp_faces=scalp, scalp_source=scalp_source,
        parting=parting, parting_source=parting_source,
        flow=flow, parting_influence=influence,
        hair_parent_to_world=parent_xf,
        default_prim=default_prim.GetName() if default_prim else None,
        stage=stage,
        head_st=head_st,
        warnings=warnings,
    )


#: Units a DCC may have written, for suggestions: metersPerUnit and name.
COMMON_UNITS = ((0.001, "millimetres"), (0.01, "centimetres"), (0.0254, "inches"), (0.1, "decimetres"),
                (1.0, "metres"))


def _suggest_units(size_in_units: float) -> str:
    """The common unit that makes ``size_in_units`` closest to a 300 mm hairstyle."""
    best = min(COMMON_UNITS, key=lambda u: abs(math.log(size_in_units * u[0] * 1000.0 / 300.0)))
    return (f"metersPerUnit = {best[0]:g} ({best[1]}) would make it {size_in_units * best[0] * 1000:.0f} mm; "
            f"set it in the stage's metadata")


def _check_sizes(path: Path, hair_prim: Usd.Prim, head_prim: Usd.Prim, hair: TriangleMesh, head: TriangleMesh,
                 mpu: float, mm: float) -> None:
    """Sizes that say the units are wrong or a vertex is damaged; every grid is sized from
    these meshes, so a stray vertex must stop the run here, not allocate memory."""
    size = float(np.linalg.norm(np.ptp(hair.points, axis=0)))
    lo, hi = PLAUSIBLE_SIZE_MM
    if not lo <= size <= hi:
        raise StageError(
            f"{path}: the hair {hair_prim.GetPath()} is {size:.4g} mm across with metersPerUnit = {mpu:g}; "
            f"a hairstyle is 100 to 1000 mm. Are the units right? {_suggest_units(size / mm)}")
    h_lo, h_hi = hair.bounds()
    head_size = float(np.linalg.norm(np.ptp(head.points, axis=0)))
    if head_size > MAX_HEAD_TO_HAIR * size:
        centre = 0.5 * (h_lo + h_hi)
        far = int(np.argmax(np.linalg.norm(head.points - centre, axis=1)))
        raise StageError(
            f"{path}: the head {head_prim.GetPath()} is {head_size / 1000:.3g} m across, more than "
            f"{MAX_HEAD_TO_HAIR:g} times the hair ({size / 1000:.3g} m); its vertex {far} lies "
            f"{np.linalg.norm(head.points[far] - centre) / 1000:.3g} m from the hair. Is that vertex damaged, or is "
            f"the head not the mesh the hair sits on? Fix the vertex or pass --head")
    d_lo, d_hi = head.bounds()
    if np.any(h_hi < d_lo) or np.any(d_hi < h_lo):
        raise StageError(f"{path}: the hair {hair_prim.GetPath()} and the head {head_prim.GetPath()} do not "
                         f"overlap (bounding boxes apart); are they in the same frame and units?")


def _up_axis(stage: Usd.Stage, path: Path) -> str:
    up_axis = str(UsdGeom.GetStageUpAxis(stage))
    if up_axis not in ("Y", "Z"):
        raise StageError(f"{path}: upAxis = {up_axis!r}; USD allows only \"Y\" or \"Z\" (fix the layer's upAxis)")
    return up_axis


def _check_transform(name: str, xf: np.ndarray) -> None:
    if not np.all(np.isfinite(xf)):
        raise MeshError(f"{name}: its transform (or an ancestor's) holds NaN or infinite values; fix the xformOps")
    if not np.allclose(xf[:3, 3], 0.0, atol=1e-9) or not math.isclose(float(xf[3, 3]), 1.0, abs_tol=1e-9):
        raise MeshError(f"{name}: its transform (or an ancestor's) is not affine (a projective last column "
                        f"{np.round(xf[:, 3], 6).tolist()}); fix the xformOps")
    lin = xf[:3, :3]
    scale = max(float(np.abs(lin).max()), 1e-300)
    if abs(np.linalg.det(lin)) <= 1e-9 * scale ** 3:
        raise MeshError(f"{name}: its transform (or an ancestor's) is singular (a zero scale flattens the mesh); "
                        f"fix the xformOps")


def _check_coordinates(name: str, world_mm: np.ndarray, file_pts: np.ndarray) -> None:
    far = np.abs(world_mm).max(axis=1)
    if far.max() > MAX_COORDINATE_MM:
        i = int(np.argmax(far))
        raise MeshError(f"{name}: vertex {i} at {tuple(float(v) for v in file_pts[i])} lies "
                        f"{far[i] / 1e6:.3g} km from the origin (the limit is 1 km); is that vertex damaged, or are "
                        f"the units or the transforms wrong?")


# ---------------------------------------------------------------------------- discovery
def _meshes(stage: Usd.Stage) -> list[Usd.Prim]:
    return [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]


def _paths(prims: list[Usd.Prim]) -> str:
    return ", ".join(str(p.GetPath()) for p in prims) or "none"


def _require_mesh(stage: Usd.Stage, path_str: str, what: str, flag: str, file: Path) -> Usd.Prim:
    try:
        sdf_path = Sdf.Path(path_str)
    except Tf.ErrorException:
        sdf_path = Sdf.Path()
    if sdf_path.isEmpty or not sdf_path.IsAbsolutePath() or not sdf_path.IsPrimPath():
        raise StageError(f"{flag} {path_str!r}: not an absolute prim path like /Char/Hair")
    prim = stage.GetPrimAtPath(sdf_path)
    if not prim or not prim.IsActive():
        raise StageError(f"{file}: {what} {path_str} does not exist; meshes in the stage: {_paths(_meshes(stage))}")
    if not prim.IsA(UsdGeom.Mesh):
        raise StageError(f"{file}: {what} {path_str} is a {prim.GetTypeName() or 'typeless prim'}, not a Mesh")
    return prim


def _find_hair(stage: Usd.Stage, hair: str | None, file: Path) -> Usd.Prim:
    if hair:
        return _require_mesh(stage, hair, "hair", "--hair", file)
    tagged = [p for p in stage.Traverse() if HAIR_SCULPT_API in p.GetAppliedSchemas()]
    if len(tagged) == 1:
        if not tagged[0].IsA(UsdGeom.Mesh):
            raise StageError(f"{file}: {tagged[0].GetPath()} has HairSculptAPI but is a "
                             f"{tagged[0].GetTypeName() or 'typeless prim'}, not a Mesh")
        return tagged[0]
    if len(tagged) > 1:
        raise StageError(f"{file}: several prims have HairSculptAPI ({_paths(tagged)}); choose one with --hair")
    meshes = _meshes(stage)
    if not meshes:
        raise StageError(f"{file}: the stage has no Mesh prims")
    named = [p for p in meshes if "hair" in p.GetName().lower()]
    if len(named) == 1:
        return named[0]
    if not named:
        raise StageError(f"{file}: no hair mesh found (no HairSculptAPI, no Mesh named *hair*); "
                         f"pass --hair PATH; meshes in the stage: {_paths(meshes)}")
    raise StageError(f"{file}: several meshes could be the hair ({_paths(named)}); pass --hair PATH or "
                     f"apply HairSculptAPI to one")


def _find_head(stage: Usd.Stage, hair_prim: Usd.Prim, head: str | None, file: Path) -> Usd.Prim:
    if head:
        prim = _require_mesh(stage, head, "head", "--head", file)
    else:
        rel = hair_prim.GetRelationship("usdhair:head")
        targets = rel.GetForwardedTargets() if rel else []
        if targets:
            if len(targets) > 1:
                raise StageError(f"{file}: {hair_prim.GetPath()}.usdhair:head has {len(targets)} targets; "
                                 f"it must name one head Mesh")
            prim = _require_mesh(stage, str(targets[0]), "head (usdhair:head target)", "usdhair:head", file)
        else:
            meshes = [p for p in _meshes(stage) if p != hair_prim]
            named = [p for p in meshes if "head" in p.GetName().lower()]
            if len(named) != 1:
                which = "no" if not named else "several"
                raise StageError(f"{file}: {which} head mesh found ({_paths(named)}); pass --head PATH or set "
                                 f"the relationship usdhair:head on {hair_prim.GetPath()}; "
                                 f"meshes in the stage: {_paths(meshes)}")
            prim = named[0]
    if prim == hair_prim:
        raise StageError(f"{file}: the hair and the head are the same prim {prim.GetPath()}")
    return prim


def _choose_time(stage: Usd.Stage, prims: list[Usd.Prim], frame: float | None, file: Path) -> float | None:
    if frame is not None:
        if not math.isfinite(frame):
            raise StageError(f"--frame {frame}: not a finite number")
        return float(frame)
    sampled = [p for p in prims if UsdGeom.Mesh(p).GetPointsAttr().GetNumTimeSamples() > 0]
    if not sampled:
        return None
    if stage.HasAuthoredTimeCodeRange():
        start = float(stage.GetStartTimeCode())
        log.info("points of %s are time-sampled; reading the start frame %g (use --frame to choose)",
                 _paths(sampled), start)
        return start
    raise StageError(f"{file}: the points of {_paths(sampled)} are time-sampled and the stage has no "
                     f"startTimeCode; choose the frame with --frame")


# ---------------------------------------------------------------------------- geometry
_TF_ERROR = re.compile(r"Error in '[^']*' at line \d+ in file [^:]* : '(.*?)'?\s*$", re.S)


def _first_line(exc: BaseException) -> str:
    """The messages of a Tf.ErrorException without USD's source locations, first (most
    specific, e.g. the parser's file:line:column) first."""
    parts = [p.strip() for p in re.split(r"\n\s*(?=Error in ')", str(exc)) if p.strip()]
    msgs = []
    for p in parts:
        m = _TF_ERROR.match(p)
        text = (m.group(1) if m else p).strip().strip("'").strip()
        if text:
            msgs.append(" ".join(text.split()))
    return msgs[0] if msgs else type(exc).__name__


def _get_array(attr: Usd.Attribute, tc: Usd.TimeCode, dtype: type, width: int | None) -> np.ndarray | None:
    """An attribute's value as a NumPy array of ``dtype`` (rows of ``width``), None when unset.

    Raises :class:`MeshError` naming the attribute when the authored value has another type
    (a damaged file can declare ``float`` where ``point3f[]`` belongs, or an unknown type).
    """
    value = attr.Get(tc)
    if value is None:
        return None
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError):
        arr = None
    expected = (1,) if width is None else (2,)
    if arr is None or arr.ndim != expected[0] or (width is not None and arr.shape[1] != width):
        raise MeshError(f"{attr.GetPath()}: holds a {attr.GetTypeName() or type(value).__name__} value, not "
                        f"{'an int array' if width is None else 'an array of 3-vectors'}; the file is damaged")
    return arr


def _read_mesh(prim: Usd.Prim, tc: Usd.TimeCode, mm_per_unit: float) -> tuple[TriangleMesh, np.ndarray]:
    """Triangulated mesh in mm, world space, and the source faceVertexCounts."""
    name = str(prim.GetPath())
    mesh = UsdGeom.Mesh(prim)
    pts = _get_array(mesh.GetPointsAttr(), tc, np.float64, 3)
    counts = _get_array(mesh.GetFaceVertexCountsAttr(), tc, np.int64, None)
    indices = _get_array(mesh.GetFaceVertexIndicesAttr(), tc, np.int64, None)
    if pts is None or len(pts) == 0:
        raise MeshError(f"{name}: the mesh has no points")
    if counts is None or indices is None or len(counts) == 0:
        raise MeshError(f"{name}: the mesh has no faces (faceVertexCounts/faceVertexIndices empty)")
    holes = _get_array(mesh.GetHoleIndicesAttr(), tc, np.int64, None)
    if holes is not None and len(holes):
        raise MeshError(f"{name}: holeIndices are authored ({len(holes)} faces); remove the holes "
                        f"(delete those faces) before processing")
    left = mesh.GetOrientationAttr().Get(tc) == UsdGeom.Tokens.leftHanded
    xf = np.asarray(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(tc), dtype=np.float64)
    # A mirroring transform flips the winding just as leftHanded does.
    with np.errstate(invalid="ignore", over="ignore"):
        flip = left != (np.linalg.det(xf[:3, :3]) < 0) if np.all(np.isfinite(xf)) else False
    if not np.all(np.isfinite(pts)):
        bad = int(np.count_nonzero(~np.isfinite(pts).all(axis=1)))
        raise MeshError(f"{name}: {bad} point(s) are NaN or infinite; fix the points attribute")
    _check_transform(name, xf)
    tris, tri_face = triangulate(counts, np.asarray(indices), len(pts), left_handed=flip, name=name)
    with np.errstate(over="ignore", invalid="ignore"):
        world = (pts @ xf[:3, :3] + xf[3, :3]) * mm_per_unit
    if not np.all(np.isfinite(world)):
        bad = int(np.argmax(~np.isfinite(world).all(axis=1)))
        raise MeshError(f"{name}: vertex {bad} becomes infinite in world space (a huge coordinate, scale or "
                        f"metersPerUnit); fix it")
    _check_coordinates(name, world, pts)
    mesh = TriangleMesh(world, tris, tri_face, len(counts), name, counts, indices)
    degenerate = mesh.triangle_areas() <= 1e-12
    if degenerate.all():
        raise MeshError(f"{name}: every face has zero area; the mesh is flat or collapsed")
    if degenerate.any():
        log.warning("%s: %d zero-area triangle(s) (of %d) are ignored by the curvature estimate",
                    name, int(degenerate.sum()), len(tris))
    _check_edges(name, world, tris)
    return mesh, counts


#: a mesh whose median edge is longer than this share of its bounding-box diagonal is not a
#: surface but scrambled points (a low-poly blockout of 500 triangles on a head is about 6 %)
MAX_EDGE_SHARE = 0.15


#: the surface tests below read every ``k``-th triangle and edge of a mesh of twice this many
#: triangles or more, k chosen to leave this many to twice as many: their figures are shares
#: and a median, and the limits are far from any sculpt's (a sculpt's share folded is under
#: 2 % against the 25 % limit), while reading all of a 200k sculpt's took 0.3 s of its 0.55 s
CHECK_SAMPLE = 60000


def _check_edges(name: str, world_mm: np.ndarray, tris: np.ndarray) -> None:
    step = max(1, len(tris) // CHECK_SAMPLE)
    some = tris[::step]
    e = world_mm[some[:, [1, 2, 0]]] - world_mm[some]
    edge = float(np.median(np.linalg.norm(e, axis=2)))
    used = referenced_points(world_mm, tris)
    diag = float(np.linalg.norm(used.max(axis=0) - used.min(axis=0)))
    if len(tris) >= 50 and edge > MAX_EDGE_SHARE * diag:
        raise MeshError(f"{name}: its median edge is {edge:.3g} mm, {100 * edge / diag:.0f} % of its "
                        f"{diag:.3g} mm size: the points do not make a surface (scrambled or noise-damaged "
                        f"points?); fix the points attribute")
    folded = _folded_share(world_mm, tris, step)
    if len(tris) >= 50 and folded > MAX_FOLDED_SHARE:
        raise MeshError(f"{name}: the surface folds back on itself (neighbouring faces more than 120° apart) "
                        f"at {100 * folded:.0f} % of its edges: noise-damaged or scrambled points?; fix the "
                        f"points attribute")


#: sculpts and heads fold back (neighbouring faces over 120° apart) at under 2 % of their edges
#: (the zoo's jittered 1M-triangle sculpts: 1.4 %); points with noise larger than the edges:
#: about half
MAX_FOLDED_SHARE = 0.25


def _folded_share(points: np.ndarray, tris: np.ndarray, step: int = 1) -> float:
    """Share of the edges shared by two faces whose normals are more than 120° apart; with
    ``step`` > 1, of the edges whose lower vertex index is a multiple of it (about one edge in
    ``step``, each with both its faces)."""
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    face = np.tile(np.arange(len(tris)), 3)
    low = np.minimum(e[:, 0], e[:, 1])
    if step > 1:
        pick = low % step == 0
        e, face, low = e[pick], face[pick], low[pick]
    key = low * len(points) + np.maximum(e[:, 0], e[:, 1])
    order = np.argsort(key, kind="stable")
    k = key[order]
    pair = k[1:] == k[:-1]
    a, b = face[order][:-1][pair], face[order][1:][pair]
    if not len(a):
        return 0.0
    # the unit normal of each face read, once (a face is in up to three pairs)
    read = np.zeros(len(tris), dtype=bool)
    read[a] = read[b] = True
    t = tris[read]
    nr = np.cross(points[t[:, 1]] - points[t[:, 0]], points[t[:, 2]] - points[t[:, 0]])
    n = np.zeros((len(tris), 3))
    n[read] = nr / np.maximum(np.linalg.norm(nr, axis=1, keepdims=True), 1e-300)
    return float(np.mean(np.einsum("ij,ij->i", n[a], n[b]) < -0.5))


def _subset(prim: Usd.Prim, name: str) -> UsdGeom.Subset | None:
    for s in UsdGeom.Subset.GetAllGeomSubsets(UsdGeom.Imageable(prim)):
        if s.GetPrim().GetName() == name:
            return s
    return None


def _subset_faces(subset: UsdGeom.Subset, face_count: int, tc: Usd.TimeCode, what: str) -> np.ndarray:
    path = subset.GetPath()
    etype = subset.GetElementTypeAttr().Get()
    if etype != UsdGeom.Tokens.face:
        raise StageError(f"{path}: the {what} GeomSubset has elementType '{etype}'; it must be 'face'")
    idx = _get_array(subset.GetIndicesAttr(), tc, np.int64, None)
    idx = idx if idx is not None else np.zeros(0, dtype=np.int64)
    if len(idx) == 0:
        raise StageError(f"{path}: the {what} GeomSubset is empty; add the {what} faces' indices")
    if idx.min() < 0 or idx.max() >= face_count:
        raise StageError(f"{path}: the {what} GeomSubset has face index {int(idx.max() if idx.max() >= face_count else idx.min())} "
                         f"but the mesh has {face_count} faces; is it on the wrong mesh?")
    mask = np.zeros(face_count, dtype=bool)
    mask[idx] = True
    return mask


def _primvar_values(prim: Usd.Prim, name: str, tc: Usd.TimeCode) -> tuple[np.ndarray, str] | None:
    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(name)
    if not pv or not pv.HasValue():
        return None
    values = pv.ComputeFlattened(tc)
    if values is None:
        return None
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise StageError(f"{prim.GetPath()}: primvar {name} has type {pv.GetTypeName()}; it must be float[] "
                         f"(or int[]/bool[]) with one value per element") from None
    if arr.ndim != 1:
        raise StageError(f"{prim.GetPath()}: primvar {name} must hold one number per element, got shape {arr.shape}")
    return arr, str(pv.GetInterpolation())


def _read_scalp(prim: Usd.Prim, mesh: TriangleMesh, tc: Usd.TimeCode) -> tuple[np.ndarray, str]:
    hint = (f"mark the scalp faces of {prim.GetPath()} with a GeomSubset named 'scalp' (elementType face) "
            f"or a primvar usdhair:scalp (uniform or vertex, 1 on the scalp)")
    subset = _subset(prim, "scalp")
    if subset is not None:
        faces, source = _subset_faces(subset, mesh.face_count, tc, "scalp"), "GeomSubset scalp"
    else:
        got = _primvar_values(prim, "usdhair:scalp", tc)
        if got is None:
            elsewhere = [str(p.GetPath()) for p in prim.GetStage().Traverse()
                         if p.GetName() == "scalp" and p.IsA(UsdGeom.Subset) and p.GetParent() != prim]
            where = f" (there is a scalp subset at {', '.join(elsewhere)}: it belongs on the head)" if elsewhere else ""
            raise StageError(f"{prim.GetPath()}: no scalp found{where}; {hint}")
        values, interp = got
        faces = _per_face(values, interp, mesh, str(prim.GetPath()), "usdhair:scalp")
        source = f"primvar usdhair:scalp ({interp})"
    if not faces.any():
        raise StageError(f"{prim.GetPath()}: the scalp marks no face; {hint}")
    if faces.all():
        raise StageError(f"{prim.GetPath()}: the scalp marks every face of the head; mark only the "
                         f"region where hair grows")
    return faces, source


def _per_face(values: np.ndarray, interp: str, mesh: TriangleMesh, path: str, name: str) -> np.ndarray:
    if interp == UsdGeom.Tokens.uniform:
        if len(values) != mesh.face_count:
            raise StageError(f"{path}: primvar {name} is uniform with {len(values)} values but the mesh has "
                             f"{mesh.face_count} faces")
        return values > 0.5
    if interp in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
        if len(values) != mesh.vertex_count:
            raise StageError(f"{path}: primvar {name} is {interp} with {len(values)} values but the mesh has "
                             f"{mesh.vertex_count} points")
        # A face belongs to the region when its corners are, on average, painted in.
        tri_mean = values[mesh.triangles].mean(axis=1)
        sums = np.bincount(mesh.tri_face, weights=tri_mean, minlength=mesh.face_count)
        n = np.bincount(mesh.tri_face, minlength=mesh.face_count)
        return sums / np.maximum(n, 1) > 0.5
    raise StageError(f"{path}: primvar {name} has interpolation '{interp}'; use 'uniform' (per face) or "
                     f"'vertex' (per point)")


def _read_parting(prim: Usd.Prim, mesh: TriangleMesh, counts: np.ndarray,
                  tc: Usd.TimeCode) -> tuple[np.ndarray | None, str | None]:
    path = str(prim.GetPath())
    got = _primvar_values(prim, "usdhair:parting", tc)
    if got is not None:
        values, interp = got
        if interp in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
            if len(values) != mesh.vertex_count:
                raise StageError(f"{path}: primvar usdhair:parting is {interp} with {len(values)} values but the "
                                 f"mesh has {mesh.vertex_count} points")
            verts = values > 0.5
        else:
            verts = _face_vertices(_per_face(values, interp, mesh, path, "usdhair:parting"), mesh)
        source = f"primvar usdhair:parting ({interp})"
    else:
        subset = _subset(prim, "parting")
        if subset is None:
            return None, None
        verts = _face_vertices(_subset_faces(subset, mesh.face_count, tc, "parting"), mesh)
        source = "GeomSubset parting"
    if not verts.any():
        log.warning("%s: the parting marks no vertex (values > 0.5); guides take their roots from gravity", path)
        return None, None
    return verts, source


def _face_vertices(face_mask: np.ndarray, mesh: TriangleMesh) -> np.ndarray:
    verts = np.zeros(mesh.vertex_count, dtype=bool)
    verts[mesh.triangles[mesh.face_mask_to_triangles(face_mask)].ravel()] = True
    return verts


def _read_st(prim: Usd.Prim, mesh: TriangleMesh, tc: Usd.TimeCode) -> tuple[np.ndarray, str] | None:
    """The head's texture coordinates (primvar ``st``) as (values, interpolation), if usable."""
    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar("st")
    if not pv or not pv.HasValue():
        return None
    values = pv.ComputeFlattened(tc)
    try:
        st = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        st = None
    interp = str(pv.GetInterpolation())
    want = {"vertex": mesh.vertex_count, "varying": mesh.vertex_count, "faceVarying": len(mesh.face_indices)}
    if st is None or st.ndim != 2 or st.shape[1] != 2 or want.get(interp) != len(st):
        log.warning("%s: primvar st is not usable (%s, %s values); guides get no surface UVs", prim.GetPath(),
                    interp, "?" if st is None else len(st))
        return None
    return st, interp


def _read_sculpt_settings(prim: Usd.Prim) -> tuple[str | None, float | None]:
    flow = influence = None
    attr = prim.GetAttribute("usdhair:flow")
    if attr and attr.HasAuthoredValue():
        flow = str(attr.Get())
        if flow not in ("falling", "rising"):
            raise StageError(f"{prim.GetPath()}.usdhair:flow = {flow!r}; it must be 'falling' or 'rising'")
    attr = prim.GetAttribute("usdhair:partingInfluence")
    if attr and attr.HasAuthoredValue():
        influence = float(attr.Get())
        if not (math.isfinite(influence) and influence > 0):
            raise StageError(f"{prim.GetPath()}.usdhair:partingInfluence = {influence}; it must be > 0 (mm)")
    return flow, influence
