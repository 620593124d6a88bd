"""The bundled samples: the generator reproduces them, their truth is consistent, and stages
built from the real meshes in ../shared/data read correctly."""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from usdhair.curves import resample
from usdhair.usd.reader import read_shot

from .conftest import SAMPLES


def _generator():
    spec = importlib.util.spec_from_file_location("usdhair_samples_generate", SAMPLES / "generate.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


gen = _generator()
SHOTS = ["tiny_groove.usda", "short_groove.usdc", "long_groove.usdc"]


def _mesh_arrays(path, prim_path):
    stage = Usd.Stage.Open(str(path))
    m = UsdGeom.Mesh(stage.GetPrimAtPath(prim_path))
    return (np.asarray(m.GetPointsAttr().Get()), np.asarray(m.GetFaceVertexCountsAttr().Get()),
            np.asarray(m.GetFaceVertexIndicesAttr().Get()))


def test_generator_reproduces_the_checked_in_samples(tmp_path):
    assert gen.main(["synthetic", "--out", str(tmp_path)]) == 0
    for name in SHOTS:
        for prim in ("/Character/HairSculpt", "/Character/Head") if "long" not in name else (
                "/World/Rig/LongHair_geo", "/World/Rig/Head_geo"):
            new, old = _mesh_arrays(tmp_path / name, prim), _mesh_arrays(SAMPLES / name, prim)
            np.testing.assert_array_equal(new[1], old[1])
            np.testing.assert_array_equal(new[2], old[2])
            np.testing.assert_allclose(new[0], old[0], atol=1e-5)
        t_new, _ = gen.load_truth(tmp_path / (name.split(".")[0] + ".truth.npz"))
        t_old, _ = gen.load_truth(SAMPLES / (name.split(".")[0] + ".truth.npz"))
        assert len(t_new) == len(t_old)
        for a, b in zip(t_new, t_old):
            np.testing.assert_allclose(a, b, atol=1e-9)


@pytest.mark.parametrize("name", SHOTS)
def test_samples_read_with_their_conventions(name):
    shot = read_shot(SAMPLES / name)
    truth, meta = gen.load_truth(SAMPLES / (name.split(".")[0] + ".truth.npz"))
    assert shot.up_axis == meta["up"]
    assert len(truth) == 2 * meta["grooves_per_side"]
    # Every truth point lies on the hair's outer shell (within float32 and rounding error) ...
    from scipy.spatial import cKDTree
    pts = np.concatenate(truth)
    d, _ = cKDTree(shot.hair.points).query(pts)
    assert np.percentile(d, 99) < 1.0
    # ... above the scalp, and runs downwards from its root (falling hair).
    up = -shot.gravity
    for c in truth:
        assert c[0] @ up > c[-1] @ up
    head_centre = shot.head.points.mean(axis=0)
    r = np.linalg.norm(pts - head_centre, axis=1)
    assert r.min() > 90.0
    if "long" in name:
        # the long style falls below the head
        assert (pts @ up).min() < (shot.head.points @ up).min() - 30.0
        assert shot.parting_influence == 120.0 and shot.parting_source == "GeomSubset parting"
    else:
        assert shot.parting_source == "primvar usdhair:parting (vertex)"


def test_truth_spacing_is_one_millimetre():
    truth, _ = gen.load_truth(SAMPLES / "short_groove.truth.npz")
    for c in truth:
        seg = np.linalg.norm(np.diff(c, axis=0), axis=1)
        assert np.allclose(seg, 1.0, atol=0.05)
        np.testing.assert_allclose(resample(c, 1.0)[-1], c[-1])


def test_sample_hair_volumes_are_closed():
    import trimesh

    for style in (gen.TINY, gen.SHORT):
        hair = gen.build_hair(style)
        q = hair["quads"]
        m = trimesh.Trimesh(hair["points"], np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]), process=False)
        assert m.is_watertight and m.is_winding_consistent and m.volume > 0
        assert len(m.split(only_watertight=True)) == 2  # one closed half each side of the parting


@pytest.mark.parametrize("name", sorted(gen.REAL_PAIRS))
def test_real_mesh_stages(name, shared_data, tmp_path):
    path = gen.write_real(shared_data, tmp_path, name)
    shot = read_shot(path)
    head_rel, hair_rel, mpu = gen.REAL_PAIRS[name]
    verts, faces = gen.read_obj(shared_data / hair_rel)
    assert shot.hair.vertex_count == len(verts) and shot.hair.face_count == len(faces)
    assert len(shot.hair.triangles) == sum(len(f) - 2 for f in faces)
    size = np.ptp(shot.head.points, axis=0)
    assert 150 < size.max() < 400, size  # a real head, in mm
    assert shot.scalp_faces.any() and not shot.scalp_faces.all()
