"""The training loop shared by both networks: a wall-clock budget, cosine learning rate over that
budget, bf16 autocast where the hardware supports it (CUDA, or CPUs with AVX512-BF16/AMX), CUDA when
present, DistributedDataParallel under ``torchrun``, checkpoints and a JSON loss log."""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.distributed as tdist
from torch import nn

from incusreg.training.nets import NetConfig, build_net
from incusreg.training.randconv import random_convolution


@dataclass
class Dist:
    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        return self.rank == 0


def init_distributed() -> Dist:
    """torchrun sets WORLD_SIZE/RANK/LOCAL_RANK; NCCL on GPUs, gloo on CPUs."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return Dist()
    backend = "nccl" if torch.cuda.is_available() else "gloo"
    if not tdist.is_initialized():
        tdist.init_process_group(backend)
    local = int(os.environ.get("LOCAL_RANK", "0"))
    if torch.cuda.is_available():
        torch.cuda.set_device(local)
    return Dist(tdist.get_rank(), tdist.get_world_size(), local)


def close_distributed() -> None:
    """End the process group ``init_distributed`` started under torchrun, if any."""
    if int(os.environ.get("WORLD_SIZE", "1")) > 1 and tdist.is_initialized():
        tdist.destroy_process_group()


def auto_threads() -> int:
    """Torch CPU threads: the cores not already busy. OpenMP threads spin-wait, so on a loaded machine
    two threads are several times slower than one (measured: 7.3 s vs 0.93 s per step)."""
    n = os.cpu_count() or 1
    try:
        busy = os.getloadavg()[0]
    except OSError:
        busy = 0.0
    return max(1, min(n, int(n - busy + 0.5)))


def log(msg: str, dist: Dist | None = None) -> None:
    """A progress line on stderr, from the main rank only."""
    if dist is None or dist.main:
        print(msg, file=sys.stderr, flush=True)


def pick_device(d: Dist) -> torch.device:
    return torch.device(f"cuda:{d.local_rank}") if torch.cuda.is_available() else torch.device("cpu")


def cpu_has_bf16() -> bool:
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return "avx512_bf16" in flags or "amx_bf16" in flags


def autocast_dtype(device: torch.device, precision: str) -> torch.dtype | None:
    if precision == "fp32":
        return None
    if device.type == "cuda":
        return torch.bfloat16 if torch.cuda.is_bf16_supported() else None
    if precision == "bf16" or cpu_has_bf16():
        return torch.bfloat16
    return None


class Progress:
    """A one-line progress bar on stderr (no dependency); silent when not the main rank."""

    def __init__(self, label: str, total: float, enabled: bool = True):
        self.label, self.total, self.enabled = label, total, enabled
        self.t0 = time.monotonic()
        self.last = 0.0

    def update(self, done: float, extra: str = "", force: bool = False) -> None:
        now = time.monotonic()
        if not self.enabled or (not force and now - self.last < 0.5):
            return
        self.last = now
        frac = min(done / self.total, 1.0) if self.total else 1.0
        bar = "#" * int(frac * 30)
        sys.stderr.write(f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}% {now - self.t0:6.0f}s {extra}")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


@dataclass
class FitResult:
    steps: int
    seconds: float
    log: list


def fit(
    net: nn.Module,
    images: np.ndarray,  # N×H×W×3 uint8
    targets: np.ndarray,  # N×C×H×W float16
    loss_fn,
    mean, std,
    budget_s: float,
    out_dir: Path,
    name: str,
    seed: int = 0,
    batch: int = 32,
    lr: float = 2e-3,
    max_steps: int | None = None,
    precision: str = "auto",
    ckpt_every_s: float = 120.0,
    meta: dict | None = None,
    dist: Dist | None = None,
    encoder_lr_scale: float = 1.0,
    randconv_p: float = 0.0,
) -> FitResult:
    """Train ``net`` on the in-memory data set until the time budget (or max_steps) is spent.
    Under DDP each rank draws its own batches (seed + rank) and gradients are averaged.
    ``randconv_p`` > 0 passes that share of each batch's images through random convolutions
    (``incusreg.training.randconv``) before normalisation."""
    dist = dist or Dist()
    device = pick_device(dist)
    torch.manual_seed(seed + dist.rank)
    rng = np.random.default_rng([seed, dist.rank])
    aug_gen = torch.Generator().manual_seed(seed * 1009 + dist.rank)
    net.to(device)
    model = net
    if dist.world > 1:
        model = nn.parallel.DistributedDataParallel(net,
                                                    device_ids=[dist.local_rank] if device.type == "cuda" else None)
    enc_params = [p for n, p in net.named_parameters() if n.startswith("encoder.") and p.requires_grad]
    other = [p for n, p in net.named_parameters() if not n.startswith("encoder.") and p.requires_grad]
    groups = [{"params": other, "lr": lr}]
    if enc_params:
        groups.append({"params": enc_params, "lr": lr * encoder_lr_scale})
    opt = torch.optim.AdamW(groups, weight_decay=1e-4)
    base_lrs = [g["lr"] for g in opt.param_groups]
    amp = autocast_dtype(device, precision)
    m = torch.tensor(mean, dtype=torch.float32, device=device).view(1, 3, 1, 1)
    s = torch.tensor(std, dtype=torch.float32, device=device).view(1, 3, 1, 1)
    imgs_t = torch.from_numpy(images)
    tgts_t = torch.from_numpy(targets)
    out_dir.mkdir(parents=True, exist_ok=True)
    ckpt_dir = out_dir / "checkpoints"
    log: list[dict] = []
    prog = Progress(f"train {name}", max_steps if max_steps else budget_s, dist.main)
    t0 = time.monotonic()
    last_ckpt = t0
    step = 0
    n = len(images)
    net.train()
    while True:
        elapsed = time.monotonic() - t0
        if (max_steps is not None and step >= max_steps) or (max_steps is None and elapsed >= budget_s):
            break
        frac = step / max_steps if max_steps else elapsed / budget_s
        warm = min(1.0, (step + 1) / 50)
        for g, b in zip(opt.param_groups, base_lrs):
            g["lr"] = b * warm * 0.5 * (1 + math.cos(math.pi * min(frac, 1.0)))
        idx = torch.from_numpy(rng.integers(0, n, min(batch, n)))
        x = imgs_t[idx].to(device).permute(0, 3, 1, 2).float().div_(255)
        x = random_convolution(x, randconv_p, aug_gen).sub_(m).div_(s)
        y = tgts_t[idx].to(device).float()
        with torch.autocast(device.type, dtype=amp, enabled=amp is not None):
            pred = model(x)
        losses = loss_fn(pred.float(), y)
        opt.zero_grad(set_to_none=True)
        losses["loss"].backward()
        nn.utils.clip_grad_norm_(net.parameters(), 5.0)
        opt.step()
        step += 1
        rec = {"step": step, "t": round(time.monotonic() - t0, 2), "lr": opt.param_groups[0]["lr"]}
        rec.update({k: float(v.detach()) for k, v in losses.items()})
        log.append(rec)
        prog.update(step if max_steps else time.monotonic() - t0, f"step {step} loss {rec['loss']:.4f}")
        if dist.main and time.monotonic() - last_ckpt > ckpt_every_s:
            save_checkpoint(net, ckpt_dir / f"{name}.pt", step, meta)
            last_ckpt = time.monotonic()
    prog.update(step, f"step {step} loss {log[-1]['loss'] if log else float('nan'):.4f}", force=True)
    prog.close()
    net.eval()
    seconds = time.monotonic() - t0
    if dist.main:
        save_checkpoint(net, ckpt_dir / f"{name}.pt", step, meta)
        record = {"name": name, "steps": step, "seconds": seconds, "autocast": str(amp), "device": str(device),
                  "world": dist.world, "log": log}
        (out_dir / f"{name}_log.json").write_text(json.dumps(record))
    return FitResult(step, seconds, log)


def save_checkpoint(net: nn.Module, path: Path, step: int, meta: dict | None) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    torch.save({"state_dict": net.state_dict(), "step": step, "meta": meta or {}}, tmp)
    os.replace(tmp, path)


def net_from_checkpoint(path: Path) -> tuple[nn.Module, dict]:
    """The network a checkpoint holds (rebuilt from its ``meta["net"]``, in eval mode) and its meta."""
    ck = torch.load(str(path), map_location="cpu", weights_only=False)
    meta = ck["meta"]
    net = build_net(NetConfig(**meta["net"]), pretrained=False)
    net.load_state_dict(ck["state_dict"])
    return net.eval(), meta
