"""Latency of `incusreg pose` over a 30-frame 1920×1080 sequence, per stage (median and p90).

    python benchmarks/infer_latency.py [--case 5997] [--frames 30] [--model M --locator L --map J]
        [--refine fast] [--tta]     # the accuracy mode: render-and-compare refinement, 8× TTA

The sequence is a shared case's frame panned by a few pixels per frame (so no two frames are equal);
the binary loads the models once and reports `timings_ms` per frame (`total` excludes decoding and
file I/O). Without --model the binary's built-in models are used; with --untrained, networks of the
training defaults (UNet base 16 / 3 levels at 64×64, locator UNet base 8 / 4 levels at 256×144) with
untrained weights are exported first: the same graphs, so the same cost, as trained ones. Needs
../shared/data/ossicles.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

import incusreg
from incusreg.data.crop import CROP_SCALE
from incusreg.data.shared import data_root

REPO = Path(__file__).resolve().parents[1]
DATA = data_root()


def export_untrained(tmp: Path, case: Path) -> tuple[str, str, str]:
    """Default-architecture networks with random weights, and the authors' incus-patch map as the atlas
    map they are declared to regress (so the binary's coordmap-id check passes)."""
    # torch and the training code only for --untrained: the timing itself needs neither
    import torch

    from incusreg.export.metadata import contract_metadata
    from incusreg.export.to_onnx import export_onnx
    from incusreg.training.nets import NetConfig, build_net

    torch.manual_seed(0)
    v2 = json.loads((DATA / "coordmap" / "ossiclesCoordinateMapping_v2.json").read_text())
    # Two vertices carry longitude 0 with latitude −1: outside the patch like the rest.
    inside = [a >= 0 and b >= 0 for a, b in zip(v2["latitude"], v2["longitude"])]
    lat = [x if ok else None for x, ok in zip(v2["latitude"], inside)]
    lon = [x if ok else None for x, ok in zip(v2["longitude"], inside)]
    region = [i for i, x in enumerate(lat) if x is not None]
    F = np.array(v2["faces"], dtype=np.int64)
    cid = incusreg.coordmap_id(F, 2315, 1084, region)
    amap = tmp / "map.json"
    amap.write_text(json.dumps({"north": 2315, "south": 1084, "latitude": lat, "longitude": lon, "meridian": []}))
    cnet = build_net(NetConfig(kind="coordmap", arch="unet", base=16, levels=3, out_channels=3), pretrained=False)
    cmd = contract_metadata("coordmap", (64, 64), (0.5,) * 3, (0.25,) * 3, ["untrained"], crop_scale=CROP_SCALE,
                            coordmap_id=cid)
    export_onnx(cnet, tmp / "coordmap.onnx", (64, 64), cmd, check=False)
    lnet = build_net(NetConfig(kind="locator", arch="unet", base=8, levels=4, out_channels=1), pretrained=False)
    lmd = contract_metadata("locator", (256, 144), (0.5,) * 3, (0.25,) * 3, ["untrained"])
    export_onnx(lnet, tmp / "locator.onnx", (256, 144), lmd, check=False)
    return str(tmp / "coordmap.onnx"), str(tmp / "locator.onnx"), str(amap)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default="5997")
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--bin", default=os.environ.get("INCUSREG_BIN", str(REPO / "target" / "release" / "incusreg")))
    ap.add_argument("--model")
    ap.add_argument("--locator")
    ap.add_argument("--map")
    ap.add_argument("--mask", action="store_true", help="use the case's hand mask instead of the locator")
    ap.add_argument("--threads", type=int)
    ap.add_argument("--untrained", action="store_true", help="time untrained networks of the default architectures")
    ap.add_argument("--refine", choices=("off", "fast", "thorough"), default="off")
    ap.add_argument("--tta", action="store_true")
    ap.add_argument("--silhouette-weight", type=float, help="the refinement's contour term (0: off)")
    ap.add_argument("--depth", help="MM[,SIGMA]: a measured depth for the refinement (pose --depth)")
    a = ap.parse_args()
    case = DATA / "cases" / a.case
    if not case.is_dir():
        print(f"no shared data at {case}", file=sys.stderr)
        return 2
    frame = np.asarray(Image.open(case / "frame.png").convert("RGB"))
    with tempfile.TemporaryDirectory() as tmp:
        if a.untrained:
            a.model, a.locator, a.map = export_untrained(Path(tmp), case)
        paths = []
        for i in range(a.frames):
            p = Path(tmp) / f"f{i:04d}.png"
            Image.fromarray(np.roll(frame, (i % 5, i % 7), axis=(0, 1))).save(p)
            paths.append(p)
        cmd = [a.bin, "pose", *map(str, paths), "--mesh", str(case / "ossicles.obj"),
               "--camera", str(DATA / "camera.json")]
        for flag in ("model", "locator", "map", "threads", "silhouette_weight", "depth"):
            if getattr(a, flag) is not None:
                cmd += [f"--{flag.replace('_', '-')}", str(getattr(a, flag))]
        if a.mask:
            cmd += ["--mask", str(case / "hand_mask.png")]
        cmd += ["--refine", a.refine] + (["--tta"] if a.tta else [])
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            print(proc.stderr.strip(), file=sys.stderr)
            return proc.returncode
    frames = json.loads(proc.stdout)["frames"]
    found = sum(f["found"] for f in frames)
    print(f"case {a.case}: {len(frames)} frames of {frame.shape[1]}×{frame.shape[0]}, {found} with a pose")
    print(f"{'stage':<12}{'median ms':>10}{'p90 ms':>10}")
    stages = ["decode", "locate", "unet", "correspond", "pnp"] + (["refine"] if a.refine != "off" else []) + ["total"]
    for stage in stages:
        v = sorted(f["timings_ms"].get(stage, 0.0) for f in frames)
        print(f"{stage:<12}{statistics.median(v):>10.2f}{v[int(0.9 * (len(v) - 1))]:>10.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
