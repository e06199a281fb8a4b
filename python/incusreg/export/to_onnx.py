"""ONNX export of both networks (opset 18, one self-contained file) with the model contract's
metadata (``incusreg.export.metadata``), and a PyTorch ↔ onnxruntime parity check."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import torch

OPSET = 18


def export_onnx(net: torch.nn.Module, path: Path, input_wh, metadata: dict[str, str],
                check: bool = True) -> float | None:
    """Export ``net`` (eval mode, CPU, fp32) with a dynamic batch axis; write ``metadata`` into
    metadata_props; return the max |PyTorch − onnxruntime| on a random batch when ``check``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    net = net.to("cpu").float().eval()
    W, H = int(input_wh[0]), int(input_wh[1])
    x = torch.randn(2, 3, H, W, generator=torch.Generator().manual_seed(0))
    tmp = path.with_suffix(".tmp.onnx")
    with torch.no_grad():
        torch.onnx.export(
            net, (x,), str(tmp), input_names=["image"], output_names=["output"], opset_version=OPSET,
            dynamic_axes={"image": {0: "N"}, "output": {0: "N"}}, dynamo=False,
        )
    model = onnx.load(str(tmp), load_external_data=True)
    tmp.unlink()
    del model.metadata_props[:]
    for k, v in metadata.items():
        p = model.metadata_props.add()
        p.key, p.value = k, v
    model.producer_name = "incusreg"
    onnx.checker.check_model(model)
    onnx.save_model(model, str(path), save_as_external_data=False)
    if not check:
        return None
    return parity(net, path, x)


def parity(net: torch.nn.Module, path: Path, x: torch.Tensor) -> float:
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    with torch.no_grad():
        ref = net(x).numpy()
    got = sess.run(["output"], {"image": x.numpy()})[0]
    return float(np.abs(ref - got).max())
