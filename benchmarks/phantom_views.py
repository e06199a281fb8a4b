"""The phantom demo's models on held-out phantom views: ``render_demo`` seeds no choice was made on
(1000-1019 by default; the settings of ``--refine region`` were chosen on 2000-2019), end to end (the
phantom locator) and with the true box of the visible region. Prints, per mode, the median and p75
rotation error, the median |dx| / |dy| at the ossicles' centroid (mm), the median |depth| error (%) and
the median time a frame; ``--json`` writes every view's figures.

    .venv/bin/python benchmarks/phantom_views.py --refine region
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import incusreg
from incusreg.demo.frame import render_demo
from incusreg.demo.phantom import K_DEMO, phantom_map

MODELS = Path(__file__).resolve().parents[1] / "models"


def rotation_error_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra @ Rb.T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--views", type=int, default=20)
    ap.add_argument("--refine", default="off", choices=["off", "fast", "thorough", "region"])
    ap.add_argument("--modes", default="locator,bbox", help="comma-separated: locator, bbox")
    ap.add_argument("--json", type=Path, help="write every view's figures here")
    a = ap.parse_args()
    V, F, _ = phantom_map()
    V, F = np.asarray(V, float), np.asarray(F, np.int64)
    centroid = V.mean(0)
    est = incusreg.Estimator(model=str(MODELS / "phantom_coordmap.onnx"), locator=str(MODELS / "phantom_locator.onnx"),
                             map=str(MODELS / "phantom_map.json"), refine=a.refine)
    rows = []
    for seed in range(a.first_seed, a.first_seed + a.views):
        frame, R, t, _, bbox = render_demo(seed)
        truth_c = R @ centroid + t
        for mode in a.modes.split(","):
            start = time.perf_counter()
            out = est.estimate(frame, V, F, K_DEMO, bbox=tuple(bbox) if mode == "bbox" else None)
            ms = (time.perf_counter() - start) * 1e3
            row = {"seed": seed, "mode": mode, "found": bool(out["found"]), "ms": ms}
            if out["found"]:
                Re = np.asarray(out["cam_R_m2c"], float).reshape(3, 3)
                te = np.asarray(out["cam_t_m2c"], float)
                d = Re @ centroid + te - truth_c
                row.update(rot_deg=rotation_error_deg(Re, R), dx_mm=float(d[0]), dy_mm=float(d[1]),
                           depth_percent=float(100.0 * d[2] / truth_c[2]))
            rows.append(row)
    for mode in a.modes.split(","):
        m = [r for r in rows if r["mode"] == mode]
        ok = [r for r in m if r["found"]]
        if not ok:
            print(f"{mode}: no view with a pose")
            continue
        rot = np.array([r["rot_deg"] for r in ok])
        med = lambda k: float(np.median([abs(r[k]) for r in ok]))  # noqa: E731
        print(f"{mode} (--refine {a.refine}): {len(ok)}/{len(m)} with a pose; rotation median {np.median(rot):.2f}° "
              f"(p75 {np.percentile(rot, 75):.2f}°), |dx| / |dy| {med('dx_mm'):.3f} / {med('dy_mm'):.3f} mm, "
              f"|depth| {med('depth_percent'):.2f} %, {np.median([r['ms'] for r in m]):.0f} ms a frame")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
