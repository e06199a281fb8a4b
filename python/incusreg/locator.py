"""Stage 1, the locator (replacing the paper's YOLOv8): a small segmentation network on the whole frame
downscaled to W×H, predicting the visible incus, whose box places the zoomed crop.

Training samples are random similarity transforms (rotation, scale, flip, shift) of the training
frames, downscaled by area averaging first (as at inference) and then warped, with the appearance
randomisation of ``synthesis``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from dataclasses import asdict, dataclass

import numpy as np

from incusreg.synthesis import PreparedCase, randomise_appearance


@dataclass
class LocatorConfig:
    width: int = 256
    height: int = 144
    max_scale: float = 1.6
    min_scale: float = 0.6
    seed: int = 0

    def to_dict(self) -> dict:
        return asdict(self)


def downscale(frame: np.ndarray, wh) -> np.ndarray:
    """The contract's locator input: the whole frame resized to W×H by area averaging."""
    import cv2

    return cv2.resize(frame, (int(wh[0]), int(wh[1])), interpolation=cv2.INTER_AREA)


def locator_sample(pc: PreparedCase, cfg: LocatorConfig, rng):
    import cv2

    W, H = cfg.width, cfg.height
    fr = pc.case.frame
    # area-downscale to 2× the network input, then warp: close to the inference path's averaging
    W2, H2 = 2 * W, 2 * H
    small = cv2.resize(fr, (W2, H2), interpolation=cv2.INTER_AREA).astype(np.float32) / 255
    msk = cv2.resize(pc.gt_visible.astype(np.float32), (W2, H2), interpolation=cv2.INTER_AREA)
    sc = np.exp(rng.uniform(np.log(cfg.min_scale), np.log(cfg.max_scale))) * W / W2
    ang = rng.uniform(-np.pi, np.pi)
    ys, xs = np.nonzero(msk > 0)
    cx, cy = xs.mean(), ys.mean()
    # keep the incus inside the output, anywhere
    tx, ty = rng.uniform(0.1 * W, 0.9 * W), rng.uniform(0.1 * H, 0.9 * H)
    c, s = np.cos(ang) * sc, np.sin(ang) * sc
    A = np.array([[c, -s, tx - (c * cx - s * cy)], [s, c, ty - (s * cx + c * cy)]])
    if rng.random() < 0.5:  # horizontal flip about the output centre
        A = np.array([[-1, 0, W], [0, 1, 0]]) @ np.vstack([A, [0, 0, 1]])
    img = cv2.warpAffine(small, A, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    m = cv2.warpAffine(msk, A, (W, H), flags=cv2.INTER_LINEAR, borderValue=0) > 0.35
    img = randomise_appearance(img, rng, m, "strong")
    return (img * 255 + 0.5).astype(np.uint8), m


def generate_locator(prepared: list[PreparedCase], cfg: LocatorConfig, n: int, start: int = 0):
    imgs = np.zeros((n, cfg.height, cfg.width, 3), np.uint8)
    tgts = np.zeros((n, 1, cfg.height, cfg.width), np.float16)
    for k in range(n):
        rng = np.random.default_rng([cfg.seed, 1_000_003, start + k])
        pc = prepared[rng.integers(len(prepared))]
        imgs[k], tgts[k, 0] = locator_sample(pc, cfg, rng)
    return imgs, tgts


def main(argv=None) -> int:
    """Train (or retrain) the locator alone:
    python -m incusreg.locator --cases DIR [DIR...] --out DIR [--budget-min N] [--samples N]"""
    import torch

    from incusreg import trainer
    from incusreg.cases import CaseError
    from incusreg.export import contract_metadata, export_onnx
    from incusreg.losses import mask_loss
    from incusreg.nets import NetConfig, build_net, default_normalisation
    from incusreg.synthesis import prepare_case
    from incusreg.train import auto_threads, load_inputs

    ap = argparse.ArgumentParser(prog="python -m incusreg.locator", description="train the locator alone")
    ap.add_argument("--cases", nargs="+", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--budget-min", type=float, default=5.0, help="training time (synthesis comes first)")
    ap.add_argument("--samples", type=int, default=600)
    ap.add_argument("--size", default="256,144", help="input W,H")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--prefix", default="")
    a = ap.parse_args(argv)
    torch.set_num_threads(auto_threads())
    t0 = time.monotonic()
    try:
        cmap, cases = load_inputs(a.cases, None)
    except CaseError as e:
        print(f"incusreg.locator: error: {e}", file=sys.stderr)
        return 2
    names = [c.name for c in cases]
    prepared = [prepare_case(c, cmap, a.seed) for c in cases]
    W, H = (int(x) for x in a.size.split(","))
    cfg = LocatorConfig(width=W, height=H, seed=a.seed)
    imgs, tgts = generate_locator(prepared, cfg, a.samples)
    net_cfg = NetConfig(kind="locator", arch="unet", base=8, levels=4, out_channels=1)
    net = build_net(net_cfg)
    mean, std = default_normalisation(net_cfg)
    md = contract_metadata("locator", (W, H), mean, std, names)
    meta = {"net": net_cfg.to_dict(), "locator": cfg.to_dict(), "input_wh": [W, H], "onnx_metadata": md,
            "mean": list(mean), "std": list(std), "training_cases": names}
    res = trainer.fit(net, imgs, tgts, mask_loss, mean, std, a.budget_min * 60, a.out, f"{a.prefix}locator",
                      seed=a.seed, batch=8, meta=meta)
    diff = export_onnx(net, a.out / f"{a.prefix}locator.onnx", (W, H), md)
    summary = {"training_cases": names, "steps": res.steps, "seconds": round(res.seconds, 1), "samples": len(imgs),
               "parity_max_abs": diff, "final_loss": res.log[-1] if res.log else None,
               "total_seconds": round(time.monotonic() - t0, 1)}
    (a.out / f"{a.prefix}locator_summary.json").write_text(json.dumps(summary, indent=1))
    print(f"{a.out / (a.prefix + 'locator.onnx')}: {res.steps} steps in {res.seconds:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
