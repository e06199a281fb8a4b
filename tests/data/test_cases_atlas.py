"""Case folders, patients' meshes, the atlas map and its identity: clear errors naming the case and the
file, the map's region and poles, its inverse on a mesh."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import incusreg
from incusreg.data import atlas as atlas_module
from incusreg.data import shared
from incusreg.data.atlas import coordmap_id, find_v2, load_v2
from incusreg.data.cases import CaseError, load_anatomy, load_case


def test_atlas_map_region_and_poles(atlas):
    assert len(atlas.region) == 721
    assert atlas.lat[atlas.north] == pytest.approx(0.0, abs=1e-9)
    assert atlas.lat[atlas.south] == pytest.approx(1.0, abs=1e-9)
    r = atlas.region
    assert np.all((atlas.lat[r] >= 0) & (atlas.lat[r] <= 1) & (atlas.lon[r] >= 0) & (atlas.lon[r] <= 1))


def test_the_map_inverts_on_the_atlas_mesh(atlas):
    """Face centroids' (μ, ν) decode to the face centroids (a few folded triangles aside)."""
    V = load_v2(find_v2())[0]
    ff = atlas.F[atlas.face_in_region]
    P, ok = atlas.points(V, atlas.lat[ff].mean(1), atlas.lon[ff].mean(1))
    err = np.linalg.norm(P - V[ff].mean(1), axis=1)
    assert ok.all() and np.median(err) < 1e-9 and np.percentile(err, 98) < 0.05


def _copy_case(src, dst):
    shutil.copytree(src, dst)
    return dst


def test_bad_case_folders_get_clear_errors(shared_data, atlas, tmp_path):
    src = shared_data / "cases" / "5997"
    (tmp_path / "camera.json").write_bytes((shared_data / "camera.json").read_bytes())
    d = _copy_case(src, tmp_path / "c1")
    (d / "hand_mask.png").chmod(0o644)
    (d / "hand_mask.png").unlink()
    with pytest.raises(CaseError, match=r"case c1: .*hand_mask.png: missing"):
        load_case(d)
    from PIL import Image

    d = _copy_case(src, tmp_path / "c2")
    (d / "frame.png").chmod(0o644)
    Image.new("RGB", (640, 360)).save(d / "frame.png")
    with pytest.raises(CaseError, match=r"case c2: .*frame.png: is 640x360"):
        load_case(d)
    d = _copy_case(src, tmp_path / "c3")
    (d / "hand_mask.png").chmod(0o644)
    Image.new("L", (1920, 1080)).save(d / "hand_mask.png")
    with pytest.raises(CaseError, match=r"case c3: .*hand_mask.png: is empty"):
        load_case(d)
    d = _copy_case(src, tmp_path / "c4")
    (d / "ossicles.obj").chmod(0o644)
    (d / "ossicles.obj").write_bytes((src / "chorda.obj").read_bytes())
    with pytest.raises(CaseError, match=r"case c4: .*ossicles.obj: not in atlas correspondence"):
        load_case(d, atlas_F=atlas.F)


def test_patient_anatomy_folders_get_clear_errors(shared_data, atlas, tmp_path):

    with pytest.raises(CaseError, match=r"patient p1: .*p1: not a directory"):
        load_anatomy(tmp_path / "p1")
    d = tmp_path / "p2"
    d.mkdir()
    with pytest.raises(CaseError, match=r"patient p2: .*ossicles.obj: missing"):
        load_anatomy(d)
    (d / "ossicles.obj").write_bytes((shared_data / "cases" / "5997" / "chorda.obj").read_bytes())
    with pytest.raises(CaseError, match=r"patient p2: .*ossicles.obj: not in atlas correspondence"):
        load_anatomy(d, atlas_F=atlas.F)


def test_coordmap_id_is_fnv1a_of_the_contract_bytes():
    F = np.array([[0, 1, 2], [0, 2, 3]])
    region = np.array([2, 0, 1])
    h = coordmap_id(F, 0, 2, region)
    assert len(h) == 16 and int(h, 16) >= 0
    assert coordmap_id(F, 0, 2, np.array([0, 1, 2])) == h  # the region is hashed sorted
    assert coordmap_id(F, 2, 0, region) != h
    assert coordmap_id(F[::-1], 0, 2, region) != h
    # FNV-1a 64 of the empty input is its offset basis; of b"a" the published test vector

    assert atlas_module.fnv1a64(b"") == 0xCBF29CE484222325 and atlas_module.fnv1a64(b"a") == 0xAF63DC4C8601EC8C
    if not hasattr(incusreg, "coordmap_id"):
        pytest.skip("the Rust incusreg.coordmap_id binding is not built in this extension")
    assert incusreg.coordmap_id(F, 0, 2, region) == h


def test_the_shared_data_folder_honours_its_environment_override(monkeypatch, tmp_path):
    monkeypatch.delenv(shared.ENV, raising=False)
    assert shared.data_root() == shared.REPO.parent / "shared" / "data" / "ossicles"
    assert (shared.REPO / "python" / "incusreg" / "data" / "shared.py").is_file()
    monkeypatch.setenv(shared.ENV, str(tmp_path))
    assert shared.data_root() == tmp_path and shared.cases_dir() == tmp_path / "cases"
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "coordmap")):
        find_v2()
