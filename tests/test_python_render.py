"""The Python rasterizer: incusreg.render / incusreg.render_scene."""

from __future__ import annotations

import threading

import numpy as np
import pytest

import incusreg

K = np.array([[50000.0, 0.0, 960.0], [0.0, 50000.0, 540.0], [0.0, 0.0, 1.0]])
SIZE = (1920, 1080)


def uv_sphere(radius: float, n: int = 24, seed: int = 0):
    """A closed UV sphere with randomly flipped winding (as the shared meshes have)."""
    th = np.linspace(0, np.pi, n + 1)[1:-1]
    ph = np.linspace(0, 2 * np.pi, 2 * n, endpoint=False)
    t, p = np.meshgrid(th, ph, indexing="ij")
    V = np.concatenate(
        [[[0, 0, radius]],
         np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3) * radius,
         [[0, 0, -radius]]]
    )
    m, top, bottom = 2 * n, 0, len(V) - 1
    F = []
    for j in range(m):
        F.append([top, 1 + j, 1 + (j + 1) % m])
        F.append([bottom, 1 + (n - 2) * m + (j + 1) % m, 1 + (n - 2) * m + j])
    for i in range(n - 2):
        for j in range(m):
            a, b = 1 + i * m + j, 1 + i * m + (j + 1) % m
            F += [[a, a + m, b], [b, a + m, b + m]]
    F = np.array(F)
    flip = np.random.default_rng(seed).random(len(F)) < 0.5
    F[flip] = F[flip][:, [0, 2, 1]]
    return V, F


def rotation(a: float, b: float, c: float) -> np.ndarray:
    ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    rz = np.array([[cc, -sc, 0], [sc, cc, 0], [0, 0, 1]])
    return rz @ ry @ rx


def test_affine_attributes_back_project_to_the_depth():
    V, F = uv_sphere(4.0)
    R, t = rotation(0.3, -0.6, 1.2), np.array([0.5, -0.3, 950.0])
    out = incusreg.render(V, F, K, R, t, SIZE, attributes=V)
    mask = out["mask"]
    assert mask.dtype == bool and mask.shape == (1080, 1920) and mask.sum() > 10_000
    assert out["attributes"].shape == (1080, 1920, 3) and out["attributes"].dtype == np.float32
    v, u = np.nonzero(mask)
    d = out["depth"][v, u].astype(np.float64)
    back = np.stack([(u + 0.5 - 960) / 50000 * d, (v + 0.5 - 540) / 50000 * d, d], -1)
    cam = out["attributes"][v, u].astype(np.float64) @ R.T + t
    assert np.abs(cam - back).max() < 1.5e-4  # mm, at 950 mm with float32 outputs
    b = out["barycentric"][v, u]
    assert np.allclose(b.sum(-1), 1, atol=1e-5) and b.min() > -1e-4
    assert (out["face_id"][~mask] == -1).all() and (out["face_id"][mask] >= 0).all()
    assert (out["depth"][~mask] == 0).all()
    assert np.isnan(out["attributes"][~mask]).all()


def test_roi_is_a_crop_of_the_full_image_and_float32_attributes_work():
    V, F = uv_sphere(3.0)
    R, t = rotation(0.1, 0.2, 0.3), np.array([0.0, 0.0, 500.0])
    full = incusreg.render(V, F, K, R, t, SIZE, attributes=V[:, 0].astype(np.float32))
    crop = incusreg.render(V, F, K, R, t, SIZE, attributes=V[:, 0].astype(np.float32), roi=(930, 500, 64, 64))
    assert crop["mask"].shape == (64, 64) and crop["roi"] == (930, 500, 64, 64)
    np.testing.assert_array_equal(crop["mask"], full["mask"][500:564, 930:994])
    np.testing.assert_array_equal(crop["face_id"], full["face_id"][500:564, 930:994])
    np.testing.assert_array_equal(crop["depth"], full["depth"][500:564, 930:994])
    np.testing.assert_array_equal(crop["attributes"], full["attributes"][500:564, 930:994])


def test_render_scene_zbuffers_across_meshes():
    V, F = uv_sphere(2.0)
    eye = np.eye(3)
    out = incusreg.render_scene(
        [(V, F, eye, [0.0, 0.0, 505.0], np.ones(len(V))), (V, F, eye, [0.5, 0.0, 500.0], None)], K, SIZE
    )
    assert out["mesh_id"][540, 968] == 1 and out["mesh_id"][540, 800] == 0
    assert out["mesh_id"][0, 0] == -1
    # The attributes of mesh 0 show where it is visible, NaN over mesh 1 (which has none).
    assert out["attributes"][540, 800, 0] == 1.0 and np.isnan(out["attributes"][540, 968, 0])


def test_mesh_behind_the_camera_is_empty_not_an_error():
    V, F = uv_sphere(2.0)
    out = incusreg.render(V, F, K, np.eye(3), [0.0, 0.0, -400.0], SIZE)
    assert not out["mask"].any()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(attributes=np.zeros(5)), "attribute values"),
        (dict(roi=(0, 0, 0, 10)), "empty"),
        (dict(roi=(1900, 0, 64, 64)), "not inside"),
        (dict(size=(0, 1080)), "positive"),
        (dict(t=[0.0, np.nan, 400.0]), "non-finite"),
        (dict(R=np.full((3, 3), np.inf)), "non-finite"),
        (dict(R=np.ones((3, 3))), "rotation"),
        (dict(K=np.ones((3, 3))), "^K: .*no skew"),
        (dict(K=np.full((3, 3), np.nan)), "^K: .*non-finite"),
    ],
)
def test_bad_input_raises_value_error(kwargs, message):
    V, F = uv_sphere(1.0, n=6)
    args = dict(V=V, F=F, K=K, R=np.eye(3), t=[0.0, 0.0, 400.0], size=SIZE)
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        incusreg.render(args["V"], args["F"], args["K"], args["R"], args["t"], args["size"],
                        attributes=args.get("attributes"), roi=args.get("roi"))


def test_renders_run_concurrently_from_threads():
    # The GIL is released while rasterizing: threads rendering at once give the same results.
    V, F = uv_sphere(3.0)
    ref = incusreg.render(V, F, K, np.eye(3), [0.0, 0.0, 450.0], SIZE, roi=(900, 480, 128, 128))
    results = []

    def work():
        for _ in range(20):
            results.append(incusreg.render(V, F, K, np.eye(3), [0.0, 0.0, 450.0], SIZE, roi=(900, 480, 128, 128)))

    threads = [threading.Thread(target=work) for _ in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert len(results) == 40
    assert all((r["face_id"] == ref["face_id"]).all() for r in results)


def test_shared_case_hand_mask_is_inside_the_rendered_ossicles(shared_data):
    from PIL import Image

    from_obj = _read_obj(shared_data / "cases" / "6088" / "ossicles.obj")
    T = np.loadtxt(shared_data / "cases" / "6088" / "gt_cam_T_obj.txt")
    out = incusreg.render(*from_obj, K, T[:3, :3], T[:3, 3], SIZE)
    hand = np.array(Image.open(shared_data / "cases" / "6088" / "hand_mask.png").convert("L")) > 127
    assert out["mask"][hand].mean() >= 0.99


def _read_obj(path):
    V, F = [], []
    for line in open(path):
        if line.startswith("v "):
            V.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            F.append([int(x.split("/")[0]) - 1 for x in line.split()[1:4]])
    return np.array(V), np.array(F)


def test_a_render_too_large_to_hold_is_refused_before_any_buffer():
    """Pixels × attribute channels past the limit is a ValueError, not an allocation that aborts the
    interpreter (a 4000² render of 1000 channels asked for 64 GB)."""
    V, F = uv_sphere(1.0, n=6)
    Kbig = np.array([[1000.0, 0, 2000], [0, 1000.0, 2000], [0, 0, 1]])
    with pytest.raises(ValueError, match="with 1000 attribute channels would hold 16000000000 values"):
        incusreg.render(V, F, Kbig, np.eye(3), [0.0, 0.0, 400.0], (4000, 4000), attributes=np.zeros((len(V), 1000)))
    r = incusreg.render(V, F, Kbig, np.eye(3), [0.0, 0.0, 400.0], (4000, 4000), attributes=np.zeros((len(V), 1000)),
                        roi=(1900, 1900, 200, 200))
    assert r["attributes"].shape == (200, 200, 1000)


def test_render_scene_keeps_the_error_type_of_a_mesh_argument():
    V, F = uv_sphere(1.0, n=6)
    with pytest.raises(TypeError, match=r"^meshes\[0\]: V must hold numbers"):
        incusreg.render_scene([(V.astype(complex), F, np.eye(3), [0.0, 0.0, 400.0], None)], K, SIZE)
