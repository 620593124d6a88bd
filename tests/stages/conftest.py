"""Fixtures the head-stage tests share: a sphere head, its distance field and its scalp, and a
closed hair volume over it that flares away at its hem."""

from __future__ import annotations

import numpy as np
import pytest
from trimesh.creation import revolve

from usdhair.limits import MemoryBudget
from usdhair.params import RepulsionParams
from usdhair.stages.headsdf import HeadSDF

from ..stagekit import sphere

#: the sphere head's radius (mm)
R = 80.0


def head_sdf(points, triangles, *, voxel_size: float = 1.0, margin: float = 20.0) -> HeadSDF:
    """A head's distance field as the pipeline builds it, the hair's region taken to be the
    head's bounds plus ``margin`` mm."""
    region = np.array([points.min(axis=0) - margin, points.max(axis=0) + margin])
    return HeadSDF(points, triangles, region=region, params=RepulsionParams(voxel_size=voxel_size),
                   budget=MemoryBudget())


@pytest.fixture(scope="session")
def ball():
    """(points, triangles, sdf) of an icosphere of radius R (5 subdivisions, 3 mm edges)."""
    pts, tris = sphere(R, 5)
    return pts, tris, head_sdf(pts, tris)


def inside_convex(points: np.ndarray, sdf: HeadSDF, chunk: int = 256) -> np.ndarray:
    """(P,) bool: behind every face plane of a convex head mesh (the sphere's polyhedron),
    i.e. exactly inside it."""
    tri = sdf.points[sdf.triangles]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    off = np.einsum("fj,fj->f", n, tri[:, 0])
    p = np.atleast_2d(points)
    return np.concatenate([np.all(p[lo:lo + chunk] @ n.T < off, axis=1) for lo in range(0, len(p), chunk)]) \
        if len(p) else np.zeros(0, dtype=bool)


def flared_hair(offset: float) -> tuple[np.ndarray, np.ndarray]:
    """A closed hair volume over the sphere head, 13 mm thick, its inner surface ``offset``
    + 2 mm off the head down to 40° from the crown, from there flaring away from it (0.6 mm
    a degree) down to its rim at 70°. Y up, faces outwards."""
    th = np.radians(np.linspace(0.0, 70.0, 71))
    flare = 0.6 * np.clip(np.degrees(th) - 40.0, 0.0, None)
    ro, ri = R + 15.0 + offset + flare, R + 2.0 + offset + flare
    profile = np.concatenate([np.stack([ro * np.sin(th), ro * np.cos(th)], 1),
                              np.stack([ri * np.sin(th), ri * np.cos(th)], 1)[::-1]])
    mesh = revolve(profile, sections=64)
    tris = mesh.faces if mesh.volume > 0 else mesh.faces[:, ::-1]
    x, y, z = mesh.vertices.T
    return np.stack([x, z, -y], axis=1), np.asarray(tris)
