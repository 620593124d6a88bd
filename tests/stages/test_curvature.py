"""§3.1 curvature: analytic spheres and cylinders."""

from __future__ import annotations

import numpy as np
import pytest

from usdhair.stages.curvature import kept_triangles, vertex_curvature

from ..stagekit import sphere


def cylinder(radius: float, height: float = 200.0, nt: int = 96, nz: int = 60):
    th = np.linspace(0, 2 * np.pi, nt, endpoint=False)
    z = np.linspace(-height / 2, height / 2, nz)
    T, Z = np.meshgrid(th, z, indexing="ij")
    pts = np.stack([radius * np.cos(T), radius * np.sin(T), Z], -1).reshape(-1, 3)
    g = np.arange(nt * nz).reshape(nt, nz)
    a, b = g[:, :-1], np.roll(g, -1, 0)[:, :-1]
    c, d = np.roll(g, -1, 0)[:, 1:], g[:, 1:]
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return pts, tris


@pytest.mark.parametrize("radius", [20.0, 50.0, 120.0])
def test_sphere_curvatures(radius):
    pts, tris = sphere(radius, 4)
    c = vertex_curvature(pts, tris)
    np.testing.assert_allclose(c.gaussian, 1 / radius ** 2, rtol=0.15)
    assert np.mean(c.gaussian) == pytest.approx(1 / radius ** 2, rel=0.01)
    # The icosphere's 12 five-valent vertices are the worst (6-7%); the rest are within 5%.
    np.testing.assert_allclose(c.mean, 1 / radius, rtol=0.07)
    np.testing.assert_allclose(np.percentile(np.abs(c.mean * radius - 1), 99), 0.0, atol=0.05)
    np.testing.assert_allclose(c.k_min, 1 / radius, rtol=0.08)
    np.testing.assert_allclose(c.k_max, 1 / radius, rtol=0.08)


@pytest.mark.parametrize("radius", [5.0, 20.0])
def test_cylinder_curvatures(radius):
    pts, tris = cylinder(radius)
    c = vertex_curvature(pts, tris)
    inner = np.abs(pts[:, 2]) < 80  # away from the open ends
    np.testing.assert_allclose(c.gaussian[inner], 0.0, atol=1e-6 / radius ** 2)
    np.testing.assert_allclose(c.mean[inner], 1 / (2 * radius), rtol=0.01)
    np.testing.assert_allclose(c.k_max[inner], 1 / radius, rtol=0.01)
    np.testing.assert_allclose(c.k_min[inner], 0.0, atol=1e-6 / radius)


def test_inward_normals_flip_mean_but_not_gaussian():
    pts, tris = sphere(40.0, 3)
    out = vertex_curvature(pts, tris)
    inv = vertex_curvature(pts, tris[:, ::-1])
    np.testing.assert_allclose(inv.gaussian, out.gaussian, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(inv.mean, -out.mean, rtol=1e-9)


def test_kept_triangles_need_all_three_vertices_below():
    values = np.array([0.0, 0.0, 1.0, 0.0])
    tris = np.array([[0, 1, 3], [0, 1, 2]])
    np.testing.assert_array_equal(kept_triangles(values, tris, threshold=0.5), [True, False])


def test_inputs_are_not_mutated():
    pts, tris = sphere(30.0, 2)
    p0, t0 = pts.copy(), tris.copy()
    vertex_curvature(pts, tris)
    np.testing.assert_array_equal(pts, p0)
    np.testing.assert_array_equal(tris, t0)
