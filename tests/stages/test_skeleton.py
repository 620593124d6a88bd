"""§3.2 skeleton strategy: contraction to an axis, bones after joint removal, auto choice."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import Delaunay

from usdhair.curves import length
from usdhair.params import GroupsParams, GuidesParams
from usdhair.stages.groups import strand_groups
from usdhair.stages.guides import generate_guides, shortest_path_guides
from usdhair.stages.skeleton import contract, skeleton_bones, skeleton_guides, thicken

from .test_groups import plane


def tube(radius=5.0, height=100.0, nt=24, nz=80):
    th = np.linspace(0, 2 * np.pi, nt, endpoint=False)
    z = np.linspace(0, height, nz)
    T, Z = np.meshgrid(th, z, indexing="ij")
    pts = np.stack([radius * np.cos(T), radius * np.sin(T), Z], -1).reshape(-1, 3)
    g = np.arange(nt * nz).reshape(nt, nz)
    a, b = g[:, :-1], np.roll(g, -1, 0)[:, :-1]
    c, d = np.roll(g, -1, 0)[:, 1:], g[:, 1:]
    return pts, np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])


ARMS = [np.array([0.0, 1.0]), np.array([np.cos(np.radians(-30)), np.sin(np.radians(-30))]),
        np.array([np.cos(np.radians(210)), np.sin(np.radians(210))])]


def y_strip(width=3.0, arm=55.0):
    xs, ys = np.meshgrid(np.arange(-60, 60.01, 0.5), np.arange(-60, 60.01, 0.5))
    p2 = np.stack([xs.ravel(), ys.ravel()], 1)

    def on(p):
        hit = np.zeros(len(p), dtype=bool)
        for d in ARMS:
            t, perp = p @ d, np.abs(p @ np.array([-d[1], d[0]]))
            hit |= (t >= 0) & (t <= arm) & (perp <= width)
        return hit
    q = p2[on(p2)]
    tri = Delaunay(q).simplices
    tri = tri[on(q[tri].mean(axis=1))]
    return np.column_stack([q, np.zeros(len(q))]), tri


def test_contraction_of_a_cylinder_gives_its_axis():
    pts, tris = tube()
    shell, shell_tris = thicken(pts, tris, half_thickness=1.0)
    c = contract(shell, shell_tris)
    assert np.linalg.norm(c[:, :2], axis=1).max() < 0.5 * 5.0      # within half the radius
    assert c[:, 2].min() < 5.0 and c[:, 2].max() > 95.0             # its whole length
    bones = skeleton_bones(c, cluster_size=2.0)
    assert len(bones) == 1
    axis = bones[0][-1] - bones[0][0]
    assert abs(axis[2]) / np.linalg.norm(axis) > 0.99


def test_y_shape_gives_three_bones_after_joint_removal():
    pts, tris = y_strip()
    shell, shell_tris = thicken(pts, tris, half_thickness=1.0)
    bones = [b for b in skeleton_bones(contract(shell, shell_tris), cluster_size=3.0) if length(b) >= 15.0]
    assert len(bones) == 3
    hit = set()
    for b in bones:
        centre = b[:, :2].mean(axis=0)
        cos = [centre @ a / np.linalg.norm(centre) for a in ARMS]
        k = int(np.argmax(cos))
        assert cos[k] > np.cos(np.radians(30)), cos  # the bone lies along that arm
        hit.add(k)
    assert hit == {0, 1, 2}  # one bone per arm
    # (contraction pulls the two lower arms towards each other near the junction: their bones
    # run up to ~11 mm off the arms' centre lines; the upright arm's within 2 mm)


def test_thicken_makes_a_closed_shell():
    import trimesh

    pts, tris = plane(6.0, 40.0)
    shell, shell_tris = thicken(pts, tris, half_thickness=1.0)
    m = trimesh.Trimesh(shell, shell_tris, process=False)
    assert m.is_watertight and m.is_winding_consistent
    assert abs(m.volume) == pytest.approx(6.0 * 40.0 * 2.0, rel=0.02)


def test_skeleton_strategy_follows_a_strip_and_auto_keeps_the_larger():
    p, t = plane(6.0, 120.0)
    groups = strand_groups(p, t, np.ones(len(t), dtype=bool), GroupsParams())
    (g,) = skeleton_guides(p, t, groups, GuidesParams(strategy="skeleton"))
    dense = g.spline.evaluate(np.linspace(0, 1, 200))
    assert g.strategy == "skeleton" and g.group == 0
    assert np.abs(dense[:, 0] - 3.0).max() < 1.0 and length(dense) > 0.8 * 120
    rec = generate_guides(p, t, groups, GuidesParams(strategy="skeleton"))
    assert rec.kind.tolist() == ["skeleton"] and rec.get("group").tolist() == [0]
    np.testing.assert_allclose(rec.curves[0], g.dense())
    # auto: the strategy with more guides, on a tie the longer ones (the paper's rule)
    auto = generate_guides(p, t, groups, GuidesParams(strategy="auto"))
    results = {"shortest": shortest_path_guides(p, t, groups, GuidesParams(strategy="auto")), "skeleton": [g]}
    score = {k: (len(v), sum(c.spline.length_estimate() for c in v)) for k, v in results.items()}
    best = max(score, key=score.get)
    assert len(auto) == score[best][0] and set(auto.kind.tolist()) == {best}
