"""End-to-end tests of `incusreg mesh-info`, `convert` and `phantom`."""

from __future__ import annotations

import json
import struct

import pytest

from conftest import CASES, assert_one_line_error

TRIANGLE_OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"


def mesh_info(run_cli, path):
    proc = run_cli("mesh-info", path, "--json")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.mark.parametrize("case", CASES)
def test_mesh_info_on_the_real_ossicles(run_cli, shared_data, case):
    info = mesh_info(run_cli, shared_data / "cases" / case / "ossicles.obj")
    assert info["vertices"] == 2454 and info["triangles"] == 4908
    assert info["components"] == 1 and info["genus"] == 1
    assert info["closed"] and info["manifold"] and info["boundary_loops"] == 0
    assert info["degenerate_triangles"] == 0
    assert 0.2 < info["obtuse_fraction"] < 0.35
    assert all(4 < s < 12 for s in info["bbox_size_mm"])
    # The raw .mesh of the same case gives the same mesh.
    (raw,) = (shared_data / "cases" / case / "raw").glob("*_ossicles.mesh")
    raw_info = mesh_info(run_cli, raw)
    for key in ("vertices", "triangles", "genus", "closed", "edges"):
        assert raw_info[key] == info[key]
    for a, b in zip(raw_info["bbox_min_mm"] + raw_info["bbox_max_mm"], info["bbox_min_mm"] + info["bbox_max_mm"]):
        assert abs(a - b) < 1e-4


def test_mesh_info_table_is_aligned(run_cli, shared_data):
    proc = run_cli("mesh-info", shared_data / "cases" / "5997" / "ossicles.obj")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    # Every value starts in the same column, two spaces after the longest label.
    column = max(line.index("  ") for line in lines) + 2
    rows = {line[:column].strip(): line[column:] for line in lines}
    assert all(line[column - 1] == " " and line[column] != " " for line in lines), lines
    assert rows["vertices"] == "2454" and rows["triangles"] == "4908"
    assert rows["genus"] == "1" and rows["closed"] == "yes" and rows["manifold"] == "yes"
    assert rows["components"] == "1" and rows["boundary loops"] == "0"


def test_phantom_then_convert_round_trip(run_cli, tmp_path):
    obj = tmp_path / "phantom.obj"
    proc = run_cli("phantom", obj)
    assert proc.returncode == 0, proc.stderr
    info = mesh_info(run_cli, obj)
    assert info["components"] == 1 and info["closed"] and info["manifold"]
    assert info["genus"] in (0, 1)
    assert 2000 < info["vertices"] < 8000
    ply = tmp_path / "phantom.ply"
    proc = run_cli("convert", obj, ply)
    assert proc.returncode == 0, proc.stderr
    back = tmp_path / "back.OBJ"
    assert run_cli("convert", ply, back).returncode == 0
    a, b = mesh_info(run_cli, ply), mesh_info(run_cli, back)
    for key in ("vertices", "triangles", "edges", "genus", "bbox_min_mm", "bbox_max_mm", "surface_area_mm2"):
        assert a[key] == b[key] == info[key], key


def test_convert_keeps_colours(run_cli, tmp_path):
    src = tmp_path / "c.ply"
    src.write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nelement face 1\n"
        "property list uchar int vertex_indices\nend_header\n0 0 0 255 0 0\n1 0 0 0 255 0\n0 1 0 1 2 3\n3 0 1 2\n"
    )
    out = tmp_path / "c_out.ply"
    assert run_cli("convert", src, out).returncode == 0
    data = out.read_bytes()
    header, body = data.split(b"end_header\n", 1)
    assert b"property uchar red" in header and b"format binary_little_endian" in header
    # 3 doubles + 3 uchar per vertex.
    rgb = [body[i * 27 + 24 : i * 27 + 27] for i in range(3)]
    assert rgb == [bytes([255, 0, 0]), bytes([0, 255, 0]), bytes([1, 2, 3])]


def vanderbilt(nv_claim, nt_claim=1, tri=(0, 1, 2)):
    head = struct.pack("<10i", 7, nv_claim, nt_claim, -1, 1, 2, -3, 10, 10, 10) + struct.pack("<3f", 0.5, 0.5, 0.25)
    head += struct.pack("<3i", 255, 0, 0)
    return head + struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0) + struct.pack("<3i", *tri)


PLY_NO_Y = (
    "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float z\nelement face 1\n"
    "property list uchar int vertex_indices\nend_header\n0 0\n1 0\n0 1\n3 0 1 2\n"
)

BAD_INPUTS = {
    "empty.obj": (b"", "empty"),
    "empty.ply": (b"", "empty"),
    "truncated.mesh": (vanderbilt(3)[:70], "truncated"),
    "claims_more.mesh": (vanderbilt(2**31 - 1), "truncated"),
    "out_of_range.obj": (TRIANGLE_OBJ.replace("f 1 2 3", "f 1 2 4").encode(), "vertex 3"),
    "negative.obj": (TRIANGLE_OBJ.replace("f 1 2 3", "f 1 2 -7").encode(), "-7"),
    "negative.mesh": (vanderbilt(3, tri=(0, -1, 2)), "vertex -1"),
    "nan.obj": (TRIANGLE_OBJ.replace("v 1 0 0", "v 1 nan 0").encode(), "non-finite"),
    "inf.obj": (TRIANGLE_OBJ.replace("v 1 0 0", "v 1 0 inf").encode(), "non-finite"),
    "missing_y.ply": (PLY_NO_Y.encode(), "'y'"),
    "unknown.stl": (b"solid x\nendsolid x\n", "unknown mesh extension"),
}


@pytest.mark.parametrize("name", sorted(BAD_INPUTS))
def test_bad_input_is_a_one_line_error_naming_the_file(run_cli, tmp_path, name):
    data, needle = BAD_INPUTS[name]
    path = tmp_path / name
    path.write_bytes(data)
    for args in (("mesh-info", path), ("mesh-info", path, "--json"), ("convert", path, tmp_path / "out.obj")):
        proc = run_cli(*args)
        assert_one_line_error(proc, code=2, mention=name)
        assert needle in proc.stderr, proc.stderr
        assert proc.stdout == ""


def test_missing_file_and_bad_output_extension(run_cli, tmp_path):
    assert_one_line_error(run_cli("mesh-info", tmp_path / "nope.obj"), code=2, mention="nope.obj")
    src = tmp_path / "t.obj"
    src.write_text(TRIANGLE_OBJ)
    assert_one_line_error(run_cli("convert", src, tmp_path / "t.mesh"), code=2, mention="t.mesh")
    assert_one_line_error(run_cli("convert", src, tmp_path / "t.stl"), code=2, mention="t.stl")
    assert_one_line_error(run_cli("phantom", tmp_path / "p.xyz"), code=2, mention="p.xyz")
    # An unwritable destination is a failure at run time.
    assert_one_line_error(run_cli("convert", src, tmp_path / "no_dir" / "t.obj"), code=1, mention="t.obj")
