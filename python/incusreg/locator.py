"""Train (and cross-validate) the locator alone.

    python -m incusreg.locator --cases DIR [DIR...] --out DIR [--arch effnet] [--budget-min N] [--members N]
    python -m incusreg.locator --loo --cases DIR DIR DIR --out DIR ...   (leave-one-case-out)

Training: ``incusreg.training.locator``; the shipped locator's options are
``incusreg.training.recipes.SHIPPED_LOCATOR`` (models/README.md). The leave-one-case-out mode trains
on all cases but one (synthesis from those only), exports the ONNX model and scores it on the
held-out frame (and the training frames) the way inference sees it
(``incusreg.evaluation.evaluate.score_locator_model``): mask IoU on the W×H grid through ONNX Runtime,
and the box of the most confident blob as the Rust pipeline finds it: its centre's distance to the
centre of the visible incus's box, and whether it lies inside the hand mask's box.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

import torch

from incusreg._cli import DefaultsHelpFormatter, size_wh
from incusreg.data.cases import CaseError, load_inputs
from incusreg.evaluation.evaluate import score_locator_model
from incusreg.synthesis.ground_truth import prepare_case
from incusreg.training.locator import LocatorTrainConfig, train_locators
from incusreg.training.trainer import auto_threads

SHOWN = ("fold", "role", "case", "iou", "centre_err_px", "centre_in_hand_box", "pred_px", "gt_px", "mean_probability")


def parse_args(argv=None) -> tuple[argparse.Namespace, LocatorTrainConfig]:
    """The cases, output folder and --loo (a Namespace) and the training run's config."""
    d = LocatorTrainConfig()
    ap = argparse.ArgumentParser(prog="python -m incusreg.locator", description=__doc__.splitlines()[0],
                                 formatter_class=DefaultsHelpFormatter)
    ap.add_argument("--cases", nargs="+", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--loo", action="store_true",
                    help="leave-one-case-out: train on the others, score each held-out case")
    ap.add_argument("--arch", choices=["unet", "effnet"], default=d.arch)
    ap.add_argument("--base", type=int, default=d.base, help="network width (unet 8, effnet 16)")
    ap.add_argument("--budget-min", type=float, default=d.budget_min,
                    help="training time per model (synthesis comes first)")
    ap.add_argument("--max-steps", type=int, default=d.max_steps, help="stop after this many steps (reproducible runs)")
    ap.add_argument("--samples", type=int, default=d.samples)
    ap.add_argument("--size", type=size_wh, default=d.size, help="input W,H")
    ap.add_argument("--min-scale", type=float, default=d.min_scale, help="smallest zoom of the downscaled frame")
    ap.add_argument("--max-scale", type=float, default=d.max_scale, help="largest zoom of the downscaled frame")
    ap.add_argument("--p-paste", type=float, default=d.p_paste, help="share of samples with a pasted extra incus")
    ap.add_argument("--p-black", type=float, default=d.p_black,
                    help="share of samples whose area beyond the frame is black (a vignette, a warped view) "
                         "instead of reflected")
    ap.add_argument("--randconv", type=float, default=d.randconv,
                    help="share of each batch's frames passed through a random convolution (appearance "
                         "randomisation per step)")
    ap.add_argument("--pos-weight", type=float, default=d.pos_weight, help="BCE weight of incus pixels")
    ap.add_argument("--input-norm", action="store_true",
                    help="per-image channel standardisation inside the graph (colour constancy), as train's "
                         "--input-norm")
    ap.add_argument("--batch", type=int, default=d.batch)
    ap.add_argument("--lr", type=float, default=d.lr)
    ap.add_argument("--precision", choices=["auto", "bf16", "fp32"], default=d.precision)
    ap.add_argument("--threads", type=int, default=d.threads, help="torch CPU threads (0: the idle cores)")
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--members", type=int, default=d.members,
                    help="train N locators (seeds SEED, SEED+1, ...) and ship their mean as one model")
    ap.add_argument("--jobs", type=int, default=d.jobs,
                    help="members trained at once, one process each (0: one per core); the threads are shared out")
    ap.add_argument("--prefix", default=d.prefix)
    a = ap.parse_args(argv)
    if a.members < 1:
        ap.error(f"--members {a.members}: expected at least 1")
    fields = {f.name for f in dataclasses.fields(LocatorTrainConfig)}
    return a, LocatorTrainConfig(**{k: v for k, v in vars(a).items() if k in fields})


def main(argv=None) -> int:
    a, cfg = parse_args(argv)
    cfg = dataclasses.replace(cfg, threads=cfg.threads or auto_threads(), jobs=cfg.jobs or (os.cpu_count() or 1))
    torch.set_num_threads(cfg.threads)
    try:
        cmap, cases = load_inputs(a.cases, None)
        prepared = [prepare_case(c, cmap, cfg.seed) for c in cases]
    except (CaseError, ValueError) as e:
        print(f"incusreg.locator: error: {e}", file=sys.stderr)
        return 2
    if not a.loo:
        train_locators(prepared, cfg, a.out)
        return 0
    if len(prepared) < 2:
        print("incusreg.locator: error: --loo needs at least two cases", file=sys.stderr)
        return 2
    rows = []
    for k, held in enumerate(prepared):
        train = [p for j, p in enumerate(prepared) if j != k]
        fold = a.out / f"holdout_{held.case.name}"
        s = train_locators(train, cfg, fold)
        scores = score_locator_model(Path(s["onnx"]), [held, *train])
        for r, role in zip(scores, ["held_out"] + ["train"] * len(train)):
            r.update(role=role, fold=f"train {'+'.join(p.case.name for p in train)} / test {held.case.name}",
                     steps=s["steps"], seconds=s["seconds"])
            rows.append(r)
            print(json.dumps({k: r[k] for k in SHOWN}, allow_nan=False), flush=True)
    (a.out / "loo_results.json").write_text(json.dumps(rows, indent=1, allow_nan=False))
    print(f"results: {a.out / 'loo_results.json'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
