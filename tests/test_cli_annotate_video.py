"""`incusreg annotate CASE --video V --at SECONDS`: the frame shown then becomes the case's frame.

The "video" here is a folder of frames (what `track` reads too, at 30 frames a second for images);
the MP4/H.264 path is the annotate crate's unit test on an MP4 it writes itself.
"""

from __future__ import annotations

import sys

import numpy as np
from PIL import Image

import incusreg

sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent / "browser"))
from annotate_driver import Server  # noqa: E402

from conftest import assert_one_line_error  # noqa: E402


def frames(folder, n=10, size=(96, 64)):
    """Frame i a uniform grey of level 20 i."""
    folder.mkdir()
    for i in range(n):
        Image.fromarray(np.full((size[1], size[0], 3), 20 * i, np.uint8)).save(folder / f"{i}.png")
    return folder


def mesh(tmp_path):
    path = tmp_path / "ossicles.ply"
    incusreg.save_mesh(path, *incusreg.ossicles_phantom())
    return path


def test_the_frame_at_a_time_is_written_into_the_case_and_served(incusreg_bin, tmp_path):
    video = frames(tmp_path / "video")
    case = tmp_path / "case"
    server = Server(incusreg_bin, case, "--video", video, "--at", "0.1", "--mesh", mesh(tmp_path))
    code, _ = server.stop()
    assert code == 0
    written = np.asarray(Image.open(case / "frame.png"))
    # 30 frames a second: 0.1 s shows frame 3.
    assert written.shape == (64, 96, 3) and np.all(written == 60), np.unique(written)


def test_a_case_with_a_frame_and_a_time_past_the_end_are_refused(run_cli, tmp_path):
    video = frames(tmp_path / "video")
    case = tmp_path / "case"
    case.mkdir()
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(case / "frame.png")
    proc = run_cli("annotate", case, "--video", video, "--at", "0", "--mesh", mesh(tmp_path), "--no-open")
    assert_one_line_error(proc, 2, "already has a frame")
    proc = run_cli("annotate", tmp_path / "new", "--video", video, "--at", "9", "--mesh", mesh(tmp_path), "--no-open")
    assert_one_line_error(proc, 2, "past the end of the video (0.333 s)")
    assert not (tmp_path / "new").exists()
