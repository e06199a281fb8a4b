"""End-to-end tests of `incusreg pose` on a phantom with a known pose.

The phantom is a sphere with its exact latitude/longitude map; its frame is ray-traced with
colours that encode what a perfect coordinate-map network would output (red = visible, green = μ,
blue = ν), and the "networks" are one-node ONNX models written here with the onnx helper API: an
Identity coordmap (returns the crop itself) and a channel-max locator. So everything but the
learned weights runs for real: decoding, locator, bbox, the contract's crop, (μ,ν) → 3D inversion
with the seam and the pole, RANSAC PnP, the JSON, overlays and the bad-input paths.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from conftest import assert_one_line_error

onnx = pytest.importorskip("onnx")
from onnx import TensorProto, helper  # noqa: E402

RADIUS = 1.5
W, H = 640, 480
K = np.array([[50_000.0, 0, 320.0], [0, 50_000.0, 240.0], [0, 0, 1]])


def uv_sphere(rings: int = 24, segments: int = 48, radius: float = RADIUS):
    """Vertices, triangles, latitude, longitude, north, south: μ = polar angle / π, ν = azimuth / 2π."""
    v, lat, lon = [[0.0, 0.0, radius]], [0.0], [0.0]
    for i in range(1, rings):
        th = math.pi * i / rings
        for j in range(segments):
            ph = 2 * math.pi * j / segments
            v.append([radius * math.sin(th) * math.cos(ph), radius * math.sin(th) * math.sin(ph),
                      radius * math.cos(th)])
            lat.append(i / rings)
            lon.append(j / segments)
    v.append([0.0, 0.0, -radius])
    lat.append(1.0)
    lon.append(0.0)
    south = len(v) - 1

    def ring(i, j):
        return 1 + (i - 1) * segments + j % segments

    f = []
    for j in range(segments):
        f.append([0, ring(1, j), ring(1, j + 1)])
        f.append([south, ring(rings - 1, j + 1), ring(rings - 1, j)])
    for i in range(1, rings - 1):
        for j in range(segments):
            f.append([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)])
            f.append([ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)])
    return np.array(v), np.array(f, dtype=np.int64), lat, lon, 0, south


def fnv1a64_id(F, north: int, south: int, region) -> str:
    """The contract's coordmap_id, implemented independently of the Rust code."""
    words = [north, south, len(region), *sorted(region), len(F), *np.asarray(F).ravel().tolist()]
    h = 0xCBF29CE484222325
    for w in words:
        for b in int(w).to_bytes(4, "little"):
            h ^= b
            h = (h * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return f"{h:016x}"


def rotation(rx: float, ry: float, rz: float) -> np.ndarray:
    """R = Rz Ry Rx (nalgebra's from_euler_angles(roll, pitch, yaw))."""
    cx, sx, cy, sy, cz, sz = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry), math.cos(rz), math.sin(rz)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def coded_frame(R: np.ndarray, t: np.ndarray, k: np.ndarray = K, w: int = W, h: int = H) -> np.ndarray:
    """Ray-trace the sphere at (R, t): (H, W, 3) uint8 with red = 255 on it, green = μ, blue = ν."""
    cols, rows = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    d = np.stack([(cols - k[0, 2]) / k[0, 0], (rows - k[1, 2]) / k[1, 1], np.ones_like(cols)], axis=-1)
    a = (d * d).sum(-1)
    b = -2 * (d @ t)
    c = t @ t - RADIUS**2
    disc = b * b - 4 * a * c
    hit = disc >= 0
    s = (-b - np.sqrt(np.where(hit, disc, 0))) / (2 * a)
    x = (d * s[..., None] - t) @ R  # Rᵀ (P − t), row-vector form
    mu = np.arccos(np.clip(x[..., 2] / RADIUS, -1, 1)) / math.pi
    nu = np.mod(np.arctan2(x[..., 1], x[..., 0]) / (2 * math.pi), 1.0)
    img = np.zeros((h, w, 3), np.uint8)
    img[..., 0] = np.where(hit, 255, 0)
    img[..., 1] = np.where(hit, np.round(mu * 255), 0)
    img[..., 2] = np.where(hit, np.round(nu * 255), 0)
    return img


def coordmap_model(size: int, crop_scale: float, coordmap_id: str, op: str = "Identity") -> onnx.ModelProto:
    x = helper.make_tensor_value_info("image", TensorProto.FLOAT, ["N", 3, size, size])
    y = helper.make_tensor_value_info("output", TensorProto.FLOAT, ["N", 3, size, size])
    graph = helper.make_graph([helper.make_node(op, ["image"], ["output"])], "oracle", [x], [y])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    helper.set_model_props(
        model,
        {
            "incusreg.kind": "coordmap",
            "incusreg.input_size": f"{size},{size}",
            "incusreg.normalize_mean": "0,0,0",
            "incusreg.normalize_std": "1,1,1",
            "incusreg.crop_scale": str(crop_scale),
            "incusreg.coordmap_id": coordmap_id,
            "incusreg.output_layout": "mask,mu,nu",
            "incusreg.training_cases": "phantom",
            "incusreg.version": "0.1.0",
        },
    )
    return model


def locator_model(w: int, h: int) -> onnx.ModelProto:
    x = helper.make_tensor_value_info("image", TensorProto.FLOAT, ["N", 3, h, w])
    y = helper.make_tensor_value_info("output", TensorProto.FLOAT, ["N", 1, h, w])
    node = helper.make_node("ReduceMax", ["image"], ["output"], axes=[1], keepdims=1)
    model = helper.make_model(helper.make_graph([node], "locator", [x], [y]),
                              opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    helper.set_model_props(
        model,
        {
            "incusreg.kind": "locator",
            "incusreg.input_size": f"{w},{h}",
            "incusreg.normalize_mean": "0,0,0",
            "incusreg.normalize_std": "1,1,1",
            "incusreg.output_layout": "mask",
        },
    )
    return model


def write_obj(path: Path, V, F) -> None:
    lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in V] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F]
    path.write_text("\n".join(lines) + "\n")


TRUE_R = rotation(0.6, -0.3, 0.4)
TRUE_T = np.array([0.3, -0.2, 400.0])


class Phantom:
    """Files of the phantom case in a temporary folder."""

    def __init__(self, root: Path, cap: float | None = None):
        V, F, lat, lon, north, south = uv_sphere()
        if cap is not None:  # map only μ ≤ cap
            lat = [m if m <= cap + 1e-9 else None for m in lat]
            lon = [n if m is not None else None for n, m in zip(lon, lat)]
        self.V, self.F = V, F
        region = [i for i, m in enumerate(lat) if m is not None]
        self.id = fnv1a64_id(F, north, south, region)
        self.mesh = root / "sphere.obj"
        write_obj(self.mesh, V, F)
        self.map = root / "map.json"
        self.map.write_text(json.dumps({"north": north, "south": south, "latitude": lat, "longitude": lon,
                                        "meridian": []}))
        self.model = root / "coordmap.onnx"
        onnx.save(coordmap_model(64, 1.3, self.id), self.model)
        self.locator = root / "locator.onnx"
        onnx.save(locator_model(64, 48), self.locator)
        self.camera = root / "camera.json"
        self.camera.write_text(json.dumps({"fx": 50000.0, "fy": 50000.0, "cx": 320.0, "cy": 240.0, "width": W,
                                           "height": H}))
        self.image = coded_frame(TRUE_R, TRUE_T)
        self.frame = root / "frame.png"
        Image.fromarray(self.image).save(self.frame)
        self.root = root

    def args(self, *frames, locator: bool = True):
        a = [*(frames or [self.frame]), "--mesh", self.mesh, "--camera", self.camera, "--model", self.model,
             "--map", self.map]
        return a + (["--locator", self.locator] if locator else [])


def rotation_error_deg(Ra, Rb) -> float:
    c = (np.trace(np.asarray(Ra).T @ np.asarray(Rb)) - 1) / 2
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def assert_close_to_truth(entry: dict) -> None:
    assert entry["found"], entry
    R = np.array(entry["cam_R_m2c"]).reshape(3, 3)
    t = np.array(entry["cam_t_m2c"])
    assert rotation_error_deg(R, TRUE_R) < 0.5
    # The sphere's centre is the object origin, so t is its camera-frame position.
    assert abs(t[0] - TRUE_T[0]) < 0.01 and abs(t[1] - TRUE_T[1]) < 0.01, t
    # Depth at f = 50,000 px and 400 mm shows only through the image scale (≈ 0.1 % per 0.4 mm).
    assert abs(t[2] - TRUE_T[2]) < 2.0, t
    assert entry["inliers"] > 0.8 * entry["correspondences"] > 500
    assert entry["reprojection_rmse_px"] < 3.0
    assert entry["std_rot_deg"] > 0 and len(entry["std_t_mm"]) == 3
    T = np.array(entry["cam_T_obj"])
    assert np.allclose(T[:3, :3], R) and np.allclose(T[:3, 3], t) and np.allclose(T[3], [0, 0, 0, 1])


@pytest.fixture()
def phantom(tmp_path):
    return Phantom(tmp_path)


def run_pose(run_cli, *args):
    proc = run_cli("pose", *args)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_pose_through_the_locator_recovers_the_known_pose(run_cli, phantom):
    doc = run_pose(run_cli, *phantom.args())
    (entry,) = doc["frames"]
    assert entry["frame"] == str(phantom.frame)
    assert entry["bbox_from"] == "locator"
    assert_close_to_truth(entry)
    # The disc of radius f r / z = 187.5 px around the projected centre (357.5, 215).
    x, y, w, h = entry["bbox"]
    assert abs(x + w / 2 - 357.5) < 10 and abs(y + h / 2 - 215) < 10 and abs(w - 375) < 20
    assert set(entry["timings_ms"]) == {"decode", "locate", "unet", "correspond", "pnp", "total"}
    t = entry["timings_ms"]
    assert t["total"] >= t["locate"] + t["unet"] + t["correspond"] + t["pnp"] - 1e-6
    assert doc["model"]["coordmap_id"] == phantom.id
    assert doc["model"]["locator"] == str(phantom.locator)  # the report names the locator it ran


def test_pose_with_bbox_mask_overlay_and_output_file(run_cli, phantom, tmp_path):
    out = tmp_path / "out.json"
    overlay = tmp_path / "overlay.png"
    # The test model carries no trust calibration: its pose is drawn on request.
    proc = run_cli("pose", *phantom.args(locator=False), "--bbox", "170,27.5,375,375", "-o", out, "--overlay", overlay,
                   "--trajectory", "0,0,0,0,0,3", "--overlay-untrusted")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""
    entry = json.loads(out.read_text())["frames"][0]
    assert entry["bbox_from"] == "bbox" and entry["timings_ms"]["locate"] < 1.0
    assert_close_to_truth(entry)
    drawn = np.asarray(Image.open(overlay).convert("RGB"))
    assert drawn.shape == (H, W, 3)
    assert (drawn != phantom.image).any(axis=-1).sum() > 1000  # the registered mesh is drawn

    mask = tmp_path / "mask.png"
    Image.fromarray(np.where(phantom.image[..., 0] > 0, 255, 0).astype(np.uint8)).save(mask)
    doc = run_pose(run_cli, *phantom.args(locator=False), "--mask", mask)
    assert doc["model"]["locator"] is None  # a mask: no locator ran
    entry = doc["frames"][0]
    assert entry["bbox_from"] == "mask"
    assert_close_to_truth(entry)


def test_sequence_keeps_going_past_bad_frames_and_smooths(run_cli, phantom, tmp_path):
    bad = tmp_path / "bad.png"
    bad.write_text("not an image")
    black = tmp_path / "black.png"
    Image.fromarray(np.zeros((H, W, 3), np.uint8)).save(black)
    doc = run_pose(run_cli, *phantom.args(phantom.frame, bad, black, phantom.frame), "--smooth")
    a, b, c, d = doc["frames"]
    assert a["found"] and d["found"]
    assert not b["found"] and "bad.png" in b["reason"]
    assert not c["found"] and "the frame is uniform" in c["reason"] and "cam_R_m2c" not in c
    assert "raw_cam_R_m2c" in a and "raw_cam_t_m2c" in d
    # Identical frames: the smoothed pose equals the raw one.
    assert np.allclose(d["cam_R_m2c"], d["raw_cam_R_m2c"], atol=1e-9)
    assert_close_to_truth(d)


def test_a_smoothed_pose_is_trusted_or_not_at_itself(run_cli, phantom, tmp_path):
    """With --smooth the pose shown is the smoothed one, and so is the pose the trust decision measures
    (its depth, silhouette agreement and view), not the frame's raw pose."""
    import incusreg

    V, _ = incusreg.load_mesh(phantom.mesh)
    centroid = V.mean(axis=0)
    frames = [tmp_path / "near.png", tmp_path / "far.png"]
    Image.fromarray(coded_frame(TRUE_R, TRUE_T)).save(frames[0])
    Image.fromarray(coded_frame(TRUE_R, TRUE_T + [0.0, 0.0, 8.0])).save(frames[1])
    entries = run_pose(run_cli, *phantom.args(*frames), "--smooth", "--smooth-alpha", "0.5")["frames"]
    far = entries[1]

    def depth(entry, prefix=""):
        R, t = np.reshape(entry[prefix + "cam_R_m2c"], (3, 3)), np.asarray(entry[prefix + "cam_t_m2c"])
        return (R @ centroid + t)[2]

    assert depth(far, "raw_") - depth(far) > 2.0  # halfway: the smoothed pose lags the raw one
    assert far["trust"]["signals"]["depth_mm"] == pytest.approx(depth(far), rel=1e-9)


def test_render_marks_a_pose_its_output_does_not_trust(run_cli, phantom, tmp_path):
    """`render --pose out.json:frames/N` of an untrusted frame draws it under the UNTRUSTED banner and
    says so on stderr; the same pose as a 4×4 text (no trust decision) is drawn plain."""
    doc = run_pose(run_cli, *phantom.args(locator=False), "--bbox", "170,27.5,375,375")
    entry = doc["frames"][0]
    assert entry["trusted"] is False  # the test model carries no calibration
    out, text = tmp_path / "out.json", tmp_path / "pose.txt"
    out.write_text(json.dumps(doc))
    np.savetxt(text, np.asarray(entry["cam_T_obj"]))
    drawn = {}
    for name, pose in (("marked", f"{out}:frames/0"), ("plain", text)):
        png = tmp_path / f"{name}.png"
        proc = run_cli("render", "--pose", pose, phantom.mesh, "--camera", phantom.camera, "--frame", phantom.frame,
                       "-o", png)
        assert proc.returncode == 0, proc.stderr
        assert ("not trusted (the model carries no trust calibration)" in proc.stderr) is (name == "marked"), \
            proc.stderr
        drawn[name] = np.asarray(Image.open(png).convert("RGB"))
    banner = (drawn["marked"] != drawn["plain"]).any(axis=-1)
    assert banner[:8].any() and not banner[H // 2:].any()  # the banner across the top, the rest the same


def test_single_frame_not_found_is_an_error_with_the_reason(run_cli, phantom, tmp_path):
    # A valid frame where the incus is not found is a failure at run time (exit 1), not bad input.
    black = tmp_path / "black.png"
    Image.fromarray(np.zeros((H, W, 3), np.uint8)).save(black)
    proc = run_cli("pose", *phantom.args(black))
    assert_one_line_error(proc, 1, "incus not found: the frame is uniform")
    assert json.loads(proc.stdout)["frames"][0]["found"] is False


def test_a_locator_speck_too_small_for_the_working_range_is_not_a_pose(run_cli, phantom, tmp_path):
    # A phantom view's one-pixel locator blob (7.5 px in the frame) once gave a pose 22 m from the
    # camera reported as found. The sphere (3 mm across) 6 m away is a 25 px disc (a 20 px box at
    # the locator's scale); at the default working range's far end (1,200 mm) it would be 125 px
    # across, and a blob must be a quarter of that.
    far = tmp_path / "far.png"
    Image.fromarray(coded_frame(TRUE_R, np.array([0.3, -0.2, 6_000.0]))).save(far)
    proc = run_cli("pose", *phantom.args(far))
    assert_one_line_error(
        proc, 1, "incus not found: the locator found 1 blob smaller than the incus can look within the camera's "
        "working range (20.0 px across, at least 31.2 px expected)")
    assert json.loads(proc.stdout)["frames"][0]["found"] is False
    # The same sphere at 1,100 mm, inside the range, is found (its disc is 136 px across).
    near = tmp_path / "near.png"
    Image.fromarray(coded_frame(TRUE_R, np.array([0.3, -0.2, 1_100.0]))).save(near)
    assert run_pose(run_cli, *phantom.args(near))["frames"][0]["found"] is True


def test_a_frame_smaller_than_the_models_crop_is_bad_input_before_anything_runs(run_cli, phantom, tmp_path):
    # Issue 29: a 10×10 frame (with the microscope camera of its size) exited 2 with "incus not found".
    tiny = tmp_path / "tiny.png"
    Image.fromarray(np.full((10, 10, 3), 128, np.uint8)).save(tiny)
    args = [tiny, "--mesh", phantom.mesh, "--model", phantom.model, "--map", phantom.map]
    proc = run_cli("pose", *args)
    assert_one_line_error(proc, 2, "the frame is 10×10 pixels, smaller than the model's 64×64 crop")
    assert proc.stdout == ""


def _bad_inputs(phantom: Phantom, root: Path):
    """(name, extra-args builder, mention) of every bad input the issue lists."""
    notimg = root / "notimage.png"
    notimg.write_text("plain text")
    tiny = root / "tiny.png"
    Image.fromarray(np.zeros((1, 1, 3), np.uint8)).save(tiny)
    small = root / "small.png"
    Image.fromarray(phantom.image[:240, :320]).save(small)
    corrupt = root / "corrupt.onnx"
    corrupt.write_bytes(b"\x08\x01garbage")
    wrong_id = root / "wrong_id.onnx"
    onnx.save(coordmap_model(64, 1.3, "0123456789abcdef"), wrong_id)
    small_mesh = root / "small.obj"
    Vs, Fs, *_ = uv_sphere(8, 10)
    write_obj(small_mesh, Vs, Fs)
    zero_f = root / "zero_f.json"
    zero_f.write_text(json.dumps({"fx": 0.0, "fy": 0.0, "cx": 320.0, "cy": 240.0, "width": W, "height": H}))
    empty_mask = root / "empty_mask.png"
    Image.fromarray(np.zeros((H, W), np.uint8)).save(empty_mask)
    base = [phantom.frame, "--mesh", phantom.mesh, "--camera", phantom.camera, "--map", phantom.map,
            "--locator", phantom.locator]
    m = [*base, "--model", phantom.model]
    return [
        ("not an image", [notimg, *base[1:], "--model", phantom.model], "notimage.png"),
        ("1x1 frame", [tiny, *base[1:], "--model", phantom.model], "tiny.png"),
        ("frame size differs from the camera", [small, *base[1:], "--model", phantom.model], "camera is for 640×480"),
        ("missing model", [*base, "--model", root / "missing.onnx"], "missing.onnx"),
        ("corrupt model", [*base, "--model", corrupt], "corrupt.onnx"),
        ("coordmap id mismatch", [*base, "--model", wrong_id], "does not match the model"),
        ("wrong vertex count", [phantom.frame, "--mesh", small_mesh, *base[2:], "--model", phantom.model],
         "atlas correspondence"),
        ("zero focal length", [phantom.frame, "--mesh", phantom.mesh, "--camera", zero_f, *base[4:],
                               "--model", phantom.model], "zero_f.json"),
        ("empty mask", [*base, "--model", phantom.model, "--mask", empty_mask], "mask is empty"),
        ("bad bbox", [*base, "--model", phantom.model, "--bbox", "1,2,3"], '--bbox "1,2,3": expected four numbers'),
        ("bad trajectory", [*base, "--model", phantom.model, "--trajectory", "1,2,3"], "--trajectory"),
        ("silhouette without a mask", [*base, "--model", phantom.model, "--mask-is-silhouette"], "needs --mask"),
        ("negative contour weight", [*m, "--silhouette-weight=-1"],
         "--silhouette-weight -1: expected a finite number in [0, 1000]"),
        # Every option's range is checked, and the error names the flag and the range.
        ("mask threshold of 1", [*m, "--mask-threshold", "1"], "--mask-threshold 1: expected a probability in [0, 1)"),
        ("negative uv tolerance", [*m, "--uv-tolerance=-0.1"], "--uv-tolerance -0.1"),
        ("no hypothesis refined", [*m, "--refine", "fast", "--refine-top", "0"],
         "--refine-top 0: expected a count in [1, 1000]"),
        ("a weight unused without --refine", [*m, "--prior-weight=-1"], "--prior-weight -1"),
        ("no locator candidate", [*m, "--locate-candidates", "0"], "--locate-candidates 0"),
        ("zero threads", [*m, "--threads", "0"], "--threads 0"),
        ("smoothing factor 0", [*m, "--smooth", "--smooth-alpha", "0"],
         "--smooth-alpha 0: expected a fraction in (0, 1]"),
        ("unknown refinement", [*base, "--model", phantom.model, "--refine", "slow"], "--refine"),
        ("depth without refinement", [*base, "--model", phantom.model, "--depth", "450"], "--depth needs --refine"),
        ("negative depth", [*base, "--model", phantom.model, "--refine", "fast", "--depth=-450"], "--depth"),
        ("depth not a number", [*base, "--model", phantom.model, "--refine", "fast", "--depth", "far,0.1"], "--depth"),
        ("missing mesh", [phantom.frame, "--mesh", root / "nope.obj", *base[2:], "--model", phantom.model], "nope.obj"),
    ]


def test_bad_input_is_a_one_line_error(run_cli, phantom, tmp_path):
    for name, args, mention in _bad_inputs(phantom, tmp_path):
        proc = run_cli("pose", *args)
        try:
            assert_one_line_error(proc, 2, mention)
        except AssertionError as e:
            raise AssertionError(f"{name}: {e}") from None


def test_fewer_than_four_usable_correspondences(run_cli, tmp_path):
    # The map covers only μ ≤ 0.5; the frame shows a "visible" square whose μ = 1 is outside it
    # (on a background of μ = 1 too, so that its blurred edges stay outside as well).
    ph = Phantom(tmp_path, cap=0.5)
    img = np.zeros((H, W, 3), np.uint8)
    img[..., 1] = 255
    img[200:260, 300:360, 0] = 255
    frame = tmp_path / "outside.png"
    Image.fromarray(img).save(frame)
    proc = run_cli("pose", *ph.args(frame, locator=False), "--bbox", "300,200,60,60")
    # A valid frame whose incus gives no pose: a run-time outcome (exit 1), not bad input.
    assert_one_line_error(proc, 1, "incus not found: only 0 usable correspondences")


def test_missing_onnxruntime_is_a_one_line_error(run_cli, phantom):
    import os

    env = dict(os.environ, ORT_DYLIB_PATH="/nonexistent/libonnxruntime.so")
    proc = run_cli("pose", *phantom.args(), env=env)
    assert_one_line_error(proc, 1, "ORT_DYLIB_PATH")


def test_no_builtin_model_says_how_to_pass_one(run_cli, phantom, repo_root):
    if (repo_root / "models" / "coordmap.onnx").exists():
        pytest.skip("this build has a built-in coordmap model")
    proc = run_cli("pose", phantom.frame, "--mesh", phantom.mesh, "--camera", phantom.camera)
    assert_one_line_error(proc, 2, "pass --model")


def test_sequence_tracks_the_incus_between_frames(run_cli, phantom):
    frames = [phantom.frame] * 3
    doc = run_pose(run_cli, *phantom.args(*frames))
    assert [f["bbox_from"] for f in doc["frames"]] == ["locator", "track", "track"]
    for f in doc["frames"]:
        assert_close_to_truth(f)
    assert doc["frames"][1]["timings_ms"]["locate"] < 1.0
    doc = run_pose(run_cli, *phantom.args(*frames), "--no-track")
    assert [f["bbox_from"] for f in doc["frames"]] == ["locator"] * 3


def test_tta_gives_the_same_pose_for_an_equivariant_network(run_cli, phantom):
    # The oracle network is the identity, so averaging it over the 8 rotations and flips of the crop,
    # each mapped back, must return the same planes: a wrong inverse would scramble (μ, ν).
    args = (*phantom.args(locator=False), "--bbox", "170,27.5,375,375")
    base = run_pose(run_cli, *args)
    tta = run_pose(run_cli, *args, "--tta")
    assert base["pipeline"]["tta"] is False and tta["pipeline"]["tta"] is True
    e0, e1 = base["frames"][0], tta["frames"][0]
    assert_close_to_truth(e1)
    assert e1["correspondences"] == e0["correspondences"]
    R0, R1 = (np.array(e["cam_R_m2c"]).reshape(3, 3) for e in (e0, e1))
    assert rotation_error_deg(R0, R1) < 1e-3


def with_prior(model_path: Path, out: Path, rotation, spread: str) -> Path:
    m = onnx.load(model_path)
    props = {p.key: p.value for p in m.metadata_props}
    props["incusreg.prior_rotation"] = ",".join(f"{x:.12g}" for x in np.asarray(rotation).ravel())
    props["incusreg.prior_spread_deg"] = spread
    del m.metadata_props[:]
    helper.set_model_props(m, props)
    onnx.save(m, out)
    return out


def test_refinement_uses_the_prior_in_the_model_metadata(run_cli, phantom, tmp_path):
    # A prior 10° off the truth about the camera's x axis: near, not at, the answer.
    c, s = math.cos(math.radians(10)), math.sin(math.radians(10))
    tilt = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    model = with_prior(phantom.model, tmp_path / "prior.onnx", tilt @ TRUE_R, "15")
    args = [a if a != phantom.model else model for a in phantom.args(locator=False)]
    args += ["--bbox", "170,27.5,375,375", "--refine", "fast"]
    doc = run_pose(run_cli, *args)
    prior = doc["pipeline"]["prior"]
    assert prior["source"] == "model" and prior["spread_deg"] == 15
    assert np.allclose(np.array(prior["rotation"]).reshape(3, 3), tilt @ TRUE_R, atol=1e-9)
    entry = doc["frames"][0]
    assert_close_to_truth(entry)
    h = entry["hypothesis"]
    assert h["depth_sigmas"] is None  # no measured depth
    assert h["hypotheses"] > 1 and h["winner"] and 5 < h["prior_deg"] < 15
    off = run_pose(run_cli, *args, "--prior", "off")
    assert off["pipeline"]["prior"] is None and off["frames"][0]["hypothesis"]["prior_deg"] is None
    assert_close_to_truth(off["frames"][0])
    # Without --refine the prior is not used and not reported.
    plain = run_pose(run_cli, *args[:-2])
    assert plain["pipeline"]["prior"] is None and "hypothesis" not in plain["frames"][0]


def test_a_bad_prior_in_the_model_is_a_one_line_error(run_cli, phantom, tmp_path):
    model = with_prior(phantom.model, tmp_path / "bad.onnx", np.diag([1.0, 1.0, -1.0]), "15")
    args = [a if a != phantom.model else model for a in phantom.args(locator=False)]
    proc = run_cli("pose", *args, "--bbox", "170,27.5,375,375")
    assert_one_line_error(proc, 2, "incusreg.prior_rotation")
    assert "bad.onnx" in proc.stderr


def test_a_measured_depth_moves_the_pose_to_it(run_cli, phantom, tmp_path):
    """--depth MM,SIGMA places the patch at the measured distance: two measurements 20 mm apart
    give poses 20 mm apart in depth. The true one (400 mm) keeps the pose exact; the one 5 % off
    disagrees with the patch's size in the image and costs under 1.5° of rotation."""
    model = with_prior(phantom.model, tmp_path / "prior.onnx", TRUE_R, "15")
    args = [a if a != phantom.model else model for a in phantom.args(locator=False)]
    args += ["--bbox", "170,27.5,375,375", "--refine", "fast"]
    near, far = (run_pose(run_cli, *args, "--depth", f"{d},0.01") for d in (400, 420))
    assert near["pipeline"]["depth"] == {"mm": 400.0, "sigma": 0.01}
    tz = []
    for doc, max_deg in ((near, 0.5), (far, 1.5)):
        (entry,) = doc["frames"]
        assert entry["found"] and entry["hypothesis"]["winner"], entry
        R = np.array(entry["cam_R_m2c"]).reshape(3, 3)
        assert rotation_error_deg(R, TRUE_R) < max_deg
        assert np.hypot(entry["cam_t_m2c"][0] - TRUE_T[0], entry["cam_t_m2c"][1] - TRUE_T[1]) < 0.1
        # the quality figure: the pose lies within one σ of the measurement
        assert abs(entry["hypothesis"]["depth_sigmas"]) < 1.0, entry["hypothesis"]
        tz.append(entry["cam_t_m2c"][2])
    assert abs(tz[1] - tz[0] - 20.0) < 1.0, tz


# A calibration that trusts the phantom's poses when the rendered sphere agrees with the network's
# silhouette (IoU above 0.5): the trust decision's own logic is tested in Rust
# (crates/infer/src/trust); here, that the model's metadata carries it to `incusreg pose`.
TRUSTING = {"features": ["mask_iou"], "mean": [0.5], "scale": [0.1], "coef": [3.0], "intercept": 0.0,
            "threshold": 0.5, "fit_cases": ["phantom"], "note": "test calibration"}


def calibrated_model(phantom, tmp_path, cal=TRUSTING) -> Path:
    from incusreg.evaluation.calibrate import write_into_model

    out = tmp_path / "calibrated.onnx"
    write_into_model(phantom.model, out, cal)
    return out


def with_model(args, model):
    args = list(args)
    args[args.index("--model") + 1] = model
    return args


def test_a_model_without_calibration_trusts_no_pose_and_draws_no_anatomy(run_cli, phantom, tmp_path):
    overlay = tmp_path / "overlay.png"
    doc = run_pose(run_cli, *phantom.args(locator=False), "--bbox", "170,27.5,375,375", "--overlay", overlay,
                   "--anatomy", phantom.mesh)
    (entry,) = doc["frames"]
    assert_close_to_truth(entry)  # the pose is right, but nothing vouches for it
    assert entry["trusted"] is False
    assert entry["trust"]["p_right"] is None
    assert entry["trust"]["reasons"] == ["the model carries no trust calibration"]
    drawn = np.asarray(Image.open(overlay).convert("RGB")).astype(int)
    changed = (drawn != phantom.image).any(axis=-1)
    # Only the banner (top rows) and the incus box's outline changed: no anatomy pixel.
    banner_rows = np.nonzero(changed.all(axis=1))[0]
    assert len(banner_rows) >= 9 and banner_rows[0] == 0
    below = changed[banner_rows[-1] + 1:]
    x, y, w, h = entry["bbox"]
    inside = np.zeros_like(changed)
    inside[int(y) + 3:int(y + h) - 2, int(x) + 3:int(x + w) - 2] = True
    assert not (below & inside[banner_rows[-1] + 1:]).any()  # nothing drawn inside the box
    assert below.sum() > 0  # the box itself


def test_an_untrusted_pose_is_said_so_on_stderr_and_a_trusted_one_is_not(run_cli, phantom, tmp_path):
    args = [*phantom.args(locator=False), "--bbox", "170,27.5,375,375"]
    proc = run_cli("pose", *args)
    assert proc.returncode == 0, proc.stderr  # an untrusted pose is still an answer
    assert f"{phantom.frame}: pose not trusted: the model carries no trust calibration" in proc.stderr
    proc = run_cli("pose", *args[:1], *args)  # two frames: one line for both
    assert "2 of 2 frames not trusted (first: " in proc.stderr
    proc = run_cli("pose", *with_model(args, calibrated_model(phantom, tmp_path)))
    assert proc.returncode == 0 and json.loads(proc.stdout)["frames"][0]["trusted"] is True
    assert "not trusted" not in proc.stderr, proc.stderr


def test_require_trusted_exits_1_for_an_untrusted_pose(run_cli, phantom):
    proc = run_cli("pose", *phantom.args(locator=False), "--bbox", "170,27.5,375,375", "--require-trusted")
    assert proc.returncode == 1, proc.stderr
    assert "not trusted" in proc.stderr and "no trust calibration" in proc.stderr
    assert json.loads(proc.stdout)["frames"][0]["trusted"] is False  # the answer is still written


def test_the_calibration_in_the_metadata_decides(run_cli, phantom, tmp_path):
    model = calibrated_model(phantom, tmp_path)
    overlay = tmp_path / "overlay.png"
    proc = run_cli("pose", *with_model(phantom.args(locator=False), model), "--bbox", "170,27.5,375,375",
                   "--require-trusted", "--overlay", overlay)
    assert proc.returncode == 0, proc.stderr
    entry = json.loads(proc.stdout)["frames"][0]
    assert_close_to_truth(entry)
    trust = entry["trust"]
    iou = trust["signals"]["features"]["mask_iou"]
    assert iou > 0.8
    # Rust applies the stored logistic model: P = σ(b + w (x − μ)/s).
    assert trust["p_right"] == pytest.approx(1 / (1 + math.exp(-(3.0 * (iou - 0.5) / 0.1))), rel=1e-9)
    assert trust["threshold"] == 0.5 and entry["trusted"] is True and trust["reasons"] == []
    drawn = np.asarray(Image.open(overlay).convert("RGB"))
    assert (drawn != phantom.image).any(axis=-1).sum() > 1000  # a trusted pose draws the mesh


def test_overlay_untrusted_draws_it_marked(run_cli, phantom, tmp_path):
    strict = dict(TRUSTING, threshold=1.0)  # a threshold of 1 trusts no pose
    model = calibrated_model(phantom, tmp_path, strict)
    plain, marked = tmp_path / "plain.png", tmp_path / "marked.png"
    args = with_model(phantom.args(locator=False), model) + ["--bbox", "170,27.5,375,375"]
    doc = run_pose(run_cli, *args, "--overlay", plain)
    assert doc["frames"][0]["trusted"] is False
    assert "calibration trusts no pose (threshold 1.00" in doc["frames"][0]["trust"]["reasons"][0]
    run_pose(run_cli, *args, "--overlay", marked, "--overlay-untrusted")
    a = np.asarray(Image.open(plain).convert("RGB"))
    b = np.asarray(Image.open(marked).convert("RGB"))
    # Marked: the mesh drawn (many more pixels changed than the banner and box alone).
    assert (b != phantom.image).any(axis=-1).sum() > (a != phantom.image).any(axis=-1).sum() + 1000
