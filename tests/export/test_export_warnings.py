"""ONNX export does not show the tracer's warnings about the EfficientNet encoder's SAME padding (frozen
H, W are what the model contract wants); the exported graph still matches PyTorch."""

from __future__ import annotations

import warnings

import pytest

torch = pytest.importorskip("torch")

from incusreg.export.to_onnx import export_onnx  # noqa: E402
from incusreg.training.nets import NetConfig, build_net  # noqa: E402


def test_export_of_the_effnet_locator_shows_no_tracer_warning(tmp_path, one_torch_thread):
    net = build_net(NetConfig(kind="locator", arch="effnet", base=8, levels=3, out_channels=1))
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        diff = export_onnx(net, tmp_path / "l.onnx", (64, 48), {})
    assert not [w for w in seen if issubclass(w.category, torch.jit.TracerWarning)]
    assert diff < 1e-4
