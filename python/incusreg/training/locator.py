"""Training stage 1, the locator (replacing the paper's YOLOv8): a segmentation network on the whole
frame downscaled to W×H, predicting the visible incus, whose box places the zoomed crop. Its samples
are ``incusreg.synthesis.locator``'s.

Two networks (``locator_net_config``): ``unet``, the small from-scratch UNet (base 8) first shipped, and
``effnet``, the ImageNet-pretrained, frozen EfficientNet-Lite0 encoder with a UNet decoder of
``incusreg.training.nets`` (the encoder that made the coordinate-map network generalise to an unseen
patient). The shipped locator's recipe is ``incusreg.training.recipes.SHIPPED_LOCATOR``.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import multiprocessing as mp
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import torch

from incusreg.export.ensemble import write_ensemble
from incusreg.export.metadata import contract_metadata
from incusreg.export.to_onnx import export_onnx
from incusreg.synthesis.ground_truth import PreparedCase
from incusreg.synthesis.locator import LocatorConfig, generate_locator
from incusreg.training import trainer
from incusreg.training.losses import mask_loss
from incusreg.training.nets import NetConfig, build_net, default_normalisation


@dataclass
class LocatorTrainConfig:
    """One locator training run (``python -m incusreg.locator``'s options; the defaults are its)."""

    arch: str = "unet"  # unet | effnet
    base: int | None = None  # network width (None: unet 8, effnet 16)
    size: tuple[int, int] = (256, 144)  # input W, H
    samples: int = 600
    min_scale: float = 0.6  # smallest zoom of the downscaled frame
    max_scale: float = 1.6
    p_paste: float = 0.0  # share of samples with a pasted extra incus
    p_black: float = 0.0  # share of samples black (not reflected) beyond the frame
    randconv: float = 0.0  # share of each batch passed through a random convolution
    pos_weight: float = 10.0  # BCE weight of incus pixels
    input_norm: bool = False  # per-image channel standardisation inside the graph
    budget_min: float = 5.0  # training time per network, after synthesis
    max_steps: int | None = None
    batch: int = 8
    lr: float = 2e-3
    precision: str = "auto"
    threads: int = 0  # torch CPU threads (0: the idle cores)
    seed: int = 0
    members: int = 1  # networks with seeds seed, seed + 1, ...; shipped as their mean
    jobs: int = 0  # members trained at once, one process each (0: one per core)
    prefix: str = ""


def locator_net_config(arch: str = "unet", base: int | None = None, input_norm: bool = False) -> NetConfig:
    """The locator network of each architecture (kind ``locator``, one output channel)."""
    if arch == "unet":
        return NetConfig(kind="locator", arch="unet", base=base or 8, levels=4, out_channels=1, input_norm=input_norm)
    if arch == "effnet":
        return NetConfig(kind="locator", arch="effnet", base=base or 16, out_channels=1, input_norm=input_norm,
                         freeze_encoder=True)
    raise ValueError(f"unknown locator architecture {arch!r} (expected unet or effnet)")


def train_locator(prepared: list[PreparedCase], cfg: LocatorTrainConfig, out: Path, name: str | None = None,
                  dist: trainer.Dist | None = None, deadline: float | None = None,
                  write_summary: bool = True) -> dict:
    """Synthesise, train and export OUT/NAME.onnx (NAME defaults to PREFIXlocator); returns the
    summary (also OUT/NAME_summary.json with ``write_summary``). Training runs for ``cfg.budget_min``
    after synthesis, or until the monotonic time ``deadline`` (at least 10 s), or ``cfg.max_steps``.
    Under DDP each rank synthesises its share of the samples; rank 0 exports."""
    dist = dist or trainer.Dist()
    t0 = time.monotonic()
    names = [pc.case.name for pc in prepared]
    W, H = cfg.size
    synth = LocatorConfig(width=W, height=H, seed=cfg.seed, min_scale=cfg.min_scale, max_scale=cfg.max_scale,
                          p_paste=cfg.p_paste, p_black=cfg.p_black)
    imgs, tgts = generate_locator(prepared, synth, max(1, cfg.samples // dist.world), start=dist.rank * 10_000_000)
    t_syn = time.monotonic() - t0
    net_cfg = locator_net_config(cfg.arch, cfg.base, input_norm=cfg.input_norm)
    torch.manual_seed(cfg.seed)  # the decoder's initial weights: reproducible runs need them seeded too
    net = build_net(net_cfg)
    mean, std = default_normalisation(net_cfg)
    md = contract_metadata("locator", (W, H), mean, std, names)
    meta = {"net": net_cfg.to_dict(), "locator": synth.to_dict(), "input_wh": [W, H], "onnx_metadata": md,
            "mean": list(mean), "std": list(std), "training_cases": names, "randconv": cfg.randconv}
    loss = functools.partial(mask_loss, pos_weight=cfg.pos_weight)
    name = name or f"{cfg.prefix}locator"
    budget_s = cfg.budget_min * 60 if deadline is None else max(deadline - time.monotonic(), 10.0)
    res = trainer.fit(net, imgs, tgts, loss, mean, std, budget_s, out, name,
                      seed=cfg.seed, batch=cfg.batch, lr=cfg.lr, max_steps=cfg.max_steps, precision=cfg.precision,
                      meta=meta, dist=dist, randconv_p=cfg.randconv)
    summary = {"training_cases": names, "arch": cfg.arch, "pretrained": bool(getattr(net, "pretrained_loaded", False)),
               "steps": res.steps, "seconds": round(res.seconds, 1), "synthesis_seconds": round(t_syn, 1),
               "samples": len(imgs) * dist.world, "final_loss": res.log[-1] if res.log else None, "config": meta}
    if dist.main:
        path = out / f"{name}.onnx"
        summary["parity_max_abs"] = export_onnx(net, path, (W, H), md)
        summary["onnx"] = str(path)
        summary["total_seconds"] = round(time.monotonic() - t0, 1)
        if write_summary:
            (out / f"{name}_summary.json").write_text(json.dumps(summary, indent=1))
        trainer.log(f"{path}: {res.steps} steps in {res.seconds:.0f} s", dist)
    return summary


def _train_member(task) -> dict:
    """One member of :func:`train_locators`, in this process or a worker's (same result for a
    seed: the threads are set here)."""
    prepared, cfg, out, name = task
    torch.set_num_threads(cfg.threads)
    return train_locator(prepared, cfg, out, name=name)


def train_locators(prepared: list[PreparedCase], cfg: LocatorTrainConfig, out: Path) -> dict:
    """``cfg.members`` locators with seeds ``cfg.seed``, ``cfg.seed + 1``, ... (OUT/members/locator_K.onnx),
    joined by ``incusreg.export.ensemble`` into OUT/PREFIXlocator.onnx, whose probability is their mean;
    one member is the plain locator. Held out, one locator run's box can be right or hundreds of pixels
    off depending on its seed; the mean of two is steadier (docs/results.md, "Where the locator puts
    the crop"). The frozen encoder is stored once, so each member adds only its decoder."""
    if cfg.members == 1:
        return train_locator(prepared, cfg, out)
    t0 = time.monotonic()
    threads = cfg.threads or trainer.auto_threads()
    jobs = max(1, min(cfg.members, cfg.jobs or os.cpu_count() or 1))
    # each job gets its share of the threads: OpenMP threads spin-wait against each other
    tasks = [(prepared, dataclasses.replace(cfg, seed=cfg.seed + k, threads=max(1, threads // jobs)), out / "members",
              f"{cfg.prefix}locator_{k}") for k in range(cfg.members)]
    if jobs == 1:
        members = [_train_member(t) for t in tasks]
    else:
        # spawn, not fork: a forked torch with OpenMP threads already started can hang
        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
            members = list(pool.map(_train_member, tasks))
    path = out / f"{cfg.prefix}locator.onnx"
    diff = write_ensemble([Path(m["onnx"]) for m in members], path)
    wall = round(time.monotonic() - t0, 1)
    # "steps" and "seconds" as a single locator's summary has them (per member; wall time)
    summary = {"training_cases": members[0]["training_cases"], "arch": cfg.arch, "members": members,
               "seeds": [cfg.seed + k for k in range(cfg.members)], "steps": [m["steps"] for m in members],
               "seconds": wall, "parity_max_abs": diff, "total_seconds": wall, "onnx": str(path),
               "config": members[0]["config"]}
    (out / f"{cfg.prefix}locator_summary.json").write_text(json.dumps(summary, indent=1))
    trainer.log(f"{path}: {cfg.members} members, mean of their probabilities (max |diff| {diff:.1e})")
    return summary
