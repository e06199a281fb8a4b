"""`incusreg.geodesic_distance` and `incusreg.coordinate_map`."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest

incusreg = pytest.importorskip("incusreg")


def icosphere(subdivisions: int):
    t = (1.0 + 5.0**0.5) / 2.0
    verts = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
             [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    verts = [list(np.asarray(v, float) / np.linalg.norm(v)) for v in verts]
    faces = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
             [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
             [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    for _ in range(subdivisions):
        mid = {}

        def m(a, b):
            k = (min(a, b), max(a, b))
            if k not in mid:
                p = np.add(verts[a], verts[b])
                verts.append(list(p / np.linalg.norm(p)))
                mid[k] = len(verts) - 1
            return mid[k]

        faces = [x for a, b, c in faces for x in
                 ([a, m(a, b), m(c, a)], [b, m(b, c), m(a, b)], [c, m(c, a), m(b, c)], [m(a, b), m(b, c), m(c, a)])]
    return np.asarray(verts), np.asarray(faces)


def test_distance_matches_great_circles_with_any_dtypes():
    v, f = icosphere(4)
    exact = np.arctan2(np.linalg.norm(np.cross(v[0], v), axis=1), v @ v[0])
    for vv, ff, src in [(v, f, 0), (v.astype(np.float32), f.astype(np.int32), [0]),
                        (v, f.astype(np.uint32), np.array([0], np.int16))]:
        d = incusreg.geodesic_distance(vv, ff, src)
        assert d.dtype == np.float64 and d.shape == (len(v),)
        rel = np.abs(d[1:] - exact[1:]) / exact[1:]
        assert rel.mean() < 0.005, rel.mean()


def test_unreachable_vertices_are_inf_and_point_sources_work():
    v, f = icosphere(2)
    v2 = np.vstack([v, v + [4.0, 0, 0]])
    f2 = np.vstack([f, f + len(v)])
    d = incusreg.geodesic_distance(v2, f2, 0)
    assert np.all(np.isfinite(d[: len(v)])) and np.all(np.isinf(d[len(v):]))
    d_point = incusreg.geodesic_distance(v, f, triangles=[0], barycentric=[[1.0, 0.0, 0.0]])
    d_vert = incusreg.geodesic_distance(v, f, int(f[0, 0]))
    assert np.allclose(d_point, d_vert)


def test_bad_input_raises_value_error():
    v, f = icosphere(1)
    with pytest.raises(ValueError, match="out of range"):
        incusreg.geodesic_distance(v, f, 10_000)
    with pytest.raises(ValueError):
        incusreg.geodesic_distance(v, f, -1)
    bad = v.copy()
    bad[2, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        incusreg.geodesic_distance(bad, f, 0)
    with pytest.raises(ValueError, match="empty"):
        incusreg.geodesic_distance(np.zeros((0, 3)), np.zeros((0, 3), int), 0)
    with pytest.raises(ValueError, match="same vertex"):
        incusreg.coordinate_map(v, f, 0, 0)


def test_coordinate_map_on_the_authors_patch(shared_data):
    d = json.loads((shared_data / "coordmap/ossiclesCoordinateMapping_v2.json").read_text())
    v, f, lat_a, lon_a = (np.asarray(d[k]) for k in ("verts", "faces", "latitude", "longitude"))
    patch = np.nonzero(lat_a >= 0)[0]
    lat, lon = incusreg.coordinate_map(v, f, 2315, 1084, region=patch)
    outside = np.ones(len(v), bool)
    outside[patch] = False
    assert np.all(np.isnan(lat[outside])) and np.all(np.isnan(lon[outside]))
    assert np.mean(np.abs(lat[patch] - lat_a[patch])) <= 0.04
    def rank(x):
        return np.argsort(np.argsort(x))

    assert abs(np.corrcoef(rank(lon[patch]), rank(lon_a[patch]))[0, 1]) >= 0.9
    # Whole surface, default poles: defined everywhere.
    lat_w, lon_w = incusreg.coordinate_map(v, f)
    assert np.all(np.isfinite(lat_w)) and np.all(np.isfinite(lon_w))


def test_gil_is_released():
    """A Python thread keeps running while the solve is in Rust (it would stall if the GIL were held)."""
    import time

    v, f = icosphere(6)
    ticks = 0
    stop = threading.Event()

    def count():
        nonlocal ticks
        while not stop.is_set():
            ticks += 1

    t = threading.Thread(target=count)
    t.start()
    try:
        time.sleep(0.2)
        base_rate = ticks / 0.2
        before = ticks
        t0 = time.perf_counter()
        for _ in range(10):
            incusreg.geodesic_distance(v, f, 0)
        elapsed = time.perf_counter() - t0
        during = ticks - before
    finally:
        stop.set()
        t.join()
    # Held, the counter would only run in the short gaps between calls (a few per cent).
    assert during > 0.25 * base_rate * elapsed, (during, base_rate * elapsed)


def test_prepared_solver_gives_the_same_distances():
    v, f = icosphere(3)
    solver = incusreg.GeodesicSolver(v, f)
    assert solver.num_vertices == len(v)
    for src in (0, [3, 7]):
        assert np.array_equal(solver.distance(src), incusreg.geodesic_distance(v, f, src))
    with pytest.raises(ValueError):
        solver.distance(len(v))
