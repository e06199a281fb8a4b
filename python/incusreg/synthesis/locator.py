"""Training samples of the locator: random similarity transforms (rotation, scale, flip, shift) of
the training frames, downscaled by area averaging first (as at inference) and then warped, with the
appearance randomisation of ``synthesis.appearance``. Optionally (``p_paste``) the incus of a
training frame is cut out with its mask and pasted, rotated and rescaled, into another place of a
training frame (copy-paste augmentation, Ghiasi et al. CVPR 2021): with two or three frames the
network otherwise sees only two or three incus/background pairings and learns the pairing instead of
the bone."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np

from incusreg.synthesis.appearance import randomise_appearance
from incusreg.synthesis.ground_truth import PreparedCase

# An area-averaged (downscaled, warped) pixel of the visible incus's mask counts as incus above this
# share of its area: the locator's label, and the truth its scores compare with.
LABEL_THRESHOLD = 0.35


@dataclass
class LocatorConfig:
    width: int = 256
    height: int = 144
    max_scale: float = 1.6
    min_scale: float = 0.6
    seed: int = 0
    p_paste: float = 0.0  # chance of pasting an extra incus (copy-paste augmentation)
    p_black: float = 0.0  # chance that the sample's area beyond the frame is black instead of reflected

    def to_dict(self) -> dict:
        return asdict(self)


def _small(pc: PreparedCase, W2: int, H2: int):
    small = cv2.resize(pc.case.frame, (W2, H2), interpolation=cv2.INTER_AREA).astype(np.float32) / 255
    msk = cv2.resize(pc.gt_visible.astype(np.float32), (W2, H2), interpolation=cv2.INTER_AREA)
    return small, msk


def _similarity(rng, cfg: LocatorConfig, cx: float, cy: float, k: float, W: int, H: int, margin: float = 0.1):
    """A random rotation/scale/flip moving (cx, cy) to a random point of the W×H output."""
    sc = np.exp(rng.uniform(np.log(cfg.min_scale), np.log(cfg.max_scale))) * k
    ang = rng.uniform(-np.pi, np.pi)
    tx, ty = rng.uniform(margin * W, (1 - margin) * W), rng.uniform(margin * H, (1 - margin) * H)
    c, s = np.cos(ang) * sc, np.sin(ang) * sc
    A = np.array([[c, -s, tx - (c * cx - s * cy)], [s, c, ty - (s * cx + c * cy)]])
    if rng.random() < 0.5:  # horizontal flip about the output centre (left and right ears)
        A = (np.array([[-1, 0, W], [0, 1, 0]]) @ np.vstack([A, [0, 0, 1]]))
    return A


def _paste(img: np.ndarray, m: np.ndarray, src: PreparedCase, cfg: LocatorConfig, rng, W2: int, H2: int):
    """Paste the visible incus of ``src`` (with a feathered alpha from its mask, so no hard seam
    identifies the paste) at a random place, scale, rotation and flip of the W×H sample."""
    W, H = cfg.width, cfg.height
    small, msk = _small(src, W2, H2)
    ys, xs = np.nonzero(msk > 0)
    A = _similarity(rng, cfg, xs.mean(), ys.mean(), W / W2, W, H)
    alpha = cv2.GaussianBlur((msk > LABEL_THRESHOLD).astype(np.float32), (0, 0), 0.8)
    alpha = np.clip(cv2.dilate(alpha, np.ones((3, 3), np.uint8)), 0, 1)
    pimg = cv2.warpAffine(small, A, (W, H), flags=cv2.INTER_LINEAR, borderValue=0)
    pa = cv2.warpAffine(alpha, A, (W, H), flags=cv2.INTER_LINEAR, borderValue=0)[..., None]
    pm = cv2.warpAffine(msk, A, (W, H), flags=cv2.INTER_LINEAR, borderValue=0) > LABEL_THRESHOLD
    # a colour change of the pasted bone alone, so it cannot be matched to its source by colour
    pimg = pimg * rng.uniform(0.85, 1.15, 3).astype(np.float32)
    img = img * (1 - pa) + pimg * pa
    # whatever the pasted bone covers is no longer visible incus of the host
    m = (m & ~(pa[..., 0] > 0.5)) | pm
    return img, m


def locator_sample(pc: PreparedCase, cfg: LocatorConfig, rng, prepared: list[PreparedCase] | None = None):
    W, H = cfg.width, cfg.height
    # area-downscale to 2× the network input, then warp: close to the inference path's averaging
    W2, H2 = 2 * W, 2 * H
    small, msk = _small(pc, W2, H2)
    ys, xs = np.nonzero(msk > 0)
    # keep the incus inside the output, anywhere
    A = _similarity(rng, cfg, xs.mean(), ys.mean(), W / W2, W, H)
    # beyond the frame the image is reflected; so is the label, or a mirrored copy of the incus
    # would be taught as background. With p_black it is black instead, as in a microscope's
    # vignette or a frame warped by a camera rotation (the re-views of `incusreg eval`); the draw is
    # skipped at p_black = 0 so that older recipes reproduce.
    black = cfg.p_black > 0 and rng.random() < cfg.p_black
    border = cv2.BORDER_CONSTANT if black else cv2.BORDER_REFLECT
    img = cv2.warpAffine(small, A, (W, H), flags=cv2.INTER_LINEAR, borderMode=border, borderValue=0)
    m = cv2.warpAffine(msk, A, (W, H), flags=cv2.INTER_LINEAR, borderMode=border, borderValue=0) > LABEL_THRESHOLD
    if cfg.p_paste > 0 and prepared and rng.random() < cfg.p_paste:
        img, m = _paste(img, m, prepared[rng.integers(len(prepared))], cfg, rng, W2, H2)
    img = randomise_appearance(img, rng, m, "strong")
    return (img * 255 + 0.5).astype(np.uint8), m


def generate_locator(prepared: list[PreparedCase], cfg: LocatorConfig, n: int, start: int = 0):
    imgs = np.zeros((n, cfg.height, cfg.width, 3), np.uint8)
    tgts = np.zeros((n, 1, cfg.height, cfg.width), np.float16)
    for k in range(n):
        rng = np.random.default_rng([cfg.seed, 1_000_003, start + k])
        pc = prepared[rng.integers(len(prepared))]
        imgs[k], tgts[k, 0] = locator_sample(pc, cfg, rng, prepared)
    return imgs, tgts
