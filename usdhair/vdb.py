"""The one adapter to OpenVDB's Python module.

Works with Debian's ``pyopenvdb`` (OpenVDB 10, Boost.Python, NumPy 1.x) and with the
``openvdb`` module of OpenVDB >= 12 (nanobind, NumPy 2). Nothing else in usdhair imports
OpenVDB; the rest of the code sees NumPy arrays and opaque grid handles.

Grids are built in a *world* frame chosen by the caller (usdhair passes millimetres) and
given a linear transform that maps voxel indices to that frame; :func:`write_grids` can
re-express them in another frame (the output prim's local space, stage units) without
resampling, by composing the transforms.
"""

from __future__ import annotations

import hashlib
import logging
import os
import uuid
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from .errors import DependencyError, UsdhairError

log = logging.getLogger(__name__)

INSTALL_HINT = ("OpenVDB's Python module is missing: on Debian/Ubuntu run "
                "'sudo apt-get install python3-openvdb' and use a virtual environment made with "
                "--system-site-packages (the README's set-up does this), or install OpenVDB >= 12 "
                "built with its nanobind Python module ('import openvdb')")


@lru_cache(maxsize=1)
def module() -> Any:
    """The OpenVDB Python module (``openvdb`` >= 12 preferred, else ``pyopenvdb``)."""
    try:
        import openvdb as vdb  # OpenVDB >= 12 (nanobind)
        return vdb
    except ImportError:
        pass
    try:
        import pyopenvdb as vdb  # OpenVDB <= 11 (Boost.Python), e.g. Debian 12's python3-openvdb
        return vdb
    except ImportError as exc:
        raise DependencyError(f"{INSTALL_HINT} ({exc})") from None


def _transform(matrix: np.ndarray) -> Any:
    """OpenVDB linear transform from a (4, 4) row-vector matrix (translation in the last row)."""
    return module().createLinearTransform([[float(v) for v in row] for row in np.asarray(matrix)])


def index_to_world_matrix(voxel_size: float, origin: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """(4, 4) row-vector matrix mapping voxel index (i, j, k) to ``origin + voxel_size * ijk``."""
    m = np.diag([voxel_size, voxel_size, voxel_size, 1.0])
    m[3, :3] = origin
    return m


def level_set_from_mesh(points: np.ndarray, triangles: np.ndarray, *, voxel_size: float,
                        half_width: float = 3.0, name: str = "sdf") -> Any:
    """Narrow-band signed distance level set of a closed triangle mesh (negative inside).

    Parameters
    ----------
    points : (N, 3) float, the caller's world frame (mm in usdhair).
    triangles : (M, 3) int, counter-clockwise seen from outside.
    voxel_size : voxel edge in the same units.
    half_width : narrow band half-width in voxels, on each side of the surface.
    """
    vdb = module()
    xf = vdb.createLinearTransform(voxelSize=float(voxel_size))
    pts = np.ascontiguousarray(points, dtype=np.float32)
    tris = np.ascontiguousarray(triangles, dtype=np.uint32)
    create = getattr(vdb.FloatGrid, "createLevelSetFromPolygons", None)
    if create is None:  # OpenVDB >= 12 moved mesh conversion to module-level tools
        create = getattr(getattr(vdb, "tools", vdb), "createLevelSetFromPolygons")
    grid = create(pts, triangles=tris, transform=xf, halfWidth=float(half_width))
    grid.name = name
    return grid


def grid_from_dense(values: np.ndarray, *, index_origin: Sequence[int], index_to_world: np.ndarray,
                    name: str, background: float | Sequence[float] | None = None,
                    level_set: bool = False) -> Any:
    """A FloatGrid (values (X, Y, Z)) or Vec3SGrid (values (X, Y, Z, 3)) from a dense block.

    Voxels equal to the background are left inactive, so a dense block with zeros outside the
    region of interest gives a sparse grid.

    Parameters
    ----------
    values : dense block; element [a, b, c] is voxel ``index_origin + (a, b, c)``.
    index_origin : (3,) int voxel index of element [0, 0, 0].
    index_to_world : (4, 4) row-vector matrix from voxel index to world.
    level_set : mark a FloatGrid as a level set (GridClass LEVEL_SET).
    """
    vdb = module()
    values = np.asarray(values)
    if values.ndim == 4 and values.shape[3] == 3:
        grid = vdb.Vec3SGrid()
        if background is not None:
            grid.background = tuple(float(v) for v in background)
        arr = np.ascontiguousarray(values, dtype=np.float32)
    elif values.ndim == 3:
        grid = vdb.FloatGrid()
        if background is not None:
            grid.background = float(background)
        arr = np.ascontiguousarray(values, dtype=np.float32)
    else:
        raise UsdhairError(f"grid values must be (X, Y, Z) or (X, Y, Z, 3), got {values.shape}")
    tol = (0.0, 0.0, 0.0) if values.ndim == 4 else 0.0
    grid.copyFromArray(arr, ijk=tuple(int(v) for v in index_origin), tolerance=tol)
    grid.transform = _transform(index_to_world)
    grid.name = name
    if level_set:
        grid.gridClass = vdb.GridClass.LEVEL_SET
    return grid


def grid_to_dense(grid: Any) -> tuple[np.ndarray, np.ndarray]:
    """Dense copy of a grid's active bounding box.

    Returns
    -------
    values : (X, Y, Z) or (X, Y, Z, 3) float32; inactive voxels hold the background.
    index_origin : (3,) int voxel index of element [0, 0, 0].
    """
    lo, hi = grid.evalActiveVoxelBoundingBox()
    lo = np.array(lo, dtype=np.int64)
    hi = np.array(hi, dtype=np.int64)
    shape = tuple(int(v) for v in hi - lo + 1)
    vdb = module()
    if isinstance(grid, vdb.Vec3SGrid):
        arr = np.zeros(shape + (3,), dtype=np.float32)
    else:
        arr = np.zeros(shape, dtype=np.float32)
    grid.copyToArray(arr, ijk=tuple(int(v) for v in lo))
    return arr, lo


def grid_index_to_world(grid: Any) -> np.ndarray:
    """(4, 4) row-vector matrix of a grid's (linear) transform."""
    t = grid.transform
    o = np.array(t.indexToWorld((0, 0, 0)), dtype=np.float64)
    m = np.eye(4)
    for axis in range(3):
        e = [0, 0, 0]
        e[axis] = 1
        m[axis, :3] = np.array(t.indexToWorld(tuple(e)), dtype=np.float64) - o
    m[3, :3] = o
    return m


def sample_trilinear(values: np.ndarray, index_origin: np.ndarray, world_to_index: np.ndarray,
                     points: np.ndarray, outside: float = np.nan) -> np.ndarray:
    """Trilinear interpolation of a dense block at world points.

    Parameters
    ----------
    values : (X, Y, Z) or (X, Y, Z, C) dense block, element [0, 0, 0] at voxel ``index_origin``.
    world_to_index : (4, 4) row-vector matrix from world to (cell-centred) voxel index space.
    points : (P, 3) world points.
    outside : value for points whose 8 neighbours are not all inside the block.

    Returns
    -------
    (P,) or (P, C) float64.
    """
    pts = np.asarray(points, dtype=np.float64)
    ijk = pts @ world_to_index[:3, :3] + world_to_index[3, :3] - np.asarray(index_origin)
    if values.ndim == 3 and values.dtype == np.float32:
        # a scalar block (the head's distance): one compiled pass over the points, the same
        # sums term by term as below, without NumPy's dozen temporaries per call (the stages
        # ask thousands of small batches: 70 µs a call went to the temporaries)
        from . import kernels

        out = np.empty(len(pts))
        kernels.trilinear_flat(np.ascontiguousarray(values).reshape(-1), np.array(values.shape, dtype=np.int64),
                               np.ascontiguousarray(ijk, dtype=np.float64), float(outside), out)
        return out
    base = np.floor(ijk).astype(np.int64)
    frac = ijk - base
    shape = np.array(values.shape[:3])
    ok = np.all((base >= 0) & (base + 1 < shape), axis=1)
    b = np.where(ok[:, None], base, 0)
    extra = values.shape[3:]
    # one flat index per point and a constant offset per corner: a gather with one index
    # array is twice as fast as with three (the sum is the same, term by term)
    block = np.ascontiguousarray(values)
    flat = block.reshape((-1,) + extra)
    sx, sy = int(shape[1] * shape[2]), int(shape[2])
    lin = b[:, 0] * sx + b[:, 1] * sy + b[:, 2]
    out = np.zeros((len(pts),) + extra, dtype=np.float64)
    for dx in (0, 1):
        wx = frac[:, 0] if dx else 1 - frac[:, 0]
        for dy in (0, 1):
            wxy = wx * (frac[:, 1] if dy else 1 - frac[:, 1])
            for dz in (0, 1):
                w = wxy * (frac[:, 2] if dz else 1 - frac[:, 2])
                v = flat[lin + (dx * sx + dy * sy + dz)]
                out += (w[:, None] * v) if extra else w * v
    out[~ok] = outside
    return out


def is_vector_grid(grid: Any) -> bool:
    return isinstance(grid, module().Vec3SGrid)


def is_level_set(grid: Any) -> bool:
    return grid.gridClass == module().GridClass.LEVEL_SET


def world_bounds(grid: Any) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned world bounds (min, max) of the grid's active voxels (voxel extents included)."""
    lo, hi = grid.evalActiveVoxelBoundingBox()
    m = grid_index_to_world(grid)
    corners = np.array([[x, y, z] for x in (lo[0] - 0.5, hi[0] + 0.5) for y in (lo[1] - 0.5, hi[1] + 0.5)
                        for z in (lo[2] - 0.5, hi[2] + 0.5)], dtype=np.float64)
    w = corners @ m[:3, :3] + m[3, :3]
    return w.min(axis=0), w.max(axis=0)


def write_grids(path: str | Path, grids: Iterable[Any], *, world_to_file: np.ndarray | None = None,
                value_scale: dict[str, float] | None = None, vector_linear: dict[str, np.ndarray] | None = None,
                metadata: dict[str, Any] | None = None) -> None:
    """Write grids to a .vdb file, deterministically.

    Parameters
    ----------
    grids : grid handles; they are copied, not modified.
    world_to_file : (4, 4) row-vector matrix from the grids' world frame to the frame the
        file's transforms should express (e.g. mm world → prim local space, stage units).
    value_scale : per grid name, a factor for its scalar values (distances in mm → stage
        units), applied to active voxels, inactive tiles and the background alike.
    vector_linear : per vector grid name, a (3, 3) row-vector matrix taking its directions to
        the file's frame; results are renormalised (the grids hold unit directions).
    metadata : file-level metadata (str, int, float, bool values).

    OpenVDB stamps every file with a random UUID; it is replaced by one derived from the
    file's content so that the same grids give byte-identical files.
    """
    vdb = module()
    out = []
    for g in grids:
        c = g.deepCopy()
        if world_to_file is not None:
            c.transform = _transform(grid_index_to_world(g) @ world_to_file)
        scale = (value_scale or {}).get(g.name)
        if scale is not None and scale != 1.0 and not is_vector_grid(c):
            _scale_values(c, float(scale))
        lin = (vector_linear or {}).get(g.name)
        if lin is not None and is_vector_grid(c) and not np.allclose(lin / np.cbrt(np.linalg.det(lin)), np.eye(3)):
            c = _map_directions(c, np.asarray(lin, dtype=np.float64))
        out.append(c)
    path = Path(path)
    vdb.write(str(path), grids=out, metadata=dict(metadata or {}))
    _stamp_uuid(path)


def _scale_values(grid: Any, scale: float) -> None:
    """Multiply every value of a scalar grid, and its background, by ``scale`` (in place).

    A level set's inactive values are ± its background, so its active voxels are those that
    hold anything else: it is rebuilt from a dense copy of its active box (the products in
    float64, as ``mapAll`` would make them) and its inactive values signed again by
    ``signedFloodFill``. The same voxels, values and tree as ``mapAll`` with a Python callback
    per voxel, which took 0.3–0.8 s for a head's level set (0.2 s this way). Any other grid
    takes ``mapAll``.
    """
    bg = float(grid.background)
    if is_level_set(grid) and bg > 0 and scale > 0:
        arr, lo = grid_to_dense(grid)
        active = np.abs(arr) != np.float32(bg)
        values = (arr[active].astype(np.float64) * scale).astype(np.float32)
        # (and no scaled value rounds onto the new background, which would leave it inactive)
        if int(active.sum()) == grid.activeVoxelCount() and not np.any(np.abs(values) == np.float32(bg * scale)):
            dense = np.full(arr.shape, bg * scale, dtype=np.float32)
            dense[active] = values
            grid.clear()
            grid.background = bg * scale
            grid.copyFromArray(dense, ijk=tuple(int(v) for v in lo), tolerance=0.0)
            grid.signedFloodFill()
            return
    grid.mapAll(lambda v, s=scale: v * s)
    grid.background = bg * scale


def _map_directions(grid: Any, lin: np.ndarray) -> Any:
    """A copy of a vector grid with every active direction taken through ``lin`` (3, 3,
    row-vector) and renormalised: on a dense copy of the active box in NumPy, not a Python
    callback per voxel (``mapOn``); transform and metadata are kept, and so are the active
    voxels (the flow's are unit vectors: none equals the zero background)."""
    arr, lo = grid_to_dense(grid)
    w = arr.reshape(-1, 3).astype(np.float64) @ lin
    n = np.linalg.norm(w, axis=1, keepdims=True)
    w = np.where(n > 0, w / np.where(n > 0, n, 1.0), w).astype(np.float32).reshape(arr.shape)
    out = grid.deepCopy()
    out.copyFromArray(np.ascontiguousarray(w), ijk=tuple(int(v) for v in lo), tolerance=(0.0, 0.0, 0.0))
    return out


# Header of a .vdb file: int64 magic, uint32 file version, uint32 x2 library version,
# char hasGridOffsets, then the 36-character UUID (file format >= 219).
_UUID_OFFSET = 8 + 4 + 4 + 4 + 1
_UUID_LEN = 36


def _stamp_uuid(path: Path) -> None:
    data = bytearray(path.read_bytes())
    head = bytes(data[_UUID_OFFSET:_UUID_OFFSET + _UUID_LEN])
    try:
        uuid.UUID(head.decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        log.warning("%s: unexpected VDB header; the file keeps OpenVDB's random UUID", path)
        return
    data[_UUID_OFFSET:_UUID_OFFSET + _UUID_LEN] = b"0" * _UUID_LEN
    digest = hashlib.sha256(bytes(data)).hexdigest()
    stable = str(uuid.UUID(digest[:32])).encode("ascii")
    data[_UUID_OFFSET:_UUID_OFFSET + _UUID_LEN] = stable
    tmp = path.with_name(path.name + ".uuid")
    tmp.write_bytes(bytes(data))
    os.replace(tmp, path)


def read_grids(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """Read every grid of a .vdb file: ``({name: grid}, file metadata)``."""
    grids, meta = module().readAll(str(path))
    return {g.name: g for g in grids}, dict(meta)


def read_grid(path: str | Path, name: str) -> Any:
    """The grid ``name`` of a .vdb file as it was written: without the ``file_*`` metadata
    OpenVDB adds when it reads one (the file's bounds, voxel count, compression), which a
    grid written out again would carry. KeyError when the file has no such grid."""
    grid = read_grids(path)[0][name]
    for key in [k for k in grid.metadata if str(k).startswith("file_")]:
        del grid[key]
    return grid


def library_version() -> str:
    """The OpenVDB module and library version (a grid it builds may differ from another's)."""
    vdb = module()
    return f"{vdb.__name__} {getattr(vdb, 'LIBRARY_VERSION', 'unknown')}"
