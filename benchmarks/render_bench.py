"""Rasterizer speed from Python, against OpenCV in the same run.

1. A full 1920x1080 render of the ossicles of case 5997 at its ground-truth pose with
   ``incusreg.render`` (mask, depth, face ids, barycentrics), against OpenCV drawing the same
   projected triangles with ``cv2.fillConvexPoly`` (a silhouette only: no depth, no ids); the two
   masks' IoU is printed as a sanity check.
2. 64x64 crops of the incus patch with the authors' (mu, nu) map as attributes, K zoomed so that the
   patch spans ~56 px (as a training crop sees it), rendered from 2 threads (the GIL is released):
   crops per second.

Run: ``.venv/bin/python benchmarks/render_bench.py`` (needs ../shared/data/ossicles).
"""

from __future__ import annotations

import json
import statistics
import threading
import time
from pathlib import Path

import cv2
import numpy as np

import incusreg
from incusreg.data.shared import data_root

DATA = data_root()


def read_obj(path: Path):
    V, F = [], []
    for line in open(path):
        if line.startswith("v "):
            V.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            F.append([int(x.split("/")[0]) - 1 for x in line.split()[1:4]])
    return np.array(V), np.array(F, dtype=np.int64)


def median_ms(f, n: int) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def main() -> None:
    case = DATA / "cases" / "5997"
    V, F = read_obj(case / "ossicles.obj")
    T = np.loadtxt(case / "gt_cam_T_obj.txt")
    R, t = T[:3, :3], T[:3, 3]
    K = np.array(json.loads((DATA / "camera.json").read_text())["K"])
    size = (1920, 1080)

    ours = median_ms(lambda: incusreg.render(V, F, K, R, t, size), 30)
    cam = V @ R.T + t
    uv = cam[:, :2] / cam[:, 2:] * K[[0, 1], [0, 1]] + K[:2, 2]
    # fillPoly samples pixel centres at integer coordinates: shift by 0.5 and use 8 fractional bits.
    pts = np.round((uv - 0.5) * 256).astype(np.int32)[F]

    tris = list(pts)

    def opencv():
        # One convex fill per triangle (fillPoly's even-odd rule would cancel overlaps).
        mask = np.zeros((1080, 1920), np.uint8)
        for tri in tris:
            cv2.fillConvexPoly(mask, tri, 1, lineType=cv2.LINE_8, shift=8)
        return mask

    ref = median_ms(opencv, 30)
    a, b = incusreg.render(V, F, K, R, t, size)["mask"], opencv().astype(bool)
    iou = (a & b).sum() / (a | b).sum()
    print(f"full 1920x1080 render, case 5997 ossicles ({len(V)} v / {len(F)} t):")
    print(f"  incusreg.render (mask, depth, ids, barycentrics): median {ours:.2f} ms")
    print(f"  cv2.fillConvexPoly per triangle (silhouette only): median {ref:.2f} ms")
    print(f"  ratio incusreg / OpenCV = {ours / ref:.2f}; silhouette IoU {iou:.4f}")

    m = json.loads((DATA / "coordmap" / "ossiclesCoordinateMapping_v2.json").read_text())
    attrs = np.stack([m["latitude"], m["longitude"]], -1)
    attrs[attrs < 0] = np.nan
    patch = uv[np.isfinite(attrs[:, 0])]
    lo, hi = patch.min(0), patch.max(0)
    s = 56.0 / (hi - lo).max()
    Kz = K.copy()
    Kz[:2] *= s
    w, h = int(1920 * s), int(1080 * s)
    cx, cy = (lo + hi) / 2 * s
    roi = (int(np.clip(round(cx - 32), 0, w - 64)), int(np.clip(round(cy - 32), 0, h - 64)), 64, 64)
    one = incusreg.render(V, F, Kz, R, t, (w, h), attributes=attrs, roi=roi)
    per = median_ms(lambda: incusreg.render(V, F, Kz, R, t, (w, h), attributes=attrs, roi=roi), 300)
    n_per_thread = 2000

    def work():
        for _ in range(n_per_thread):
            incusreg.render(V, F, Kz, R, t, (w, h), attributes=attrs, roi=roi)

    threads = [threading.Thread(target=work) for _ in range(2)]
    t0 = time.perf_counter()
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    rate = 2 * n_per_thread / (time.perf_counter() - t0)
    print(f"64x64 incus crops (image {w}x{h}, roi {roi}, {one['mask'].sum()} covered px, mu/nu attributes):")
    print(f"  one thread: median {per * 1e3:.0f} us per crop; 2 threads: {rate:.0f} crops/s")


if __name__ == "__main__":
    main()
