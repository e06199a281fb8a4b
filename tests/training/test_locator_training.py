"""`python -m incusreg.locator`: options that reach training, members seeded apart and shipped as
their mean."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
ort = pytest.importorskip("onnxruntime")

from incusreg.locator import main  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_locator_input_norm_makes_it_blind_to_each_channel_s_gain_and_offset(shared_data, tmp_path):
    """--input-norm (as train's): the locator standardises each channel of its input in the graph,
    so a change of exposure or white balance (a gain and an offset per channel) does not move it."""
    ort = pytest.importorskip("onnxruntime")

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
