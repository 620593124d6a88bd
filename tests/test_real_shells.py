"""Smooth real hair shells (no strand grooves) still get guides that cover the scalp."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from usdhair.pipeline import process
from usdhair.usd.reader import read_shot

from .test_samples import gen


@pytest.mark.parametrize("name", ["makehuman_short02", "valid_white_f1"])
def test_real_shell_is_covered(name, shared_data, tmp_path):
    path = gen.write_real(shared_data, tmp_path, name)
    res = process(path)
    shot = read_shot(path)
    tri = shot.head.triangles[shot.head.face_mask_to_triangles(shot.scalp_faces)]
    p = shot.head.points[tri]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    d, _ = cKDTree(np.array([c[0] for c in res.result.curves])).query(p.mean(axis=1))
    assert area[d <= 10.0].sum() / area.sum() >= 0.9
    body = np.concatenate([c[1:] for c in res.result.curves])
    assert res.head.sdf.distance(body).min() >= 0.0
    assert res.result.primvars["rootOnScalp"].mean() >= 0.98
