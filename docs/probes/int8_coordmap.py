"""Probe (2026-12-22, not kept): int8 quantization of the shipped coordinate-map network.

    .venv/bin/python docs/probes/int8_coordmap.py OUT_DIR [--rounds 20]

Builds a static QDQ int8 model (per-channel int8 weights, uint8 activations, MinMax calibration on
90 crops of the three shared frames: 30 per case, the hand-mask crop and 29 jittered) with the
metadata of models/coordmap.onnx, so that `incusreg pose/eval --model OUT_DIR/qdq.onnx` take it; then
prints, on 60 held-out crops (another seed), the output's difference from fp32 on the pixels fp32
calls visible, and the paired latency at one ONNX Runtime thread (rounds of 50 runs each, models
alternating; the median of the per-round ratios and its IQR, because the machine is noisy).

Crops are cut as crates/infer/src/crop.rs cuts them (the box × 1.5, 64 × 64, (x/255 − 0.5)/0.5).
ONNX Runtime's symbolic shape inference (quant_pre_process's default) copies this model's `If`
then-branch over its else-branch, so the quantized model would always run the amodal decoders: it is
skipped here, and the amodal plane is checked to be zero. docs/experiments/latency.md has the result.
Needs ../shared/data/ossicles and the training extras (onnx, onnxruntime).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
from onnxruntime.quantization import CalibrationDataReader, CalibrationMethod, QuantFormat, QuantType, quantize_static
from onnxruntime.quantization.shape_inference import quant_pre_process
from PIL import Image

from incusreg.data.shared import data_root

REPO = Path(__file__).resolve().parents[2]
SOURCE = REPO / "models" / "coordmap.onnx"
CASES = ["5997", "6088", "6742"]
S, CROP_SCALE = 64, 1.5


def bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Pixel-centre bilinear sampling, zero outside the frame."""
    h, w = img.shape[:2]
    x, y = u - 0.5, v - 0.5
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = (x - x0).astype(np.float32), (y - y0).astype(np.float32)
    out = np.zeros(x.shape + img.shape[2:], np.float32)
    for dy, wy in ((0, 1 - fy), (1, fy)):
        for dx, wx in ((0, 1 - fx), (1, fx)):
            xi, yi = x0 + dx, y0 + dy
            inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
            out += np.where(inside, wx * wy, 0)[..., None] * img[np.clip(yi, 0, h - 1), np.clip(xi, 0, w - 1)]
    return out


def crops(per_case: int, seed: int) -> np.ndarray:
    """Per case the hand-mask crop, then crops jittered in scale (0.8–1.25), shift (±12 %) and, in 60 %
    of them, roll about the crop's centre."""
    rng = np.random.default_rng(seed)
    out = []
    for c in CASES:
        case = data_root() / "cases" / c
        frame = np.asarray(Image.open(case / "frame.png").convert("RGB"), np.float32)
        mask = np.asarray(Image.open(case / "hand_mask.png").convert("L")) > 127
        rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
        x, y, w, h = cols[0], rows[0], cols[-1] + 1 - cols[0], rows[-1] + 1 - rows[0]
        for k in range(per_case):
            scale, (dx, dy), angle = 1.0, (0.0, 0.0), 0.0
            if k:
                scale = float(np.exp(rng.uniform(np.log(0.8), np.log(1.25))))
                dx, dy = rng.uniform(-0.12, 0.12, 2)
                angle = float(rng.uniform(-np.pi, np.pi)) if rng.random() < 0.6 else 0.0
            side = CROP_SCALE * max(w, h) * scale
            cx, cy = x + w / 2 + dx * side, y + h / 2 + dy * side
            j, i = np.mgrid[0:S, 0:S].astype(np.float64)
            u, v = cx - side / 2 + (i + 0.5) * side / S, cy - side / 2 + (j + 0.5) * side / S
            ca, sa = np.cos(angle), np.sin(angle)
            u, v = cx + ca * (u - cx) - sa * (v - cy), cy + sa * (u - cx) + ca * (v - cy)
            out.append(((bilinear(frame, u, v) / 255 - 0.5) / 0.5).transpose(2, 0, 1))
    return np.stack(out).astype(np.float32)


class Reader(CalibrationDataReader):
    def __init__(self, x: np.ndarray):
        self.feeds = iter([{"image": x[i:i + 1], "amodal": np.array(False)} for i in range(len(x))])

    def get_next(self):
        return next(self.feeds, None)


def quantize(out: Path) -> Path:
    pre, qdq = out / "pre.onnx", out / "qdq.onnx"
    quant_pre_process(str(SOURCE), str(pre), skip_optimization=False, skip_symbolic_shape=True)
    quantize_static(str(pre), str(qdq), Reader(crops(30, 0)), quant_format=QuantFormat.QDQ, per_channel=True,
                    activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                    calibrate_method=CalibrationMethod.MinMax, extra_options={"ActivationSymmetric": False})
    model = onnx.load(str(qdq))
    del model.metadata_props[:]
    for p in onnx.load(str(SOURCE), load_external_data=False).metadata_props:
        model.metadata_props.add(key=p.key, value=p.value)
    onnx.save(model, str(qdq))
    return qdq


def session(path: Path) -> ort.InferenceSession:
    o = ort.SessionOptions()
    o.intra_op_num_threads, o.inter_op_num_threads, o.log_severity_level = 1, 1, 3
    return ort.InferenceSession(str(path), o, providers=["CPUExecutionProvider"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--rounds", type=int, default=20)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    qdq = quantize(args.out)
    fp32, int8 = session(SOURCE), session(qdq)
    held_out = crops(20, 12345)

    def run(s):
        return np.concatenate([s.run(None, {"image": held_out[i:i + 1], "amodal": np.array(False)})[0]
                               for i in range(len(held_out))])

    ref, out = run(fp32), run(int8)
    assert np.abs(out[:, 3]).max() == 0, "the quantized model runs the amodal decoders"
    ious, dmu, dnu = [], [], []
    for r, q in zip(ref, out):
        a, b = r[0] > 0.5, q[0] > 0.5
        ious.append((a & b).sum() / max((a | b).sum(), 1))
        dmu.append(np.abs(r[1] - q[1])[a])
        dnu.append(np.abs(r[2] - q[2])[a])
    dmu, dnu = np.concatenate(dmu), np.concatenate(dnu)
    print(f"{len(held_out)} held-out crops: mask IoU fp32 vs int8 median {np.median(ious):.3f} (min {min(ious):.3f}); "
          f"|Δμ| mean {dmu.mean():.4f} max {dmu.max():.3f}; |Δν| mean {dnu.mean():.4f} max {dnu.max():.3f}; "
          "the hand-mask crops' IoU " + " / ".join(f"{ious[k]:.3f}" for k in (0, 20, 40)))

    feeds = {"image": held_out[:1], "amodal": np.array(False)}
    blocks = {"fp32": [], "int8": []}
    for s in (fp32, int8):
        for _ in range(20):
            s.run(None, feeds)
    for r in range(args.rounds):
        for name, s in (("fp32", fp32), ("int8", int8))[:: 1 if r % 2 == 0 else -1]:
            times = []
            for _ in range(50):
                t = time.perf_counter()
                s.run(None, feeds)
                times.append(time.perf_counter() - t)
            blocks[name].append(1e3 * np.median(times))
    ratio = np.array(blocks["fp32"]) / np.array(blocks["int8"])
    print(f"one thread, {args.rounds} rounds of 50 runs (load average {os.getloadavg()[0]:.1f}): block medians "
          f"fp32 {np.median(blocks['fp32']):.2f} ms, int8 {np.median(blocks['int8']):.2f} ms; paired ratio "
          f"×{np.median(ratio):.2f} (IQR {np.percentile(ratio, 25):.2f}–{np.percentile(ratio, 75):.2f})")
    print(f"the model: {qdq} ({qdq.stat().st_size / 2**20:.1f} MiB); poses: incusreg eval CASE --hint hand-mask "
          f"--views 30 --threads 1 --model {qdq}")


if __name__ == "__main__":
    main()
