"""The stage-1 locator: its networks, its training-sample synthesis and its scores (no shared data
needed: a synthetic frame stands in for a case)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("cv2")

from incusreg import trainer  # noqa: E402
from incusreg.locator import (  # noqa: E402
    LocatorConfig,
    generate_locator,
    locator_net_config,
    most_confident_component,
    score_locator,
)
from incusreg.losses import mask_loss  # noqa: E402
from incusreg.nets import build_net  # noqa: E402


@pytest.fixture(autouse=True)
def one_thread():
    """Tiny tensors: one thread avoids OpenMP spin-waiting against other jobs on a busy CPU."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _fake_case(name="fake", cx=700, cy=300, r=60):
    """A 1920×1080 frame of dim noise with a bright disc, the disc being the visible incus."""
    rng = np.random.default_rng(1)
    H, W = 1080, 1920
    frame = rng.integers(40, 90, (H, W, 3)).astype(np.uint8)
    jj, ii = np.mgrid[0:H, 0:W]
    disc = (ii - cx) ** 2 + (jj - cy) ** 2 < r * r
    frame[disc] = (230, 220, 200)
    hand = (ii - cx) ** 2 + (jj - cy) ** 2 < (r + 8) ** 2
    return SimpleNamespace(case=SimpleNamespace(name=name, frame=frame, hand_mask=hand), gt_visible=disc)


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


@pytest.mark.parametrize("p_paste", [0.0, 1.0])
def test_locator_samples_are_deterministic_and_aligned(p_paste):
    pcs = [_fake_case("a"), _fake_case("b", cx=1500, cy=800, r=90)]
    cfg = LocatorConfig(width=128, height=72, seed=3, p_paste=p_paste)
    i1, t1 = generate_locator(pcs, cfg, 6)
    i2, t2 = generate_locator(pcs, cfg, 6)
    assert np.array_equal(i1, i2) and np.array_equal(t1, t2)
    for img, t in zip(i1, t1):
        m = t[0] > 0.5
        assert m.any()
        # the label lies on the bright disc wherever the warp (and a paste) put it
        lum = img.astype(np.float32).mean(axis=-1)
        assert lum[m].mean() > lum[~m].mean() + 40
    if p_paste:
        import cv2

        # every sample holds a pasted incus: usually a second blob besides the host's own
        ncomp = [cv2.connectedComponents((t[0] > 0.5).astype(np.uint8))[0] - 1 for t in t1]
        assert max(ncomp) >= 2


def test_black_borders_replace_the_reflected_frame_beyond_its_edges():
    """p_black: a zoomed-out sample shows black (a vignette, a warped view) beyond the frame instead
    of its reflection, with the label still on the disc; p_black = 0 draws the samples it always did."""
    pcs = [_fake_case("a"), _fake_case("b", cx=1500, cy=800, r=90)]
    dark = {}
    for p_black in (0.0, 1.0):
        cfg = LocatorConfig(width=128, height=72, seed=3, p_black=p_black, min_scale=0.4, max_scale=0.4)
        imgs, tgts = generate_locator(pcs, cfg, 6)
        lum = imgs.astype(np.float32).mean(axis=-1)
        dark[p_black] = [(l < 20).mean() for l in lum]
        for l, t in zip(lum, tgts):
            m = t[0] > 0.5
            # the label lies on the bright disc, brighter than the rest of the frame
            assert m.any() and l[m].mean() > l[~m & (l >= 20)].mean() + 30
    # the frame covers a fifth of each sample's width: the rest is reflected or black
    assert max(dark[0.0]) < 0.01 and min(dark[1.0]) > 0.5, dark
    old = generate_locator(pcs, LocatorConfig(width=128, height=72, seed=3), 4)
    new = generate_locator(pcs, LocatorConfig(width=128, height=72, seed=3, p_black=0.0), 4)
    assert all(np.array_equal(a, b) for a, b in zip(old, new))


def test_score_of_a_perfect_and_an_empty_locator():
    import cv2

    pc = _fake_case()
    W, H = 256, 144
    gt = cv2.resize(pc.gt_visible.astype(np.float32), (W, H), interpolation=cv2.INTER_AREA)
    prob = (gt > 0.35).astype(np.float32)
    prob[5:8, 200:203] = 1  # a stray blob elsewhere, as sure, must not move the box (ties: the larger)
    s = score_locator(prob, pc)
    assert s["found"] and s["centre_in_hand_box"]
    assert s["centre_err_px"] < 8  # one W×H pixel is 7.5 frame pixels
    assert s["iou"] > 0.9
    prob[100:130, 20:50] = 0.6  # nor a larger lukewarm one (it only lowers the mask's IoU)
    lw = score_locator(prob, pc)
    assert lw["centre_err_px"] == s["centre_err_px"] and lw["iou"] < 0.5
    e = score_locator(np.zeros((H, W), np.float32), pc)
    assert not e["found"] and e["iou"] == 0.0
    far = np.zeros((H, W), np.float32)
    far[100:110, 200:210] = 1
    f = score_locator(far, pc)
    assert f["found"] and not f["centre_in_hand_box"] and f["centre_err_px"] > 500


def test_python_evaluation_crops_at_the_most_confident_blob():
    """incusreg.evaluate's locator figures place the crop as the Rust pipeline does: at the most
    confident blob's box, not at the box of everything above 0.5."""
    import cv2

    from incusreg.evaluate import evaluate_locator

    pc = _fake_case()
    W, H = 256, 144
    gt = cv2.resize(pc.gt_visible.astype(np.float32), (W, H), interpolation=cv2.INTER_AREA) > 0.35
    prob = np.where(gt, 0.95, 0.0).astype(np.float32)
    prob[100:130, 180:220] = 0.6  # a larger lukewarm blob far from the incus
    seen = {}

    def run_locator(imgs):
        return prob[None, None]

    def run_model(imgs):
        seen["crop"] = imgs.shape
        return np.zeros((imgs.shape[0], 3, 64, 64), np.float32)  # sees nothing: no pose

    locator = SimpleNamespace(wh=(W, H))
    model = SimpleNamespace(wh=(64, 64), md={"incusreg.crop_scale": "1.5"})
    pc.case.K = np.array([[50000.0, 0, 960], [0, 50000.0, 540], [0, 0, 1]])
    pc.case.V = np.zeros((4, 3))
    out = evaluate_locator(_Callable(locator, run_locator), _Callable(model, run_model), pc, None, None, False)
    assert out["locator_found"] and out["locator_centre_err_px"] < 8, out
    assert seen["crop"][0] == 1 and "pipeline_rot_deg" not in out


class _Callable:
    """A stand-in for incusreg.evaluate.OnnxModel: attributes of ``ns``, called through ``fn``."""

    def __init__(self, ns, fn):
        self.__dict__.update(vars(ns))
        self._fn = fn

    def __call__(self, imgs):
        return self._fn(imgs)


def test_locator_components_use_8_connectivity():
    m = np.zeros((10, 10), np.float32)
    m[1, 1] = m[2, 2] = m[3, 3] = 0.9  # diagonal chain: one 8-connected component of 3
    m[7, 7:9] = 0.9
    assert most_confident_component(m).sum() == 3


def test_most_confident_component_beats_a_larger_lukewarm_one():
    p = np.zeros((20, 20), np.float32)
    p[0:6, 0:6] = 0.6  # 36 pixels, lukewarm
    p[10:12, 10:13] = 0.95  # 6 pixels, sure
    p[15, 15] = 0.55  # a fringe pixel
    assert most_confident_component(p).sum() == 6 and most_confident_component(p)[10, 10]
    p[18, 18] = 0.99  # a sure speck, a 36th of the largest: too few pixels for its mean to count
    assert most_confident_component(p).sum() == 6
    p[10:12, 10:13] = 0.6  # equal means: the larger
    assert most_confident_component(p).sum() == 36
    assert not most_confident_component(np.zeros((4, 4), np.float32)).any()


def test_locator_input_norm_makes_it_blind_to_each_channel_s_gain_and_offset(shared_data, tmp_path):
    """--input-norm (as train's): the locator standardises each channel of its input in the graph,
    so a change of exposure or white balance (a gain and an offset per channel) does not move it."""
    ort = pytest.importorskip("onnxruntime")
    from incusreg.locator import main

    cases = [str(shared_data / "cases" / c) for c in ("6088", "6742")]
    out = tmp_path / "loc"
    assert main(["--cases", *cases, "--out", str(out), "--max-steps", "2", "--samples", "8", "--threads", "1",
                 "--input-norm"]) == 0
    s = json.loads((out / "locator_summary.json").read_text())
    assert s["config"]["net"]["input_norm"] is True
    x = np.random.default_rng(0).normal(size=(1, 3, 144, 256)).astype(np.float32)
    gain = np.array([1.5, 0.7, 1.2], np.float32)[None, :, None, None]
    offset = np.array([0.3, -0.2, 0.1], np.float32)[None, :, None, None]
    sess = ort.InferenceSession(str(out / "locator.onnx"))
    a = sess.run(None, {"image": x})[0]
    b = sess.run(None, {"image": x * gain + offset})[0]
    np.testing.assert_allclose(a, b, atol=1e-4)


def test_locator_members_are_seeded_apart_and_shipped_as_their_mean(shared_data, tmp_path):
    ort = pytest.importorskip("onnxruntime")
    from incusreg.locator import main

    cases = [str(shared_data / "cases" / c) for c in ("6088", "6742")]
    out = tmp_path / "loc"
    assert main(["--cases", *cases, "--out", str(out), "--members", "2", "--max-steps", "2", "--samples", "8",
                 "--threads", "1", "--p-black", "0.5"]) == 0
    s = json.loads((out / "locator_summary.json").read_text())
    assert s["seeds"] == [0, 1] and [m["steps"] for m in s["members"]] == s["steps"] == [2, 2]
    assert s["training_cases"] == ["6088", "6742"] and s["config"]["locator"]["p_black"] == 0.5
    x = np.random.default_rng(0).normal(size=(1, 3, 144, 256)).astype(np.float32)
    run = lambda p: ort.InferenceSession(str(p)).run(None, {"image": x})[0]  # noqa: E731
    a, b = run(out / "members" / "locator_0.onnx"), run(out / "members" / "locator_1.onnx")
    assert np.abs(a - b).max() > 1e-3  # two seeds, two networks
    # member k is the run `--seed k` would make on its own
    alone = tmp_path / "alone"
    assert main(["--cases", *cases, "--out", str(alone), "--max-steps", "2", "--samples", "8", "--threads", "1",
                 "--p-black", "0.5", "--seed", "1"]) == 0
    np.testing.assert_array_equal(run(alone / "locator.onnx"), b)
    joined = ort.InferenceSession(str(out / "locator.onnx"))
    assert joined.get_modelmeta().custom_metadata_map["incusreg.ensemble_members"] == "2"
    np.testing.assert_allclose(joined.run(None, {"image": x})[0], (a + b) / 2, atol=1e-5)
    with pytest.raises(SystemExit) as e:
        main(["--cases", *cases, "--out", str(out), "--members", "0"])
    assert e.value.code == 2


def test_locator_randconv_reaches_training_and_is_seeded(shared_data, tmp_path):
    """--randconv (as train's): the option changes what the locator learns, is recorded in its
    summary, and two runs with the same seed give the same network."""
    ort = pytest.importorskip("onnxruntime")
    from incusreg.locator import main

    cases = [str(shared_data / "cases" / c) for c in ("6088", "6742")]
    common = ["--cases", *cases, "--max-steps", "2", "--samples", "8", "--threads", "1"]
    x = np.random.default_rng(0).normal(size=(1, 3, 144, 256)).astype(np.float32)
    outs = {}
    for tag, extra in (("plain", []), ("rc", ["--randconv", "1"]), ("rc_again", ["--randconv", "1"])):
        out = tmp_path / tag
        assert main([*common, "--out", str(out), *extra]) == 0
        outs[tag] = ort.InferenceSession(str(out / "locator.onnx")).run(None, {"image": x})[0]
    s = json.loads((tmp_path / "rc" / "locator_summary.json").read_text())
    assert s["config"]["randconv"] == 1.0
    np.testing.assert_array_equal(outs["rc"], outs["rc_again"])
    assert np.abs(outs["rc"] - outs["plain"]).max() > 1e-4
