"""Smooth real hair shells (no strand grooves) still get guides that cover the scalp, bound
to the head as authored (an open, cropped mesh), and on long hair that hangs off the head the
guides run down it to its ends.

Uses the real meshes in ../shared/data (skipped when absent).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from usdhair.curves import resample
from usdhair.pipeline import process
from usdhair.usd.reader import read_shot
from usdhair.usd.writer import read_guides

from .test_interop import check_binding
from .test_samples import gen

SHELLS = ["makehuman_short02", "valid_white_f1"]


@pytest.fixture(scope="module")
def shell(request, shared_data, tmp_path_factory):
    """One pipeline run per shell, shared by the tests (indirect parametrization)."""
    path = gen.write_real(shared_data, tmp_path_factory.mktemp(request.param), request.param)
    res = process(path)
    return request.param, read_shot(path), res


@pytest.mark.parametrize("shell", SHELLS, indirect=True)
def test_real_shell_is_covered(shell):
    _, shot, res = shell
    guides = res.result.guides
    tri = shot.head.triangles[shot.head.face_mask_to_triangles(shot.scalp_faces)]
    p = shot.head.points[tri]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    d, _ = cKDTree(guides.roots).query(p.mean(axis=1))
    # makehuman_short02 has few grooves, and its traced guides follow the field of those few:
    # small changes of the groove trace move this share between 0.883 and 0.909 (measured);
    # valid_white_f1: 0.878 (0.881 with the sculpt's triangle normals: two traces of 969 fewer;
    # 0.755 when the traces down its long hair ended below the crown)
    assert area[d <= 10.0].sum() / area.sum() >= 0.87
    body = np.concatenate([c[1:] for c in guides.curves])
    assert res.result.sdf.distance(body).min() >= 0.0
    assert guides.get("rootOnScalp").mean() >= 0.98


@pytest.mark.parametrize("shell", SHELLS, indirect=True)
def test_real_shell_binds_to_the_head_as_authored(shell):
    _, shot, res = shell
    guides = res.result.guides
    # the cropped head is open: its distance field closes the holes with triangles of its own,
    # but every guide binds to a face of the head as authored
    assert res.result.summary["headsdf"]["holes_closed"] > 0
    skin, uv = guides.get("skinprim"), guides.get("skinprimuv")
    assert np.all(skin >= 0) and np.all(skin < shot.head.face_count)
    dist = check_binding(guides.roots, shot.head, skin, uv, tol=0.05)
    on = guides.get("rootOnScalp") == 1
    assert np.all(dist[on] <= res.result.params.scalp.attach_distance + 1e-6)
    # the bound faces are scalp faces for the roots on the scalp, nearly all of them
    assert shot.scalp_faces[skin[on]].mean() >= 0.95
    # ... and the layer says the same
    layer = read_guides(res.output)
    np.testing.assert_array_equal(layer["dcc_primvars"]["skinprim"], skin)
    np.testing.assert_allclose(layer["dcc_primvars"]["skinprimuv"], uv, atol=1e-6)


@pytest.mark.parametrize("shell", ["valid_white_f1"], indirect=True)
def test_long_real_hair_is_guided_down_to_its_ends(shell):
    """valid_white_f1's wig hangs 260 mm below its scalp, down the back past the cropped neck,
    and shows no grooves there (its ten groove guides lie on the crown). The traced guides run
    down it: the lowest guide point is within 15 mm of the wig's lowest point (a trace stops
    ``HANG_END``, 10 mm, above where the sculpt ends below it), and most of the
    wig below the scalp is within 10 mm of a guide (75 %; 23 % when the traces ended within a
    hand's width of the scalp, where they turned away from the head, in a field that carried
    the crown's grooves round the head)."""
    _, shot, res = shell
    guides = res.result.guides
    tri = shot.head.triangles[shot.head.face_mask_to_triangles(shot.scalp_faces)]
    scalp_low = shot.head.points[tri].reshape(-1, 3)[:, 1].min()
    hair = shot.hair.points
    assert hair[:, 1].min() < scalp_low - 250.0
    pts = np.concatenate([resample(c, 1.0) for c in guides.curves])
    assert pts[:, 1].min() <= hair[:, 1].min() + 15.0
    hanging = hair[hair[:, 1] < scalp_low]
    d, _ = cKDTree(pts).query(hanging)
    assert np.mean(d <= 10.0) >= 0.65
