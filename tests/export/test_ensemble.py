"""`python -m incusreg.ensemble`: the mean of several networks of one contract as one ONNX model."""

from __future__ import annotations

import copy
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")
ort = pytest.importorskip("onnxruntime")

from incusreg.export.ensemble import EnsembleError, ensemble_model, write_ensemble  # noqa: E402
from incusreg.export.metadata import contract_metadata  # noqa: E402
from incusreg.export.reader import read_metadata  # noqa: E402
from incusreg.export.to_onnx import export_onnx  # noqa: E402
from incusreg.training.nets import NetConfig, build_net  # noqa: E402

CFG = NetConfig(kind="coordmap", arch="unet", base=8, levels=2, out_channels=3)


def _members(tmp_path, cases=("5997", "6088")):
    """Three exported coordmap nets that share every weight but their last layer's (as members with
    one frozen encoder do)."""
    torch.manual_seed(0)
    base = build_net(CFG).eval()
    last = [n for n, _ in base.named_parameters()][-2:]
    paths, nets = [], []
    for k in range(3):
        net = copy.deepcopy(base)
        with torch.no_grad():
            for name, p in net.named_parameters():
                if name in last:
                    p.add_(0.3 * k * torch.randn(p.shape, generator=torch.Generator().manual_seed(k)))
        md = contract_metadata("coordmap", (64, 64), (0.5, 0.5, 0.5), (0.5, 0.5, 0.5), list(cases),
                               crop_scale=1.5, coordmap_id="0123456789abcdef")
        path = tmp_path / f"m{k}.onnx"
        export_onnx(net, path, (64, 64), md)
        paths.append(path)
        nets.append(net)
    return paths, nets


def test_the_ensemble_is_the_mean_of_its_members_and_stores_shared_weights_once(tmp_path):
    paths, nets = _members(tmp_path)
    out = tmp_path / "ens.onnx"
    diff = write_ensemble(paths, out)
    assert diff <= 1e-5
    x = np.random.default_rng(1).normal(size=(2, 3, 64, 64)).astype(np.float32)
    got = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"]).run(["output"], {"image": x})[0]
    with torch.no_grad():
        ref = np.mean([n(torch.from_numpy(x)).numpy() for n in nets], axis=0)
    assert np.abs(got - ref).max() <= 1e-4
    # The members differ (else the test would not tell a mean from a copy).
    with torch.no_grad():
        assert np.abs(nets[0](torch.from_numpy(x)).numpy() - ref).max() > 1e-3
    # Shared weights once: far smaller than three members.
    one = paths[0].stat().st_size
    assert out.stat().st_size < 1.5 * one
    md = read_metadata(out)
    assert md["incusreg.ensemble_members"] == "3"
    assert md["incusreg.coordmap_id"] == "0123456789abcdef" and md["incusreg.training_cases"] == "5997,6088"


def test_members_of_different_contracts_are_refused_naming_the_file(tmp_path):
    paths, _ = _members(tmp_path)
    other_dir = tmp_path / "other"
    other_dir.mkdir()
    other, _ = _members(other_dir, cases=("5997", "6742"))
    with pytest.raises(EnsembleError, match=r"other/m0\.onnx: incusreg\.training_cases"):
        ensemble_model([paths[0], other[0]])
    with pytest.raises(EnsembleError, match="at least two"):
        ensemble_model([paths[0]])
    r = subprocess.run([sys.executable, "-m", "incusreg.ensemble", str(tmp_path / "e.onnx"), str(paths[0]),
                        str(tmp_path / "missing.onnx")], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [f"incusreg.ensemble: error: {tmp_path / 'missing.onnx'}: no such model"]


def _amodal_member(tmp_path, cases=("5997", "6088")):
    """A coordmap net with the amodal plane (layout mask,mu,nu,amodal)."""
    torch.manual_seed(5)
    net = build_net(NetConfig(kind="coordmap", arch="unet", base=8, levels=2, out_channels=4)).eval()
    md = contract_metadata("coordmap", (64, 64), (0.5, 0.5, 0.5), (0.5, 0.5, 0.5), list(cases),
                           crop_scale=1.5, coordmap_id="0123456789abcdef", amodal=True)
    path = tmp_path / "amodal.onnx"
    export_onnx(net, path, (64, 64), md)
    return path, net


def test_an_amodal_model_adds_its_fourth_channel_to_the_members_mean(tmp_path):
    paths, nets = _members(tmp_path)
    amodal, anet = _amodal_member(tmp_path)
    out = tmp_path / "ens.onnx"
    assert write_ensemble(paths[:2], out, amodal=[amodal]) <= 1e-5
    x = np.random.default_rng(4).normal(size=(2, 3, 64, 64)).astype(np.float32)
    got = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"]).run(["output"], {"image": x})[0]
    with torch.no_grad():
        visible = np.mean([n(torch.from_numpy(x)).numpy() for n in nets[:2]], axis=0)
        plane = anet(torch.from_numpy(x)).numpy()[:, 3:4]
    assert got.shape == (2, 4, 64, 64)
    assert np.abs(got[:, :3] - visible).max() <= 1e-4 and np.abs(got[:, 3:] - plane).max() <= 1e-4
    md = read_metadata(out)
    assert md["incusreg.output_layout"] == "mask,mu,nu,amodal"
    assert md["incusreg.ensemble_members"] == "2" and md["incusreg.amodal_members"] == "1"
    # The amodal decoders are switched off by the optional input the metadata names: the same three
    # channels and a zero plane, for a caller that does not compare renders with the silhouette.
    assert md["incusreg.amodal_input"] == "amodal"
    sess = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    off = sess.run(["output"], {"image": x, "amodal": np.array(False)})[0]
    assert np.array_equal(off[:, :3], got[:, :3]) and not off[:, 3:].any()
    assert np.array_equal(sess.run(["output"], {"image": x, "amodal": np.array(True)})[0], got)
    # Refused: a model without the plane as the amodal one, or one of other training cases.
    with pytest.raises(EnsembleError, match=r"m2\.onnx: output layout 'mask,mu,nu'"):
        ensemble_model(paths[:2], [paths[2]])
    other_dir = tmp_path / "other"
    other_dir.mkdir()
    other, _ = _amodal_member(other_dir, cases=("5997", "6742"))
    with pytest.raises(EnsembleError, match=r"other/amodal\.onnx: incusreg\.training_cases"):
        ensemble_model(paths[:2], [other])
