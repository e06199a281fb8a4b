"""Messages a new user reads (issue 29, item 5): each says what happened and exits with the right
code (2 bad input, 1 a failure at run time)."""

from __future__ import annotations

import json
import re

from conftest import assert_one_line_error


def test_map_mesh_says_where_each_pole_came_from(run_cli, shared_data, tmp_path):
    mesh = shared_data / "cases" / "6088" / "ossicles.obj"
    given = run_cli("map-mesh", mesh, "--north", "2315", "-o", tmp_path / "a.json")
    assert given.returncode == 0, given.stderr
    assert "north pole: vertex 2315 (given by --north)\n" in given.stdout
    south = re.search(r"south pole: vertex (\d+) \(default: the vertex farthest from the north pole\)\n", given.stdout)
    assert south, given.stdout
    assert "geodesic diameter" not in given.stdout
    assert json.loads((tmp_path / "a.json").read_text())["south"] == int(south.group(1))
    both = run_cli("map-mesh", mesh, "--north", "2315", "--south", south.group(1), "-o", tmp_path / "b.json")
    assert both.returncode == 0, both.stderr
    assert f"south pole: vertex {south.group(1)} (given by --south)\n" in both.stdout
    default = run_cli("map-mesh", mesh, "-o", tmp_path / "c.json")
    assert default.returncode == 0, default.stderr
    assert default.stdout.count("(default: an end of the geodesic diameter)") == 2, default.stdout


def test_a_camera_file_missing_a_field_names_it(run_cli, shared_data, tmp_path):
    case = shared_data / "cases" / "6088"
    camera = tmp_path / "camera.json"
    camera.write_text(json.dumps({"fx": 50000.0, "fy": 50000.0, "cx": 960.0, "width": 1920, "height": 1080}))
    proc = run_cli("render", case / "ossicles.obj", "--pose", case / "gt_cam_T_obj.txt", "--camera", camera,
                   "-o", tmp_path / "r.png")
    assert_one_line_error(proc, 2, f'{camera}: no intrinsics found: "cy" missing')


def test_eval_views_are_bounded_with_the_range_in_the_message(run_cli, shared_data):
    case = shared_data / "cases" / "6088"
    proc = run_cli("eval", case, "--views", "5000")
    assert_one_line_error(proc, 2, "5000 re-views per case is outside [0, 1000]")
    proc = run_cli("eval", case, "--views", "9" * 300)
    assert_one_line_error(proc, 2, "is not a whole number of re-views in [0, 1000]")
    assert len(proc.stderr) < 200, proc.stderr
