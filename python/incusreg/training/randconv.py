"""Random convolutions of the training batch (Xu et al., "Robust and Generalizable Visual
Representation Learning via Random Convolutions", ICLR 2021): each chosen image passes
through a freshly drawn k×k convolution (3 → 3 channels, normal weights of variance 1 / (3k²)),
which keeps the shapes and scrambles colour and local texture, and is mixed with the original,
α x + (1 − α) conv(x), α ~ U(0, 1) (the paper's mixing variant).

Applied on the fly to every batch, not at synthesis: the synthesised set is a fixed 1,500 samples
seen some 37 times each in a 3,500-step run, so an appearance drawn per step gives every sample a
new one each time. Only the image changes; the mask and the map stay aligned because the
convolution does not move pixels (reflect padding, odd kernels)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

KERNEL_SIZES = (1, 3, 5)


def random_convolution(x: torch.Tensor, p: float, gen: torch.Generator) -> torch.Tensor:
    """``x``: B×3×H×W in [0, 1]. Each image, with probability ``p``, becomes the mix of itself and
    a random convolution of itself, the convolution's output rescaled to the input's mean and
    standard deviation over all three channels (so the image keeps its brightness range, and the
    colours may change), clipped to [0, 1]."""
    if p <= 0:
        return x
    B, C, H, W = x.shape
    dev = x.device
    pick = torch.rand(B, generator=gen) < p
    if not bool(pick.any()):
        return x
    k = KERNEL_SIZES[int(torch.randint(len(KERNEL_SIZES), (1,), generator=gen))]
    idx = torch.nonzero(pick).squeeze(1).to(dev)
    n = len(idx)
    xs = x[idx]
    w = torch.randn(n * C, C, k, k, generator=gen) / (C * k * k) ** 0.5
    src = xs.reshape(1, n * C, H, W)
    if k > 1:
        src = F.pad(src, (k // 2,) * 4, mode="reflect")
    y = F.conv2d(src, w.to(dev, x.dtype), groups=n).reshape(n, C, H, W)
    dims = (1, 2, 3)
    mean_x, std_x = xs.mean(dim=dims, keepdim=True), xs.std(dim=dims, keepdim=True)
    mean_y, std_y = y.mean(dim=dims, keepdim=True), y.std(dim=dims, keepdim=True)
    y = (y - mean_y) / (std_y + 1e-6) * std_x + mean_x
    alpha = torch.rand(n, 1, 1, 1, generator=gen).to(dev, x.dtype)
    out = x.clone()
    out[idx] = (alpha * xs + (1 - alpha) * y).clamp_(0, 1)
    return out
