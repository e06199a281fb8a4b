"""Data synthesis on a real case: deterministic for a seed, and image / map / mask aligned after
augmentation — each pixel's (μ, ν) decoded to a 3D point on the mesh projects back onto that pixel."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

pytest.importorskip("torch")

from incusreg.cases import CaseError, load_case  # noqa: E402
from incusreg.decode import MapDecoder  # noqa: E402
from incusreg.geometry import MIRROR, project  # noqa: E402


@pytest.fixture(scope="module")
def atlas():
    from incusreg.atlas import atlas_map, find_v2

    try:
        v2 = find_v2()
    except FileNotFoundError as e:
        pytest.skip(str(e))
    cmap, _ = atlas_map(v2)
    return cmap


@pytest.fixture(scope="module")
def prepared(shared_data, atlas):
    from incusreg.synthesis import prepare_case

    return prepare_case(load_case(shared_data / "cases" / "5997", atlas_F=atlas.F), atlas)


def test_atlas_map_region_and_poles(atlas):
    assert len(atlas.region) == 721
    assert atlas.lat[atlas.north] == pytest.approx(0.0, abs=1e-9)
    assert atlas.lat[atlas.south] == pytest.approx(1.0, abs=1e-9)
    r = atlas.region
    assert np.all((atlas.lat[r] >= 0) & (atlas.lat[r] <= 1) & (atlas.lon[r] >= 0) & (atlas.lon[r] <= 1))


def test_map_decoder_inverts_the_map(atlas):
    """Face centroids' (μ, ν) decode to the face centroids (a few folded triangles aside)."""
    from incusreg.atlas import find_v2, load_v2

    V = load_v2(find_v2())[0]
    ff = atlas.F[atlas.face_in_region]
    dec = MapDecoder(atlas.lat, atlas.lon, atlas.F, atlas.north, atlas.south)
    P, ok = dec.points(V, atlas.lat[ff].mean(1), atlas.lon[ff].mean(1))
    err = np.linalg.norm(P - V[ff].mean(1), axis=1)
    assert ok.all() and np.median(err) < 1e-9 and np.percentile(err, 98) < 0.05


def test_ground_truth_lies_inside_the_hand_mask(prepared):
    vis = prepared.gt_visible
    hand = prepared.case.hand_mask
    assert vis.sum() > 0.5 * hand.sum()  # the hand mask lies on the mapped incus
    assert not (vis & ~hand).any()


def _sample(prepared, atlas, source, seed, index, shape_jitter=0.0):
    from incusreg.synthesis import SynthConfig, make_sample

    p = {"real": (1.0, 0.0), "transfer": (0.0, 1.0), "procedural": (0.0, 0.0)}[source]
    cfg = SynthConfig(seed=seed, p_real=p[0], p_transfer=p[1], shape_jitter=shape_jitter)
    return make_sample([prepared], atlas, cfg, index)


def test_synthesis_is_deterministic_for_a_seed(prepared, atlas):
    for source in ("real", "procedural"):
        a = _sample(prepared, atlas, source, 3, 5)
        b = _sample(prepared, atlas, source, 3, 5)
        c = _sample(prepared, atlas, source, 4, 5)
        assert np.array_equal(a.image, b.image) and np.array_equal(a.mask, b.mask) and np.array_equal(a.mu, b.mu)
        assert not np.array_equal(a.image, c.image)


@pytest.mark.parametrize("source,shape_jitter", [("real", 0.0), ("transfer", 0.0), ("procedural", 0.0),
                                                 ("procedural", 0.2)])
def test_map_decodes_to_points_that_project_onto_their_pixel(prepared, atlas, source, shape_jitter):
    """(μ, ν) → 3D (piecewise-linear inverse of the map) → projection lands on the pixel it came
    from, for augmented samples (rotation, flip/mirror, zoom, occluders, stretched anatomy)."""
    dec = MapDecoder(atlas.lat, atlas.lon, atlas.F, atlas.north, atlas.south)
    case = prepared.case
    errs = []
    mirrors = set()
    for index in range(6):
        s = _sample(prepared, atlas, source, 11, index, shape_jitter)
        mirrors.add(s.mirror)
        assert (s.stretch is not None) == (shape_jitter > 0 and source != "real")
        S = s.mask.shape[0]
        j, i = np.nonzero(s.mask)
        assert len(i) > 0
        P, ok = dec.points(case.V, s.mu[s.mask], s.nu[s.mask])
        assert ok.mean() > 0.99
        if s.A is not None:  # a real crop: through the ground-truth pose into the original frame
            uv, _ = project(case.K, case.R, case.t, P)
            pix = np.stack([i + 0.5, j + 0.5, np.ones_like(i, dtype=float)], 1) @ s.A.T
            scale = np.sqrt(abs(np.linalg.det(s.A[:2, :2])))  # frame px per crop px
            errs.append(np.linalg.norm(uv - pix[:, :2], axis=1) / scale)
        else:  # a re-rendered view: through the sample's (stretched, mirrored) camera into the crop
            if s.stretch is not None:
                B, c0 = s.stretch
                assert not np.allclose(B, np.eye(3), atol=0.02)
                P = (P - c0) @ B.T + c0
            X = P @ MIRROR if s.mirror else P
            uv, _ = project(s.K, s.R, s.t, X)
            errs.append(np.linalg.norm(uv - np.stack([i + 0.5, j + 0.5], 1), axis=1))
        assert s.image.shape == (S, S, 3) and s.image.dtype == np.uint8
    e = np.concatenate(errs)
    assert np.median(e) < 0.25, np.median(e)  # crop pixels
    assert np.percentile(e, 99) < 1.0, np.percentile(e, 99)
    assert mirrors == {False, True}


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


def test_train_cli_rejects_a_bad_case_folder(shared_data, tmp_path):
    import subprocess
    import sys

    bad = tmp_path / "9999"
    bad.mkdir()
    proc = subprocess.run([sys.executable, "-m", "incusreg.train", "--cases", str(bad), "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "case 9999" in proc.stderr and "frame.png: missing" in proc.stderr
    assert "Traceback" not in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "incusreg.train", "--cases", str(shared_data / "cases" / "5997"),
                           "--patient", str(bad), "--out", str(tmp_path / "out")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "patient 9999" in proc.stderr and "ossicles.obj: missing" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_the_amodal_target_is_the_whole_mapped_region(prepared, atlas):
    """With ``amodal``, the fourth target plane is the mapped region as rendered: it holds every
    visible pixel, and also the pixels tissue (the hand mask's edge, blobs) hides."""
    from incusreg.synthesis import SynthConfig, generate

    hidden = 0
    for p_real, p_transfer in ((1.0, 0.0), (0.0, 0.0)):
        cfg = SynthConfig(seed=2, p_real=p_real, p_transfer=p_transfer, amodal=True)
        _, t = generate([prepared], atlas, cfg, 6)
        assert t.shape[1] == 4
        mask, region = t[:, 0] > 0.5, t[:, 3] > 0.5
        assert not (mask & ~region).any()
        hidden += int((region & ~mask).sum())
        _, t3 = generate([prepared], atlas, SynthConfig(seed=2, p_real=p_real, p_transfer=p_transfer), 6)
        assert t3.shape[1] == 3 and np.array_equal(t3, t[:, :3])
    assert hidden > 0


def test_a_patients_anatomy_is_placed_in_the_case_frame_and_its_labels_follow_it(shared_data, atlas):
    """``prepare_case(..., patient=)``: another patient's ossicles, mirrored when the ears differ
    (6742 is a left ear), land on the case's own (rigidly, vertex to vertex); re-rendered views of
    it carry (μ, ν) that decode on *its* vertices onto the pixel they came from, and not on the
    case's."""
    from incusreg import mesh_side
    from incusreg.cases import load_anatomy
    from incusreg.synthesis import SynthConfig, make_sample, place_anatomy, prepare_case

    case = load_case(shared_data / "cases" / "5997", atlas_F=atlas.F)
    own = place_anatomy(load_anatomy(shared_data / "cases" / "5997", atlas_F=atlas.F), case)
    assert np.abs(own.V - case.V).max() < 1e-9
    left = load_anatomy(shared_data / "cases" / "6742", atlas_F=atlas.F)
    assert (mesh_side(left.V, left.F), mesh_side(case.V, case.F)) == ("left", "right")
    pc = prepare_case(case, atlas, patient=left)
    placed = pc.patient.V
    assert mesh_side(placed, case.F) == "right"  # mirrored into a right ear
    rms = np.sqrt(((placed - case.V) ** 2).sum(1).mean())
    assert 0.05 < rms < 1.0, rms  # the same anatomy, a different shape
    assert np.allclose(placed.mean(0), case.V.mean(0))
    assert len(pc.patient.occluders) == 2
    dec = MapDecoder(atlas.lat, atlas.lon, atlas.F, atlas.north, atlas.south)
    cfg = SynthConfig(seed=5, p_real=0.0, p_transfer=0.5, p_patient=1.0)

    def reprojection(s, V):
        j, i = np.nonzero(s.mask)
        P, ok = dec.points(V, s.mu[s.mask], s.nu[s.mask])
        assert ok.mean() > 0.99
        uv, _ = project(s.K, s.R, s.t, P @ MIRROR if s.mirror else P)
        return np.linalg.norm(uv - np.stack([i + 0.5, j + 0.5], 1), axis=1)

    for index in range(4):
        s = make_sample([pc], atlas, cfg, index)
        assert s.anatomy == "6742"
        assert np.median(reprojection(s, placed)) < 0.25
        assert np.median(reprojection(s, case.V)) > 0.5  # the case's shape would not fit the labels
    s = make_sample([pc], atlas, SynthConfig(seed=5, p_real=0.0, p_transfer=0.5, p_patient=0.0), 0)
    assert s.anatomy is None


def test_patient_anatomy_folders_get_clear_errors(shared_data, atlas, tmp_path):
    from incusreg.cases import load_anatomy

    with pytest.raises(CaseError, match=r"patient p1: .*p1: not a directory"):
        load_anatomy(tmp_path / "p1")
    d = tmp_path / "p2"
    d.mkdir()
    with pytest.raises(CaseError, match=r"patient p2: .*ossicles.obj: missing"):
        load_anatomy(d)
    (d / "ossicles.obj").write_bytes((shared_data / "cases" / "5997" / "chorda.obj").read_bytes())
    with pytest.raises(CaseError, match=r"patient p2: .*ossicles.obj: not in atlas correspondence"):
        load_anatomy(d, atlas_F=atlas.F)


def test_a_wall_hides_much_of_the_incus_and_the_amodal_target_keeps_it(prepared, atlas):
    """``p_wall``: a canal-wall-like edge across the re-rendered incus. The visible share of the
    mapped region drops (6742's real frame shows 7 % of it), the amodal target still holds the hidden
    part, and the visible pixels are a subset of it."""
    from incusreg.synthesis import SynthConfig, generate

    shares = {}
    for p_wall in (0.0, 1.0):
        cfg = SynthConfig(seed=4, p_real=0.0, p_transfer=0.5, p_blob=0.0, p_wall=p_wall, amodal=True)
        _, t = generate([prepared], atlas, cfg, 12)
        mask, region = t[:, 0] > 0.5, t[:, 3] > 0.5
        assert not (mask & ~region).any()
        shares[p_wall] = np.median(mask.sum((1, 2)) / region.sum((1, 2)))
    assert shares[0.0] > 0.99  # no blobs, no wall: the nerve and chorda alone rarely hide it
    assert shares[1.0] < 0.8, shares
