"""ONNX export: contract metadata, a single self-contained file, PyTorch ↔ onnxruntime parity, the
viewing prior of the training cases."""

from __future__ import annotations

import numpy as np
import onnx
import pytest

torch = pytest.importorskip("torch")
ort = pytest.importorskip("onnxruntime")

import incusreg  # noqa: E402
from incusreg.data.cases import load_case  # noqa: E402
from incusreg.export.__main__ import main as export_main  # noqa: E402
from incusreg.export.metadata import contract_metadata, prior_metadata  # noqa: E402
from incusreg.export.reader import read_metadata  # noqa: E402
from incusreg.export.to_onnx import export_onnx  # noqa: E402
from incusreg.training.nets import NetConfig, build_net  # noqa: E402


@pytest.mark.parametrize(
    "kind,cfg,wh",
    [
        ("coordmap", NetConfig(kind="coordmap", arch="unet", base=8, levels=2, out_channels=3, input_norm=True),
         (64, 64)),
        ("coordmap", NetConfig(kind="coordmap", arch="unet", base=8, levels=2, out_channels=4), (64, 64)),
        ("locator", NetConfig(kind="locator", arch="unet", base=4, levels=3, out_channels=1), (96, 56)),
    ],
)
def test_export_parity_and_metadata(tmp_path, kind, cfg, wh):
    torch.manual_seed(0)
    net = build_net(cfg).eval()
    md = contract_metadata(kind, wh, (0.5, 0.4, 0.3), (0.25, 0.2, 0.2), ["5997", "6088"],
                           crop_scale=1.5 if kind == "coordmap" else None,
                           coordmap_id="0123456789abcdef" if kind == "coordmap" else None,
                           amodal=cfg.out_channels == 4)
    path = tmp_path / f"{kind}.onnx"
    diff = export_onnx(net, path, wh, md)
    assert diff <= 1e-4
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # one file, no external data
    got = read_metadata(path)
    assert got["incusreg.kind"] == kind
    assert got["incusreg.input_size"] == f"{wh[0]},{wh[1]}"
    assert got["incusreg.normalize_mean"] == "0.5,0.4,0.3"
    assert got["incusreg.training_cases"] == "5997,6088"
    assert got["incusreg.version"] == incusreg.__version__
    layout = {1: "mask", 3: "mask,mu,nu", 4: "mask,mu,nu,amodal"}[cfg.out_channels]
    assert got["incusreg.output_layout"] == layout
    if kind == "coordmap":
        assert got["incusreg.crop_scale"] == "1.5" and got["incusreg.coordmap_id"] == "0123456789abcdef"
    # batch axis is dynamic, opset >= 17
    m = onnx.load(str(path))
    assert max(o.version for o in m.opset_import if o.domain in ("", "ai.onnx")) >= 17
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    x = np.random.default_rng(0).normal(size=(3, 3, wh[1], wh[0])).astype(np.float32)
    out = sess.run(["output"], {"image": x})[0]
    assert out.shape == (3, cfg.out_channels, wh[1], wh[0])
    with torch.no_grad():
        assert np.abs(net(torch.from_numpy(x)).numpy() - out).max() <= 1e-4


def test_coordmap_metadata_requires_the_map_identity():
    with pytest.raises(ValueError):
        contract_metadata("coordmap", (64, 64), (0.5,) * 3, (0.25,) * 3, ["a"])


def _rot(axis: int, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    i, j = [k for k in range(3) if k != axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def test_viewing_prior_binding_mirrors_left_ears_and_pools_the_spread():
    base = _rot(1, 80) @ _rot(0, -20)
    rots = [_rot(0, 10) @ base, _rot(0, -10) @ base]
    mean, spread = incusreg.viewing_prior(rots, ["right", "right"])
    axis = lambda R: R.T @ np.array([0, 0, 1.0])  # noqa: E731
    assert np.allclose(axis(mean), axis(base), atol=1e-9)
    # σ² = (n σ̂² + 2 · 20²) / (n + 2) with σ̂ = 10°, n = 2.
    assert abs(spread - np.sqrt((2 * 100 + 2 * 400) / 4)) < 1e-6
    S = np.diag([-1.0, 1, 1])
    mean_l, spread_l = incusreg.viewing_prior([S @ R @ S for R in rots], ["left", "left"])
    assert np.allclose(mean_l, mean, atol=1e-9) and abs(spread_l - spread) < 1e-9
    with pytest.raises(ValueError, match="sides"):
        incusreg.viewing_prior(rots, ["right"])
    with pytest.raises(ValueError, match="expected"):
        incusreg.viewing_prior(rots, ["right", "up"])
    with pytest.raises(ValueError, match="not a rotation"):
        incusreg.viewing_prior([2 * np.eye(3)], ["right"])


def test_mesh_side_is_the_sign_of_the_enclosed_volume():
    V, F = incusreg.ossicles_phantom()
    side = incusreg.mesh_side(V, F)
    assert side in ("right", "left")
    flipped = np.asarray(F)[:, ::-1]
    assert incusreg.mesh_side(V, flipped) == ({"right": "left", "left": "right"}[side])
    assert incusreg.mesh_side(np.zeros((3, 3)), np.array([[0, 1, 2]])) is None
    with pytest.raises(ValueError, match="refers to vertex"):
        incusreg.mesh_side(V, np.array([[0, 1, len(V)]]))


def test_prior_metadata_of_the_shared_cases(shared_data):

    cases = [load_case(shared_data / "cases" / c, with_occluders=False) for c in ("5997", "6742")]
    md = prior_metadata(cases)
    R = np.array([float(x) for x in md["incusreg.prior_rotation"].split(",")]).reshape(3, 3)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0
    # 5997 and 6742 (mirrored) look along axes 7.6° apart: σ̂ = 3.8°, pooled with 2 × 20°.
    assert abs(float(md["incusreg.prior_spread_deg"]) - np.sqrt((2 * 3.8**2 + 800) / 4)) < 0.1


def test_export_refuses_a_prior_from_cases_the_checkpoint_did_not_train_on(tmp_path, shared_data):

    cfg = NetConfig(kind="coordmap", arch="unet", base=4, levels=2, out_channels=3)
    net = build_net(cfg)
    md = contract_metadata("coordmap", (64, 64), (0.5,) * 3, (0.25,) * 3, ["5997", "6742"], crop_scale=1.5,
                           coordmap_id="0123456789abcdef")
    ckpt = tmp_path / "c.pt"
    meta = {"net": cfg.to_dict(), "input_wh": [64, 64], "onnx_metadata": md}
    torch.save({"state_dict": net.state_dict(), "meta": meta}, ckpt)
    cases = shared_data / "cases"
    assert export_main([str(ckpt), str(tmp_path / "bad.onnx"), "--prior-cases", str(cases / "5997"),
                        str(cases / "6088")]) == 2
    assert not (tmp_path / "bad.onnx").exists()
    assert export_main([str(ckpt), str(tmp_path / "ok.onnx"), "--prior-cases", str(cases / "6742"),
                        str(cases / "5997")]) == 0
    got = read_metadata(tmp_path / "ok.onnx")
    assert "incusreg.prior_rotation" in got and float(got["incusreg.prior_spread_deg"]) > 10
