"""`incusreg render`: overlays, coordinate-map images and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from conftest import assert_one_line_error

CASE = "6088"


@pytest.fixture()
def case(shared_data):
    return shared_data / "cases" / CASE


def test_overlay_on_the_frame(run_cli, shared_data, case, tmp_path):
    out = tmp_path / "overlay.png"
    proc = run_cli(
        "render", case / "ossicles.obj", case / "facial_nerve.obj", case / "chorda.obj",
        "--pose", case / "gt_cam_T_obj.txt", "--camera", shared_data / "camera.json",
        "--frame", case / "frame.png", "--trajectory", "-1,0,-3,2,1,4", "--outline", "-o", out,
    )
    assert proc.returncode == 0, proc.stderr
    assert "visible" in proc.stdout
    img = np.array(Image.open(out).convert("RGB")).astype(int)
    frame = np.array(Image.open(case / "frame.png").convert("RGB")).astype(int)
    assert img.shape == frame.shape == (1080, 1920, 3)
    changed = (np.abs(img - frame).sum(-1) > 0)
    hand = np.array(Image.open(case / "hand_mask.png").convert("L")) > 127
    # The incus seen by hand is painted over; far from the anatomy the frame is untouched.
    assert changed[hand].mean() > 0.99
    assert 0.05 < changed.mean() < 0.6


def test_coordinate_map_outputs(run_cli, shared_data, case, tmp_path):
    src = json.loads((shared_data / "coordmap" / "ossiclesCoordinateMapping_v2.json").read_text())
    mp = tmp_path / "map.json"
    mp.write_text(json.dumps({
        "latitude": [None if x < 0 else x for x in src["latitude"]],
        "longitude": [None if x < 0 else x for x in src["longitude"]],
    }))
    out = tmp_path / "cm.png"
    proc = run_cli(
        "render", case / "ossicles.obj", case / "facial_nerve.obj", "--pose", case / "gt_cam_T_obj.txt",
        "--camera", shared_data / "camera.json", "--map", mp, "-o", out,
    )
    assert proc.returncode == 0, proc.stderr
    cv2 = pytest.importorskip("cv2")
    png16 = cv2.imread(str(tmp_path / "cm.coords16.png"), cv2.IMREAD_UNCHANGED)[..., ::-1]  # BGR → RGB
    assert png16.dtype == np.uint16 and png16.shape == (1080, 1920, 3)
    npy = np.load(tmp_path / "cm.coords.npy")
    assert npy.shape == (1080, 1920, 3) and npy.dtype == np.float32
    mask = npy[..., 2] == 1
    np.testing.assert_array_equal(png16[..., 2] == 65535, mask)
    assert (png16[~mask] == 0).all() and np.isnan(npy[~mask][:, :2]).all()
    assert np.abs(png16[mask][:, :2] / 65535 - npy[mask][:, :2]).max() <= 0.5 / 65535 + 1e-7
    preview = np.array(Image.open(out).convert("RGB"))
    assert (preview[mask][:, 2] == 0).all() and (preview[~mask] == 0).all()
    assert mask.sum() > 10_000


def test_mesh_behind_the_camera_renders_nothing(run_cli, shared_data, case, tmp_path):
    pose = tmp_path / "behind.txt"
    pose.write_text("1 0 0 0\n0 1 0 0\n0 0 1 -500\n0 0 0 1\n")
    proc = run_cli("render", case / "ossicles.obj", "--pose", pose, "--camera", shared_data / "camera.json",
                   "-o", tmp_path / "o.png")
    assert proc.returncode == 0, proc.stderr
    assert " 0 px" in proc.stdout
    assert not np.array(Image.open(tmp_path / "o.png")).any()


@pytest.mark.parametrize(
    "extra, mention",
    [
        (["--trajectory", "1,2"], "--trajectory"),
        (["--trajectory", "1,2,nan,4,5,6"], "--trajectory"),
        (["--roi", "0,0,64,64"], "--roi"),
        (["--opacity", "2"], "--opacity"),
    ],
)
def test_bad_arguments(run_cli, shared_data, case, tmp_path, extra, mention):
    proc = run_cli("render", case / "ossicles.obj", "--pose", case / "gt_cam_T_obj.txt",
                   "--camera", shared_data / "camera.json", "-o", tmp_path / "o.png", *extra)
    assert_one_line_error(proc, 2, mention)


def test_bad_files(run_cli, shared_data, case, tmp_path):
    cam = shared_data / "camera.json"
    pose = case / "gt_cam_T_obj.txt"
    nan_pose = tmp_path / "nan.txt"
    nan_pose.write_text("1 0 0 nan\n0 1 0 0\n0 0 1 400\n0 0 0 1\n")
    assert_one_line_error(run_cli("render", case / "ossicles.obj", "--pose", nan_pose, "--camera", cam), 2, "nan.txt")
    assert_one_line_error(run_cli("render", tmp_path / "missing.obj", "--pose", pose, "--camera", cam), 2,
                          "missing.obj")
    small = tmp_path / "small.png"
    Image.new("RGB", (64, 48)).save(small)
    assert_one_line_error(
        run_cli("render", case / "ossicles.obj", "--pose", pose, "--camera", cam, "--frame", small,
                "-o", tmp_path / "o.png"), 2, "small.png"
    )
    short_map = tmp_path / "short.json"
    short_map.write_text(json.dumps({"latitude": [0.5] * 10, "longitude": [0.5] * 10}))
    assert_one_line_error(
        run_cli("render", case / "ossicles.obj", "--pose", pose, "--camera", cam, "--map", short_map,
                "-o", tmp_path / "m.png"), 2, "short.json"
    )
    full_map = tmp_path / "full.json"
    full_map.write_text(json.dumps({"latitude": [0.5] * 2454, "longitude": [0.5] * 2454}))
    assert_one_line_error(
        run_cli("render", case / "ossicles.obj", "--pose", pose, "--camera", cam, "--map", full_map,
                "--roi", "1900,0,64,64", "-o", tmp_path / "m.png"),
        2,
        "region of interest",
    )
    # An STL keeps triangles alone: its vertices come back in another order, so a map of the right
    # length would land on the wrong vertices; refused, saying what to give instead.
    stl = tmp_path / "ossicles.stl"
    assert run_cli("convert", case / "ossicles.obj", stl).returncode == 0
    assert_one_line_error(
        run_cli("render", stl, "--pose", pose, "--camera", cam, "--map", full_map, "-o", tmp_path / "m.png"),
        2,
        f"{stl}: an STL stores triangles alone",
    )
