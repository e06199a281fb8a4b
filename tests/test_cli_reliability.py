"""Issue 32's findings through the binary: inputs that parse but are not sane are refused in one
line with exit code 2, before any work or allocation sized by them (each test names the finding).

The `timeout` of each run is a hang guard: the inputs below made `pose` spin for minutes and
`render` abort on a 928 GB allocation.
"""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from conftest import assert_one_line_error

MICROSCOPE = {"fx": 50000.0, "fy": 50000.0, "cx": 960.0, "cy": 540.0, "width": 1920, "height": 1080}
TETRA_OBJ = "v 0 0 0\nv 4 0 0\nv 0 4 0\nv 0 0 4\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
POSE_TXT = "1 0 0 0\n0 1 0 0\n0 0 1 400\n0 0 0 1\n"


def cube_obj(z8: str) -> str:
    corners = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1)]
    text = "".join(f"v {x} {y} {z}\n" for x, y, z in corners) + f"v 0 1 {z8}\n"
    faces = [
        (1, 3, 2),
        (1, 4, 3),
        (5, 6, 7),
        (5, 7, 8),
        (1, 2, 6),
        (1, 6, 5),
        (2, 3, 7),
        (2, 7, 6),
        (3, 4, 8),
        (3, 8, 7),
        (4, 1, 5),
        (4, 5, 8),
    ]
    return text + "".join(f"f {a} {b} {c}\n" for a, b, c in faces)


def short_one_line(proc, code=2, mention=None):
    """One line of at most 200 characters besides the file's path (the issue's bound on a message;
    the path is the caller's, here pytest's long temporary folders)."""
    assert_one_line_error(proc, code=code, mention=mention)
    message = proc.stderr.strip()
    for arg in proc.args[1:]:
        if "/" in arg:
            message = message.replace(str(arg.rsplit("/", 1)[0]) + "/", "")
    assert len(message) <= 200, proc.stderr


def write_camera(path, **fields):
    path.write_text(json.dumps({**MICROSCOPE, **fields}))
    return path


# --- meshes: mesh-info printed `surface area inf` / JSON null for a vertex at z = −1e200 ---------


@pytest.mark.parametrize("z", ["-1e200", "1" + "0" * 300, "12000"])
def test_a_vertex_beyond_10_m_is_refused_naming_file_line_and_vertex(run_cli, tmp_path, z):
    mesh = tmp_path / "cube.obj"
    mesh.write_text(cube_obj(z))
    for args in (
        ("mesh-info", mesh),
        ("mesh-info", mesh, "--json"),
        ("convert", mesh, tmp_path / "o.ply"),
        ("map-mesh", mesh),
    ):
        proc = run_cli(*args, timeout=120)
        short_one_line(proc, mention="cube.obj")
        assert "line 8: vertex 7" in proc.stderr and "10 m" in proc.stderr, proc.stderr
        assert proc.stdout == ""


def test_binary_ply_and_vanderbilt_vertices_beyond_10_m_are_refused(run_cli, tmp_path):
    header = (
        "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
    )
    ply = tmp_path / "far.ply"
    ply.write_bytes(
        header.encode() + struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 3e38, 0) + struct.pack("<Biii", 3, 0, 1, 2)
    )
    proc = run_cli("mesh-info", ply, "--json")
    short_one_line(proc, mention="far.ply")
    assert "vertex 2" in proc.stderr, proc.stderr
    # A .mesh whose voxel size (4e4 mm) puts a vertex at 40 m once converted to millimetres.
    mesh = tmp_path / "far.mesh"
    mesh.write_bytes(
        struct.pack("<10i", 7, 3, 1, -1, 1, 2, 3, 10, 10, 10)
        + struct.pack("<3f", 4e4, 1, 1)
        + struct.pack("<3i", 255, 0, 0)
        + struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)
        + struct.pack("<3i", 0, 1, 2)
    )
    proc = run_cli("mesh-info", mesh)
    short_one_line(proc, mention="far.mesh")
    assert "vertex 1" in proc.stderr and "4.000e4" in proc.stderr, proc.stderr


def test_mesh_info_json_has_a_number_for_every_figure_up_to_the_bound(run_cli, tmp_path):
    # The cube stretched to ±10 m: the largest areas a readable mesh can have are finite numbers.
    text = "".join(
        "v " + " ".join(str((float(c) * 2 - 1) * 1e4) for c in line.split()[1:]) + "\n"
        if line.startswith("v ")
        else line + "\n"
        for line in cube_obj("1").splitlines()
    )
    mesh = tmp_path / "big.obj"
    mesh.write_text(text)
    proc = run_cli("mesh-info", mesh, "--json")
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["surface_area_mm2"] == pytest.approx(6 * 2e4 * 2e4)
    numbers = [info[k] for k in ("surface_area_mm2", "obtuse_fraction")] + info["bbox_min_mm"] + info["bbox_max_mm"]
    assert all(isinstance(x, float | int) and np.isfinite(x) for x in numbers), info


# --- camera files: render aborted on a 928 GB allocation / panicked; pose spun on cx = 1e308 -----


@pytest.mark.parametrize("size", [(2147483647, 2147483647), (4294967295, 4294967295), (1_000_000, 1080)])
def test_render_refuses_a_camera_image_beyond_16384_px_before_allocating(run_cli, tmp_path, size):
    mesh = tmp_path / "tetra.obj"
    mesh.write_text(TETRA_OBJ)
    pose = tmp_path / "pose.txt"
    pose.write_text(POSE_TXT)
    camera = write_camera(tmp_path / "huge_camera.json", width=size[0], height=size[1])
    map_json = tmp_path / "map.json"
    map_json.write_text(json.dumps({"latitude": [0.0, 0.5, 0.5, 1.0], "longitude": [0.0, 0.2, 0.7, 0.5]}))
    for extra in ((), ("--map", map_json)):
        proc = run_cli("render", mesh, "--pose", pose, "--camera", camera, "-o", tmp_path / "r.png", *extra, timeout=60)
        short_one_line(proc, mention="huge_camera.json")
        assert "16384 pixels a side" in proc.stderr, proc.stderr
    assert not (tmp_path / "r.png").exists()


@pytest.mark.parametrize(
    "fields, needle",
    [
        ({"cx": 1e308, "cy": 1e308}, "principal point cx"),
        ({"cx": -1e308, "cy": -1e308}, "principal point cx"),
        ({"cx": 1e200}, "principal point cx"),
        ({"cy": 5000.0}, "principal point cy"),
        ({"fx": 1e-300}, "fx"),
        ({"fy": 1e12}, "fy"),
    ],
)
def test_pose_refuses_a_camera_with_an_absurd_principal_point_or_focal_length(run_cli, tmp_path, fields, needle):
    frame = tmp_path / "frame.png"
    frame.write_bytes(b"not read: the camera is refused first")
    mesh = tmp_path / "tetra.obj"
    mesh.write_text(TETRA_OBJ)
    camera = write_camera(tmp_path / "bad_camera.json", **fields)
    proc = run_cli("pose", frame, "--mesh", mesh, "--camera", camera, timeout=60)
    short_one_line(proc, mention="bad_camera.json")
    assert needle in proc.stderr, proc.stderr
    assert proc.stdout == ""


def test_a_300_digit_camera_number_is_not_echoed_in_full(run_cli, tmp_path):
    camera = tmp_path / "camera.json"
    camera.write_text(json.dumps(MICROSCOPE).replace('"cx": 960.0', '"cx": 1' + "0" * 300))
    mesh = tmp_path / "tetra.obj"
    mesh.write_text(TETRA_OBJ)
    pose = tmp_path / "pose.txt"
    pose.write_text(POSE_TXT)
    proc = run_cli("render", mesh, "--pose", pose, "--camera", camera, "-o", tmp_path / "r.png", timeout=60)
    short_one_line(proc, mention="camera.json")
    assert "1.000e300" in proc.stderr, proc.stderr


# --- pose files: eval scored a truth with t_z = −1e20 (ADD 1e20, mspd_px null) ------------------


def make_case(root, gt_text: str):
    case = root / "cases" / "c1"
    case.mkdir(parents=True)
    from PIL import Image

    Image.fromarray(np.zeros((48, 64, 3), np.uint8)).save(case / "frame.png")
    (case / "ossicles.obj").write_text(TETRA_OBJ)
    (case / "gt_cam_T_obj.txt").write_text(gt_text)
    return case


@pytest.mark.parametrize(
    "gt, needle",
    [
        (POSE_TXT.replace("400", "-1e20"), "-1.000e20 mm"),
        (POSE_TXT.replace("400", "1" + "0" * 300), "1.000e300"),
        (POSE_TXT.replace("400", "-400"), "behind the camera"),
        (POSE_TXT.replace("1 0 0 0\n", "1 0.001 0 0\n", 1), "not a rotation"),
        (POSE_TXT.replace("1 400", "-1 400"), "not a rotation"),
        (POSE_TXT.replace("400", "nan"), "non-finite"),
    ],
)
def test_eval_refuses_a_ground_truth_that_is_not_a_pose_in_front_of_the_camera(run_cli, tmp_path, gt, needle):
    case = make_case(tmp_path, gt)
    proc = run_cli("eval", case, "--views", "0", "-o", tmp_path / "report.json", timeout=120)
    short_one_line(proc, mention="gt_cam_T_obj.txt")
    assert needle in proc.stderr, proc.stderr
    assert not (tmp_path / "report.json").exists()


@pytest.mark.parametrize("t", ["0 0 -1e20", "1e5 0 400"])
def test_render_refuses_a_bop_pose_beyond_10_m(run_cli, tmp_path, t):
    mesh = tmp_path / "tetra.obj"
    mesh.write_text(TETRA_OBJ)
    pose = tmp_path / "pose.json"
    pose.write_text(json.dumps({"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [float(x) for x in t.split()]}))
    camera = write_camera(tmp_path / "camera.json")
    proc = run_cli("render", mesh, "--pose", pose, "--camera", camera, "-o", tmp_path / "r.png", timeout=60)
    short_one_line(proc, mention="pose.json")
    assert "10 m" in proc.stderr, proc.stderr
