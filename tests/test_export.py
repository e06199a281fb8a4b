"""ONNX export: contract metadata, a single self-contained file, PyTorch ↔ onnxruntime parity."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
ort = pytest.importorskip("onnxruntime")

import incusreg  # noqa: E402
from incusreg.atlas import coordmap_id  # noqa: E402
from incusreg.export import contract_metadata, export_onnx, read_metadata  # noqa: E402
from incusreg.nets import NetConfig, build_net  # noqa: E402


@pytest.mark.parametrize(
    "kind,cfg,wh",
    [
        ("coordmap", NetConfig(kind="coordmap", arch="unet", base=8, levels=2, out_channels=3, input_norm=True), (64, 64)),
        ("locator", NetConfig(kind="locator", arch="unet", base=4, levels=3, out_channels=1), (96, 56)),
    ],
)
def test_export_parity_and_metadata(tmp_path, kind, cfg, wh):
    torch.manual_seed(0)
    net = build_net(cfg).eval()
    md = contract_metadata(kind, wh, (0.5, 0.4, 0.3), (0.25, 0.2, 0.2), ["5997", "6088"],
                           crop_scale=1.5 if kind == "coordmap" else None,
                           coordmap_id="0123456789abcdef" if kind == "coordmap" else None)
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
    assert got["incusreg.output_layout"] == ("mask,mu,nu" if kind == "coordmap" else "mask")
    if kind == "coordmap":
        assert got["incusreg.crop_scale"] == "1.5" and got["incusreg.coordmap_id"] == "0123456789abcdef"
    # batch axis is dynamic, opset >= 17
    import onnx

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


def test_coordmap_id_is_fnv1a_of_the_contract_bytes():
    F = np.array([[0, 1, 2], [0, 2, 3]])
    region = np.array([2, 0, 1])
    h = coordmap_id(F, 0, 2, region)
    assert len(h) == 16 and int(h, 16) >= 0
    assert coordmap_id(F, 0, 2, np.array([0, 1, 2])) == h  # the region is hashed sorted
    assert coordmap_id(F, 2, 0, region) != h
    assert coordmap_id(F[::-1], 0, 2, region) != h
    # FNV-1a 64 of the empty input is its offset basis; of b"a" the published test vector
    import incusreg.atlas as atlas

    assert atlas.fnv1a64(b"") == 0xCBF29CE484222325 and atlas.fnv1a64(b"a") == 0xAF63DC4C8601EC8C
    if not hasattr(incusreg, "coordmap_id"):
        pytest.skip("the Rust incusreg.coordmap_id binding is not built in this extension")
    assert incusreg.coordmap_id(F, 0, 2, region) == h
