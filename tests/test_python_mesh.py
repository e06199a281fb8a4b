"""The mesh functions of the Python package: load_mesh, save_mesh, ossicles_phantom, mesh_summary."""

from __future__ import annotations

import numpy as np
import pytest

import incusreg

from conftest import CASES


@pytest.mark.parametrize("case", CASES)
def test_load_mesh_reads_the_real_cases(shared_data, case):
    V, F = incusreg.load_mesh(shared_data / "cases" / case / "ossicles.obj")
    assert V.dtype == np.float64 and V.shape == (2454, 3)
    assert F.dtype == np.int64 and F.shape == (4908, 3)
    assert F.min() == 0 and F.max() == 2453
    (raw,) = (shared_data / "cases" / case / "raw").glob("*_ossicles.mesh")
    V2, F2 = incusreg.load_mesh(str(raw))
    assert np.abs(V2 - V).max() < 1e-4
    assert np.array_equal(F2, F)
    s = incusreg.mesh_summary(V, F)
    assert s["genus"] == 1 and s["closed"] and s["components"] == 1


def test_save_and_load_round_trip(tmp_path):
    V, F = incusreg.ossicles_phantom()
    colors = (np.arange(V.shape[0] * 3).reshape(-1, 3) % 256).astype(np.uint8)
    for name in ("p.obj", "p.ply"):
        incusreg.save_mesh(tmp_path / name, V, F, colors=colors)
        V2, F2 = incusreg.load_mesh(tmp_path / name)
        assert np.array_equal(V2, V) and np.array_equal(F2, F)
    # Integer-typed and list inputs are accepted.
    incusreg.save_mesh(str(tmp_path / "tri.obj"), [[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.array([[0, 1, 2]], np.int32))
    V3, F3 = incusreg.load_mesh(tmp_path / "tri.obj")
    assert V3.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0]] and F3.tolist() == [[0, 1, 2]]


def test_phantom_is_a_closed_manifold_of_ossicle_size():
    V, F = incusreg.ossicles_phantom()
    s = incusreg.mesh_summary(V, F)
    assert s["components"] == 1 and s["closed"] and s["manifold"] and s["genus"] in (0, 1)
    size = np.ptp(V, axis=0)
    assert np.all((size > 4) & (size < 10)), size


def test_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.obj"):
        incusreg.load_mesh(tmp_path / "missing.obj")
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    with pytest.raises(ValueError, match="bad.obj.*vertex 8"):
        incusreg.load_mesh(bad)
    empty = tmp_path / "empty.ply"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match="empty.ply"):
        incusreg.load_mesh(empty)
    with pytest.raises(ValueError, match="unknown mesh extension"):
        incusreg.load_mesh(tmp_path / "x.stl")
    with pytest.raises(OSError, match="t.obj"):
        incusreg.save_mesh(tmp_path / "no_dir" / "t.obj", [[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])


def test_save_mesh_validates_its_arrays(tmp_path):
    V = np.zeros((3, 3))
    with pytest.raises(ValueError, match="V must have shape"):
        incusreg.save_mesh(tmp_path / "a.obj", np.zeros((3, 2)), [[0, 1, 2]])
    with pytest.raises(ValueError, match="vertex"):
        incusreg.save_mesh(tmp_path / "a.obj", V, [[0, 1, 3]])
    with pytest.raises(ValueError, match="invalid vertex index"):
        incusreg.save_mesh(tmp_path / "a.obj", V, [[0, 1, -1]])
    with pytest.raises(ValueError, match="non-finite"):
        incusreg.save_mesh(tmp_path / "a.obj", [[0, 0, 0], [np.nan, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    with pytest.raises(ValueError, match="colors"):
        incusreg.save_mesh(tmp_path / "a.ply", V, [[0, 1, 2]], colors=np.zeros((2, 3), np.uint8))
    with pytest.raises(ValueError, match="outside 0..=255"):
        incusreg.save_mesh(tmp_path / "a.ply", V, [[0, 1, 2]], colors=[[0, 0, 0], [0, 0, 0], [0, 0, 256]])
    assert not (tmp_path / "a.obj").exists() and not (tmp_path / "a.ply").exists()
