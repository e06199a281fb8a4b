"""The Python `incusreg.Tracker` makes the decisions of `incusreg track`: on the same frames the same
`tracking` states and the same entries, poses equal to round-off; bad frames are errors naming the
argument; the tracker keeps no frame.

Two sequences: the phantom of test_cli_pose (a sphere whose colours encode a perfect network's output,
one-node ONNX "networks"; always runs), turning by 0.2° a frame; and exact re-views of case 5997's
real frame with the built-in model (a camera rolling 0.3° a frame about its optical axis sees the
frame warped by K R K⁻¹; needs ../shared/data/ossicles).
"""

from __future__ import annotations

import json
import math
import resource
import sys

import numpy as np
import pytest
from PIL import Image

import incusreg

from test_cli_pose import TRUE_R, TRUE_T, K, Phantom, coded_frame, rotation

pytest.importorskip("onnx")


@pytest.fixture(scope="module")
def phantom(tmp_path_factory):
    return Phantom(tmp_path_factory.mktemp("phantom"))


def phantom_frames(n: int) -> list[np.ndarray]:
    """The phantom turning by 0.2° a frame about the camera's x and y axes."""
    return [coded_frame(rotation(math.radians(0.2 * i), math.radians(0.1 * i), 0.0) @ TRUE_R, TRUE_T)
            for i in range(n)]


def phantom_tracker(phantom, **kw) -> incusreg.Tracker:
    kw.setdefault("bbox", (170, 27.5, 375, 375))
    kw.setdefault("threads", 1)
    V, F = incusreg.load_mesh(phantom.mesh)  # the command's mesh: the OBJ's rounded vertices
    return incusreg.Tracker(V, F, K, model=str(phantom.model), locator=str(phantom.locator),
                            map=str(phantom.map), **kw)


def without_timings(entry: dict) -> dict:
    return {k: v for k, v in entry.items() if k != "timings_ms"}


def assert_same_entry(py: dict, cli: dict, where: str) -> None:
    """The same keys and values (numbers to round-off), timings aside; `timings_ms` has the CLI's
    keys but its decoding time."""
    assert set(py["timings_ms"]) == set(cli["timings_ms"]) - {"decode"}, where
    assert_same(without_timings(py), without_timings(cli), where)


def assert_same(a, b, where: str) -> None:
    if isinstance(b, dict):
        assert isinstance(a, dict) and set(a) == set(b), (where, sorted(set(a) ^ set(b)))
        for k in b:
            assert_same(a[k], b[k], f"{where}.{k}")
    elif isinstance(b, list):
        assert isinstance(a, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(b, float) and not isinstance(a, bool):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-9), where
    else:
        assert a == b, where


def run_track(run_cli, frames_dir, *args) -> dict:
    proc = run_cli("track", frames_dir, *args)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def write_frames(folder, frames) -> None:
    folder.mkdir()
    for i, f in enumerate(frames):
        Image.fromarray(f).save(folder / f"frame_{i:06d}.png")


def test_the_tracker_follows_the_phantom_as_incusreg_track_does(phantom, run_cli, tmp_path):
    frames = phantom_frames(6)
    write_frames(tmp_path / "frames", frames)
    doc = run_track(run_cli, tmp_path / "frames", *phantom.args()[1:], "--threads", "1", "--bbox", "170,27.5,375,375")
    cli = doc["frames"]
    tracker = phantom_tracker(phantom)
    assert not tracker.holds and tracker.frames == 0
    py = [tracker.update(f, timestamp_s=i / 30) for i, f in enumerate(frames)]
    assert [e["tracking"] for e in py] == [e["tracking"] for e in cli]
    assert py[0]["tracking"] == "acquired" and "tracked" in [e["tracking"] for e in py[1:]], py
    for i, (p, c) in enumerate(zip(py, cli)):
        assert p["frame"] == c["frame"] == i
        assert_same_entry(p, c, f"frame {i}")
    assert tracker.holds and tracker.frames == len(frames)
    assert tracker.pipeline == doc["pipeline"]


def test_a_frame_is_trusted_at_the_pose_it_reports_and_drawn_only_then(phantom, run_cli, tmp_path):
    """A tracked frame's trust is decided at the pose it reports (the filtered one, not the network's
    own), and `track --overlay-dir` draws the ossicles only at a trusted pose: with a calibration that
    trusts nothing, no anatomy unless `--overlay-untrusted` asks for it, marked. `--anatomy` and
    `--trajectory` are drawn with the ossicles, as `pose --overlay` draws them."""
    from test_cli_pose import TRUSTING, calibrated_model, with_model, write_obj

    frames = phantom_frames(4)
    write_frames(tmp_path / "frames", frames)
    V, F = incusreg.load_mesh(phantom.mesh)
    centroid = V.mean(axis=0)
    beside = V + [np.ptp(V[:, 0]) * 1.2, 0.0, 0.0]  # a "nerve" beside the ossicles
    write_obj(tmp_path / "beside.obj", beside, F)
    path = ",".join(f"{x:.6f}" for x in [*centroid, *(centroid - [0.0, np.ptp(V[:, 1]) * 1.5, 0.0])])
    changed = {}
    runs = {"trusting": (TRUSTING, []), "strict": (dict(TRUSTING, threshold=1.0), []),
            "marked": (dict(TRUSTING, threshold=1.0), ["--overlay-untrusted"]),
            "anatomy": (TRUSTING, ["--anatomy", tmp_path / "beside.obj", "--trajectory", path])}
    for name, (cal, extra) in runs.items():
        (tmp_path / name).mkdir()
        model = calibrated_model(phantom, tmp_path / name, cal)
        overlays = tmp_path / name / "overlays"
        entries = run_track(run_cli, tmp_path / "frames", *with_model(phantom.args()[1:], model), "--threads", "1",
                            "--bbox", "170,27.5,375,375", "--overlay-dir", overlays, *extra)["frames"]
        assert [e["tracking"] for e in entries] == ["acquired", "tracked", "tracked", "tracked"], name
        for i, e in enumerate(entries):
            R, t = np.reshape(e["cam_R_m2c"], (3, 3)), np.asarray(e["cam_t_m2c"])
            assert e["trust"]["signals"]["depth_mm"] == pytest.approx((R @ centroid + t)[2], rel=1e-9), (name, i)
            assert e["trusted"] is (cal is TRUSTING), (name, i, e["trust"]["reasons"])
        drawn = [np.asarray(Image.open(overlays / f"frame_{i:06d}.png").convert("RGB")) for i in range(len(frames))]
        changed[name] = [(d != f).any(axis=-1).sum() for d, f in zip(drawn, frames)]
    for i in range(len(frames)):
        # The mesh drawn changes many more pixels than the banner and the box alone.
        assert changed["trusting"][i] > changed["strict"][i] + 1000, (i, changed)
        assert changed["marked"][i] > changed["strict"][i] + 1000, (i, changed)
        assert changed["anatomy"][i] > changed["trusting"][i] + 1000, (i, changed)


def test_a_start_from_a_mask_or_a_pose_is_the_commands(phantom, run_cli, tmp_path):
    frames = phantom_frames(3)
    write_frames(tmp_path / "frames", frames)
    mask = (frames[0][..., 0] > 0).astype(np.uint8) * 255
    Image.fromarray(mask).save(tmp_path / "mask.png")
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = TRUE_R, TRUE_T
    np.savetxt(tmp_path / "pose.txt", pose, fmt="%.17g")
    starts = {
        "mask": (dict(mask=mask > 0, bbox=None), ["--mask", tmp_path / "mask.png"]),
        "init_pose": (dict(init_pose=np.loadtxt(tmp_path / "pose.txt"), bbox=None), ["--init-pose",
                                                                                      tmp_path / "pose.txt"]),
    }
    for what, (kw, flags) in starts.items():
        cli = run_track(run_cli, tmp_path / "frames", *phantom.args()[1:], "--threads", "1", *flags)["frames"]
        tracker = phantom_tracker(phantom, **kw)
        py = [tracker.update(f, timestamp_s=i / 30) for i, f in enumerate(frames)]
        assert [e["tracking"] for e in py] == [e["tracking"] for e in cli], what
        for i, (p, c) in enumerate(zip(py, cli)):
            assert_same_entry(p, c, f"{what}, frame {i}")


def test_track_refuses_a_bad_start_naming_the_file_and_writes_no_partial_json(phantom, run_cli, tmp_path):
    """A start that cannot work (a pose behind the camera, a first frame of another size than the
    camera) is a one-line error naming its file, exit 2, with nothing on standard output and no `-o`
    file; a frame of another size later in the sequence is a lost entry, counted in the summary; `-o`
    is whole JSON when the run ends."""
    from conftest import assert_one_line_error

    frames = phantom_frames(2)
    write_frames(tmp_path / "frames", frames)
    base = [*phantom.args()[1:], "--threads", "1"]
    behind = tmp_path / "behind.txt"
    pose = np.eye(4)
    pose[2, 3] = -500.0  # the mesh 500 mm behind the camera
    np.savetxt(behind, pose)
    out = tmp_path / "out.json"
    proc = run_cli("track", tmp_path / "frames", *base, "--init-pose", behind, "-o", out)
    assert_one_line_error(proc, 2, f"{behind}: the initial pose puts")
    assert "behind the camera" in proc.stderr and proc.stdout == ""
    assert not out.exists() and not out.with_name("out.json.partial").exists()

    # An -o into a folder that is not there: refused before the work, named as given (not as the
    # `.partial` the run writes first).
    nowhere = tmp_path / "nodir" / "x.json"
    proc = run_cli("track", tmp_path / "frames", *base, "--bbox", "170,27.5,375,375", "-o", nowhere)
    assert_one_line_error(proc, 2, f"{nowhere}: the folder {nowhere.parent} does not exist")
    assert ".partial" not in proc.stderr

    small = tmp_path / "small"
    write_frames(small, [f[::2, ::2] for f in frames])
    proc = run_cli("track", small, *base, "--bbox", "10,10,50,50")
    assert_one_line_error(proc, 2, f"{small / 'frame_000000.png'}: the frame is")
    assert proc.stdout == ""

    mixed = tmp_path / "mixed"
    write_frames(mixed, [frames[0], frames[1][::2, ::2]])
    proc = run_cli("track", mixed, *base, "--bbox", "170,27.5,375,375", "-o", out)
    assert proc.returncode == 0, proc.stderr
    entries = json.loads(out.read_text())["frames"]
    assert [e["tracking"] for e in entries] == ["acquired", "lost"]
    assert entries[1]["trusted"] is False and "frame_000001.png" in entries[1]["reason"]
    assert "2 frames: 1 acquired, 0 tracked, 0 re-acquired, 0 lost, 1 skipped (bad frame)" in proc.stderr
    assert not out.with_name("out.json.partial").exists()


def test_the_start_pose_may_be_a_frame_of_a_pose_output(phantom, run_cli, tmp_path):
    """`--init-pose out.json:frames/N` (a frame of `pose` output) starts the track as the same pose as a
    4×4 text file does."""
    frames = phantom_frames(3)
    write_frames(tmp_path / "frames", frames)
    proc = run_cli("pose", tmp_path / "frames" / "frame_000000.png", *phantom.args()[1:], "--bbox",
                   "170,27.5,375,375")
    assert proc.returncode == 0, proc.stderr
    (tmp_path / "out.json").write_text(proc.stdout)
    np.savetxt(tmp_path / "pose.txt", np.asarray(json.loads(proc.stdout)["frames"][0]["cam_T_obj"]), fmt="%.17g")
    base = [*phantom.args()[1:], "--threads", "1"]
    a = run_track(run_cli, tmp_path / "frames", *base, "--init-pose", f"{tmp_path / 'out.json'}:frames/0")["frames"]
    b = run_track(run_cli, tmp_path / "frames", *base, "--init-pose", tmp_path / "pose.txt")["frames"]
    for i, (x, y) in enumerate(zip(a, b)):
        assert_same(without_timings(x), without_timings(y), f"frame {i}")


def test_bad_frames_are_errors_naming_the_argument_and_leave_the_track(phantom):
    frames = phantom_frames(2)
    tracker = phantom_tracker(phantom)
    tracker.update(frames[0])
    assert tracker.holds
    bad = [
        (frames[1][..., 0], ValueError, r"^frame must have shape \(H, W, 3\), got \(480, 640\)$"),
        (frames[1] > 0, TypeError, "^frame is a bool array"),
        (frames[1].astype(complex), TypeError, r"^frame must hold numbers .* got dtype complex128$"),
        (frames[1].astype(np.float32) / 255, ValueError, r"frame holds floats in \[0, 1\]"),
        (frames[1][:240, :320], ValueError,
         r"^frame is 320×240 pixels but the sequence's first frame was 640×480 \(reset\(\) starts a new sequence\)$"),
    ]
    for frame, error, match in bad:
        with pytest.raises(error, match=match):
            tracker.update(frame)
        assert tracker.holds and tracker.frames == 1, match
    e = tracker.update(frames[1].astype(np.float64))  # any numeric dtype, rounded
    assert e["frame"] == 1 and e["tracking"] == "tracked", e
    tracker.reset()
    assert not tracker.holds and tracker.frames == 0
    e = tracker.update(frames[0])
    assert e["frame"] == 0 and e["tracking"] == "acquired" and e["bbox_from"] == "bbox", e
    assert e["timestamp_s"] is None


@pytest.mark.parametrize(
    "kw, error, match",
    [
        (dict(mask=np.ones((480, 640), bool)), ValueError, "one of a box, a mask or an initial pose, not several"),
        (dict(init_pose=np.eye(4)[:3]), ValueError, r"^init_pose must have shape \(4, 4\), got \(3, 4\)$"),
        (dict(init_pose=np.ones((4, 4)), bbox=None), ValueError, "^init_pose: .*0 0 0 1"),
        (dict(init_pose=np.diag([1.0, 1.0, -1.0, 1.0]) @ np.diag([-1.0, 1.0, 1.0, 1.0]), bbox=None), ValueError,
         r"^init_pose: the initial pose puts \d+ of the mesh's \d+ vertices behind the camera"),
        (dict(mask=np.ones((480, 640, 1), bool), bbox=None), ValueError,
         r"^mask must have shape \(H, W\), got \(480, 640, 1\)$"),
        (dict(mask=np.full((480, 640), np.nan), bbox=None), ValueError, "^mask holds NaN$"),
        (dict(bbox=(0, 0, -5, 10)), ValueError, "."),
        (dict(prior="slow"), ValueError, "expected"),
        (dict(refine="thorough"), TypeError, "refine"),
        (dict(threads=0), ValueError, "threads 0"),
    ],
)
def test_bad_construction_is_a_one_line_error_naming_the_argument(phantom, kw, error, match):
    with pytest.raises(error, match=match) as e:
        phantom_tracker(phantom, **kw)
    assert "\n" not in str(e.value)


def test_bad_mesh_and_camera_name_their_argument(phantom):
    with pytest.raises(ValueError, match=r"^K must have shape \(3, 3\), got \(9,\)$"):
        incusreg.Tracker(phantom.V, phantom.F, K.reshape(-1), bbox=(170, 27.5, 375, 375), model=str(phantom.model),
                         map=str(phantom.map))
    skewed = K.copy()
    skewed[0, 1] = 1.0
    with pytest.raises(ValueError, match="^K: .*no skew"):
        incusreg.Tracker(phantom.V, phantom.F, skewed, bbox=(170, 27.5, 375, 375), model=str(phantom.model),
                         map=str(phantom.map))
    with pytest.raises(ValueError, match=r"^V must have shape \(n, 3\)"):
        incusreg.Tracker(np.asarray(phantom.V)[:, :2], phantom.F, K, bbox=(170, 27.5, 375, 375),
                         model=str(phantom.model), map=str(phantom.map))
    with pytest.raises(ValueError, match="^mesh: coordinate-map id .* does not match the model's"):
        incusreg.Tracker(phantom.V, np.asarray(phantom.F)[::-1], K, bbox=(170, 27.5, 375, 375),
                         model=str(phantom.model), map=str(phantom.map))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the resident set from /proc/self/statm")
def test_the_tracker_keeps_no_frame(phantom):
    """Neither a reference to the frames given nor their pixels: the resident set after 60 frames is
    that after 10 (keeping the 50 frames between, 640×480×3 bytes each, would add 46 MB)."""
    frames = phantom_frames(2)
    tracker = phantom_tracker(phantom)
    f = frames[0].copy()
    refs = sys.getrefcount(f)
    tracker.update(f)
    assert sys.getrefcount(f) == refs

    def rss_mib() -> float:  # the current resident set (not the peak, which earlier tests may have set)
        pages = int(open("/proc/self/statm").read().split()[1])
        return pages * resource.getpagesize() / 2**20

    for i in range(10):
        tracker.update(frames[i % 2].copy())
    before = rss_mib()
    for i in range(50):
        tracker.update(frames[i % 2].copy())
    assert rss_mib() - before < 15, (before, rss_mib())
    assert tracker.holds


# --- the real case ---


def reviews(shared_data, n: int) -> tuple[list[np.ndarray], np.ndarray]:
    """Case 5997's frame seen by a camera rolling 0.3° a frame about its optical axis, with the
    shared camera: the frame warped by K R K⁻¹ (bilinear), exact truth R T_gt."""
    cv2 = pytest.importorskip("cv2")
    cam = json.loads((shared_data / "camera.json").read_text())
    k = np.asarray(cam["K"], float)
    rgb = np.asarray(Image.open(shared_data / "cases" / "5997" / "frame.png").convert("RGB"))
    h, w = rgb.shape[:2]
    frames = []
    for i in range(n):
        a = math.radians(0.3 * i)
        r = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
        frames.append(cv2.warpPerspective(rgb, k @ r @ np.linalg.inv(k), (w, h), flags=cv2.INTER_LINEAR,
                                          borderMode=cv2.BORDER_REFLECT))
    return frames, k


def test_the_tracker_makes_the_commands_decisions_on_a_real_sequence(shared_data, run_cli, tmp_path):
    """8 re-views of case 5997 from the hand mask's box, the built-in networks: the same states, the
    same entries (the filtered and the raw pose to 1e-9) frame by frame."""
    frames, k = reviews(shared_data, 8)
    write_frames(tmp_path / "frames", frames)
    case = shared_data / "cases" / "5997"
    ys, xs = np.nonzero(np.asarray(Image.open(case / "hand_mask.png").convert("L")) > 127)
    bbox = (int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1))
    cli = run_track(run_cli, tmp_path / "frames", "--mesh", case / "ossicles.obj", "--camera",
                    shared_data / "camera.json", "--bbox", ",".join(map(str, bbox)))["frames"]
    V, F = incusreg.load_mesh(case / "ossicles.obj")
    tracker = incusreg.Tracker(V, F, k, bbox=bbox)
    py = [tracker.update(f, timestamp_s=i / 30) for i, f in enumerate(frames)]
    assert [e["tracking"] for e in py] == [e["tracking"] for e in cli]
    assert "tracked" in [e["tracking"] for e in py], [e["tracking"] for e in py]
    for i, (p, c) in enumerate(zip(py, cli)):
        for key in ("cam_R_m2c", "cam_t_m2c", "raw_cam_R_m2c", "raw_cam_t_m2c"):
            assert (key in p) == (key in c), (i, key)
            if key in c:
                np.testing.assert_allclose(p[key], c[key], rtol=1e-12, atol=1e-9, err_msg=f"frame {i} {key}")
        assert_same_entry(p, c, f"frame {i}")


def test_the_tracker_takes_the_options_of_incusreg_track_with_its_defaults(run_cli):
    """Every option of `incusreg track` that sets the pipeline or the tracker is a keyword of the Tracker
    (the flag with underscores; `--track-refine` / `--no-track-refine` are `track_refine=True` / `False`,
    `--no-region-term` `region_term=False`), with the Estimator's
    defaults for the Estimator's keywords but `tta` and `refine`, which the tracker chooses."""
    import inspect
    import re

    keywords = inspect.signature(incusreg.Tracker).parameters
    flags = set(re.findall(r"^\s+--([a-z][a-z-]+)", run_cli("track", "--help").stdout, re.M))
    # The command's own: inputs, outputs, the mesh file and its atlas fit (Python takes (V, F) and fits
    # with incusreg.fit_atlas), the camera file (Python takes K).
    own = {"mesh", "camera", "output", "overlay-dir", "overlay-untrusted", "anatomy", "trajectory", "help", "no-fit",
           "fit-template", "template", "track-refine", "no-track-refine", "no-region-term"}
    for flag in flags - own:
        assert flag.replace("-", "_") in keywords, flag
    assert keywords["track_refine"].default is None and keywords["region_term"].default is True
    estimator = inspect.signature(incusreg.Estimator).parameters
    # but the mode the tracker chooses per frame (acquisition with both, tracked frames without)
    for name, p in estimator.items():
        if name not in ("tta", "refine"):
            assert keywords[name].default == p.default, name
    assert "tta" not in keywords and "refine" not in keywords


def test_the_documented_example_runs(shared_data, repo_root):
    """docs/video.md's "From Python" example runs as written, from the repository root."""
    import subprocess

    from test_docs_commands import code_blocks

    blocks = [t for h, t in code_blocks(repo_root / "docs" / "video.md") if h == "From Python"]
    assert len(blocks) == 1, "docs/video.md has one fenced block under '### From Python'"
    p = subprocess.run([sys.executable, "-c", blocks[0]], cwd=repo_root, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert [ln.split()[:2] for ln in lines[:4]][0] == ["0", "acquired"], p.stdout
    assert len(lines) == 5 and lines[-1].startswith("holds:"), p.stdout
