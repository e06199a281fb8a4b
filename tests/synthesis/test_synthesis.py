"""Data synthesis on a real case: deterministic for a seed, and image / map / mask aligned after
augmentation — each pixel's (μ, ν) decoded to a 3D point on the mesh projects back onto that pixel."""

from __future__ import annotations

import numpy as np
import pytest

from incusreg._incusreg import mesh_side
from incusreg.data.cases import load_anatomy, load_case
from incusreg.data.geometry import MIRROR, project
from incusreg.synthesis.crops import SynthConfig, generate, make_sample
from incusreg.synthesis.ground_truth import place_anatomy, prepare_case


@pytest.fixture(scope="module")
def prepared(shared_data, atlas):

    return prepare_case(load_case(shared_data / "cases" / "5997", atlas_F=atlas.F), atlas)


def test_ground_truth_lies_inside_the_hand_mask(prepared):
    vis = prepared.gt_visible
    hand = prepared.case.hand_mask
    assert vis.sum() > 0.5 * hand.sum()  # the hand mask lies on the mapped incus
    assert not (vis & ~hand).any()


def _sample(prepared, atlas, source, seed, index, shape_jitter=0.0):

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
        P, ok = atlas.points(case.V, s.mu[s.mask], s.nu[s.mask])
        # (at the pipeline's tolerance a few pixels on folded triangles of the map have no inverse)
        assert ok.mean() > 0.99
        P, i, j = P[ok], i[ok], j[ok]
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


def test_the_amodal_target_is_the_whole_mapped_region(prepared, atlas):
    """With ``amodal``, the fourth target plane is the mapped region as rendered: it holds every
    visible pixel, and also the pixels tissue (the hand mask's edge, blobs) hides."""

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
    cfg = SynthConfig(seed=5, p_real=0.0, p_transfer=0.5, p_patient=1.0)

    def reprojection(s, V):
        j, i = np.nonzero(s.mask)
        P, ok = atlas.points(V, s.mu[s.mask], s.nu[s.mask])
        assert ok.mean() > 0.99
        P, i, j = P[ok], i[ok], j[ok]
        uv, _ = project(s.K, s.R, s.t, P @ MIRROR if s.mirror else P)
        return np.linalg.norm(uv - np.stack([i + 0.5, j + 0.5], 1), axis=1)

    for index in range(4):
        s = make_sample([pc], atlas, cfg, index)
        assert s.anatomy == "6742"
        assert np.median(reprojection(s, placed)) < 0.25
        assert np.median(reprojection(s, case.V)) > 0.5  # the case's shape would not fit the labels
    s = make_sample([pc], atlas, SynthConfig(seed=5, p_real=0.0, p_transfer=0.5, p_patient=0.0), 0)
    assert s.anatomy is None


def test_a_wall_hides_much_of_the_incus_and_the_amodal_target_keeps_it(prepared, atlas):
    """``p_wall``: a canal-wall-like edge across the re-rendered incus. The visible share of the
    mapped region drops (6742's real frame shows 7 % of it), the amodal target still holds the hidden
    part, and the visible pixels are a subset of it."""

    shares = {}
    for p_wall in (0.0, 1.0):
        cfg = SynthConfig(seed=4, p_real=0.0, p_transfer=0.5, p_blob=0.0, p_wall=p_wall, amodal=True)
        _, t = generate([prepared], atlas, cfg, 12)
        mask, region = t[:, 0] > 0.5, t[:, 3] > 0.5
        assert not (mask & ~region).any()
        shares[p_wall] = np.median(mask.sum((1, 2)) / region.sum((1, 2)))
    assert shares[0.0] > 0.99  # no blobs, no wall: the nerve and chorda alone rarely hide it
    assert shares[1.0] < 0.8, shares
