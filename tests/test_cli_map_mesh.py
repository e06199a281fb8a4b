"""`incusreg map-mesh`: the geodesic coordinate map from the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import assert_one_line_error

AUTHORS = "coordmap/ossiclesCoordinateMapping_v2.json"


def spearman(x, y) -> float:
    rx = np.argsort(np.argsort(x)).astype(float)
    ry = np.argsort(np.argsort(y)).astype(float)
    return float(np.corrcoef(rx, ry)[0, 1])


@pytest.fixture(scope="module")
def authors(shared_data):
    d = json.loads((shared_data / AUTHORS).read_text())
    return {k: np.asarray(d[k]) for k in ("verts", "faces", "latitude", "longitude")}


def write_obj(path, v, f):
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in v]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
    path.write_text("\n".join(lines) + "\n")


def test_map_mesh_alone_works_and_prints_the_default_poles(run_cli, shared_data, tmp_path):
    mesh = shared_data / "cases" / "5997" / "ossicles.obj"
    proc = run_cli("map-mesh", mesh, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "north pole: vertex" in proc.stdout and "default" in proc.stdout
    m = json.loads((tmp_path / "map.json").read_text())
    assert len(m["latitude"]) == len(m["longitude"]) == 2454
    lat = np.asarray(m["latitude"], float)
    lon = np.asarray(m["longitude"], float)
    assert np.all((lat >= 0) & (lat <= 1)) and np.all((lon >= 0) & (lon <= 1))
    assert lat[m["north"]] == 0.0 and lat[m["south"]] == 1.0
    # The meridian runs from the south pole to the north pole.
    v = np.loadtxt([ln[2:] for ln in mesh.read_text().splitlines() if ln.startswith("v ")])
    assert np.allclose(m["meridian"][0], v[m["south"]]) and np.allclose(m["meridian"][-1], v[m["north"]])


def test_authors_patch_matches_their_latitude_and_orders_their_longitude(run_cli, authors, tmp_path):
    obj = tmp_path / "atlas.obj"
    write_obj(obj, authors["verts"], authors["faces"])
    patch = np.nonzero(authors["latitude"] >= 0)[0]
    assert len(patch) == 721
    region = tmp_path / "patch.txt"
    region.write_text("\n".join(map(str, patch)) + "\n")
    out, ply = tmp_path / "map.json", tmp_path / "map.ply"
    proc = run_cli("map-mesh", obj, "--north", 2315, "--south", 1084, "--region", region, "-o", out, "--ply", ply)
    assert proc.returncode == 0, proc.stderr
    m = json.loads(out.read_text())
    lat = np.asarray([np.nan if x is None else x for x in m["latitude"]])
    lon = np.asarray([np.nan if x is None else x for x in m["longitude"]])
    inside = np.zeros(len(lat), bool)
    inside[patch] = True
    assert np.all(np.isfinite(lat[inside])) and np.all(np.isnan(lat[~inside])) and np.all(np.isnan(lon[~inside]))
    dmu = float(np.mean(np.abs(lat[patch] - authors["latitude"][patch])))
    rho = spearman(lon[patch], authors["longitude"][patch])
    assert dmu <= 0.04, dmu
    assert abs(rho) >= 0.9, rho
    assert ply.stat().st_size > 0


def test_disk_region(run_cli, shared_data, tmp_path):
    mesh = shared_data / "cases" / "6088" / "ossicles.obj"
    proc = run_cli("map-mesh", mesh, "--disk", "1200,2.0", "-o", tmp_path / "d.json")
    assert proc.returncode == 0, proc.stderr
    m = json.loads((tmp_path / "d.json").read_text())
    defined = [x is not None for x in m["longitude"]]
    assert 10 < sum(defined) < 2454
    assert m["longitude_sides"]["kind"] == "boundary_arcs"


@pytest.mark.parametrize(
    "extra, mention",
    [
        (["--north", "5", "--south", "5"], "same vertex"),
        (["--north", "99999"], "out of range"),
        (["--north", "-3"], "out of range"),
        (["--north", "abc"], "not a vertex index"),
        (["--disk", "12"], "V,R_MM"),
        (["--disk", "12,-1"], "positive"),
        (["--disk", "12,1", "--region", "r.txt"], "not both"),
    ],
)
def test_bad_arguments_are_one_line_errors(run_cli, shared_data, tmp_path, extra, mention):
    mesh = shared_data / "cases" / "5997" / "ossicles.obj"
    proc = run_cli("map-mesh", mesh, *extra, "-o", tmp_path / "x.json")
    assert_one_line_error(proc, 2, mention)


def tetra(tmp_path, name, v, f):
    p = tmp_path / name
    write_obj(p, v, f)
    return p


TET_V = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
TET_F = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]


def test_bad_meshes_and_regions_are_one_line_errors(run_cli, tmp_path):
    ok = tetra(tmp_path, "tet.obj", TET_V, TET_F)
    # Two tetrahedra: poles in different components.
    two = tetra(tmp_path, "two.obj", TET_V + [[x + 5, y, z] for x, y, z in TET_V],
                TET_F + [[a + 4, b + 4, c + 4] for a, b, c in TET_F])
    fin = tetra(tmp_path, "fin.obj", TET_V + [[1, 1, 1]], TET_F + [[0, 1, 4]])
    flat = tetra(tmp_path, "flat.obj", TET_V + [[2, 0, 0]], TET_F + [[0, 1, 4]])
    nan = tmp_path / "nan.obj"
    nan.write_text("v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n")
    empty = tmp_path / "empty.obj"
    empty.write_text("# nothing\n")
    region = tmp_path / "r.txt"
    region.write_text("0\n1\n2\n")
    bad_region = tmp_path / "bad.txt"
    bad_region.write_text("0\nx\n")
    cases = [
        ([two, "--north", 0, "--south", 5], "different connected components"),
        ([fin, "--north", 0, "--south", 3], "not manifold"),
        ([flat, "--north", 0, "--south", 3], "zero area"),
        ([nan], "nan.obj"),
        ([empty], "empty.obj"),
        ([ok, "--north", 0, "--south", 3, "--region", region], "does not contain the south pole"),
        ([ok, "--region", bad_region], "bad.txt:2"),
        ([ok, "--region", tmp_path / "missing.txt"], "missing.txt"),
        ([tmp_path / "missing.obj"], "missing.obj"),
    ]
    for args, mention in cases:
        proc = run_cli("map-mesh", *args, "-o", tmp_path / "x.json")
        assert_one_line_error(proc, 2, mention)


def test_an_output_that_cannot_be_written_is_refused_before_anything_is_written(run_cli, tmp_path):
    """A --ply into a folder that is not there used to fail after the JSON was written."""
    mesh = tetra(tmp_path, "tet.obj", TET_V, TET_F)
    out, ply = tmp_path / "m.json", tmp_path / "nodir" / "x.ply"
    proc = run_cli("map-mesh", mesh, "--north", 0, "--south", 3, "-o", out, "--ply", ply)
    assert_one_line_error(proc, 2, f"{ply}: the folder {ply.parent} does not exist")
    assert not out.exists()
