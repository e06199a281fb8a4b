"""incusreg.solve_pnp / incusreg.pose_errors through the Python package, against OpenCV."""

from __future__ import annotations

import threading

import numpy as np
import pytest

import incusreg

K_MICRO = np.array([[50000.0, 0.0, 960.0], [0.0, 50000.0, 540.0], [0.0, 0.0, 1.0]])


def rotation(rng):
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


def scene(n=500, noise=1.0, outliers=0.0, seed=0, K=K_MICRO, depth=600.0, scale=1.0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-3, 3, n)
    y = rng.uniform(-2, 2, n)
    obj = np.stack([x + 7, y + 6, 0.12 * x * x - 0.1 * y * y + 7], axis=1) * scale
    R = rotation(rng)
    t = np.array([0.0, 0.0, depth]) - R @ obj.mean(axis=0)
    cam = obj @ R.T + t
    uv = cam[:, :2] / cam[:, 2:] * [K[0, 0], K[1, 1]] + K[:2, 2] + rng.normal(scale=noise, size=(n, 2))
    bad = rng.choice(n, int(outliers * n), replace=False)
    uv[bad] += rng.uniform(-200, 200, size=(len(bad), 2))
    return obj, uv, R, t, bad


def rot_err(R, R_gt):
    return np.degrees(np.arccos(np.clip((np.trace(R @ R_gt.T) - 1) / 2, -1, 1)))


def test_solve_pnp_keys_and_accuracy():
    obj, uv, R, t, bad = scene(outliers=0.3, noise=2.0)
    r = incusreg.solve_pnp(obj, uv, K_MICRO)
    assert set(r) >= {"cam_R_m2c", "cam_t_m2c", "inliers", "inlier_mask", "reprojection_rmse_px", "std_rot_deg",
                      "std_t_mm", "iterations"}
    assert r["cam_R_m2c"].shape == (3, 3) and r["cam_t_m2c"].shape == (3,) and r["std_t_mm"].shape == (3,)
    assert r["inlier_mask"].dtype == bool and r["inlier_mask"].shape == (len(obj),)
    assert r["inliers"] == int(r["inlier_mask"].sum())
    assert rot_err(r["cam_R_m2c"], R) < 2.0
    assert r["inlier_mask"][bad].mean() < 0.05
    assert 0 < r["reprojection_rmse_px"] < 4 and r["std_rot_deg"] > 0 and r["iterations"] >= 1


def test_exact_and_reproducible():
    obj, uv, R, t, _ = scene(noise=0.0, n=100)
    r = incusreg.solve_pnp(obj, uv, K_MICRO, ransac=False)
    assert rot_err(r["cam_R_m2c"], R) < 1e-6
    np.testing.assert_allclose(r["cam_t_m2c"], t, atol=1e-6)
    obj, uv, *_ = scene(outliers=0.3, seed=3)
    a = incusreg.solve_pnp(obj, uv, K_MICRO, seed=7)
    b = incusreg.solve_pnp(obj, uv, K_MICRO, seed=7)
    np.testing.assert_array_equal(a["cam_R_m2c"], b["cam_R_m2c"])
    np.testing.assert_array_equal(a["inlier_mask"], b["inlier_mask"])


def test_no_flip_where_opencv_iterative_flips():
    cv2 = pytest.importorskip("cv2")
    ours_flips = cv_flips = 0
    for seed in range(30):
        obj, uv, R, t, _ = scene(n=300, noise=2.0, seed=100 + seed, depth=400 + 18 * seed)
        r = incusreg.solve_pnp(obj, uv, K_MICRO, ransac=False)
        ours_flips += rot_err(r["cam_R_m2c"], R) > 90
        ok, rvec, _ = cv2.solvePnP(obj, uv, K_MICRO, None, flags=cv2.SOLVEPNP_ITERATIVE)
        cv_flips += (not ok) or rot_err(cv2.Rodrigues(rvec)[0], R) > 90
    assert ours_flips == 0
    # The premise of the comparison: this regime does trip OpenCV's ITERATIVE.
    assert cv_flips > 0


def test_ordinary_camera_matches_opencv_refine_lm():
    cv2 = pytest.importorskip("cv2")
    K = np.array([[600.0, 0, 320], [0, 600, 240], [0, 0, 1]])
    obj, uv, R, t, _ = scene(n=300, noise=1.0, K=K, depth=1000.0, scale=60.0, seed=5)
    r = incusreg.solve_pnp(obj, uv, K, ransac=False)
    ok, rvec, tvec = cv2.solvePnP(obj, uv, K, None, flags=cv2.SOLVEPNP_EPNP)
    rvec, tvec = cv2.solvePnPRefineLM(obj, uv, K, None, rvec, tvec)
    # Both reach the same least-squares minimum.
    assert rot_err(r["cam_R_m2c"], cv2.Rodrigues(rvec)[0]) < 1e-3
    np.testing.assert_allclose(r["cam_t_m2c"], tvec.ravel(), atol=1e-2)


def test_pose_errors():
    R_gt = rotation(np.random.default_rng(1))
    t_gt = np.array([1.0, 2.0, 500.0])
    c, s = np.cos(np.radians(10)), np.sin(np.radians(10))
    dR = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    e = incusreg.pose_errors(dR @ R_gt, t_gt, R_gt, t_gt)
    assert abs(e["rotation_deg"] - 10) < 1e-9
    assert e["add_mm"] is None and e["mspd_px"] is None
    pts = np.random.default_rng(2).normal(size=(200, 3))
    d = np.array([0.3, -0.4, 1.2])
    e = incusreg.pose_errors(R_gt, t_gt + d, R_gt, t_gt, points=pts, K=K_MICRO)
    assert abs(e["add_mm"] - np.linalg.norm(d)) < 1e-12
    assert abs(e["mssd_mm"] - np.linalg.norm(d)) < 1e-12
    assert e["adds_mm"] <= e["add_mm"] + 1e-12
    np.testing.assert_allclose([e["dx_mm"], e["dy_mm"], e["dz_mm"]], d, atol=1e-12)
    np.testing.assert_allclose(e["centroid"], pts.mean(0), atol=1e-12)
    assert e["mspd_px"] > 0
    assert abs(e["dz_percent"] - 100 * 1.2 / (R_gt @ pts.mean(0) + t_gt)[2]) < 1e-9


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda o, u: incusreg.solve_pnp(o[:3], u[:3], K_MICRO), "at least 4"),
        (lambda o, u: incusreg.solve_pnp(o, u[:-1], K_MICRO), "object points but"),
        (lambda o, u: incusreg.solve_pnp(np.where(np.arange(len(o))[:, None] == 2, np.nan, o), u, K_MICRO),
         "object point 2"),
        (lambda o, u: incusreg.solve_pnp(o, u, np.diag([0.0, 1.0, 1.0])), "focal"),
        (lambda o, u: incusreg.solve_pnp(o, u, np.eye(2)), r"shape \(3, 3\)"),
        (lambda o, u: incusreg.solve_pnp(o[:, :2], u, K_MICRO), r"shape \(n, 3\)"),
        (lambda o, u: incusreg.solve_pnp(np.tile(o[:1], (len(o), 1)), u, K_MICRO), "coincide"),
        (lambda o, u: incusreg.solve_pnp(o, u, K_MICRO, loss="l1"), "loss"),
        (lambda o, u: incusreg.solve_pnp(o, u, K_MICRO, confidence=1.5), "confidence"),
        (lambda o, u: incusreg.solve_pnp(o, u, K_MICRO, max_iterations=-1), "non-negative"),
        (lambda o, u: incusreg.solve_pnp(o, u, K_MICRO, max_iterations=0), "at least 1"),
        (lambda o, u: incusreg.solve_pnp(o, u, K_MICRO, threshold_px=0.0), "threshold"),
        (lambda o, u: incusreg.pose_errors(np.eye(3) * 2, np.zeros(3), np.eye(3), np.ones(3)), "not a rotation"),
    ],
)
def test_errors_raise_value_error(call, match):
    obj, uv, *_ = scene(n=50)
    with pytest.raises(ValueError, match=match):
        call(obj, uv)


def test_gil_released_while_solving():
    # A solve that draws all 1000 hypotheses (a 0.01 px threshold on 2 px noise) runs tens of
    # milliseconds; another Python thread must make progress strictly inside that interval,
    # which it cannot while the call holds the GIL.
    import time

    obj, uv, *_ = scene(n=2000, noise=2.0, seed=9)
    stamps = []
    stop = threading.Event()

    def tick():
        while not stop.is_set():
            stamps.append(time.perf_counter())
            time.sleep(0.0005)

    th = threading.Thread(target=tick)
    th.start()
    try:
        time.sleep(0.01)
        t0 = time.perf_counter()
        with pytest.raises(ValueError, match="no pose"):
            incusreg.solve_pnp(obj, uv, K_MICRO, threshold_px=0.01, max_iterations=1000)
        t1 = time.perf_counter()
    finally:
        stop.set()
        th.join()
    assert t1 - t0 > 0.01
    inside = [s for s in stamps if t0 + 0.002 < s < t1 - 0.002]
    assert len(inside) >= 3, (len(inside), t1 - t0)
