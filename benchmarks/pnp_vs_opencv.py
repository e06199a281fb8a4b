"""incusreg.solve_pnp against OpenCV's PnP solvers on identical data, in one process.

Data: points sampled uniformly by area on the authors' incus patch (triangles of
ossiclesCoordinateMapping_v2.json whose three vertices all have latitude >= 0), random rotations,
the object's centroid 400-950 mm in front of the microscope camera
K = [[50000, 0, 960], [0, 50000, 540], [0, 0, 1]] (1920x1080), projected, Gaussian pixel noise,
gross outliers displaced uniformly by up to +-200 px in u and v. A second regime uses an ordinary
camera (f = 600 px, 640x480) with the patch scaled x60 at 0.5-2 m.

A "flip" is a rotation error above 90 degrees (the mirrored pose). Times are medians per call of
process CPU time (time.process_time; every solver here is single-threaded) with wall-clock time
(time.perf_counter) alongside, on the same machine, interleaved per trial; a warm-up trial is
run and discarded first.

Run:  .venv/bin/python benchmarks/pnp_vs_opencv.py [--trials 60] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

import incusreg
from incusreg.data.camera import microscope_K
from incusreg.data.shared import data_root

REPO = Path(__file__).resolve().parents[1]
COORDMAP = data_root() / "coordmap" / "ossiclesCoordinateMapping_v2.json"
K_MICRO = microscope_K(1920, 1080)
SAME_MINIMUM_DEG = 1e-4
K_ORD = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])


def load_patch() -> tuple[np.ndarray, np.ndarray]:
    d = json.loads(COORDMAP.read_text())
    v = np.asarray(d["verts"], dtype=float)
    f = np.asarray(d["faces"], dtype=np.int64)
    lat = np.asarray(d["latitude"], dtype=float)
    keep = (lat[f] >= 0).all(axis=1)
    return v, f[keep]


def sample_surface(v: np.ndarray, f: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    tri = rng.choice(len(f), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    w = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)
    return w[:, :1] * a[tri] + w[:, 1:2] * b[tri] + w[:, 2:] * c[tri]


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def make_case(obj, K, depth_range, size_wh, noise_px, outlier_frac, rng):
    """A random pose with the centroid in view at a random depth; noisy projections with outliers."""
    R = random_rotation(rng)
    c = obj.mean(axis=0)
    z = rng.uniform(*depth_range)
    # Centroid within the middle half of the frame.
    u0 = rng.uniform(0.25, 0.75) * size_wh[0]
    v0 = rng.uniform(0.25, 0.75) * size_wh[1]
    pc = np.array([(u0 - K[0, 2]) * z / K[0, 0], (v0 - K[1, 2]) * z / K[1, 1], z])
    t = pc - R @ c
    cam = obj @ R.T + t
    uv = cam[:, :2] / cam[:, 2:] * [K[0, 0], K[1, 1]] + K[:2, 2]
    uv = uv + rng.normal(scale=noise_px, size=uv.shape)
    n_out = int(round(outlier_frac * len(obj)))
    out = rng.choice(len(obj), size=n_out, replace=False)
    uv[out] += rng.uniform(-200.0, 200.0, size=(n_out, 2))
    return R, t, uv


def rot_err_deg(R, R_gt) -> float:
    m = R @ R_gt.T
    s = np.linalg.norm([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]]) / 2
    return float(np.degrees(np.arctan2(s, (np.trace(m) - 1) / 2)))


def centroid_err_mm(R, t, R_gt, t_gt, c) -> float:
    return float(np.linalg.norm((R @ c + t) - (R_gt @ c + t_gt)))


def timed(fn):
    """(result, CPU seconds, wall seconds). CPU time of this process (all solvers here are
    single-threaded) is the figure compared: it is what a quiet machine's wall clock would show,
    and unlike wall time it is not inflated when other jobs share the cores."""
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.process_time() - c0, time.perf_counter() - w0


# --- the solvers, each returning (R, t) or None ---------------------------------------------


def ours(obj, uv, K, ransac):
    r = incusreg.solve_pnp(obj, uv, K, ransac=ransac, threshold_px=8.0, confidence=0.999, max_iterations=1000, seed=0)
    return r["cam_R_m2c"], r["cam_t_m2c"]


def cv_ransac(flag):
    def run(obj, uv, K):
        ok, rvec, tvec, _ = cv2.solvePnPRansac(
            obj, uv, K, None, iterationsCount=100, reprojectionError=8.0, confidence=0.999, flags=flag
        )
        if not ok:
            return None
        return cv2.Rodrigues(rvec)[0], tvec.ravel()

    return run


def cv_plain(flag, refine_lm=False):
    def run(obj, uv, K):
        ok, rvec, tvec = cv2.solvePnP(obj, uv, K, None, flags=flag)
        if not ok:
            return None
        if refine_lm:
            rvec, tvec = cv2.solvePnPRefineLM(obj, uv, K, None, rvec, tvec)
        return cv2.Rodrigues(rvec)[0], tvec.ravel()

    return run


def run_scenario(name, methods, trials, make, rng):
    """methods: list of (label, fn(obj, uv, K)); make(rng) -> (obj, uv, K, R_gt, t_gt)."""
    # Warm-up (page faults, lazy initialisation), not recorded.
    obj, uv, K, _, _ = make(np.random.default_rng(12345))
    for _, fn in methods:
        fn(np.ascontiguousarray(obj), np.ascontiguousarray(uv), K)
    stats = {label: {"rot": [], "tc": [], "time": [], "wall": [], "fail": 0} for label, _ in methods}
    for _ in range(trials):
        obj, uv, K, R_gt, t_gt = make(rng)
        obj = np.ascontiguousarray(obj, dtype=np.float64)
        uv = np.ascontiguousarray(uv, dtype=np.float64)
        c = obj.mean(axis=0)
        for label, fn in methods:
            out, dt, wall = timed(lambda: fn(obj, uv, K))
            s = stats[label]
            s["time"].append(dt)
            s["wall"].append(wall)
            if out is None:
                s["fail"] += 1
                s["rot"].append(180.0)
                s["tc"].append(np.inf)
                continue
            R, t = out
            s["rot"].append(rot_err_deg(R, R_gt))
            s["tc"].append(centroid_err_mm(R, t, R_gt, t_gt, c))
    print(f"\n## {name}  ({trials} trials)\n")
    print(
        "| method | median rot err (deg) | p90 rot err (deg) | median centroid err (mm) | flips (>90 deg) "
        "| failures | median CPU time (ms) | median wall time (ms) |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    summary = {}
    for label, _ in methods:
        s = stats[label]
        rot = np.array(s["rot"])
        summary[label] = {
            "rot": float(np.median(rot)),
            "flips": int((rot > 90).sum()),
            "time": float(np.median(s["time"])) * 1e3,
            "tc": float(np.median(s["tc"])),
        }
        print(
            f"| {label} | {np.median(rot):.4f} | {np.percentile(rot, 90):.4f} | {np.median(s['tc']):.3f} | "
            f"{summary[label]['flips']} | {s['fail']} | {summary[label]['time']:.3f} | "
            f"{np.median(s['wall']) * 1e3:.3f} |"
        )
    return summary


def check(label, ok, detail):
    print(f"- [{'PASS' if ok else 'FAIL'}] {label}: {detail}")
    return ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if not COORDMAP.exists():
        print(f"the shared data is missing: {COORDMAP}", file=sys.stderr)
        return 2
    v, f = load_patch()
    rng = np.random.default_rng(args.seed)
    print(f"incusreg {incusreg.__version__}, OpenCV {cv2.__version__}, numpy {np.__version__}")
    print(f"incus patch: {len(f)} triangles; K = diag(50000, 50000) + (960, 540); depth 400-950 mm")
    ok = True

    # 1. The microscope with 30 % gross outliers.
    def make_outliers(rng):
        obj = sample_surface(v, f, 2000, rng)
        R, t, uv = make_case(obj, K_MICRO, (400, 950), (1920, 1080), 2.0, 0.30, rng)
        return obj, uv, K_MICRO, R, t

    m1 = [
        ("incusreg RANSAC", lambda o, u, K: ours(o, u, K, True)),
        ("OpenCV RANSAC EPNP", cv_ransac(cv2.SOLVEPNP_EPNP)),
        ("OpenCV RANSAC ITERATIVE", cv_ransac(cv2.SOLVEPNP_ITERATIVE)),
    ]
    s1 = run_scenario("microscope, n = 2000, 2 px noise, 30 % outliers (+-200 px)", m1, args.trials, make_outliers, rng)
    cv_best = min(("OpenCV RANSAC EPNP", "OpenCV RANSAC ITERATIVE"), key=lambda k: s1[k]["rot"])
    cv_fast = min(s1["OpenCV RANSAC EPNP"]["time"], s1["OpenCV RANSAC ITERATIVE"]["time"])
    ours1 = s1["incusreg RANSAC"]
    print()
    ok &= check("0 flips", ours1["flips"] == 0, f"{ours1['flips']} flips in {args.trials} trials")
    ok &= check(
        "accuracy within 5 % of the better OpenCV RANSAC",
        ours1["rot"] <= 1.05 * s1[cv_best]["rot"],
        f"median {ours1['rot']:.4f} deg vs {cv_best} {s1[cv_best]['rot']:.4f} deg "
        f"(ratio {ours1['rot'] / s1[cv_best]['rot']:.3f})",
    )
    ok &= check(
        ">= 2x faster than the faster OpenCV RANSAC",
        cv_fast >= 2 * ours1["time"],
        f"{ours1['time']:.3f} ms vs {cv_fast:.3f} ms (speed-up {cv_fast / ours1['time']:.2f}x)",
    )

    # 2. Outlier-free microscope, 1-5 px noise.
    for n in (100, 1000, 4096):

        def make_clean(rng, n=n):
            obj = sample_surface(v, f, n, rng)
            R, t, uv = make_case(obj, K_MICRO, (400, 950), (1920, 1080), rng.uniform(1, 5), 0.0, rng)
            return obj, uv, K_MICRO, R, t

        m2 = [
            ("incusreg (no RANSAC)", lambda o, u, K: ours(o, u, K, False)),
            ("OpenCV EPNP", cv_plain(cv2.SOLVEPNP_EPNP)),
            ("OpenCV EPNP + RefineLM", cv_plain(cv2.SOLVEPNP_EPNP, refine_lm=True)),
            ("OpenCV ITERATIVE", cv_plain(cv2.SOLVEPNP_ITERATIVE)),
        ]
        s2 = run_scenario(f"microscope, outlier-free, n = {n}, 1-5 px noise", m2, args.trials, make_clean, rng)
        o2 = s2["incusreg (no RANSAC)"]
        ref = s2["OpenCV EPNP + RefineLM"]
        print()
        # Both end at the same least-squares minimum; their medians then differ only by the two
        # LMs' stopping tolerances (~1e-6 deg), so "<=" is judged to SAME_MINIMUM_DEG.
        ok &= check(
            f"n={n}: error <= OpenCV EPnP + RefineLM",
            o2["rot"] <= ref["rot"] + SAME_MINIMUM_DEG,
            f"median {o2['rot']:.6f} vs {ref['rot']:.6f} deg (ratio {o2['rot'] / ref['rot']:.4f})",
        )
        ok &= check(
            f"n={n}: time <= OpenCV EPnP alone",
            o2["time"] <= s2["OpenCV EPNP"]["time"],
            f"{o2['time']:.3f} vs {s2['OpenCV EPNP']['time']:.3f} ms",
        )
        ok &= check(
            f"n={n}: 0 flips (OpenCV ITERATIVE: {s2['OpenCV ITERATIVE']['flips']})",
            o2["flips"] == 0,
            f"{o2['flips']} flips",
        )

    # 3. The ordinary regime: f = 600 px, the patch scaled x60 (~0.3 m across) at 0.5-2 m.
    def make_ordinary(rng, outliers):
        obj = sample_surface(v, f, 1000, rng) * 60.0
        R, t, uv = make_case(obj, K_ORD, (500, 2000), (640, 480), 2.0, outliers, rng)
        return obj, uv, K_ORD, R, t

    m3 = [
        ("incusreg (no RANSAC)", lambda o, u, K: ours(o, u, K, False)),
        ("OpenCV EPNP + RefineLM", cv_plain(cv2.SOLVEPNP_EPNP, refine_lm=True)),
        ("OpenCV ITERATIVE", cv_plain(cv2.SOLVEPNP_ITERATIVE)),
    ]
    s3 = run_scenario("ordinary camera f = 600 px, n = 1000, 2 px noise, no outliers", m3, args.trials,
                      lambda r: make_ordinary(r, 0.0), rng)
    m4 = [
        ("incusreg RANSAC", lambda o, u, K: ours(o, u, K, True)),
        ("OpenCV RANSAC EPNP", cv_ransac(cv2.SOLVEPNP_EPNP)),
        ("OpenCV RANSAC ITERATIVE", cv_ransac(cv2.SOLVEPNP_ITERATIVE)),
    ]
    s4 = run_scenario("ordinary camera f = 600 px, n = 1000, 2 px noise, 30 % outliers", m4, args.trials,
                      lambda r: make_ordinary(r, 0.3), rng)
    print()
    best3 = min(s3["OpenCV EPNP + RefineLM"]["rot"], s3["OpenCV ITERATIVE"]["rot"])
    ok &= check("ordinary, outlier-free: parity (within 5 %)", s3["incusreg (no RANSAC)"]["rot"] <= 1.05 * best3,
                f"{s3['incusreg (no RANSAC)']['rot']:.4f} vs {best3:.4f} deg")
    best4 = min(s4["OpenCV RANSAC EPNP"]["rot"], s4["OpenCV RANSAC ITERATIVE"]["rot"])
    ok &= check("ordinary, 30 % outliers: parity (within 5 %)", s4["incusreg RANSAC"]["rot"] <= 1.05 * best4,
                f"{s4['incusreg RANSAC']['rot']:.4f} vs {best4:.4f} deg")
    print("\nall targets met" if ok else "\nsome targets missed")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
