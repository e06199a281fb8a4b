"""What `pose`, `render` and `eval` check before the work and what they count as an answer: a
sequence's unreadable frames are frames without a pose (not trusted, all of them unreadable: bad
input), an output that cannot be written is bad input found before anything runs, an empty hand mask
or a case given twice is refused, a mask of another size names itself and the frame.

Most run on the phantom of test_cli_pose.py (one-node ONNX "networks", a ray-traced sphere), so
they need no shared data; those that read a shared case skip without it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from conftest import assert_one_line_error

pytest.importorskip("onnx")
from test_cli_pose import TRUE_R, TRUE_T, Phantom, calibrated_model, with_model  # noqa: E402

IMAGE_TYPES = "(use .png, .jpg, .bmp or .tiff)"
BBOX = ["--bbox", "170,27.5,375,375"]


@pytest.fixture()
def phantom(tmp_path):
    return Phantom(tmp_path)


def unreadable(root, name="bad.png"):
    p = root / name
    p.write_text("not an image")
    return p


# 1. Frames without a pose in a sequence.


def test_a_sequence_of_only_unreadable_frames_is_bad_input_and_writes_nothing(run_cli, phantom, tmp_path):
    a, b = unreadable(tmp_path, "garbage.png"), tmp_path / "empty.png"
    b.write_bytes(b"")
    out = tmp_path / "out.json"
    proc = run_cli("pose", *phantom.args(a, b), *BBOX, "-o", out)
    assert_one_line_error(proc, 2, f"{a}: not a readable image")
    assert "all 2 frames are bad input" in proc.stderr
    assert not out.exists() and proc.stdout == ""


def test_an_unreadable_frame_of_a_sequence_is_a_frame_without_a_pose(run_cli, phantom, tmp_path):
    """The calibrated model trusts the phantom's pose: the unreadable second frame alone makes the
    sequence not all trusted (it once went uncounted, and --require-trusted exited 0)."""
    bad = unreadable(tmp_path)
    args = [*with_model(phantom.args(phantom.frame, bad, locator=False), calibrated_model(phantom, tmp_path)), *BBOX]
    proc = run_cli("pose", *args)
    assert proc.returncode == 0, proc.stderr
    first, second = json.loads(proc.stdout)["frames"]
    assert first["trusted"] is True
    assert second["found"] is False and second["trusted"] is False
    assert second["trust"]["reasons"][0].startswith("no pose: not a readable image")
    assert (f"incusreg pose: 1 of 2 frames not trusted (first: {bad}: pose not trusted: no pose: "
            "not a readable image") in proc.stderr, proc.stderr

    proc = run_cli("pose", *args, "--require-trusted")
    assert_one_line_error(proc, 1, f"--require-trusted: 1 of 2 frames not trusted ({bad}: pose not trusted: no pose: ")
    assert len(json.loads(proc.stdout)["frames"]) == 2  # the answer is still written


def test_an_unreadable_frame_of_a_track_has_no_pose_and_is_counted_apart_from_losses(run_cli, phantom, tmp_path):
    # A PNG cut short: a frame of the sequence (its signature says PNG) that does not decode.
    bad = tmp_path / "cut.png"
    bad.write_bytes(phantom.frame.read_bytes()[:200])
    proc = run_cli("track", *phantom.args(phantom.frame, bad, phantom.frame), *BBOX, "--threads", "1")
    assert proc.returncode == 0, proc.stderr
    first, second, third = json.loads(proc.stdout)["frames"]
    assert second["found"] is False and second["trusted"] is False and second["tracking"] == "lost"
    assert str(bad) in second["reason"]
    assert first["tracking"] == "acquired" and third["found"] is True
    # (the frame after it is followed again or re-acquired: either way not a loss)
    assert "0 lost, 1 skipped (bad frame);" in proc.stderr and "incusreg track: 3 frames" in proc.stderr, proc.stderr


def test_a_frame_whose_name_is_not_utf8_is_refused_not_renamed_or_skipped(run_cli, phantom, tmp_path):
    """The output names each frame by its path: a name with replacement characters would name no
    file, and a folder's frame left out would be a silent hole in the video."""
    import os
    import shutil

    folder = tmp_path / "frames"
    folder.mkdir()
    shutil.copy(phantom.frame, folder / "0001.png")
    odd = folder / os.fsdecode(b"0002-\xff.png")
    shutil.copy(phantom.frame, odd)
    for proc in (run_cli("track", *phantom.args(folder), *BBOX), run_cli("pose", *phantom.args(odd), *BBOX)):
        assert_one_line_error(proc, 2, "the path is not valid UTF-8 (the output names each frame by its path)")
        assert proc.stdout == ""


# 2. Outputs that cannot be written: bad input, found before any work.


def test_pose_refuses_an_unwritable_output_before_reading_anything(run_cli, phantom, tmp_path):
    # The mesh and the frames do not exist: an output checked first is named, not them.
    missing = [tmp_path / "missing.png", "--mesh", tmp_path / "missing.obj"]
    for flag, path, problem in (
        ("--overlay", tmp_path / "o.txt", 'cannot write an image of type "txt" ' + IMAGE_TYPES),
        ("--overlay", tmp_path / "o", "cannot write an image without an extension naming its type"),
        ("--overlay", tmp_path / "nodir" / "o.png", f"the folder {tmp_path / 'nodir'} does not exist"),
        ("-o", tmp_path / "nodir" / "x.json", f"the folder {tmp_path / 'nodir'} does not exist"),
        ("-o", tmp_path, "is a folder, not a file"),
        # A folder that takes no file (tried, not read from mode bits: the tests may run as root).
        ("-o", Path("/proc/incusreg-out.json"), "cannot be written ("),
        ("--overlay", Path("/sys/incusreg-out.png"), "cannot be written ("),
    ):
        proc = run_cli("pose", *missing, flag, path)
        assert_one_line_error(proc, 2, f"{path}: {problem}")
    # An existing output is probed without being changed.
    kept = tmp_path / "kept.json"
    kept.write_text("an earlier answer")
    proc = run_cli("pose", *missing, "-o", kept)
    assert_one_line_error(proc, 2, "missing")
    assert kept.read_text() == "an earlier answer"
    # A long sequence with a working pipeline fails the same way, with nothing written.
    frames = [phantom.frame] * 200
    proc = run_cli("pose", *phantom.args(*frames), "-o", tmp_path / "nodir" / "x.json",
                   "--overlay", tmp_path / "o.png")
    assert_one_line_error(proc, 2, f"{tmp_path / 'nodir' / 'x.json'}: the folder {tmp_path / 'nodir'} does not exist")
    assert proc.stdout == "" and not list(tmp_path.glob("o_*.png")) and not (tmp_path / "nodir").exists()


def test_pose_overlays_of_a_sequence_are_pngs_beside_the_name(run_cli, phantom, tmp_path):
    # With several frames the overlays are NAME_0000.png, ...: the name's own extension is not used.
    proc = run_cli("pose", *phantom.args(phantom.frame, phantom.frame, locator=False), *BBOX,
                   "--overlay", tmp_path / "o.txt")
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in tmp_path.glob("o_*")) == ["o_0000.png", "o_0001.png"]


def test_render_refuses_an_unwritable_output_before_reading_anything(run_cli, phantom, tmp_path):
    missing = [tmp_path / "missing.obj", "--pose", tmp_path / "missing.txt", "--camera", tmp_path / "missing.json"]
    for path, problem in (
        (tmp_path / "x.txt", 'cannot write an image of type "txt" ' + IMAGE_TYPES),
        (tmp_path / "x", "cannot write an image without an extension naming its type " + IMAGE_TYPES),
        (tmp_path / "nodir" / "x.png", f"the folder {tmp_path / 'nodir'} does not exist"),
    ):
        proc = run_cli("render", *missing, "-o", path)
        assert_one_line_error(proc, 2, f"{path}: {problem}")
    pose = tmp_path / "pose.txt"
    np.savetxt(pose, np.block([[TRUE_R, TRUE_T[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]))
    for out in (tmp_path / "x.txt", tmp_path / "nodir" / "x.png"):
        proc = run_cli("render", phantom.mesh, "--pose", pose, "--camera", phantom.camera, "--map", phantom.map,
                       "-o", out)
        assert_one_line_error(proc, 2, str(out))
    assert not list(tmp_path.glob("x*")), list(tmp_path.glob("x*"))  # no preview, .coords16.png or .npy


def test_eval_refuses_an_unwritable_report_or_plot_before_reading_the_cases(run_cli, tmp_path):
    missing = tmp_path / "missing_case"
    for flag, path, problem in (
        ("--plot", tmp_path / "p.txt", 'cannot write an image of type "txt" ' + IMAGE_TYPES),
        ("--plot", tmp_path / "nodir" / "p.png", f"the folder {tmp_path / 'nodir'} does not exist"),
        ("-o", tmp_path / "nodir" / "r.json", f"the folder {tmp_path / 'nodir'} does not exist"),
    ):
        proc = run_cli("eval", missing, flag, path)
        assert_one_line_error(proc, 2, f"{path}: {problem}")


def test_eval_with_a_bad_plot_writes_no_report(run_cli, shared_data, tmp_path):
    report, plot = tmp_path / "report.json", tmp_path / "p.txt"
    proc = run_cli("eval", shared_data / "cases" / "5997", "-o", report, "--plot", plot)
    assert_one_line_error(proc, 2, f"{plot}: cannot write an image of type \"txt\"")
    assert proc.stdout == "" and not report.exists() and not plot.exists()


# 3. What render --map's .npy holds outside the mask.


def test_render_help_says_the_coordinates_are_nan_where_no_surface_is_seen(run_cli, phantom, tmp_path):
    proc = run_cli("render", "--help")
    assert proc.returncode == 0
    text = " ".join(proc.stdout.split())
    assert "μ and ν are NaN where no mapped surface is seen, and the mask channel, 1 or 0, says where one is" in text
    # ... as the file has it.
    pose = tmp_path / "pose.txt"
    np.savetxt(pose, np.block([[TRUE_R, TRUE_T[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]))
    proc = run_cli("render", phantom.mesh, "--pose", pose, "--camera", phantom.camera, "--map", phantom.map,
                   "-o", tmp_path / "cm.png")
    assert proc.returncode == 0, proc.stderr
    npy = np.load(tmp_path / "cm.coords.npy")
    inside = npy[..., 2] == 1
    assert 0 < inside.sum() < inside.size
    assert np.isnan(npy[~inside][:, :2]).all() and np.isfinite(npy[inside]).all()


# 4. eval's case folders.


def synthetic_case(phantom: Phantom, root, name="0001", mask=None, frame=None):
    """A case folder of the phantom: its frame (or `frame`), the sphere as the truth, its pose, its
    camera, and `mask` as hand_mask.png when given."""
    d = root / name
    d.mkdir()
    Image.fromarray(phantom.image if frame is None else frame).save(d / "frame.png")
    (d / "ossicles.obj").write_text(phantom.mesh.read_text())
    np.savetxt(d / "gt_cam_T_obj.txt", np.block([[TRUE_R, TRUE_T[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]))
    (d / "camera.json").write_text(phantom.camera.read_text())
    if mask is not None:
        Image.fromarray(mask).save(d / "hand_mask.png")
    return d


def eval_args(phantom, model=None):
    return ["--model", model or phantom.model, "--map", phantom.map, "--locator", phantom.locator]


def test_eval_refuses_an_empty_hand_mask_as_pose_does(run_cli, phantom, tmp_path):
    empty = np.full(phantom.image.shape[:2], 127, np.uint8)  # 127 is not inside
    case = synthetic_case(phantom, tmp_path, mask=empty)
    for hint in ("locate", "hand-mask"):
        proc = run_cli("eval", case, *eval_args(phantom), "--hint", hint)
        assert_one_line_error(proc, 2, f"case 0001: {case / 'hand_mask.png'}: the mask is empty (no pixel > 127)")
        assert proc.stdout == ""
    proc = run_cli("pose", *phantom.args(), "--mask", case / "hand_mask.png")
    assert_one_line_error(proc, 2, f"{case / 'hand_mask.png'}: the mask is empty (no pixel > 127)")


def test_eval_refuses_a_case_folder_given_twice(run_cli, phantom, tmp_path):
    case = synthetic_case(phantom, tmp_path)
    proc = run_cli("eval", case, case, *eval_args(phantom))
    assert_one_line_error(proc, 2, f"{case}: the case folder is given twice")
    other = tmp_path / case.name / ".." / case.name
    proc = run_cli("eval", case, other, *eval_args(phantom))
    assert_one_line_error(proc, 2, f"{other}: the case folder is given twice (also as {case})")
    assert proc.stdout == ""


def test_eval_without_a_pose_says_why_no_frame_is_trusted(run_cli, phantom, tmp_path):
    """A frame without a pose has no calibrated P: with a calibrated model the line says that, not
    that the model carries no calibration (which only a model without one is told)."""
    case = synthetic_case(phantom, tmp_path, frame=np.zeros_like(phantom.image))
    calibrated = calibrated_model(phantom, tmp_path)
    proc = run_cli("eval", case, *eval_args(phantom, calibrated))
    assert proc.returncode == 0, proc.stderr
    assert "poses found in 0 of 1 frames" in proc.stdout, proc.stdout
    assert ("trust: no frame has a pose, so the model's calibration gave no probability (no pose is trusted)"
            in proc.stdout), proc.stdout
    assert "carries no trust calibration" not in proc.stdout
    proc = run_cli("eval", case, *eval_args(phantom))
    assert proc.returncode == 0, proc.stderr
    assert "trust: the model carries no trust calibration (no pose is trusted)" in proc.stdout, proc.stdout


# 5. A mask of another size than the frame.


def test_a_mask_of_another_size_names_the_mask_and_the_frame(run_cli, phantom, tmp_path):
    mask = tmp_path / "mask.png"
    Image.fromarray(np.full((100, 100), 255, np.uint8)).save(mask)
    proc = run_cli("pose", *phantom.args(), "--mask", mask)
    assert_one_line_error(proc, 2, f"{mask}: the mask is 100×100 but the frame {phantom.frame} is 640×480")
    assert proc.stdout == ""
    # In a sequence every frame is that: bad input, as one frame is.
    proc = run_cli("pose", *phantom.args(phantom.frame, phantom.frame), "--mask", mask)
    assert_one_line_error(proc, 2, f"{mask}: the mask is 100×100 but the frame {phantom.frame} is 640×480")
    # So does the tracker's start.
    proc = run_cli("track", *phantom.args(phantom.frame, phantom.frame), "--mask", mask, "--threads", "1")
    assert_one_line_error(proc, 2, f"{mask}: the mask is 100×100 but the frame {phantom.frame} is 640×480")


# 6. The intrinsics the poses were solved with, in the document.


def test_the_pose_and_track_documents_record_the_camera_and_its_source(run_cli, phantom, tmp_path):
    """A reader reprojects a pose with the K it was solved with: the document says which (the
    given file's, or the default for the frame size when no --camera was given)."""
    out = tmp_path / "out.json"
    proc = run_cli("pose", *phantom.args(), *BBOX, "-o", out)
    assert proc.returncode == 0, proc.stderr
    cam = json.loads(out.read_text())["camera"]
    assert cam == {"fx": 50000.0, "fy": 50000.0, "cx": 320.0, "cy": 240.0, "width": 640, "height": 480,
                   "source": str(phantom.camera)}
    args = phantom.args()
    i = args.index("--camera")
    proc = run_cli("pose", *args[:i], *args[i + 2:], *BBOX, "-o", out)
    assert proc.returncode == 0, proc.stderr
    cam = json.loads(out.read_text())["camera"]
    assert (cam["fx"], cam["cx"], cam["cy"], cam["width"]) == (50000.0, 320.0, 240.0, 640)
    assert cam["source"].startswith("default: f = 50,000 px")
    track = tmp_path / "track.json"
    proc = run_cli("track", *phantom.args(phantom.frame, phantom.frame), *BBOX, "--threads", "1", "-o", track)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(track.read_text())["camera"]["source"] == str(phantom.camera)


# 7. No option silently ignored; a negative number reaches its range check.


@pytest.mark.parametrize("flag, value", [("--prior-weight", "0.5"), ("--refine-top", "3"),
                                         ("--silhouette-weight", "0"), ("--rendered-beyond-weight", "0.5"),
                                         ("--prior", "off"), ("--visible-silhouette", None)])
def test_an_option_of_the_refinement_without_refine_is_refused(run_cli, phantom, flag, value):
    """Without --refine these would do nothing: the user who sets one is told, not ignored."""
    given = [flag] if value is None else [flag, value]
    proc = run_cli("pose", *phantom.args(), *BBOX, *given)
    assert_one_line_error(proc, 2, f"{flag} needs --refine")
    assert proc.stdout == ""
    proc = run_cli("pose", *phantom.args(), *BBOX, *given, "--refine", "fast")
    assert proc.returncode == 0, proc.stderr


def test_the_tracker_offers_no_mode_it_chooses_itself(run_cli, phantom):
    """`track` acquires with --tta --refine thorough and chooses the tracked frames' refinement
    (--track-refine): it has no --tta or --refine to be ignored; Python's Tracker neither."""
    import inspect
    import re

    import incusreg

    options = re.findall(r"^\s+(--[a-z-]+)", run_cli("track", "--help").stdout, re.M)
    assert "--track-refine" in options and "--tta" not in options and "--refine" not in options
    keywords = inspect.signature(incusreg.Tracker).parameters
    assert "tta" not in keywords and "refine" not in keywords
    proc = run_cli("track", *phantom.args(), *BBOX, "--refine", "fast")
    assert proc.returncode == 2 and "--refine" in proc.stderr


def test_the_estimator_refuses_an_option_of_the_refinement_without_refine(phantom):
    import incusreg

    with pytest.raises(ValueError, match=r'^prior_weight needs refine="fast" or "thorough"'):
        incusreg.Estimator(model=str(phantom.model), map=str(phantom.map), prior_weight=0.5)
    incusreg.Estimator(model=str(phantom.model), map=str(phantom.map), prior_weight=0.5, refine="fast")


@pytest.mark.parametrize("args, message", [
    (["--opacity", "-0.5"], "--opacity -0.5 is outside [0, 1]"),
    (["--map", "MAP", "--roi", "-5,0,10,10"], '--roi needs x,y,width,height as four non-negative integers'),
])
def test_render_takes_a_negative_number_as_a_value_and_refuses_it_by_its_range(run_cli, phantom, tmp_path,
                                                                            args, message):
    args = [str(phantom.map) if a == "MAP" else a for a in args]
    pose = tmp_path / "pose.txt"
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = np.asarray(TRUE_R).reshape(3, 3), np.asarray(TRUE_T)
    np.savetxt(pose, T)
    proc = run_cli("render", "--pose", pose, "--camera", phantom.camera, phantom.mesh, *args,
                   "-o", tmp_path / "r.png")
    assert_one_line_error(proc, 2, message)


def test_a_negative_weight_is_refused_by_its_range_not_taken_for_a_flag(run_cli, phantom):
    proc = run_cli("pose", *phantom.args(), *BBOX, "--refine", "fast", "--prior-weight", "-3")
    assert_one_line_error(proc, 2, "--prior-weight -3: expected a finite number in [0, 1000]")


# 8. Advice that helps.


def test_a_mesh_that_no_fit_can_help_is_not_told_to_fit_the_atlas(run_cli, phantom, tmp_path):
    """The phantom's map and model are of another atlas than the fit's built-in template: a mesh
    outside their correspondence cannot be fitted, so the message asks about the map and model
    instead of advising `fit-atlas`."""
    mesh = tmp_path / "octahedron.obj"
    verts = "\n".join(f"v {x} {y} {z}" for x, y, z in
                      [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)])
    faces = "\n".join(f"f {a} {b} {c}" for a, b, c in
                      [(1, 3, 5), (3, 2, 5), (2, 4, 5), (4, 1, 5), (3, 1, 6), (2, 3, 6), (4, 2, 6), (1, 4, 6)])
    mesh.write_text(verts + "\n" + faces + "\n")
    args = phantom.args()
    args[args.index("--mesh") + 1] = mesh
    proc = run_cli("pose", *args, *BBOX)
    assert_one_line_error(proc, 2, f"{mesh}: the mesh has 6 vertices, but the atlas map ({phantom.map}) has")
    assert "it is not in atlas correspondence, and neither is the atlas fit's template" in proc.stderr
    assert "fit-atlas" not in proc.stderr
