"""The phantom demo models: a coordinate map on the procedural ossicles phantom, synthetic frames with
procedural textures, and two small networks trained in a few minutes (``python -m incusreg.phantom``).

The phantom's canonical view is R = I (camera axes = object axes, the camera looking along the
object's +z at the incus body's −z face); training views are within ``max_tilt_deg`` (40°) of it with a
roll of at most ``max_roll_deg`` (30°) about the optical axis, a share ``p_mirror`` (0) mirrored, at 400–950 mm depth
through the microscope's camera (``incusreg.data.camera``: f = 50,000 px, 1920×1080).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from incusreg._incusreg import coordinate_map, ossicles_phantom
from incusreg.data import geometry
from incusreg.data.atlas import CoordMap
from incusreg.data.camera import FRAME_WH, microscope_K
from incusreg.data.cases import Case
from incusreg.export.metadata import contract_metadata
from incusreg.export.to_onnx import export_onnx
from incusreg.synthesis.appearance import procedural_albedo, randomise_appearance, shade, tissue_texture
from incusreg.synthesis.crops import SynthConfig, generate, random_pose
from incusreg.synthesis.ground_truth import PreparedCase
from incusreg.training import trainer
from incusreg.training.losses import coordmap_loss, mask_loss
from incusreg.training.nets import NetConfig, build_net, default_normalisation

K_DEMO = microscope_K(*FRAME_WH)
INCUS_BODY_CENTRE = np.array([0.0, 0.0, -1.3])  # the −z face of the incus-body ellipsoid (mesh crate)
DISK_RADIUS_MM = 2.2


@dataclass
class PhantomConfig:
    """What ``python -m incusreg.phantom`` is told (its options; the defaults are its)."""

    out: Path = Path("models")
    budget_min: float = 3.0  # training time of both networks (synthesis comes first), unless steps are given
    max_steps: int | None = None  # stop each network after this many steps (reproducible runs)
    coordmap_steps: int | None = None  # the coordinate-map network's steps (overrides max_steps)
    locator_steps: int | None = None  # the locator's steps (overrides max_steps)
    networks: tuple[str, ...] = ("coordmap", "locator")  # which networks to train
    samples: int = 800
    locator_samples: int = 96
    seed: int = 0
    size: int = 64
    locator_size: tuple[int, int] = (256, 144)
    max_tilt_deg: float = 40.0
    # The coordinate-map network's views: roll about the optical axis and mirroring. TTA averages the
    # network over the 8 rotations and flips of the crop, so its views must include them.
    max_roll_deg: float = 30.0
    p_mirror: float = 0.0
    # The locator's views: the demo's range (the demo frame's roll is within it)
    locator_max_roll_deg: float = 30.0
    batch: int = 16
    locator_batch: int = 8
    # Continue the coordinate-map network from a previous run's checkpoint (its
    # checkpoints/phantom_coordmap.pt) instead of fresh weights: a new warm-up and cosine schedule
    # from `coordmap_lr`, on this run's crops (another `seed` draws new ones).
    coordmap_init: Path | None = None
    coordmap_lr: float = 2e-3
    threads: int = 0  # torch CPU threads (0: the idle cores)


def phantom_map():
    """(V, F, CoordMap): region = the geodesic disk of radius DISK_RADIUS_MM around the phantom vertex
    nearest the incus body's front face; poles = the ends of the region's geodesic diameter (the Rust
    default when no poles are given), so the map spans the disk's longest extent."""
    V, F = ossicles_phantom()
    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    centre = int(np.argmin(np.linalg.norm(V - INCUS_BODY_CENTRE, axis=1)))
    lat, lon = coordinate_map(V, F, None, None, disk=(centre, DISK_RADIUS_MM))
    lat = np.asarray(lat, np.float64)
    lon = np.asarray(lon, np.float64)
    north = int(np.nanargmin(lat))
    south = int(np.nanargmax(lat))
    return V, F, CoordMap(north, south, lat, lon, F)


def phantom_case(V, F, seed: int) -> Case:
    """The phantom as a "case": a procedural background frame, the canonical pose at 600 mm."""
    rng = np.random.default_rng([seed, 424242])
    W, H = FRAME_WH
    small = tissue_texture(270, rng, None)
    frame = cv2.resize((small * 255).astype(np.uint8), (W, H), interpolation=cv2.INTER_CUBIC)
    c = V.mean(axis=0)
    R = np.eye(3)
    t = np.array([0.0, 0.0, 600.0]) - c
    return Case("phantom", Path("."), frame, np.zeros((H, W), bool), V, F, K_DEMO.copy(), R, t, [])


def prepare_phantom(case: Case, cmap: CoordMap, seed: int) -> PreparedCase:
    uv, _ = geometry.project(case.K, case.R, case.t, case.V[cmap.region])
    rng = np.random.default_rng([seed, 31337])
    return PreparedCase(case, uv, None, geometry.vertex_normals(case.V, case.F), procedural_albedo(case.V, rng),
                        np.zeros(len(case.V), bool), [])


def locator_data(pc: PreparedCase, cmap: CoordMap, wh, n: int, seed: int, max_tilt_deg: float, max_roll_deg: float):
    """Whole synthetic frames at the locator's resolution: the phantom (procedural albedo, shading) at a
    random pose and place over procedural tissue; target = the visible mapped region."""
    W, H = wh
    Ks = np.diag([W / FRAME_WH[0], H / FRAME_WH[1], 1.0]) @ K_DEMO
    imgs = np.zeros((n, H, W, 3), np.uint8)
    tgts = np.zeros((n, 1, H, W), np.float16)
    cfg = SynthConfig(max_tilt_deg=max_tilt_deg, max_roll_deg=max_roll_deg)
    lat = np.nan_to_num(cmap.lat, nan=-1.0)
    for k in range(n):
        rng = np.random.default_rng([seed, 77, k])
        D = np.eye(3)
        R0, t0 = random_pose(pc.case, cfg, rng)
        # anywhere in the middle 80 % of the frame
        z = (R0 @ pc.case.V.mean(0) + t0)[2]
        off = np.array([(rng.uniform(0.1, 0.9) * FRAME_WH[0] - K_DEMO[0, 2]) * z / K_DEMO[0, 0],
                        (rng.uniform(0.1, 0.9) * FRAME_WH[1] - K_DEMO[1, 2]) * z / K_DEMO[1, 1], 0.0])
        t0 = t0 + off
        Rv, tv = D @ R0 @ D, D @ t0
        attrs = np.concatenate([lat[:, None], pc.normals @ D, procedural_albedo(pc.case.V, rng)], 1)
        mesh_id, face_id, a, _ = geometry.render_scene([(pc.case.V @ D, pc.case.F, Rv, tv, attrs)], Ks, (W, H))
        fg = mesh_id >= 0
        region = np.zeros((H, W), bool)
        region[fg] = cmap.face_in_region[face_id[fg]]
        img = np.where(fg[..., None], shade(a[..., 4:7], a[..., 1:4] @ Rv.T, rng),
                       tissue_texture(max(W, H), rng, None)[:H, :W])
        imgs[k] = (randomise_appearance(img, rng, region, "strong") * 255 + 0.5).astype(np.uint8)
        tgts[k, 0] = region
    return imgs, tgts

def _steps(cfg: PhantomConfig, which: str) -> int | None:
    own = cfg.coordmap_steps if which == "coordmap" else cfg.locator_steps
    return own if own is not None else cfg.max_steps


def coordmap_net_config() -> NetConfig:
    """The phantom's coordinate-map network (small: the demo's model stays a few MB)."""
    return NetConfig(kind="coordmap", arch="unet", base=16, levels=3, out_channels=3)


def train_phantom_coordmap(cfg: PhantomConfig, pc: PreparedCase, cmap: CoordMap, budget_s: float,
                           init: dict | None = None) -> dict:
    """Synthesise, train and export OUT/phantom_coordmap.onnx, from the weights of the checkpoint
    `init` (read by `read_init`) when given; its summary entry."""
    t0 = time.monotonic()
    # a smooth, nearly symmetric patch: the crop's context (the processes, the malleus) tells its
    # orientation; the roll and mirroring of the views are cfg's
    synth = SynthConfig(size=cfg.size, p_real=0.0, p_transfer=0.0, max_tilt_deg=cfg.max_tilt_deg,
                        max_roll_deg=cfg.max_roll_deg, p_mirror=cfg.p_mirror, seed=cfg.seed, p_blob=0.4)
    imgs, tgts = generate([pc], cmap, synth, cfg.samples)
    t_data = time.monotonic() - t0
    print(f"phantom: {len(imgs)} coordinate-map samples in {t_data:.0f} s", file=sys.stderr)
    net_cfg = coordmap_net_config()
    # Seeded before the weights are drawn (torch's own seed differs per process), so that a run is
    # reproducible.
    torch.manual_seed(cfg.seed)
    net = build_net(net_cfg)
    if init is not None:
        net.load_state_dict(init["state_dict"])
    mean, std = default_normalisation(net_cfg)
    md = contract_metadata("coordmap", (cfg.size, cfg.size), mean, std, ["phantom"], crop_scale=synth.crop_scale,
                           coordmap_id=cmap.id)
    out = Path(cfg.out)
    meta = {"net": net_cfg.to_dict(), "synth": synth.to_dict(), "input_wh": [cfg.size, cfg.size], "onnx_metadata": md}
    res = trainer.fit(net, imgs, tgts, coordmap_loss, mean, std, budget_s, out, "phantom_coordmap", seed=cfg.seed,
                      batch=cfg.batch, lr=cfg.coordmap_lr, max_steps=_steps(cfg, "coordmap"), meta=meta)
    parity = export_onnx(net, out / "phantom_coordmap.onnx", (cfg.size, cfg.size), md)
    entry = {"steps": res.steps, "seconds": round(res.seconds, 1), "samples": len(imgs), "parity": parity,
             "synthesis_seconds": round(t_data, 1), "final": res.log[-1] if res.log else None,
             "max_roll_deg": cfg.max_roll_deg, "p_mirror": cfg.p_mirror, "lr": cfg.coordmap_lr, "seed": cfg.seed}
    if init is not None:
        entry["init"] = {"checkpoint": str(cfg.coordmap_init), "steps": int(init.get("step", 0))}
    return entry


def read_init(path: Path) -> dict:
    """A previous run's coordinate-map checkpoint. One of another architecture is refused
    (ValueError naming the file), not loaded partly."""
    if not path.is_file():
        raise ValueError(f"{path}: no such checkpoint (a previous run's checkpoints/phantom_coordmap.pt)")
    ck = torch.load(str(path), map_location="cpu", weights_only=False)
    theirs = (ck.get("meta") or {}).get("net")
    ours = coordmap_net_config().to_dict()
    if theirs != ours:
        raise ValueError(f"{path}: a checkpoint of another network ({theirs}), not the phantom's "
                         f"coordinate-map network ({ours})")
    return ck


def train_phantom_locator(cfg: PhantomConfig, pc: PreparedCase, cmap: CoordMap, budget_s: float) -> dict:
    """Synthesise, train and export OUT/phantom_locator.onnx; its summary entry."""
    t0 = time.monotonic()
    W, H = cfg.locator_size
    imgs, tgts = locator_data(pc, cmap, (W, H), cfg.locator_samples, cfg.seed, cfg.max_tilt_deg,
                              cfg.locator_max_roll_deg)
    t_data = time.monotonic() - t0
    print(f"phantom: {len(imgs)} locator frames in {t_data:.0f} s", file=sys.stderr)
    net_cfg = NetConfig(kind="locator", arch="unet", base=8, levels=4, out_channels=1)
    torch.manual_seed(cfg.seed)
    net = build_net(net_cfg)
    mean, std = default_normalisation(net_cfg)
    md = contract_metadata("locator", (W, H), mean, std, ["phantom"])
    out = Path(cfg.out)
    res = trainer.fit(net, imgs, tgts, mask_loss, mean, std, budget_s, out, "phantom_locator", seed=cfg.seed,
                      batch=cfg.locator_batch, max_steps=_steps(cfg, "locator"),
                      meta={"net": net_cfg.to_dict(), "input_wh": [W, H], "onnx_metadata": md})
    parity = export_onnx(net, out / "phantom_locator.onnx", (W, H), md)
    return {"steps": res.steps, "seconds": round(res.seconds, 1), "samples": len(imgs), "parity": parity,
            "synthesis_seconds": round(t_data, 1), "final": res.log[-1] if res.log else None,
            "max_roll_deg": cfg.locator_max_roll_deg}


def train_phantom(cfg: PhantomConfig) -> dict:
    """Synthesise, train and export the phantom networks ``cfg.networks`` and write the phantom's map
    (OUT/phantom_coordmap.onnx, OUT/phantom_locator.onnx, OUT/phantom_map.json); returns the summary,
    also written to OUT/phantom_train_summary.json."""
    unknown = set(cfg.networks) - {"coordmap", "locator"}
    if unknown or not cfg.networks:
        raise ValueError(f"networks {','.join(cfg.networks)}: expected coordmap and/or locator")
    init = None
    if cfg.coordmap_init is not None and "coordmap" in cfg.networks:
        init = read_init(Path(cfg.coordmap_init))  # refused before minutes of synthesis, not after
    torch.set_num_threads(cfg.threads or trainer.auto_threads())
    t0 = time.monotonic()
    budget = cfg.budget_min * 60  # training only
    V, F, cmap = phantom_map()
    case = phantom_case(V, F, cfg.seed)
    pc = prepare_phantom(case, cmap, cfg.seed)
    out = Path(cfg.out)
    share = {"coordmap": 0.7, "locator": 0.3} if len(cfg.networks) == 2 else {n: 1.0 for n in cfg.networks}
    summary: dict = {}
    if "coordmap" in cfg.networks:
        summary["coordmap"] = train_phantom_coordmap(cfg, pc, cmap, share["coordmap"] * budget, init)
    if "locator" in cfg.networks:
        summary["locator"] = train_phantom_locator(cfg, pc, cmap, share["locator"] * budget)
    cmap.to_json(out / "phantom_map.json")
    summary["map"] = {"north": cmap.north, "south": cmap.south, "region_vertices": int(len(cmap.region)),
                      "id": cmap.id, "disk_radius_mm": DISK_RADIUS_MM}
    summary["seed"] = cfg.seed
    summary["total_seconds"] = round(time.monotonic() - t0, 1)
    (out / "phantom_train_summary.json").write_text(json.dumps(summary, indent=1, allow_nan=False))
    print(f"phantom models in {out} ({summary['total_seconds']:.0f} s)", file=sys.stderr)
    return summary
