"""Every shared real case through `incusreg pose`: rotation and x / y / depth error against the
ground truth (translation at the ossicles' centroid, camera axes), inliers, and overlays.

    python benchmarks/infer_cases.py --model 'runs/loo_{case}/coordmap.onnx' \
        [--locator 'runs/loo_{case}/locator.onnx'] [--map models/atlas_map.json] [--mask] [--out runs/pose]

`{case}` in a model path is replaced by the held-out case, so leave-one-case-out models (trained
without that case) are evaluated on it. Overlays (ossicles, facial nerve, chorda) go to --out.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from incusreg.data.shared import data_root

REPO = Path(__file__).resolve().parents[1]
DATA = data_root()
CASES = ("5997", "6088", "6742")


def read_pose(path: Path) -> np.ndarray:
    rows = [ln.split() for ln in path.read_text().splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    return np.array(rows, dtype=float)


def read_obj_vertices(path: Path) -> np.ndarray:
    return np.array([ln.split()[1:4] for ln in path.read_text().splitlines() if ln.startswith("v ")], dtype=float)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", default=os.environ.get("INCUSREG_BIN", str(REPO / "target" / "release" / "incusreg")))
    ap.add_argument("--model")
    ap.add_argument("--locator")
    ap.add_argument("--map")
    ap.add_argument("--mask", action="store_true", help="use the hand mask instead of the locator")
    ap.add_argument("--out", default=str(REPO / "runs" / "pose"))
    a = ap.parse_args()
    if not DATA.is_dir():
        print(f"no shared data at {DATA}", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"{'case':<6}{'found':>6}{'rot °':>8}{'x mm':>8}{'y mm':>8}{'z mm':>9}{'inliers':>9}{'corr':>6}"
          f"{'total ms':>10}")
    for case in CASES:
        d = DATA / "cases" / case
        cmd = [a.bin, "pose", str(d / "frame.png"), "--mesh", str(d / "ossicles.obj"),
               "--camera", str(DATA / "camera.json"), "--overlay", str(out / f"{case}_overlay.png"),
               "--anatomy", str(d / "facial_nerve.obj"), str(d / "chorda.obj")]
        for flag in ("model", "locator", "map"):
            v = getattr(a, flag)
            if v is not None:
                cmd += [f"--{flag}", v.replace("{case}", case)]
        if a.mask:
            cmd += ["--mask", str(d / "hand_mask.png")]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.stdout.strip().startswith("{"):
            entry = json.loads(proc.stdout)["frames"][0]
        else:
            print(f"{case:<6} error: {proc.stderr.strip()}")
            continue
        (out / f"{case}.json").write_text(json.dumps(entry, indent=1))
        if not entry["found"]:
            print(f"{case:<6}{'no':>6}  {entry['reason']}")
            continue
        gt = read_pose(d / "gt_cam_T_obj.txt")
        T = np.array(entry["cam_T_obj"])
        c = read_obj_vertices(d / "ossicles.obj").mean(axis=0)
        dR = T[:3, :3].T @ gt[:3, :3]
        rot = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(dR) - 1) / 2))))
        dt = (T[:3, :3] @ c + T[:3, 3]) - (gt[:3, :3] @ c + gt[:3, 3])
        print(f"{case:<6}{'yes':>6}{rot:>8.2f}{dt[0]:>8.3f}{dt[1]:>8.3f}{dt[2]:>9.2f}{entry['inliers']:>9}"
              f"{entry['correspondences']:>6}{entry['timings_ms']['total']:>10.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
