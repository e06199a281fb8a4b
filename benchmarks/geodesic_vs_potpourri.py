"""Fast marching: incusreg vs geometry-central (potpourri3d), side by side in one run.

Meshes: the unit icosphere with 10,242 vertices and a 10,000-vertex random sphere (the convex hull
of seeded uniform points on the sphere; about half of its triangles are obtuse). Single source
(vertex 0); accuracy is the mean relative error against the exact great-circle distance (source
excluded); time is the median wall time of repeated single-source solves.

Both tools are timed two ways: solve only (the solver built once: `incusreg.GeodesicSolver`,
`potpourri3d.MeshFastMarchingDistanceSolver`) and build + solve from (V, F) on every call
(`incusreg.geodesic_distance`). The "speed-up" column is geometry-central's median over
incusreg's for the same kind of timing. The heat method (geometry-central, prefactored) is
listed for its accuracy.

    .venv/bin/python benchmarks/geodesic_vs_potpourri.py [--repeats 21]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import potpourri3d as pp3d
from scipy.spatial import ConvexHull

import incusreg


def icosphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    t = (1.0 + 5.0**0.5) / 2.0
    verts = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
             [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    verts = [list(np.asarray(v, float) / np.linalg.norm(v)) for v in verts]
    faces = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
             [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
             [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    for _ in range(subdivisions):
        mid: dict[tuple[int, int], int] = {}

        def midpoint(a: int, b: int) -> int:
            key = (min(a, b), max(a, b))
            if key not in mid:
                p = np.add(verts[a], verts[b])
                verts.append(list(p / np.linalg.norm(p)))
                mid[key] = len(verts) - 1
            return mid[key]

        nxt = []
        for a, b, c in faces:
            ab, bc, ca = midpoint(a, b), midpoint(b, c), midpoint(c, a)
            nxt += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        faces = nxt
    return np.asarray(verts), np.asarray(faces, dtype=np.int64)


def random_sphere(n: int, seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    f = ConvexHull(p).simplices.astype(np.int64)
    # Qhull does not orient its facets; wind them all outwards (geometry-central needs a
    # consistently oriented mesh).
    n = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    inward = np.einsum("ij,ij->i", n, p[f[:, 0]]) < 0
    f[inward] = f[inward][:, [0, 2, 1]]
    return p, f


def obtuse_fraction(v: np.ndarray, f: np.ndarray) -> float:
    e = [np.sum((v[f[:, (k + 1) % 3]] - v[f[:, (k + 2) % 3]]) ** 2, axis=1) for k in range(3)]
    e = np.stack(e, axis=1)
    return float(np.mean(2 * e.max(axis=1) > e.sum(axis=1)))


def mean_relative_error(v: np.ndarray, d: np.ndarray, src: int) -> float:
    exact = np.arctan2(np.linalg.norm(np.cross(v[src], v), axis=1), v @ v[src])
    mask = np.arange(len(v)) != src
    return float(np.mean(np.abs(d[mask] - exact[mask]) / exact[mask]))


def median_time(fn, repeats: int) -> tuple[float, np.ndarray]:
    out = fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), np.asarray(out).ravel()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=21)
    args = ap.parse_args()
    meshes = {
        "icosphere 10,242": icosphere(5),
        "random sphere 10,000": random_sphere(10_000),
    }
    rows = []
    for name, (v, f) in meshes.items():
        src = 0
        face = int(np.nonzero((f == src).any(axis=1))[0][0])
        bary = [1.0 if f[face, k] == src else 0.0 for k in range(3)]
        gc = pp3d.MeshFastMarchingDistanceSolver(v, f)
        heat = pp3d.MeshHeatMethodDistanceSolver(v, f)
        ours = incusreg.GeodesicSolver(v, f)
        gc_src = [[(face, bary)]]
        t_ours, d_ours = median_time(lambda: ours.distance(src), args.repeats)
        t_ours_full, d_ours_full = median_time(lambda: incusreg.geodesic_distance(v, f, src), args.repeats)
        assert np.array_equal(d_ours, d_ours_full)
        t_gc, d_gc = median_time(lambda: gc.compute_distance(gc_src), args.repeats)
        t_gc_full, _ = median_time(
            lambda: pp3d.MeshFastMarchingDistanceSolver(v, f).compute_distance(gc_src), args.repeats
        )
        t_heat, d_heat = median_time(lambda: heat.compute_distance(src), args.repeats)
        n = len(v)
        e_ours, e_gc = mean_relative_error(v, d_ours, src), mean_relative_error(v, d_gc, src)
        obt = obtuse_fraction(v, f)
        rows += [
            (name, n, obt, "incusreg FMM, solve", e_ours, t_ours, t_gc / t_ours),
            (name, n, None, "geometry-central FMM, solve", e_gc, t_gc, None),
            (name, n, None, "incusreg FMM, build + solve", e_ours, t_ours_full, t_gc_full / t_ours_full),
            (name, n, None, "geometry-central FMM, build + solve", e_gc, t_gc_full, None),
            (name, n, None, "geometry-central heat, solve", mean_relative_error(v, d_heat, src), t_heat, None),
        ]
    print(f"{'mesh':22} {'vertices':>8} {'obtuse':>7}  {'method':36} {'mean rel err':>12} "
          f"{'median ms':>10} {'Mvert/s':>8} {'speed-up':>9}")
    for name, n, obt, method, err, t, ratio in rows:
        obt_s = f"{100 * obt:6.1f}%" if obt is not None else ""
        ratio_s = f"{ratio:8.2f}x" if ratio is not None else ""
        print(f"{name:22} {n:8d} {obt_s:>7}  {method:36} {100 * err:11.3f}% {1e3 * t:10.3f} "
              f"{n / t / 1e6:8.2f} {ratio_s:>9}")


if __name__ == "__main__":
    main()
