"""The Python API of the inference crate: `incusreg.Estimator` and `incusreg.coordmap_id`.

Uses the phantom of test_cli_pose (a sphere with its exact map, frames whose colours encode a
perfect network's output, one-node ONNX "networks"), plus a network with real weights to compare
ONNX Runtime from Rust with ONNX Runtime from Python on the same input.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

import incusreg

from test_cli_pose import K, Phantom, assert_close_to_truth, coordmap_model, fnv1a64_id, uv_sphere

onnx = pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")
from onnx import TensorProto, helper, numpy_helper  # noqa: E402


@pytest.fixture()
def phantom(tmp_path):
    return Phantom(tmp_path)


@pytest.fixture()
def estimator(phantom):
    return incusreg.Estimator(model=str(phantom.model), locator=str(phantom.locator), map=str(phantom.map), threads=1)


def test_coordmap_id_matches_an_independent_implementation():
    V, F, lat, lon, north, south = uv_sphere(6, 8)
    region = [0, 3, 1, 7, 2]
    assert incusreg.coordmap_id(F, north, south, region) == fnv1a64_id(F, north, south, region)
    assert incusreg.coordmap_id(F, north, south, region) != incusreg.coordmap_id(F[::-1], north, south, region)
    with pytest.raises(ValueError):
        incusreg.coordmap_id(F, north, south, [-1])


def test_estimate_recovers_the_known_pose(estimator, phantom):
    r = estimator.estimate(phantom.image, phantom.V, phantom.F, K)
    assert_close_to_truth(r)
    n = r["correspondences"]
    assert r["image_points"].shape == (n, 2) and r["object_points"].shape == (n, 3)
    assert r["inlier_mask"].shape == (n,) and r["inlier_mask"].sum() == r["inliers"]
    # Every object point lies on the sphere's mesh (within its chord sag of r (1 − cos(π/48))).
    radii = np.linalg.norm(r["object_points"], axis=1)
    assert np.all(radii <= 1.5 + 1e-9) and np.all(radii > 1.5 * 0.99)
    assert set(r["timings_ms"]) == {"locate", "unet", "correspond", "pnp", "total"}
    assert estimator.metadata["coordmap_id"] == phantom.id


def test_estimate_with_mask_or_bbox(estimator, phantom):
    mask = (phantom.image[..., 0] > 0).astype(np.uint8)
    r = estimator.estimate(phantom.image, phantom.V, phantom.F, K, mask=mask)
    assert_close_to_truth(r)
    assert r["timings_ms"]["locate"] < 50  # the mask's bbox, no network
    r = estimator.estimate(phantom.image, phantom.V, phantom.F, K, bbox=(170, 27.5, 375, 375))
    assert_close_to_truth(r)
    r = estimator.estimate(np.zeros_like(phantom.image), phantom.V, phantom.F, K)
    assert r["found"] is False and "the frame is uniform" in r["reason"]
    assert r["image_points"].shape == (0, 2)


def test_bad_input_raises_value_error(estimator, phantom, tmp_path):
    with pytest.raises(ValueError, match="shape"):
        estimator.estimate(phantom.image[..., :2], phantom.V, phantom.F, K)
    # A 1×1 frame for this camera: refused, either for its size or for the camera it contradicts.
    with pytest.raises(ValueError, match="too small|outside the image"):
        estimator.estimate(phantom.image[:1, :1], phantom.V, phantom.F, K)
    with pytest.raises(ValueError, match="focal"):
        estimator.estimate(phantom.image, phantom.V, phantom.F, np.diag([0.0, 0.0, 1.0]))
    Vs, Fs, *_ = uv_sphere(8, 10)
    with pytest.raises(ValueError, match="atlas correspondence"):
        estimator.estimate(phantom.image, Vs, Fs, K)
    with pytest.raises(ValueError, match="mask must have"):
        estimator.estimate(phantom.image, phantom.V, phantom.F, K, mask=np.ones((4, 4), np.uint8))
    with pytest.raises(ValueError, match="missing.onnx"):
        incusreg.Estimator(model=str(tmp_path / "missing.onnx"), map=str(phantom.map))


def conv_sigmoid_model(size: int, coordmap_id: str, seed: int = 0) -> onnx.ModelProto:
    """A coordmap-shaped network with real (random) weights: 3×3 conv, ReLU, 3×3 conv, sigmoid."""
    rng = np.random.default_rng(seed)
    w1 = numpy_helper.from_array(rng.normal(0, 0.3, (8, 3, 3, 3)).astype(np.float32), "w1")
    b1 = numpy_helper.from_array(rng.normal(0, 0.1, 8).astype(np.float32), "b1")
    w2 = numpy_helper.from_array(rng.normal(0, 0.3, (3, 8, 3, 3)).astype(np.float32), "w2")
    b2 = numpy_helper.from_array(rng.normal(0, 0.1, 3).astype(np.float32), "b2")
    nodes = [
        helper.make_node("Conv", ["image", "w1", "b1"], ["h1"], pads=[1, 1, 1, 1]),
        helper.make_node("Relu", ["h1"], ["h2"]),
        helper.make_node("Conv", ["h2", "w2", "b2"], ["h3"], pads=[1, 1, 1, 1]),
        helper.make_node("Sigmoid", ["h3"], ["output"]),
    ]
    base = coordmap_model(size, 1.5, coordmap_id)
    x = helper.make_tensor_value_info("image", TensorProto.FLOAT, ["N", 3, size, size])
    y = helper.make_tensor_value_info("output", TensorProto.FLOAT, ["N", 3, size, size])
    graph = helper.make_graph(nodes, "convnet", [x], [y], initializer=[w1, b1, w2, b2])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    model.metadata_props.extend(base.metadata_props)
    return model


def _compare(estimator: incusreg.Estimator, model_path, size: int) -> float:
    x = np.random.default_rng(1).normal(0, 1, (2, 3, size, size)).astype(np.float32)
    ours = estimator.run_coordmap(x)
    sess = ort.InferenceSession(str(model_path), providers=["CPUExecutionProvider"])
    theirs = sess.run(["output"], {"image": x})[0]
    channels = 4 if estimator.metadata["amodal"] else 3
    assert ours.shape == theirs.shape == (2, channels, size, size)
    return float(np.abs(ours - theirs).max())


def test_rust_and_python_onnxruntime_agree(phantom, tmp_path):
    path = tmp_path / "conv.onnx"
    onnx.save(conv_sigmoid_model(64, phantom.id), path)
    est = incusreg.Estimator(model=str(path), map=str(phantom.map))
    assert _compare(est, path, 64) <= 1e-5


def test_rust_and_python_onnxruntime_agree_on_the_shipped_model(repo_root):
    model, amap = repo_root / "models" / "coordmap.onnx", repo_root / "models" / "atlas_map.json"
    if not (model.exists() and amap.exists()):
        pytest.skip("no trained model in models/ (models/coordmap.onnx + models/atlas_map.json)")
    est = incusreg.Estimator(model=str(model), map=str(amap))
    size = est.metadata["input_size"][0]
    assert _compare(est, model, size) <= 1e-5


def test_map_to_points_inverts_a_planar_map_and_flags_points_outside():
    import numpy as np

    import incusreg

    # A planar grid whose (μ, ν) map is its own (x, y), so the inverse is the identity. Its cells
    # are small (a triangle spanning half of ν would read as crossing the map's ν seam); the poles are
    # two unmapped vertices off the grid, so no triangle is a pole fan.
    g = np.linspace(0.1, 0.9, 5)
    xy = np.array([(x, y) for y in g for x in g])
    V = np.vstack([np.c_[xy, np.zeros(len(xy))], [[5, 5, 5], [6, 6, 6]]])
    F = np.array([t for j in range(4) for i in range(4)
                  for t in ([5 * j + i, 5 * j + i + 1, 5 * j + i + 6], [5 * j + i, 5 * j + i + 6, 5 * j + i + 5])])
    lat, lon = V[:, 0].copy(), V[:, 1].copy()
    lat[-2:] = lon[-2:] = np.nan
    mu = np.array([0.25, 0.8, 3.0])
    nu = np.array([0.5, 0.15, 3.0])
    P, ok = incusreg.map_to_points(V, F, lat, lon, 25, 26, mu, nu)
    assert ok.tolist() == [True, True, False]
    np.testing.assert_allclose(P[:2], [[0.25, 0.5, 0], [0.8, 0.15, 0]], atol=1e-12)
    with pytest.raises(ValueError, match="one value per vertex"):
        incusreg.map_to_points(V, F, lat[:3], lon, 25, 26, mu, nu)
    # Every argument checked and named: nothing located silently wrong or silently nothing.
    for kwargs, error, match in [
        (dict(mu=mu.astype(complex)), TypeError, "^mu must hold numbers"),
        (dict(mu=mu[:, None]), ValueError, r"^mu must have shape \(n,\), got \(3, 1\)$"),
        (dict(tolerance=-1.0), ValueError, "^tolerance -1: expected a finite"),
        (dict(tolerance=float("nan")), ValueError, "^tolerance NaN: expected a finite"),
        (dict(north=10**6), ValueError, "invalid poles north 1000000 / south 26"),
        (dict(north=26), ValueError, "invalid poles north 26 / south 26"),
    ]:
        args = dict(V=V, F=F, lat=lat, lon=lon, north=25, south=26, mu=mu, nu=nu) | kwargs
        with pytest.raises(error, match=match):
            incusreg.map_to_points(**args)


def test_refinement_and_tta_from_python(phantom, tmp_path):
    from test_cli_pose import TRUE_R, with_prior

    model = with_prior(phantom.model, tmp_path / "prior.onnx", TRUE_R, "15")
    est = incusreg.Estimator(model=str(model), map=str(phantom.map), threads=1, tta=True, refine="fast")
    r = est.estimate(phantom.image, phantom.V, phantom.F, K, bbox=(170, 27.5, 375, 375))
    assert_close_to_truth(r)
    h = r["hypothesis"]
    assert h["winner"] and h["hypotheses"] > 1 and h["prior_deg"] < 1.0
    assert "refine" in r["timings_ms"]
    plain = incusreg.Estimator(model=str(model), map=str(phantom.map), threads=1, prior="off", refine="thorough")
    r = plain.estimate(phantom.image, phantom.V, phantom.F, K, bbox=(170, 27.5, 375, 375))
    assert_close_to_truth(r)
    assert r["hypothesis"]["prior_deg"] is None
    # The region term after the fast refinement: the sphere's outline keeps the pose the network
    # gave (its rotation the network's alone) and says what it did.
    region = incusreg.Estimator(model=str(model), map=str(phantom.map), threads=1, refine="region")
    r = region.estimate(phantom.image, phantom.V, phantom.F, K, bbox=(170, 27.5, 375, 375))
    assert_close_to_truth(r)
    g = r["region_term"]
    assert g["rounds"] >= 1 and g["lines"] >= 50 and g["moved_deg"] < 0.5, g
    assert region.pipeline["refine"] == "region"
    for bad in ({"refine": "slow"}, {"prior": "shared"}, {"locate_candidates": 0}):
        with pytest.raises(ValueError, match="expected"):
            incusreg.Estimator(model=str(model), map=str(phantom.map), **bad)
    # Every option's range is checked, as `incusreg pose` checks it, and the error names the
    # keyword and the range.
    for kw, message in (
        ({"silhouette_weight": -1.0}, "silhouette_weight -1: expected a finite number in [0, 1000]"),
        ({"mask_threshold": 1.0}, "mask_threshold 1: expected a probability in [0, 1)"),
        ({"uv_tolerance": float("nan")}, "uv_tolerance NaN"),
        ({"prior_weight": -0.5}, "prior_weight -0.5"),
        ({"refine_top": 0, "refine": "fast"}, "refine_top 0: expected a count in [1, 1000]"),
        ({"rendered_beyond_weight": float("inf")}, "rendered_beyond_weight inf"),
        ({"threads": 0}, "threads 0"),
    ):
        with pytest.raises(ValueError, match=re.escape(message)):
            incusreg.Estimator(model=str(model), map=str(phantom.map), **kw)


def test_the_estimator_takes_the_options_of_incusreg_pose_with_its_defaults(phantom, run_cli):
    """Every option of `incusreg pose` that sets the pipeline is a keyword of the Estimator (the
    flag with underscores), and the keywords' defaults are the pipeline's own, as it reports them."""
    import inspect
    import re

    keywords = inspect.signature(incusreg.Estimator).parameters
    help_text = run_cli("pose", "--help").stdout
    flags = set(re.findall(r"--([a-z][a-z-]+)", help_text))
    # The pose command's own options (frames and outputs, sequences, the measured depth passed
    # to estimate()) are not the estimator's.
    own = {"mesh", "camera", "mask", "bbox", "overlay", "anatomy", "trajectory", "smooth", "smooth-alpha",
           "no-track", "depth", "output", "help", "refine", "mask-is-silhouette", "visible-silhouette",
           "locator", "model", "map", "overlay-untrusted", "require-trusted",
           # the patient mesh's atlas fit: Python fits with incusreg.fit_atlas, the Estimator takes (V, F)
           "no-fit", "fit-template", "template"}
    for flag in flags - own:
        assert flag.replace("-", "_") in keywords, flag
    for name in ("model", "locator", "map", "refine", "mask_is_silhouette", "visible_silhouette"):
        assert name in keywords, name
    est = incusreg.Estimator(model=str(phantom.model), map=str(phantom.map), refine="fast")
    reported = est.pipeline
    for name in ("mask_threshold", "uv_tolerance", "tta", "locate_candidates", "mask_is_silhouette",
                 "prior_weight", "refine_top", "silhouette_weight", "rendered_beyond_weight"):
        assert reported[name] == pytest.approx(keywords[name].default), name
    assert reported["refine"] == "fast" and keywords["refine"].default == "off"


def test_the_contour_term_and_a_mask_as_silhouette_from_python(phantom, tmp_path):
    from test_cli_pose import TRUE_R, with_prior

    model = with_prior(phantom.model, tmp_path / "prior.onnx", TRUE_R, "15")
    mask = (phantom.image[..., 0] > 0).astype(np.uint8) * 255
    for kw in ({"silhouette_weight": 0.0}, {"silhouette_weight": 2.0, "mask_is_silhouette": True}):
        est = incusreg.Estimator(model=str(model), map=str(phantom.map), threads=1, refine="fast", **kw)
        r = est.estimate(phantom.image, phantom.V, phantom.F, K, mask=mask)
        assert_close_to_truth(r)
        assert r["hypothesis"]["winner"]


def test_a_measured_depth_from_python(phantom, tmp_path):
    from test_cli_pose import TRUE_R, with_prior

    model = with_prior(phantom.model, tmp_path / "prior.onnx", TRUE_R, "15")
    est = incusreg.Estimator(model=str(model), map=str(phantom.map), threads=1, refine="fast")
    tz = []
    for d in (400.0, 420.0):
        r = est.estimate(phantom.image, phantom.V, phantom.F, K, bbox=(170, 27.5, 375, 375), depth_mm=d,
                         depth_sigma=0.01)
        assert r["found"] and r["hypothesis"]["winner"], r
        tz.append(r["cam_t_m2c"][2])
    assert abs(tz[1] - tz[0] - 20.0) < 1.0, tz
    with pytest.raises(ValueError, match="depth"):
        est.estimate(phantom.image, phantom.V, phantom.F, K, bbox=(170, 27.5, 375, 375), depth_mm=-1.0)
    plain = incusreg.Estimator(model=str(model), map=str(phantom.map), threads=1)
    with pytest.raises(ValueError, match="needs refine"):
        plain.estimate(phantom.image, phantom.V, phantom.F, K, bbox=(170, 27.5, 375, 375), depth_mm=400.0)


def test_the_python_trust_decision_is_rusts(phantom, tmp_path, run_cli):
    """Estimator.estimate carries the trust decision the Rust pipeline made (the same as
    `incusreg pose` on the same frame), never one recomputed in Python."""
    import json

    from test_cli_pose import TRUSTING, calibrated_model, with_model

    model = calibrated_model(phantom, tmp_path)
    est = incusreg.Estimator(model=str(model), map=str(phantom.map), threads=1)
    r = est.estimate(phantom.image, phantom.V, phantom.F, K, bbox=(170, 27.5, 375, 375))
    assert est.metadata["trust"]["coef"] == TRUSTING["coef"]  # the round trip through the metadata
    proc = run_cli("pose", *with_model(phantom.args(locator=False), model), "--bbox", "170,27.5,375,375")
    assert proc.returncode == 0, proc.stderr
    cli = json.loads(proc.stdout)["frames"][0]
    assert r["trusted"] is cli["trusted"] is True
    assert r["trust"]["p_right"] == pytest.approx(cli["trust"]["p_right"], rel=1e-12)
    assert r["trust"]["reasons"] == cli["trust"]["reasons"]
    features, cli_features = r["trust"]["signals"]["features"], cli["trust"]["signals"]["features"]
    assert features.keys() == cli_features.keys()
    for name, v in cli_features.items():  # a feature not measured on this frame is null in both
        assert (features[name] is None) if v is None else features[name] == pytest.approx(v, rel=1e-9), name
