"""The ``train`` job: the coordinate-map network(s) and the locator trained on real cases, exported to
ONNX with the atlas map they were trained on.

Writes OUT/coordmap.onnx (the mean of the members with ``members`` > 1, the amodal networks' silhouette
as its fourth plane with ``amodal_members``), OUT/locator.onnx, OUT/atlas_map.json,
OUT/train_summary.json, the JSON loss logs and checkpoints (OUT/checkpoints/). Runs unchanged under
``torchrun --nproc_per_node=K`` (DDP).
"""

from __future__ import annotations

import functools
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from incusreg.data.atlas import CoordMap
from incusreg.data.cases import Anatomy, Case, load_anatomy, load_inputs
from incusreg.data.crop import CROP_SCALE
from incusreg.export.ensemble import write_ensemble
from incusreg.export.metadata import contract_metadata, prior_metadata
from incusreg.export.to_onnx import export_onnx
from incusreg.synthesis.crops import SynthConfig, generate
from incusreg.synthesis.ground_truth import prepare_case
from incusreg.training import trainer
from incusreg.training.locator import LocatorTrainConfig, train_locator
from incusreg.training.losses import coordmap_loss
from incusreg.training.nets import NetConfig, build_net, default_normalisation, lite_wheel
from incusreg.training.recipes import SHIPPED_LOCATOR
from incusreg.training.trainer import Dist, log


@dataclass
class TrainConfig:
    """Everything ``python -m incusreg.train`` is told (its options; the defaults are its)."""

    cases: list[Path]  # case folders to train on
    out: Path  # output folder for the models
    budget_min: float = 25.0  # total wall-clock budget
    seed: int = 0
    # the coordinate-map network
    arch: str = "unet"  # unet | effnet
    base: int = 16
    levels: int = 3
    input_norm: bool = False  # per-image standardisation in the graph
    freeze_encoder: bool = False  # keep the pretrained encoder fixed (effnet)
    tune_encoder_stages: int = 0  # with freeze_encoder: the encoder's last N resolution stages train
    encoder: str = "lite0"  # effnet: lite0 | lite1 | lite2
    size: int = 64  # input side S
    amodal: bool = False  # a fourth output: the amodal silhouette
    amodal_weight: float = 1.0
    amodal_members: int = 0  # amodal networks whose silhouette the shipped model's fourth plane averages
    members: int = 1  # networks (seeds seed, seed + 1, ...) shipped as their mean
    # synthesis (incusreg.synthesis.crops.SynthConfig)
    crop_scale: float = CROP_SCALE
    crop_mode: str = "zoom"  # zoom | paper
    centre_jitter: float = 0.08
    scale_jitter: float = 0.2
    samples: int = 0  # synthetic samples (0: as many as a fifth of the budget allows)
    p_real: float = 0.4
    p_transfer: float = 0.3
    max_tilt_deg: float = 40.0
    appearance: str = "strong"  # strong | paper | none
    shape_jitter: float = 0.0
    patient: Path | None = None  # the patient's CT meshes, shown in a share p_patient of the re-rendered views
    p_patient: float = 0.5
    p_wall: float = 0.0
    p_blob: float = 0.6
    randconv: float = 0.0
    # optimisation
    batch: int = 16
    lr: float = 2e-3
    encoder_lr_scale: float = 0.3
    precision: str = "auto"  # auto | bf16 | fp32
    max_steps: int | None = None
    # the locator stage (incusreg.training.recipes.SHIPPED_LOCATOR's design, one network)
    locator: str = "train"  # train | skip
    locator_frac: float = 0.2  # share of the budget
    locator_size: tuple[int, int] = (256, 144)
    locator_samples: int = 1200
    # output
    prefix: str = ""
    map: Path | None = None  # coordinate map JSON (default: the atlas map)
    threads: int = 0  # torch CPU threads (0: the idle cores)


def generate_timed(prepared, cmap, cfg: SynthConfig, n: int | None, budget_s: float, dist: Dist, chunk: int = 64):
    """Generate n samples, or as many as fit in budget_s when n is None; rank r makes r, r+W, …"""
    imgs, tgts = [], []
    t0 = time.monotonic()
    prog = trainer.Progress("synthesis", n or budget_s, dist.main)
    k = 0
    while True:
        if n is not None and k >= n:
            break
        if n is None and time.monotonic() - t0 > budget_s and k >= chunk:
            break
        m = chunk if n is None else min(chunk, n - k)
        a, b = generate(prepared, cmap, cfg, m, start=dist.rank * 10_000_000 + k)
        imgs.append(a)
        tgts.append(b)
        k += m
        prog.update(k if n is not None else time.monotonic() - t0, f"{k} samples")
    prog.update(k if n is not None else budget_s, f"{k} samples", force=True)
    prog.close()
    return np.concatenate(imgs), np.concatenate(tgts)


def train_coordmap(cfg: TrainConfig, cases: list[Case], cmap: CoordMap, seed: int, end: float, out: Path, name: str,
                   onnx_path: Path, dist: Dist, amodal: bool = False, patient: Anatomy | None = None) -> dict:
    """Synthesise, train (until the monotonic time ``end`` or ``cfg.max_steps``) and export one
    coordinate-map network with ``seed`` (with the amodal target when ``amodal``); its summary entry."""
    t0 = time.monotonic()
    names = [c.name for c in cases]
    prepared = [prepare_case(c, cmap, seed, patient=patient) for c in cases]
    synth = SynthConfig(size=cfg.size, crop_scale=cfg.crop_scale, crop_mode=cfg.crop_mode, p_real=cfg.p_real,
                        p_transfer=cfg.p_transfer, max_tilt_deg=cfg.max_tilt_deg, appearance=cfg.appearance,
                        shape_jitter=cfg.shape_jitter, p_blob=cfg.p_blob, p_wall=cfg.p_wall,
                        centre_jitter=cfg.centre_jitter, scale_jitter=cfg.scale_jitter, amodal=amodal,
                        p_patient=cfg.p_patient if patient is not None else 0.0, seed=seed)
    n = cfg.samples if cfg.samples > 0 else None
    if n is not None:
        n = max(1, n // dist.world)
    imgs, tgts = generate_timed(prepared, cmap, synth, n, 0.2 * (end - t0), dist)
    log(f"{len(imgs)} coordinate-map samples in {time.monotonic() - t0:.0f} s", dist)
    net_cfg = NetConfig(kind="coordmap", arch=cfg.arch, base=cfg.base, levels=cfg.levels,
                        out_channels=4 if amodal else 3, input_norm=cfg.input_norm, freeze_encoder=cfg.freeze_encoder,
                        tune_encoder_stages=cfg.tune_encoder_stages, encoder=cfg.encoder)
    # Seeded before the weights are drawn, so that a run is reproducible.
    torch.manual_seed(seed)
    net = build_net(net_cfg)
    if cfg.arch == "effnet":
        weights = ("ImageNet weights" if net.pretrained_loaded
                   else f"random init ({lite_wheel(cfg.encoder)} not installed)")
        log(f"EfficientNet-{cfg.encoder} encoder: {weights}", dist)
    mean, std = default_normalisation(net_cfg)
    md = contract_metadata("coordmap", (cfg.size, cfg.size), mean, std, names,
                           crop_scale=cfg.crop_scale if cfg.crop_mode == "zoom" else float("nan"), coordmap_id=cmap.id,
                           amodal=amodal)
    md.update(prior_metadata(cases))
    if patient is not None:
        md["incusreg.patient_anatomy"] = patient.name
    meta = {"net": net_cfg.to_dict(), "synth": synth.to_dict(), "amodal_weight": cfg.amodal_weight if amodal else None,
            "randconv": cfg.randconv, "input_wh": [cfg.size, cfg.size], "onnx_metadata": md,
            "mean": list(mean), "std": list(std), "training_cases": names,
            "patient_anatomy": str(patient.path) if patient is not None else None}
    loss = functools.partial(coordmap_loss, amodal_weight=cfg.amodal_weight)
    res = trainer.fit(net, imgs, tgts, loss, mean, std, max(end - time.monotonic(), 10.0), out, name, seed=seed,
                      batch=cfg.batch, lr=cfg.lr, max_steps=cfg.max_steps, precision=cfg.precision, meta=meta,
                      dist=dist, encoder_lr_scale=cfg.encoder_lr_scale if cfg.arch == "effnet" else 1.0,
                      randconv_p=cfg.randconv)
    entry = {"seed": seed, "steps": res.steps, "seconds": round(res.seconds, 1), "samples": int(len(imgs)) * dist.world,
             "final_loss": res.log[-1] if res.log else None, "config": meta}
    if dist.main:
        diff = export_onnx(net, onnx_path, (cfg.size, cfg.size), md)
        entry["onnx"] = str(onnx_path)
        entry["parity_max_abs"] = diff
        log(f"{onnx_path}: exported (torch vs onnxruntime max |diff| {diff:.1e})", dist)
    return entry


def run(cfg: TrainConfig) -> dict:
    """Train, export and summarise everything ``cfg`` asks for; returns the summary
    (OUT/PREFIXtrain_summary.json)."""
    torch.set_num_threads(cfg.threads or trainer.auto_threads())
    dist = trainer.init_distributed()
    t_start = time.monotonic()
    budget = cfg.budget_min * 60
    cmap, cases = load_inputs(cfg.cases, cfg.map)
    names = [c.name for c in cases]
    log(f"training on {', '.join(names)}; map {cmap.id} ({len(cmap.region)} region vertices)", dist)
    patient = load_anatomy(cfg.patient, atlas_F=cmap.F) if cfg.patient is not None else None
    if patient is not None:
        log(f"patient anatomy {patient.name} ({patient.path}) in {cfg.p_patient:.0%} of the re-rendered views", dist)
    loc_frac = cfg.locator_frac if cfg.locator == "train" else 0.0
    out = Path(cfg.out)
    # Each member of an ensemble is the run `--seed SEED+k` would make (its own synthesis and
    # weights) in its share of the coordinate-map budget.
    coord_end = t_start + budget * (1 - loc_frac)
    # Each amodal network is the run `--amodal --seed SEED+MEMBERS+k` would make.
    jobs = [(cfg.seed + k, cfg.amodal, f"coordmap_{k}") for k in range(cfg.members)]
    jobs += [(cfg.seed + cfg.members + k, True, f"coordmap_amodal_{k}") for k in range(cfg.amodal_members)]
    single = len(jobs) == 1
    trained = []
    for k, (seed, amodal, member) in enumerate(jobs):
        share_end = t_start + (coord_end - t_start) * (k + 1) / len(jobs)
        name = f"{cfg.prefix}coordmap" if single else f"{cfg.prefix}{member}"
        path = out / f"{name}.onnx" if single else out / "members" / f"{name}.onnx"
        if not single:
            log(f"member {k + 1}/{len(jobs)} (seed {seed}{', amodal' if amodal and not cfg.amodal else ''})", dist)
        trained.append(train_coordmap(cfg, cases, cmap, seed, share_end, out, name, path, dist, amodal=amodal,
                                      patient=patient))
    members, amodal_members = trained[: cfg.members], trained[cfg.members:]
    summary = {"training_cases": names, "coordmap": trained[0] if single else {
        "members": members, "amodal_members": amodal_members, "steps": sum(m["steps"] for m in trained),
        "seconds": round(sum(m["seconds"] for m in trained), 1), "config": trained[0]["config"]}}
    if dist.main:
        if not single:
            onnx_path = out / f"{cfg.prefix}coordmap.onnx"
            diff = write_ensemble([Path(m["onnx"]) for m in members], onnx_path,
                                  amodal=[Path(m["onnx"]) for m in amodal_members])
            summary["coordmap"]["onnx"] = str(onnx_path)
            summary["coordmap"]["ensemble_parity_max_abs"] = diff
            extra = f" + {len(amodal_members)} amodal" if amodal_members else ""
            log(f"{onnx_path}: ensemble of {cfg.members}{extra} (onnxruntime vs the members' mean max |diff| "
                f"{diff:.1e})", dist)
        cmap.to_json(out / f"{cfg.prefix}atlas_map.json")
    if cfg.locator == "train":
        prepared = [prepare_case(c, cmap, cfg.seed) for c in cases]
        # One network of the shipped locator's design (the shipped locator is two such networks,
        # `python -m incusreg.locator --members 2`) for the rest of the budget.
        r = SHIPPED_LOCATOR
        loc = LocatorTrainConfig(arch=r.arch, size=cfg.locator_size, samples=cfg.locator_samples, min_scale=r.min_scale,
                                 max_scale=r.max_scale, p_paste=r.p_paste, p_black=r.p_black,
                                 input_norm=cfg.input_norm, max_steps=cfg.max_steps, lr=cfg.lr,
                                 precision=cfg.precision, seed=cfg.seed, prefix=cfg.prefix)
        summary["locator"] = train_locator(prepared, loc, out, dist=dist, deadline=t_start + budget,
                                           write_summary=False)
    summary["total_seconds"] = round(time.monotonic() - t_start, 1)
    if dist.main:
        (out / f"{cfg.prefix}train_summary.json").write_text(json.dumps(summary, indent=1, default=str))
        log(f"done in {summary['total_seconds']:.0f} s", dist)
    return summary
