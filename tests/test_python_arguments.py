"""The Python binding's array arguments: any numeric numpy dtype is converted (an integer K, a float
frame, a bool or float mask), a wrong shape or dtype is an error naming the argument, a pose has the
same keys from `solve_pnp` as from `Estimator.estimate`, and the runtime docstrings list the keys
each function returns (`Tracker.update` included).

Uses the phantom of test_cli_pose (a sphere with its exact map, a frame whose colours encode a
perfect network's output, one-node ONNX "networks").
"""

from __future__ import annotations

import re

import numpy as np
import pytest

import incusreg

from test_cli_pose import K, Phantom, assert_close_to_truth

pytest.importorskip("onnx")

# The pose keys every pose-returning function shares (docs/output.md's pose entry).
POSE_KEYS = {"cam_R_m2c", "cam_t_m2c", "inliers", "inlier_mask", "reprojection_rmse_px", "std_rot_deg", "std_t_mm",
             "std_centroid_mm"}


@pytest.fixture(scope="module")
def phantom(tmp_path_factory):
    return Phantom(tmp_path_factory.mktemp("phantom"))


@pytest.fixture(scope="module")
def estimator(phantom):
    return incusreg.Estimator(model=str(phantom.model), locator=str(phantom.locator), map=str(phantom.map), threads=1)


def pose_of(r: dict) -> tuple[np.ndarray, np.ndarray]:
    return np.reshape(r["cam_R_m2c"], (3, 3)), np.asarray(r["cam_t_m2c"], float)


def test_estimate_converts_any_numeric_dtype(estimator, phantom):
    ref = estimator.estimate(phantom.image, phantom.V, phantom.F, K)
    assert_close_to_truth(ref)
    R0, t0 = pose_of(ref)
    mask_u8 = (phantom.image[..., 0] > 0).astype(np.uint8) * 255
    with_mask = estimator.estimate(phantom.image, phantom.V, phantom.F, K, mask=mask_u8)
    variants = {
        "integer K": (dict(K=K.astype(np.int64)), ref),
        "float32 frame": (dict(frame=phantom.image.astype(np.float32)), ref),
        "float64 frame": (dict(frame=phantom.image.astype(np.float64)), ref),
        "int16 frame": (dict(frame=phantom.image.astype(np.int16)), ref),
        "V as nested lists, int32 F": (dict(V=np.asarray(phantom.V).tolist(), F=np.asarray(phantom.F, np.int32)), ref),
        "bool mask": (dict(mask=mask_u8 > 0), with_mask),
        "float32 mask": (dict(mask=mask_u8.astype(np.float32)), with_mask),
        "int64 mask": (dict(mask=mask_u8.astype(np.int64)), with_mask),
        "0/1 uint8 mask": (dict(mask=(mask_u8 > 0).astype(np.uint8)), with_mask),
    }
    for what, (override, expected) in variants.items():
        args = dict(frame=phantom.image, V=phantom.V, F=phantom.F, K=K) | override
        r = estimator.estimate(**args)
        R, t = pose_of(r)
        Re, te = pose_of(expected)
        assert r["found"], (what, r)
        np.testing.assert_allclose(R, Re, atol=1e-9, err_msg=what)
        np.testing.assert_allclose(t, te, atol=1e-6, err_msg=what)
        assert r["correspondences"] == expected["correspondences"], what
    np.testing.assert_allclose(pose_of(with_mask)[0], R0, atol=1e-3)


@pytest.mark.parametrize(
    "override, error, match",
    [
        (lambda p: dict(frame=p.image[..., 0]), ValueError, r"^frame must have shape \(H, W, 3\), got \(480, 640\)$"),
        (lambda p: dict(frame=p.image.astype(np.float32) / 255), ValueError, r"frame holds floats in \[0, 1\]"),
        (lambda p: dict(frame=p.image.astype(np.int32) + 300), ValueError, r"frame holds 30\d; expected RGB values"),
        (lambda p: dict(frame=p.image > 0), TypeError, "frame is a bool array"),
        (lambda p: dict(K=K.reshape(-1)), ValueError, r"^K must have shape \(3, 3\), got \(9,\)$"),
        (lambda p: dict(K=K.astype(complex)), TypeError, r"^K must hold numbers .* got dtype complex128$"),
        (lambda p: dict(V=np.asarray(p.V)[:, :2]), ValueError, r"^V must have shape \(n, 3\), got \(\d+, 2\)$"),
        (lambda p: dict(F=np.asarray(p.F, float) + 0.5), ValueError,
         r"^F\[0, 0\] = \d+\.5 is an invalid vertex index$"),
        (lambda p: dict(mask=np.ones((480, 640, 1), bool)), ValueError,
         r"^mask must have the frame's shape \(480, 640\), got \(480, 640, 1\)$"),
        (lambda p: dict(mask=np.full((480, 640), np.nan)), ValueError, "^mask holds NaN$"),
        (lambda p: dict(mask=np.full((480, 640), "x")), TypeError, "^mask must hold numbers"),
        (lambda p: dict(bbox=(170, 27.5, 375)), ValueError, r"^bbox must have shape \(4,\), got \(3,\)$"),
        (lambda p: dict(frame=np.zeros((20000, 8, 3), np.uint8)), ValueError,
         "^frame is 8×20000; frames of at most 16384 pixels a side are taken$"),
        (lambda p: dict(bbox=(170, 27.5, -375, 375)), ValueError, "^bbox 170,27.5,-375,375 must be finite"),
    ],
)
def test_estimate_names_the_argument_in_errors(estimator, phantom, override, error, match):
    args = dict(frame=phantom.image, V=phantom.V, F=phantom.F, K=K) | override(phantom)
    with pytest.raises(error, match=match):
        estimator.estimate(**args)


def test_a_numeric_mask_is_read_as_the_cli_reads_a_mask_png(estimator, phantom):
    """A grey mask array selects what `incusreg pose --mask` selects from the same PNG (> 127 inside):
    a faint ramp at the drawn edge is not counted in (non-zero used to count it: another pose)."""
    inside = phantom.image[..., 0] > 0
    ramp = np.where(inside, 255, 0).astype(np.uint8)
    ring = np.zeros_like(inside)
    ys, xs = np.nonzero(inside)
    ring[ys.min() - 6:ys.max() + 7, xs.min() - 6:xs.max() + 7] = True
    ramp[ring & ~inside] = 100  # a grey edge, under the threshold
    as_bool = estimator.estimate(phantom.image, phantom.V, phantom.F, K, mask=inside)
    as_grey = estimator.estimate(phantom.image, phantom.V, phantom.F, K, mask=ramp)
    assert as_grey["visible_pixels"] == as_bool["visible_pixels"]
    assert as_grey["bbox"] == as_bool["bbox"]
    np.testing.assert_array_equal(pose_of(as_grey)[1], pose_of(as_bool)[1])


@pytest.mark.parametrize(
    "mask, match",
    [
        (lambda m: m.astype(np.float32) * 0.9,
         r"^mask: no value is above 127 .* pass a bool array, e\.g\. mask > 0\.5$"),
        (lambda m: m.astype(np.uint8) * 100, r"^mask: no value is above 127"),
        (lambda m: np.zeros(m.shape, np.uint8), r"^mask is empty: no pixel is inside$"),
        (lambda m: np.zeros(m.shape, bool), r"^mask is empty: no pixel is inside$"),
    ],
)
def test_a_mask_that_selects_nothing_is_refused_saying_why(estimator, phantom, mask, match):
    m = mask(phantom.image[..., 0] > 0)
    with pytest.raises(ValueError, match=match):
        estimator.estimate(phantom.image, phantom.V, phantom.F, K, mask=m)


def test_a_mask_and_a_box_together_are_refused(estimator, phantom):
    with pytest.raises(ValueError, match=r"^give mask or bbox, not both"):
        estimator.estimate(phantom.image, phantom.V, phantom.F, K, mask=phantom.image[..., 0] > 0,
                           bbox=(0, 0, 10, 10))


def test_run_coordmap_converts_and_names_its_input(estimator):
    x = np.zeros((2, 3, 64, 64))
    out = estimator.run_coordmap(x)  # float64 in, run as float32
    np.testing.assert_array_equal(out, estimator.run_coordmap(x.astype(np.float32)))
    with pytest.raises(ValueError, match=r"^x must have shape \(N, 3, 64, 64\), got \(3, 64, 64\)$"):
        estimator.run_coordmap(x[0])
    with pytest.raises(ValueError, match="^x holds NaN; expected finite values$"):
        estimator.run_coordmap(np.full((1, 3, 64, 64), np.nan))


def scene(n=60, seed=0):
    rng = np.random.default_rng(seed)
    obj = np.c_[rng.uniform(-2, 2, (n, 2)), rng.uniform(-0.5, 0.5, n)]
    t = np.array([0.2, -0.1, 500.0])
    cam = obj + t
    uv = cam[:, :2] / cam[:, 2:] * 50000.0 + [320.0, 240.0]
    return obj, uv, t


def test_solve_pnp_converts_and_returns_the_pose_keys_of_estimate(estimator, phantom):
    obj, uv, t = scene()
    obj32 = obj.astype(np.float32)
    ref = incusreg.solve_pnp(obj32.astype(np.float64), uv, K, ransac=False)
    r = incusreg.solve_pnp(obj32, uv.tolist(), K.astype(np.int64), ransac=False)
    np.testing.assert_allclose(r["cam_R_m2c"], ref["cam_R_m2c"], atol=1e-12)
    np.testing.assert_allclose(r["cam_t_m2c"], ref["cam_t_m2c"], atol=1e-12)
    np.testing.assert_allclose(r["cam_t_m2c"], t, atol=1e-3)
    est = estimator.estimate(phantom.image, phantom.V, phantom.F, K)
    assert POSE_KEYS <= set(r) and POSE_KEYS <= set(est), (POSE_KEYS - set(r), POSE_KEYS - set(est))
    assert not {"R", "t", "rmse_px", "inlier_count"} & set(r)
    for k in ("inliers", "reprojection_rmse_px", "std_rot_deg"):
        assert type(r[k]) is type(est[k]), k
    assert r["inlier_mask"].dtype == est["inlier_mask"].dtype == bool
    with pytest.raises(ValueError, match=r"^image_points must have shape \(n, 2\), got \(60,\)$"):
        incusreg.solve_pnp(obj, uv[:, 0], K)


def test_pose_errors_and_render_convert_and_name_arguments(phantom):
    e = incusreg.pose_errors(np.eye(3, dtype=np.int8), [0, 0, 400], np.eye(3), np.array([0.0, 0.0, 401.0]))
    assert abs(e["dz_mm"] + 1.0) < 1e-12
    with pytest.raises(ValueError, match=r"^t_gt must have shape \(3,\), got \(2,\)$"):
        incusreg.pose_errors(np.eye(3), np.zeros(3), np.eye(3), np.zeros(2))
    a = incusreg.render(phantom.V, phantom.F, K, np.eye(3), np.array([0.0, 0.0, 400.0]), (640, 480))
    b = incusreg.render(phantom.V, np.asarray(phantom.F, np.uint16), K.astype(np.int32), np.eye(3, dtype=int),
                        [0, 0, 400], (640, 480), attributes=np.ones(len(phantom.V), bool))
    np.testing.assert_array_equal(a["mask"], b["mask"])
    with pytest.raises(ValueError, match=r"^t must have shape \(3,\), got \(3, 1\)$"):
        incusreg.render(phantom.V, phantom.F, K, np.eye(3), np.zeros((3, 1)), (640, 480))
    # The window: any numeric sequence of four non-negative integers; else a ValueError naming it.
    t = [0, 0, 400]
    window = incusreg.render(phantom.V, phantom.F, K, np.eye(3), t, (640, 480), roi=np.array([100, 50, 64, 32]))
    assert window["roi"] == (100, 50, 64, 32) and window["mask"].shape == (32, 64)
    np.testing.assert_array_equal(window["mask"], a["mask"][50:82, 100:164])
    for roi, match in [((-5, 0, 10, 10), r"^roi must be \(x, y, w, h\) in pixels, non-negative integers; got \(-5,"),
                       ((0.5, 0, 10, 10), "^roi must be .* got \\(0.5,"),
                       ((0, 0, 10), r"^roi must have shape \(4,\), got \(3,\)$")]:
        with pytest.raises(ValueError, match=match):
            incusreg.render(phantom.V, phantom.F, K, np.eye(3), t, (640, 480), roi=roi)
        with pytest.raises(ValueError, match=match):
            incusreg.render_scene([(phantom.V, phantom.F, np.eye(3), t, None)], K, (640, 480), roi=roi)


def documented_keys(doc: str) -> set[str]:
    return set(re.findall(r"`+([A-Za-z_][A-Za-z0-9_]*)`+", doc))


def test_runtime_docstrings_list_the_returned_keys(estimator, phantom):
    obj, uv, _ = scene()
    V = np.asarray(phantom.V)
    returns = {
        incusreg.solve_pnp: incusreg.solve_pnp(obj, uv, K),
        incusreg.pose_errors: incusreg.pose_errors(np.eye(3), [0, 0, 400.0], np.eye(3), [0, 0, 401.0], V, K),
        incusreg.render: incusreg.render(phantom.V, phantom.F, K, np.eye(3), [0, 0, 400.0], (64, 48)),
        incusreg.Estimator.estimate: estimator.estimate(phantom.image, phantom.V, phantom.F, K),
        incusreg.Tracker.update: incusreg.Tracker(phantom.V, phantom.F, K, bbox=(170, 27.5, 375, 375),
                                                  model=str(phantom.model), map=str(phantom.map),
                                                  threads=1).update(phantom.image),
    }
    for fn, out in returns.items():
        missing = set(out) - documented_keys(fn.__doc__)
        assert not missing, f"{fn.__qualname__}'s docstring does not list {sorted(missing)}"


def test_a_camera_out_of_range_is_refused_naming_k(estimator, phantom):
    """fx of half a pixel: the Tracker refuses it when made (it does not need the frame's size to
    know), and estimate names K, as for its other checks."""
    bad = np.array(K, float)
    bad[0, 0] = bad[1, 1] = 0.5
    with pytest.raises(ValueError, match=r"^K: invalid camera: fx = 5\.000e-1 px is outside \[1, 1e8\] px$"):
        estimator.estimate(phantom.image, phantom.V, phantom.F, bad)
    with pytest.raises(ValueError, match=r"^K: invalid camera: fx = 5\.000e-1 px is outside"):
        incusreg.Tracker(phantom.V, phantom.F, bad, bbox=(170, 27.5, 375, 375), model=str(phantom.model),
                         map=str(phantom.map))


def test_bool_indices_are_refused_not_read_as_zero_and_one(phantom):
    with pytest.raises(TypeError, match=r"^F is a bool array; expected integers \(vertex indices\)$"):
        incusreg.render(phantom.V, np.asarray(phantom.F).astype(bool), K, np.eye(3), [0, 0, 400], (640, 480))
