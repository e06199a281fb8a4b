"""The phantom demo models: a coordinate map on the procedural ossicles phantom, synthetic frames with
procedural textures, and two small networks trained in a few minutes.

    python -m incusreg.phantom --out models/ [--budget-min 3] [--seed 0]

Writes models/phantom_coordmap.onnx, models/phantom_locator.onnx and models/phantom_map.json.

The phantom's canonical view is R = I (camera axes = object axes, the camera looking along the
object's +z at the incus body's −z face); training views are within ``max_tilt_deg`` (40°) of it with a
roll of at most ``max_roll_deg`` (30°) about the optical axis, never mirrored, at 400–950 mm depth with K = [[50000, 0, 960], [0, 50000, 540], [0, 0, 1]].
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from incusreg import geometry, trainer
from incusreg.atlas import CoordMap
from incusreg.cases import Case
from incusreg.synthesis import PreparedCase, SynthConfig, generate, procedural_albedo, tissue_texture

K_DEMO = np.array([[50000.0, 0.0, 960.0], [0.0, 50000.0, 540.0], [0.0, 0.0, 1.0]])
FRAME_WH = (1920, 1080)
INCUS_BODY_CENTRE = np.array([0.0, 0.0, -1.3])  # the −z face of the incus-body ellipsoid (mesh crate)
DISK_RADIUS_MM = 2.2


def phantom_map():
    """(V, F, CoordMap): region = the geodesic disk of radius DISK_RADIUS_MM around the phantom vertex
    nearest the incus body's front face; poles = the ends of the region's geodesic diameter (the Rust
    default when no poles are given), so the map spans the disk's longest extent."""
    import incusreg

    V, F = incusreg.ossicles_phantom()
    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    centre = int(np.argmin(np.linalg.norm(V - INCUS_BODY_CENTRE, axis=1)))
    lat, lon = incusreg.coordinate_map(V, F, None, None, disk=(centre, DISK_RADIUS_MM))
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
    import cv2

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
    from incusreg.synthesis import randomise_appearance, random_pose, shade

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
        img = np.where(fg[..., None], shade(a[..., 4:7], a[..., 1:4] @ Rv.T, rng), tissue_texture(max(W, H), rng, None)[:H, :W])
        imgs[k] = (randomise_appearance(img, rng, region, "strong") * 255 + 0.5).astype(np.uint8)
        tgts[k, 0] = region
    return imgs, tgts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m incusreg.phantom", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("models"))
    ap.add_argument("--budget-min", type=float, default=3.0, help="training time of both networks (data synthesis comes first)")
    ap.add_argument("--samples", type=int, default=800)
    ap.add_argument("--locator-samples", type=int, default=96)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--locator-size", default="256,144")
    ap.add_argument("--max-tilt-deg", type=float, default=40.0)
    ap.add_argument("--max-roll-deg", type=float, default=30.0)
    a = ap.parse_args(argv)
    from incusreg.export import contract_metadata, export_onnx
    from incusreg.losses import coordmap_loss, mask_loss
    from incusreg.nets import NetConfig, build_net, default_normalisation

    import torch

    from incusreg.train import auto_threads

    torch.set_num_threads(auto_threads())
    t0 = time.monotonic()
    budget = a.budget_min * 60  # training only
    V, F, cmap = phantom_map()
    case = phantom_case(V, F, a.seed)
    pc = prepare_phantom(case, cmap, a.seed)
    # a limited roll and no mirroring: the demo shows one phantom in one orientation range, and a
    # smooth, nearly symmetric patch cannot be told apart from its rotated / mirrored self
    cfg = SynthConfig(size=a.size, p_real=0.0, p_transfer=0.0, max_tilt_deg=a.max_tilt_deg, max_roll_deg=a.max_roll_deg,
                      p_mirror=0.0, seed=a.seed, p_blob=0.4)
    imgs, tgts = generate([pc], cmap, cfg, a.samples)
    n = len(imgs)
    print(f"phantom: {n} coordinate-map samples in {time.monotonic() - t0:.0f} s", file=sys.stderr)
    W, H = (int(x) for x in a.locator_size.split(","))
    li, lt = locator_data(pc, cmap, (W, H), a.locator_samples, a.seed, a.max_tilt_deg, a.max_roll_deg)
    t_data = time.monotonic() - t0
    net_cfg = NetConfig(kind="coordmap", arch="unet", base=16, levels=3, out_channels=3)
    net = build_net(net_cfg)
    mean, std = default_normalisation(net_cfg)
    md = contract_metadata("coordmap", (a.size, a.size), mean, std, ["phantom"], crop_scale=cfg.crop_scale, coordmap_id=cmap.id)
    out = a.out
    meta = {"net": net_cfg.to_dict(), "synth": cfg.to_dict(), "input_wh": [a.size, a.size], "onnx_metadata": md}
    res = trainer.fit(net, imgs, tgts, coordmap_loss, mean, std, 0.7 * budget, out, "phantom_coordmap", seed=a.seed,
                      batch=16, meta=meta)
    d1 = export_onnx(net, out / "phantom_coordmap.onnx", (a.size, a.size), md)
    lcfg = NetConfig(kind="locator", arch="unet", base=8, levels=4, out_channels=1)
    lnet = build_net(lcfg)
    lmd = contract_metadata("locator", (W, H), mean, std, ["phantom"])
    lres = trainer.fit(lnet, li, lt, mask_loss, mean, std, 0.3 * budget, out, "phantom_locator",
                       seed=a.seed, batch=8, meta={"net": lcfg.to_dict(), "input_wh": [W, H], "onnx_metadata": lmd})
    d2 = export_onnx(lnet, out / "phantom_locator.onnx", (W, H), lmd)
    cmap.to_json(out / "phantom_map.json")
    summary = {"coordmap": {"steps": res.steps, "seconds": round(res.seconds, 1), "samples": n, "parity": d1,
                            "final": res.log[-1] if res.log else None},
               "locator": {"steps": lres.steps, "seconds": round(lres.seconds, 1), "samples": len(li), "parity": d2,
                           "final": lres.log[-1] if lres.log else None},
               "map": {"north": cmap.north, "south": cmap.south, "region_vertices": int(len(cmap.region)), "id": cmap.id,
                       "disk_radius_mm": DISK_RADIUS_MM},
               "data_seconds": round(t_data, 1), "total_seconds": round(time.monotonic() - t0, 1)}
    (out / "phantom_train_summary.json").write_text(json.dumps(summary, indent=1))
    print(f"phantom models in {out} ({summary['total_seconds']:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
