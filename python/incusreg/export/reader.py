"""Reading an exported model back: its contract metadata, and the network run through ONNX Runtime
on uint8 images with the contract's normalisation (the network-level figures of the evaluation)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort


def read_metadata(path: Path) -> dict[str, str]:
    """The model's ``metadata_props`` (the contract's ``incusreg.*`` keys) as a dict."""
    m = onnx.load(str(path), load_external_data=False)
    return {p.key: p.value for p in m.metadata_props}


class OnnxModel:
    """An exported network in an ONNX Runtime session; called on (N, H, W, 3) uint8 images, it returns
    the network's (N, C, H, W) output (probabilities, (μ, ν))."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.md = read_metadata(path)
        so = ort.SessionOptions()
        so.intra_op_num_threads = 2
        so.log_severity_level = 3  # not the amodal switch's "cannot constant-fold" warning
        self.sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        self.wh = tuple(int(x) for x in self.md["incusreg.input_size"].split(","))
        self.mean = np.array([float(x) for x in self.md["incusreg.normalize_mean"].split(",")], np.float32)
        self.std = np.array([float(x) for x in self.md["incusreg.normalize_std"].split(",")], np.float32)

    def __call__(self, imgs_u8: np.ndarray) -> np.ndarray:
        x = (imgs_u8.astype(np.float32) / 255 - self.mean) / self.std
        return self.sess.run(["output"], {"image": np.ascontiguousarray(x.transpose(0, 3, 1, 2))})[0]
