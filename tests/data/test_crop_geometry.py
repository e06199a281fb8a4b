"""The contract's crop geometry, bilinear sampling and the exact in-plane augmentation as a virtual
camera (no bindings or data needed)."""

from __future__ import annotations

import numpy as np
import pytest

from incusreg.data.camera import microscope_K
from incusreg.data.crop import CropWindow, bbox_of_mask, crop_image, sample_bilinear
from incusreg.data.geometry import project, rodrigues, virtual_view

K = microscope_K()


def test_crop_camera_matches_the_crop_sampling_points():
    """A 3D point projected with the crop camera lands where the contract's crop samples it."""
    win = CropWindow.from_bbox((900.3, 500.7, 40.0, 25.0), 1.5)
    assert win.s == pytest.approx(60.0)
    assert (win.x0 + win.s / 2, win.y0 + win.s / 2) == pytest.approx((920.3, 513.2))
    S = 64
    X = np.array([[0.3, -0.2, 400.0], [-0.1, 0.05, 400.0]])
    uv, _ = project(K, np.eye(3), np.zeros(3), X)
    uvc, _ = project(win.camera(K, S), np.eye(3), np.zeros(3), X)
    ci, cj = win.frame_to_pixel(uv[:, 0], uv[:, 1], S)
    assert np.allclose(uvc, np.stack([ci, cj], 1), atol=1e-9)
    # pixel centre (i + ½) of the crop ↔ frame coordinate x0 + (i + ½)·s/S
    u, v = win.pixel_to_frame(np.array([0]), np.array([63]), S)
    assert u[0] == pytest.approx(win.x0 + 0.5 * win.s / S) and v[0] == pytest.approx(win.y0 + 63.5 * win.s / S)


def test_bilinear_sampling_convention():
    img = np.arange(12, dtype=np.float64).reshape(3, 4)
    # pixel centres reproduce the pixel values; halfway between two centres is their mean
    assert sample_bilinear(img, np.array([0.5, 3.5]), np.array([0.5, 2.5])) == pytest.approx([0.0, 11.0])
    assert sample_bilinear(img, np.array([1.0]), np.array([0.5]))[0] == pytest.approx(0.5)
    # outside the frame: black (neighbours outside count as 0)
    assert sample_bilinear(img, np.array([-2.0, 10.0]), np.array([1.0, 1.0])) == pytest.approx([0.0, 0.0])
    assert sample_bilinear(img, np.array([4.0]), np.array([0.5]))[0] == pytest.approx(3.0 / 2)
    # an identity crop (s = S, aligned to pixel edges) is the image itself
    frame = np.random.default_rng(0).integers(0, 255, (20, 30, 3))
    out = crop_image(frame, CropWindow(5.0, 3.0, 8.0), 8)
    assert np.array_equal(out, frame[3:11, 5:13].astype(np.float64))
    assert bbox_of_mask(np.pad(np.ones((2, 3), bool), ((4, 1), (5, 2)))) == (5.0, 4.0, 3.0, 2.0)


@pytest.mark.parametrize("mirror", [False, True])
def test_virtual_view_is_the_image_plane_similarity(mirror):
    """Rolling / mirroring the camera (3D) moves every projection by the 2D map H (image plane)."""
    rng = np.random.default_rng(1)

    R = rodrigues(rng.normal(size=3))
    t = np.array([2.0, -1.0, 500.0])
    X = rng.normal(size=(20, 3)) * 3
    Rv, tv, D, H = virtual_view(K, R, t, mirror, 0.7)
    assert np.linalg.det(Rv) == pytest.approx(1.0)
    uv, _ = project(K, R, t, X)
    uvv, _ = project(K, Rv, tv, X @ D)
    assert np.allclose(uv @ H[:2, :2].T + H[:2, 2], uvv, atol=1e-6)
