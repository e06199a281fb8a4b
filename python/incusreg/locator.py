"""Stage 1, the locator (replacing the paper's YOLOv8): a segmentation network on the whole frame
downscaled to W×H, predicting the visible incus, whose box places the zoomed crop.

Training samples are random similarity transforms (rotation, scale, flip, shift) of the training
frames, downscaled by area averaging first (as at inference) and then warped, with the appearance
randomisation of ``synthesis``. Optionally (``p_paste``) the incus of a training frame is cut out with
its mask and pasted, rotated and rescaled, into another place of a training frame (copy-paste
augmentation, Ghiasi et al. CVPR 2021): with two or three frames the network otherwise sees only two or
three incus/background pairings and learns the pairing instead of the bone.

Two networks (``locator_net_config``): ``unet``, the small from-scratch UNet (base 8) first shipped, and
``effnet``, the ImageNet-pretrained, frozen EfficientNet-Lite0 encoder with a UNet decoder of
``incusreg.nets`` (the encoder that made the coordinate-map network generalise to an unseen patient).

    python -m incusreg.locator --cases DIR [DIR...] --out DIR [--arch effnet] [--budget-min N] [--members N]
    python -m incusreg.locator --loo --cases DIR DIR DIR --out DIR ...   (leave-one-case-out)

The leave-one-case-out mode trains on all cases but one (synthesis from those only), exports the
ONNX model and scores it on the held-out frame through onnxruntime, the way inference sees it: mask IoU
on the W×H grid, and the box of the most confident 8-connected component of prob > 0.5 (the highest mean
probability, docs/model_contract.md)
scaled to the full frame: its centre's distance to the centre of the visible incus's box, and whether
it lies inside the hand mask's box.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from incusreg.synthesis import PreparedCase, randomise_appearance


@dataclass
class LocatorConfig:
    width: int = 256
    height: int = 144
    max_scale: float = 1.6
    min_scale: float = 0.6
    seed: int = 0
    p_paste: float = 0.0  # chance of pasting an extra incus (copy-paste augmentation)
    p_black: float = 0.0  # chance that the sample's area beyond the frame is black instead of reflected

    def to_dict(self) -> dict:
        return asdict(self)


def locator_net_config(arch: str = "unet", base: int | None = None, input_norm: bool = False):
    """The locator network of each architecture (kind ``locator``, one output channel)."""
    from incusreg.nets import NetConfig

    if arch == "unet":
        return NetConfig(kind="locator", arch="unet", base=base or 8, levels=4, out_channels=1, input_norm=input_norm)
    if arch == "effnet":
        return NetConfig(kind="locator", arch="effnet", base=base or 16, out_channels=1, input_norm=input_norm,
                         freeze_encoder=True)
    raise ValueError(f"unknown locator architecture {arch!r} (expected unet or effnet)")


def downscale(frame: np.ndarray, wh) -> np.ndarray:
    """The contract's locator input: the whole frame resized to W×H by area averaging."""
    import cv2

    return cv2.resize(frame, (int(wh[0]), int(wh[1])), interpolation=cv2.INTER_AREA)


def _small(pc: PreparedCase, W2: int, H2: int):
    import cv2

    small = cv2.resize(pc.case.frame, (W2, H2), interpolation=cv2.INTER_AREA).astype(np.float32) / 255
    msk = cv2.resize(pc.gt_visible.astype(np.float32), (W2, H2), interpolation=cv2.INTER_AREA)
    return small, msk


def _similarity(rng, cfg: LocatorConfig, cx: float, cy: float, k: float, W: int, H: int, margin: float = 0.1):
    """A random rotation/scale/flip moving (cx, cy) to a random point of the W×H output."""
    sc = np.exp(rng.uniform(np.log(cfg.min_scale), np.log(cfg.max_scale))) * k
    ang = rng.uniform(-np.pi, np.pi)
    tx, ty = rng.uniform(margin * W, (1 - margin) * W), rng.uniform(margin * H, (1 - margin) * H)
    c, s = np.cos(ang) * sc, np.sin(ang) * sc
    A = np.array([[c, -s, tx - (c * cx - s * cy)], [s, c, ty - (s * cx + c * cy)]])
    if rng.random() < 0.5:  # horizontal flip about the output centre (left and right ears)
        A = (np.array([[-1, 0, W], [0, 1, 0]]) @ np.vstack([A, [0, 0, 1]]))
    return A


def _paste(img: np.ndarray, m: np.ndarray, src: PreparedCase, cfg: LocatorConfig, rng, W2: int, H2: int):
    """Paste the visible incus of ``src`` (with a feathered alpha from its mask, so no hard seam
    identifies the paste) at a random place, scale, rotation and flip of the W×H sample."""
    import cv2

    W, H = cfg.width, cfg.height
    small, msk = _small(src, W2, H2)
    ys, xs = np.nonzero(msk > 0)
    A = _similarity(rng, cfg, xs.mean(), ys.mean(), W / W2, W, H)
    alpha = cv2.GaussianBlur((msk > 0.35).astype(np.float32), (0, 0), 0.8)
    alpha = np.clip(cv2.dilate(alpha, np.ones((3, 3), np.uint8)), 0, 1)
    pimg = cv2.warpAffine(small, A, (W, H), flags=cv2.INTER_LINEAR, borderValue=0)
    pa = cv2.warpAffine(alpha, A, (W, H), flags=cv2.INTER_LINEAR, borderValue=0)[..., None]
    pm = cv2.warpAffine(msk, A, (W, H), flags=cv2.INTER_LINEAR, borderValue=0) > 0.35
    # a colour change of the pasted bone alone, so it cannot be matched to its source by colour
    pimg = pimg * rng.uniform(0.85, 1.15, 3).astype(np.float32)
    img = img * (1 - pa) + pimg * pa
    # whatever the pasted bone covers is no longer visible incus of the host
    m = (m & ~(pa[..., 0] > 0.5)) | pm
    return img, m


def locator_sample(pc: PreparedCase, cfg: LocatorConfig, rng, prepared: list[PreparedCase] | None = None):
    import cv2

    W, H = cfg.width, cfg.height
    # area-downscale to 2× the network input, then warp: close to the inference path's averaging
    W2, H2 = 2 * W, 2 * H
    small, msk = _small(pc, W2, H2)
    ys, xs = np.nonzero(msk > 0)
    # keep the incus inside the output, anywhere
    A = _similarity(rng, cfg, xs.mean(), ys.mean(), W / W2, W, H)
    # beyond the frame the image is reflected; so is the label, or a mirrored copy of the incus
    # would be taught as background. With p_black it is black instead, as in a microscope's
    # vignette or a frame warped by a camera rotation (the re-views of `incusreg eval`); the draw is
    # skipped at p_black = 0 so that older recipes reproduce.
    black = cfg.p_black > 0 and rng.random() < cfg.p_black
    border = cv2.BORDER_CONSTANT if black else cv2.BORDER_REFLECT
    img = cv2.warpAffine(small, A, (W, H), flags=cv2.INTER_LINEAR, borderMode=border, borderValue=0)
    m = cv2.warpAffine(msk, A, (W, H), flags=cv2.INTER_LINEAR, borderMode=border, borderValue=0) > 0.35
    if cfg.p_paste > 0 and prepared and rng.random() < cfg.p_paste:
        img, m = _paste(img, m, prepared[rng.integers(len(prepared))], cfg, rng, W2, H2)
    img = randomise_appearance(img, rng, m, "strong")
    return (img * 255 + 0.5).astype(np.uint8), m


def generate_locator(prepared: list[PreparedCase], cfg: LocatorConfig, n: int, start: int = 0):
    imgs = np.zeros((n, cfg.height, cfg.width, 3), np.uint8)
    tgts = np.zeros((n, 1, cfg.height, cfg.width), np.float16)
    for k in range(n):
        rng = np.random.default_rng([cfg.seed, 1_000_003, start + k])
        pc = prepared[rng.integers(len(prepared))]
        imgs[k], tgts[k, 0] = locator_sample(pc, cfg, rng, prepared)
    return imgs, tgts


MIN_SHARE_OF_LARGEST = 0.15  # Rust: Mask::MIN_SHARE_OF_LARGEST


def most_confident_component(prob: np.ndarray, threshold: float = 0.5) -> np.ndarray:
    """The 8-connected component of ``prob > threshold`` with the highest mean probability (ties: the
    larger) among those of at least MIN_SHARE_OF_LARGEST of the largest's area, the contract's rule
    for the locator's blobs (Rust: ``Mask::components_by_confidence``). On an unseen patient a bone
    surface can come out larger than the incus but lukewarm; a speck's mean is too noisy to count."""
    import cv2

    n, lab, stats, _ = cv2.connectedComponentsWithStats((prob > threshold).astype(np.uint8), connectivity=8)
    if n <= 1:
        return np.zeros(prob.shape, bool)
    area = stats[1:, cv2.CC_STAT_AREA]
    mean = np.bincount(lab.ravel(), weights=prob.astype(np.float64).ravel(), minlength=n)[1:] / area
    substantial = area >= MIN_SHARE_OF_LARGEST * area.max()
    # lexsort sorts by its last key first: size class, then mean, then area
    return lab == 1 + int(np.lexsort((area, mean, substantial))[-1])


def locator_box(prob: np.ndarray, frame_shape) -> tuple[float, float, float, float] | None:
    """The contract's box of a W×H probability map in the pixels of a frame of ``frame_shape``
    (H, W, ...): the most confident blob's box, scaled; None without a blob. Where the crop goes."""
    from incusreg.crop import bbox_of_mask

    H, W = prob.shape
    bb = bbox_of_mask(most_confident_component(prob))
    if bb is None:
        return None
    sx, sy = frame_shape[1] / W, frame_shape[0] / H
    return bb[0] * sx, bb[1] * sy, bb[2] * sx, bb[3] * sy


def score_locator(prob: np.ndarray, pc: PreparedCase) -> dict:
    """Scores of one W×H probability map against a case's ground truth (see the module docstring)."""
    from incusreg.crop import bbox_of_mask

    case = pc.case
    H, W = prob.shape
    gt_small = downscale(pc.gt_visible.astype(np.float32), (W, H)) > 0.35
    pm = prob > 0.5
    out = {"case": case.name, "iou": float((pm & gt_small).sum() / max((pm | gt_small).sum(), 1)),
           "pred_px": int(pm.sum()), "gt_px": int(gt_small.sum())}
    box = locator_box(prob, case.frame.shape)
    if box is None:
        out.update(found=False, centre_err_px=None, centre_in_hand_box=False)
        return out
    cx, cy = box[0] + box[2] / 2, box[1] + box[3] / 2
    gx, gy, gw, gh = bbox_of_mask(pc.gt_visible)
    hx, hy, hw, hh = bbox_of_mask(case.hand_mask)
    out.update(found=True, box_full=[round(v, 1) for v in box],
               centre_err_px=float(np.hypot(cx - gx - gw / 2, cy - gy - gh / 2)),
               centre_in_hand_box=bool(hx <= cx <= hx + hw and hy <= cy <= hy + hh))
    return out


def score_onnx(path: Path, prepared: list[PreparedCase]) -> list[dict]:
    from incusreg.evaluate import OnnxModel

    model = OnnxModel(path)
    rows = []
    for pc in prepared:
        prob = model(downscale(pc.case.frame, model.wh)[None])[0, 0]
        rows.append(score_locator(prob, pc))
    return rows


def train_locator(prepared: list[PreparedCase], a, out: Path, name: str | None = None) -> dict:
    """Synthesise, train, export OUT/NAME.onnx (NAME defaults to PREFIXlocator); returns the summary."""
    import torch

    from incusreg import trainer
    from incusreg.export import contract_metadata, export_onnx
    from incusreg.losses import mask_loss
    from incusreg.nets import build_net, default_normalisation

    t0 = time.monotonic()
    names = [pc.case.name for pc in prepared]
    W, H = (int(x) for x in a.size.split(","))
    cfg = LocatorConfig(width=W, height=H, seed=a.seed, min_scale=a.min_scale, max_scale=a.max_scale, p_paste=a.p_paste,
                        p_black=a.p_black)
    imgs, tgts = generate_locator(prepared, cfg, a.samples)
    t_syn = time.monotonic() - t0
    net_cfg = locator_net_config(a.arch, a.base, input_norm=a.input_norm)
    torch.manual_seed(a.seed)  # the decoder's initial weights: reproducible runs need them seeded too
    net = build_net(net_cfg)
    mean, std = default_normalisation(net_cfg)
    md = contract_metadata("locator", (W, H), mean, std, names)
    meta = {"net": net_cfg.to_dict(), "locator": cfg.to_dict(), "input_wh": [W, H], "onnx_metadata": md,
            "mean": list(mean), "std": list(std), "training_cases": names, "randconv": a.randconv}
    loss = functools.partial(mask_loss, pos_weight=a.pos_weight)
    name = name or f"{a.prefix}locator"
    res = trainer.fit(net, imgs, tgts, loss, mean, std, a.budget_min * 60, out, name,
                      seed=a.seed, batch=a.batch, lr=a.lr, max_steps=a.max_steps, precision=a.precision, meta=meta,
                      randconv_p=a.randconv)
    path = out / f"{name}.onnx"
    diff = export_onnx(net, path, (W, H), md)
    summary = {"training_cases": names, "arch": a.arch, "pretrained": bool(getattr(net, "pretrained_loaded", False)),
               "steps": res.steps, "seconds": round(res.seconds, 1), "synthesis_seconds": round(t_syn, 1),
               "samples": len(imgs), "parity_max_abs": diff, "final_loss": res.log[-1] if res.log else None,
               "config": meta, "total_seconds": round(time.monotonic() - t0, 1), "onnx": str(path)}
    (out / f"{name}_summary.json").write_text(json.dumps(summary, indent=1))
    print(f"{path}: {res.steps} steps in {res.seconds:.0f} s", file=sys.stderr)
    return summary


def _train_member(task) -> dict:
    """One member of :func:`train_locators`, in this process or a worker's (same result for a
    seed: the threads are set here)."""
    import torch

    prepared, a, out, name = task
    torch.set_num_threads(a.threads)
    return train_locator(prepared, a, out, name=name)


def train_locators(prepared: list[PreparedCase], a, out: Path) -> dict:
    """``a.members`` locators with seeds ``a.seed``, ``a.seed + 1``, ... (OUT/members/locator_K.onnx),
    joined by ``incusreg.ensemble`` into OUT/PREFIXlocator.onnx, whose probability is their mean; one
    member is the plain locator. Held out, one locator run's box can be right or hundreds of pixels
    off depending on its seed; the mean of two is steadier (docs/results.md, "Where the locator puts
    the crop"). The frozen encoder is stored once, so each member adds only its decoder."""
    if a.members == 1:
        return train_locator(prepared, a, out)
    from copy import copy

    from incusreg.ensemble import write_ensemble

    t0 = time.monotonic()
    jobs = max(1, min(a.members, a.jobs))
    tasks = []
    for k in range(a.members):
        ak = copy(a)
        ak.seed = a.seed + k
        # each job gets its share of the threads: OpenMP threads spin-wait against each other
        ak.threads = max(1, a.threads // jobs)
        tasks.append((prepared, ak, out / "members", f"{a.prefix}locator_{k}"))
    if jobs == 1:
        members = [_train_member(t) for t in tasks]
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        # spawn, not fork: a forked torch with OpenMP threads already started can hang
        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
            members = list(pool.map(_train_member, tasks))
    path = out / f"{a.prefix}locator.onnx"
    diff = write_ensemble([Path(m["onnx"]) for m in members], path)
    wall = round(time.monotonic() - t0, 1)
    # "steps" and "seconds" as a single locator's summary has them (per member; wall time)
    summary = {"training_cases": members[0]["training_cases"], "arch": a.arch, "members": members,
               "seeds": [a.seed + k for k in range(a.members)], "steps": [m["steps"] for m in members],
               "seconds": wall, "parity_max_abs": diff, "total_seconds": wall, "onnx": str(path),
               "config": members[0]["config"]}
    (out / f"{a.prefix}locator_summary.json").write_text(json.dumps(summary, indent=1))
    print(f"{path}: {a.members} members, mean of their probabilities (max |diff| {diff:.1e})", file=sys.stderr)
    return summary


def parse_args(argv=None):
    ap = argparse.ArgumentParser(prog="python -m incusreg.locator", description="train (and cross-validate) the locator alone")
    ap.add_argument("--cases", nargs="+", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--loo", action="store_true", help="leave-one-case-out: train on the others, score each held-out case")
    ap.add_argument("--arch", choices=["unet", "effnet"], default="unet")
    ap.add_argument("--base", type=int, default=None, help="network width (unet 8, effnet 16)")
    ap.add_argument("--budget-min", type=float, default=5.0, help="training time per model (synthesis comes first)")
    ap.add_argument("--max-steps", type=int, default=None, help="stop after this many steps (reproducible runs)")
    ap.add_argument("--samples", type=int, default=600)
    ap.add_argument("--size", default="256,144", help="input W,H")
    ap.add_argument("--min-scale", type=float, default=0.6, help="smallest zoom of the downscaled frame")
    ap.add_argument("--max-scale", type=float, default=1.6, help="largest zoom of the downscaled frame")
    ap.add_argument("--p-paste", type=float, default=0.0, help="share of samples with a pasted extra incus")
    ap.add_argument("--p-black", type=float, default=0.0,
                    help="share of samples whose area beyond the frame is black (a vignette, a warped view) instead of reflected")
    ap.add_argument("--randconv", type=float, default=0.0,
                    help="share of each batch's frames passed through a random convolution (appearance randomisation per step)")
    ap.add_argument("--pos-weight", type=float, default=10.0, help="BCE weight of incus pixels")
    ap.add_argument("--input-norm", action="store_true",
                    help="per-image channel standardisation inside the graph (colour constancy), as train's --input-norm")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--precision", choices=["auto", "bf16", "fp32"], default="auto")
    ap.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: the idle cores)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--members", type=int, default=1,
                    help="train N locators (seeds SEED, SEED+1, ...) and ship their mean as one model")
    ap.add_argument("--jobs", type=int, default=0,
                    help="members trained at once, one process each (0: one per core); the threads are shared out")
    ap.add_argument("--prefix", default="")
    a = ap.parse_args(argv)
    if a.members < 1:
        ap.error(f"--members {a.members}: expected at least 1")
    return a


def main(argv=None) -> int:
    import torch

    from incusreg.cases import CaseError
    from incusreg.synthesis import prepare_case
    from incusreg.train import auto_threads, load_inputs

    a = parse_args(argv)
    a.threads = a.threads or auto_threads()
    a.jobs = a.jobs or (os.cpu_count() or 1)
    torch.set_num_threads(a.threads)
    try:
        cmap, cases = load_inputs(a.cases, None)
        prepared = [prepare_case(c, cmap, a.seed) for c in cases]
    except (CaseError, ValueError) as e:
        print(f"incusreg.locator: error: {e}", file=sys.stderr)
        return 2
    if not a.loo:
        train_locators(prepared, a, a.out)
        return 0
    if len(prepared) < 2:
        print("incusreg.locator: error: --loo needs at least two cases", file=sys.stderr)
        return 2
    rows = []
    for k, held in enumerate(prepared):
        train = [p for j, p in enumerate(prepared) if j != k]
        fold = a.out / f"holdout_{held.case.name}"
        s = train_locators(train, a, fold)
        for r, role in zip(score_onnx(Path(s["onnx"]), [held, *train]), ["held_out"] + ["train"] * len(train)):
            r.update(role=role, fold=f"train {'+'.join(p.case.name for p in train)} / test {held.case.name}",
                     steps=s["steps"], seconds=s["seconds"])
            rows.append(r)
            print(json.dumps({k: r[k] for k in ("fold", "role", "case", "iou", "centre_err_px", "centre_in_hand_box", "pred_px", "gt_px")}), flush=True)
    (a.out / "loo_results.json").write_text(json.dumps(rows, indent=1))
    print(f"results: {a.out / 'loo_results.json'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
