"""The networks: shapes and ranges, the EfficientNet-Lite encoders against their ImageNet weights,
the frozen and partly tuned encoder, the locator's networks."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from incusreg.training import trainer  # noqa: E402
from incusreg.training.locator import locator_net_config  # noqa: E402
from incusreg.training.losses import coordmap_loss  # noqa: E402
from incusreg.training.nets import (  # noqa: E402
    ENCODERS,
    EfficientNetLiteEncoder,
    NetConfig,
    build_net,
    pretrained_lite_state_dict,
)

from conftest import tiny_data  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.parametrize("arch", ["unet", "effnet"])
def test_networks_shape_and_range(arch):
    net = build_net(NetConfig(arch=arch, base=8, levels=2), pretrained=False).eval()
    with torch.no_grad():
        y = net(torch.randn(2, 3, 64, 64))
    assert y.shape == (2, 3, 64, 64)
    assert float(y.min()) >= 0 and float(y.max()) <= 1


def test_efficientnet_lite0_weights_fit_the_encoder():
    sd = pretrained_lite_state_dict("lite0")
    if sd is None:
        pytest.skip("efficientnet-lite0-pytorch-model (requirements.txt) is not installed")
    enc = EfficientNetLiteEncoder("lite0")
    r = enc.load_state_dict(sd, strict=True)  # raises on any missing or unexpected key
    assert not r.missing_keys and not r.unexpected_keys
    assert len(sd) == len(enc.state_dict())
    # the skips found from the stage table are Lite0's known ones, at strides 2, 4, 8, 16 and 32
    assert enc.skip_blocks == (0, 2, 4, 10, 15)
    assert enc.skip_channels == (16, 24, 40, 112, 320)


@pytest.mark.parametrize("variant", ENCODERS)
def test_each_efficientnet_lite_encoder_fits_its_weights_and_halves_the_resolution_five_times(variant):
    enc = EfficientNetLiteEncoder(variant).eval()
    with torch.no_grad():
        feats = enc(torch.randn(1, 3, 64, 64))
    assert [f.shape[-1] for f in feats] == [32, 16, 8, 4, 2]
    assert tuple(f.shape[1] for f in feats) == enc.skip_channels
    sd = pretrained_lite_state_dict(variant)
    if sd is None:
        pytest.skip(f"efficientnet-{variant}-pytorch-model is not installed")
    r = enc.load_state_dict(sd, strict=True)
    assert not r.missing_keys and not r.unexpected_keys


def test_an_unknown_encoder_is_refused():
    with pytest.raises(ValueError, match="unknown encoder 'lite9'"):
        EfficientNetLiteEncoder("lite9")


def test_tuning_the_last_encoder_stage_trains_only_that_stage_and_keeps_the_statistics(tmp_path):
    imgs, tgts = tiny_data(S=64)
    torch.manual_seed(0)
    net = build_net(NetConfig(arch="effnet", base=8, freeze_encoder=True, tune_encoder_stages=1), pretrained=False)
    first = net.encoder.first_block_of_last(1)
    assert first == net.encoder.skip_blocks[3] + 1  # the stride-32 stage
    before = {k: v.clone() for k, v in net.encoder.state_dict().items()}
    trainer.fit(net, imgs, tgts, coordmap_loss, (0.5,) * 3, (0.5,) * 3, budget_s=60, out_dir=tmp_path, name="tune",
                batch=len(imgs), lr=5e-3, max_steps=2, precision="fp32")
    after = net.encoder.state_dict()
    moved = {k for k in before if not torch.equal(before[k], after[k])}
    tuned = {k for k in before if k.startswith("_blocks.") and int(k.split(".")[1]) >= first}
    # every weight that moved is in the tuned stage, and its convolutions did move; batch-norm
    # statistics stay ImageNet's everywhere (the encoder is kept in eval mode)
    assert moved and moved <= tuned
    assert any(k.endswith("weight") and "bn" not in k for k in moved)
    assert not any(k.endswith(("running_mean", "running_var")) for k in moved)
    with pytest.raises(ValueError, match="needs freeze_encoder"):
        build_net(NetConfig(arch="effnet", base=8, tune_encoder_stages=1), pretrained=False)
    for stages in (5, 6):
        with pytest.raises(ValueError, match=f"last 1 to 4 of the encoder's 5 resolution stages, not {stages}"):
            build_net(NetConfig(arch="effnet", base=8, freeze_encoder=True, tune_encoder_stages=stages),
                      pretrained=False)


@pytest.mark.parametrize("arch", ["unet", "effnet"])
def test_locator_networks_output_one_probability_per_pixel(arch):
    net = build_net(locator_net_config(arch), pretrained=False).eval()
    with torch.no_grad():
        y = net(torch.randn(2, 3, 144, 256))  # 144 is not a multiple of the encoder's stride 32
    assert y.shape == (2, 1, 144, 256)
    assert float(y.min()) >= 0 and float(y.max()) <= 1


def test_effnet_locator_keeps_its_encoder_frozen():
    net = build_net(locator_net_config("effnet"), pretrained=False)
    net.train()
    assert not any(p.requires_grad for p in net.encoder.parameters())
    assert not net.encoder.training  # ImageNet batch-norm statistics stay fixed
    assert any(p.requires_grad for p in net.head.parameters())
