"""The training loop: a few steps lower the loss of either network; the autocast choice."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from incusreg.training import trainer  # noqa: E402
from incusreg.training.locator import locator_net_config  # noqa: E402
from incusreg.training.losses import coordmap_loss, mask_loss  # noqa: E402
from incusreg.training.nets import NetConfig, build_net  # noqa: E402

from conftest import tiny_data  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_two_training_steps_lower_the_loss(tmp_path):
    imgs, tgts = tiny_data()
    torch.manual_seed(0)
    net = build_net(NetConfig(arch="unet", base=8, levels=2))
    mean, std = (0.5,) * 3, (0.25,) * 3
    x = (torch.from_numpy(imgs).permute(0, 3, 1, 2).float() / 255 - 0.5) / 0.25
    y = torch.from_numpy(tgts).float()
    net.train()
    with torch.no_grad():
        before = float(coordmap_loss(net(x), y)["loss"])
    res = trainer.fit(net, imgs, tgts, coordmap_loss, mean, std, budget_s=60, out_dir=tmp_path, name="tiny",
                      batch=len(imgs), lr=5e-3, max_steps=2, precision="fp32", meta={"note": "test"})
    net.train()
    with torch.no_grad():
        after = float(coordmap_loss(net(x), y)["loss"])
    assert res.steps == 2
    assert after < before
    log = json.loads((tmp_path / "tiny_log.json").read_text())
    assert [r["step"] for r in log["log"]] == [1, 2] and {"bce", "mse", "ssim", "loss"} <= set(log["log"][0])
    ck = torch.load(tmp_path / "checkpoints" / "tiny.pt", weights_only=False)
    assert ck["step"] == 2 and ck["meta"] == {"note": "test"}


def test_bf16_autocast_selection():
    cpu = torch.device("cpu")
    assert trainer.autocast_dtype(cpu, "fp32") is None
    assert trainer.autocast_dtype(cpu, "bf16") is torch.bfloat16
    assert trainer.autocast_dtype(cpu, "auto") is (torch.bfloat16 if trainer.cpu_has_bf16() else None)


def test_two_training_steps_lower_the_locator_loss(tmp_path):
    rng = np.random.default_rng(0)
    n, H, W = 4, 36, 64
    imgs = rng.integers(0, 60, (n, H, W, 3)).astype(np.uint8)
    tgts = np.zeros((n, 1, H, W), np.float16)
    jj, ii = np.mgrid[0:H, 0:W]
    for k in range(n):
        m = (ii - rng.uniform(15, 50)) ** 2 + (jj - rng.uniform(10, 26)) ** 2 < 36
        imgs[k][m] = 220
        tgts[k, 0] = m
    torch.manual_seed(0)
    net = build_net(locator_net_config("effnet"), pretrained=False)
    mean, std = (0.5,) * 3, (0.5,) * 3
    x = (torch.from_numpy(imgs).permute(0, 3, 1, 2).float() / 255 - 0.5) / 0.5
    y = torch.from_numpy(tgts).float()
    net.train()
    with torch.no_grad():
        before = float(mask_loss(net(x), y)["loss"])
    res = trainer.fit(net, imgs, tgts, mask_loss, mean, std, budget_s=60, out_dir=tmp_path, name="loc",
                      batch=n, lr=5e-3, max_steps=2, precision="fp32")
    net.train()
    with torch.no_grad():
        after = float(mask_loss(net(x), y)["loss"])
    assert res.steps == 2
    assert after < before
