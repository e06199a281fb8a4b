"""Crop geometry of the model contract (docs/model_contract.md), shared by training and inference.

From a box (x, y, w, h) in full-frame pixels the crop is the square of side s = crop_scale·max(w, h)
centred on the box centre; crop pixel (i, j) samples the frame at (x0 + (i + ½)·s/S, y0 + (j + ½)·s/S)
by bilinear interpolation of pixel centres (frame pixel (c, r) is centred at (c + ½, r + ½)); pixels
outside the frame count as 0, so samples beyond the frame are black. Rendering a crop directly uses the
crop camera K' = diag(S/s, S/s, 1)·[[1, 0, −x0], [0, 1, −y0], [0, 0, 1]]·K, whose pixel centres are
exactly those sampling points. The locator's input is the whole frame downscaled by area averaging
(``downscale``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

# The crop side over the larger side of the incus's box: the shipped models' ``incusreg.crop_scale``
# and the training default (``SynthConfig.crop_scale``, ``train --crop-scale``).
CROP_SCALE = 1.5
# ``crop_mode="paper"``: the paper's fixed window, 64 px in its 192×108 downscaled frame = 640 px at
# 1920×1080.
PAPER_WINDOW_PX = 640.0


@dataclass(frozen=True)
class CropWindow:
    """A square window of side ``s`` with top-left corner (x0, y0), continuous frame coordinates."""

    x0: float
    y0: float
    s: float

    @staticmethod
    def from_bbox(bbox: tuple[float, float, float, float], crop_scale: float) -> "CropWindow":
        x, y, w, h = bbox
        s = crop_scale * max(w, h)
        if not s > 0:
            raise ValueError(f"empty box {bbox}: cannot place a crop")
        cx, cy = x + w / 2, y + h / 2
        return CropWindow(cx - s / 2, cy - s / 2, s)

    def pixel_to_frame(self, i: np.ndarray, j: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
        """Frame coordinates of crop pixel centres (i = column, j = row, integers or fractional)."""
        step = self.s / size
        return self.x0 + (np.asarray(i) + 0.5) * step, self.y0 + (np.asarray(j) + 0.5) * step

    def frame_to_pixel(self, u: np.ndarray, v: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of pixel_to_frame: continuous crop coordinates whose integer part is the pixel."""
        step = self.s / size
        return (np.asarray(u) - self.x0) / step, (np.asarray(v) - self.y0) / step

    def camera(self, K: np.ndarray, size: int) -> np.ndarray:
        """The intrinsics whose pixel (i, j) centre is this crop's pixel (i, j) centre."""
        k = size / self.s
        A = np.array([[k, 0.0, -k * self.x0], [0.0, k, -k * self.y0], [0.0, 0.0, 1.0]])
        return A @ np.asarray(K, dtype=np.float64)


def bbox_of_mask(mask: np.ndarray) -> tuple[float, float, float, float] | None:
    """(x, y, w, h) in pixel-edge coordinates of the pixels set in ``mask``, None when empty."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return None
    return float(cols[0]), float(rows[0]), float(cols[-1] + 1 - cols[0]), float(rows[-1] + 1 - rows[0])


def sample_bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``img`` (H×W or H×W×C) at continuous frame coordinates (u, v), pixel centres
    at +½, pixels outside the image counting as 0. Returns float64, shape u.shape (+ (C,))."""
    img = np.asarray(img)
    H, W = img.shape[:2]
    x = np.asarray(u, dtype=np.float64) - 0.5
    y = np.asarray(v, dtype=np.float64) - 0.5
    x0 = np.floor(x).astype(np.int64)
    y0 = np.floor(y).astype(np.int64)
    fx = x - x0
    fy = y - y0
    out = np.zeros(x.shape + img.shape[2:], dtype=np.float64)
    for dy, wy in ((0, 1.0 - fy), (1, fy)):
        for dx, wx in ((0, 1.0 - fx), (1, fx)):
            xi = x0 + dx
            yi = y0 + dy
            ok = (xi >= 0) & (xi < W) & (yi >= 0) & (yi < H)
            w = np.where(ok, wx * wy, 0.0)
            vals = img[np.clip(yi, 0, H - 1), np.clip(xi, 0, W - 1)].astype(np.float64)
            if vals.ndim > w.ndim:
                w = w[..., None]
            out += w * vals
    return out


def crop_image(frame: np.ndarray, win: CropWindow, size: int) -> np.ndarray:
    """The contract's crop of ``frame`` (H×W×C or H×W), float64, size×size(×C)."""
    j, i = np.mgrid[0:size, 0:size]
    u, v = win.pixel_to_frame(i, j, size)
    return sample_bilinear(frame, u, v)


def sample_affine(img: np.ndarray, A: np.ndarray, size: int) -> np.ndarray:
    """Bilinear samples at A·(i + ½, j + ½, 1) for every output pixel (i, j): a general affine crop
    (rotation, flip, scale) used by augmentation. A is 2×3, output pixel centre → frame coordinates."""
    j, i = np.mgrid[0:size, 0:size].astype(np.float64)
    pc = np.stack([i + 0.5, j + 0.5, np.ones_like(i)], axis=-1)
    uv = pc @ np.asarray(A, dtype=np.float64).T
    return sample_bilinear(img, uv[..., 0], uv[..., 1])


def downscale(frame: np.ndarray, wh) -> np.ndarray:
    """The contract's locator input: the whole frame resized to W×H by area averaging."""
    return cv2.resize(frame, (int(wh[0]), int(wh[1])), interpolation=cv2.INTER_AREA)
