"""The losses (BCE + masked MSE + SSIM, the amodal plane's BCE, the locator's BCE + Dice) and the random
convolutions of a batch."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from incusreg.training.losses import coordmap_loss, mask_loss, ssim_map  # noqa: E402
from incusreg.training.randconv import random_convolution  # noqa: E402


def test_ssim_is_one_for_equal_images_and_drops_with_noise():
    g = torch.Generator().manual_seed(0)
    a = torch.rand(2, 2, 32, 32, generator=g)
    assert torch.allclose(ssim_map(a, a), torch.ones_like(a), atol=1e-5)
    b = (a + 0.3 * torch.randn(a.shape, generator=g)).clamp(0, 1)
    assert ssim_map(a, b).mean() < 0.8


def test_coordmap_loss_ignores_mu_nu_outside_the_mask():
    t = torch.zeros(1, 3, 16, 16)
    t[:, 0, 4:12, 4:12] = 1
    t[:, 1:, 4:12, 4:12] = 0.3
    p = t.clone()
    p[:, 0] = t[:, 0] * 0.98 + 0.01
    base = coordmap_loss(p, t)
    p2 = p.clone()
    p2[:, 1:, :2, :2] = 0.9  # outside the visible region: must not change the map terms
    assert float(coordmap_loss(p2, t)["mse"]) == pytest.approx(float(base["mse"]))
    p3 = p.clone()
    p3[:, 1, 6, 6] = 0.9  # inside: must
    assert float(coordmap_loss(p3, t)["mse"]) > float(base["mse"])


def test_the_amodal_plane_adds_its_own_bce_and_leaves_the_other_terms():
    t = torch.zeros(1, 4, 16, 16)
    t[:, 0, 4:12, 4:12] = 1
    t[:, 1:3, 4:12, 4:12] = 0.3
    t[:, 3, 2:14, 4:12] = 1  # the amodal region: the visible one and what tissue hides
    p = t.clone().clamp(0.01, 0.99)
    good = coordmap_loss(p, t)
    three = coordmap_loss(p[:, :3], t[:, :3])
    assert "amodal" in good and "amodal" not in three
    for k in ("bce", "mse", "ssim"):
        assert float(good[k]) == pytest.approx(float(three[k]))
    assert float(good["loss"]) == pytest.approx(float(three["loss"]) + float(good["amodal"]))
    heavy = coordmap_loss(p, t, amodal_weight=3.0)
    assert float(heavy["loss"]) == pytest.approx(float(three["loss"]) + 3 * float(good["amodal"]))
    bad = p.clone()
    bad[:, 3] = p[:, 0]  # the visible silhouette in place of the amodal one
    assert float(coordmap_loss(bad, t)["amodal"]) > 10 * float(good["amodal"])


def test_locator_loss_rewards_overlap():
    t = torch.zeros(1, 1, 16, 16)
    t[..., 5:9, 5:9] = 1
    good = t * 0.9 + 0.05
    bad = torch.roll(good, 6, dims=3)
    assert float(mask_loss(good, t)["loss"]) < float(mask_loss(bad, t)["loss"])


def test_random_convolution_is_seeded_and_changes_only_the_chosen_images():
    x = torch.rand(16, 3, 32, 32, generator=torch.Generator().manual_seed(1))
    a = random_convolution(x, 0.5, torch.Generator().manual_seed(7))
    b = random_convolution(x, 0.5, torch.Generator().manual_seed(7))
    assert torch.equal(a, b)
    assert a.shape == x.shape and float(a.min()) >= 0 and float(a.max()) <= 1
    changed = (a - x).abs().amax(dim=(1, 2, 3)) > 1e-6
    assert 0 < int(changed.sum()) < 16
    assert torch.equal(a[~changed], x[~changed])
    assert torch.equal(random_convolution(x, 0.0, torch.Generator().manual_seed(7)), x)


def test_random_convolution_moves_no_pixel():
    # A bright square on black: whatever colours the convolution gives, it responds only within
    # its kernel's reach (2 pixels) of the square's edges, so the image keeps its shapes where the
    # mask and map (which the convolution never sees) say they are.
    x = torch.zeros(8, 3, 32, 32)
    x[:, :, 10:20, 12:22] = 1
    y = random_convolution(x, 1.0, torch.Generator().manual_seed(3))
    assert not torch.equal(y, x)
    for region in (y[:, :, :7, :], y[:, :, 23:, :], y[:, :, 13:17, 15:19]):
        assert float(region.std(dim=(2, 3)).max()) < 1e-5
    edge = y[:, :, 8:12, 10:24]
    assert float(edge.std(dim=(2, 3)).max()) > 1e-3
