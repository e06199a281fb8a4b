"""Training losses of the paper: BCE on the visibility mask, and MSE + SSIM on (μ, ν) over the visible
region, weighted equally (Zhang et al., SPIE, Sec. 2.3)."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def gaussian_window(size: int = 7, sigma: float = 1.5, device=None) -> torch.Tensor:
    x = torch.arange(size, dtype=torch.float32, device=device) - (size - 1) / 2
    g = torch.exp(-(x**2) / (2 * sigma**2))
    g = g / g.sum()
    return (g[:, None] * g[None, :])[None, None]


def ssim_map(a: torch.Tensor, b: torch.Tensor, window: int = 7, sigma: float = 1.5) -> torch.Tensor:
    """Per-pixel SSIM (Wang et al. 2004, Eq. 13) of images with values in [0, 1], [N, C, H, W]; a
    Gaussian window (7×7 here, not 11×11, because the crops are only 64 px across). Zero padding
    keeps the output the input's size."""
    c = a.shape[1]
    w = gaussian_window(window, sigma, a.device).to(a.dtype).expand(c, 1, window, window)
    pad = window // 2

    def filt(x):
        return F.conv2d(x, w, padding=pad, groups=c)

    mu_a, mu_b = filt(a), filt(b)
    var_a = filt(a * a) - mu_a**2
    var_b = filt(b * b) - mu_b**2
    cov = filt(a * b) - mu_a * mu_b
    c1, c2 = 0.01**2, 0.03**2
    return ((2 * mu_a * mu_b + c1) * (2 * cov + c2)) / ((mu_a**2 + mu_b**2 + c1) * (var_a + var_b + c2))


def coordmap_loss(pred: torch.Tensor, target: torch.Tensor, weights=(1.0, 1.0, 1.0),
                  amodal_weight: float | None = None) -> dict[str, torch.Tensor]:
    """pred, target: [N, C, H, W], channel 0 the visibility, 1–2 (μ, ν), all in [0, 1]; with C = 4,
    channel 3 the amodal silhouette (the mapped region, hidden by tissue or not), a second BCE with the
    visibility's weight unless ``amodal_weight`` is given. The target's channels 1–2 are only
    meaningful where channel 0 is 1. Returns the total and its terms."""
    pred = pred.float()
    target = target.float()
    m = target[:, :1]
    bce = F.binary_cross_entropy(pred[:, :1].clamp(1e-6, 1 - 1e-6), m)
    denom = m.sum().clamp_min(1.0) * 2
    mse = (((pred[:, 1:3] - target[:, 1:3]) ** 2) * m).sum() / denom
    # SSIM of the masked maps (outside the visible region both are 0), averaged over visible pixels
    s = ssim_map(pred[:, 1:3] * m, target[:, 1:3] * m)
    ssim = 1.0 - (s * m).sum() / denom
    total = weights[0] * bce + weights[1] * mse + weights[2] * ssim
    out = {"bce": bce.detach(), "mse": mse.detach(), "ssim": ssim.detach()}
    if pred.shape[1] == 4:
        amodal = F.binary_cross_entropy(pred[:, 3:4].clamp(1e-6, 1 - 1e-6), target[:, 3:4])
        total = total + (weights[0] if amodal_weight is None else amodal_weight) * amodal
        out["amodal"] = amodal.detach()
    return {"loss": total, **out}


def mask_loss(pred: torch.Tensor, target: torch.Tensor, pos_weight: float = 10.0) -> dict[str, torch.Tensor]:
    """Locator: positive-weighted BCE + soft Dice (the visible incus is a few hundred of 37k pixels, so
    plain BCE is dominated by background and a short training run learns "nothing anywhere";
    Milletari et al. 2016, Eq. 1)."""
    pred = pred.float().clamp(1e-6, 1 - 1e-6)
    target = target.float()
    bce = F.binary_cross_entropy(pred, target, weight=1 + (pos_weight - 1) * target)
    inter = (pred * target).sum(dim=(1, 2, 3))
    dice = 1 - (2 * inter + 1) / (pred.sum(dim=(1, 2, 3)) + target.sum(dim=(1, 2, 3)) + 1)
    dice = dice.mean()
    return {"loss": bce + dice, "bce": bce.detach(), "dice": dice.detach()}
