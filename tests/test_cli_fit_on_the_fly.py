"""A patient mesh that is not in atlas correspondence, given to `pose`, `eval` and Python.

The patient here is a shared case's ossicles re-meshed (1-to-4 subdivided, vertices permuted,
triangles shuffled) in the case's own CT frame: the surface a segmentation of that patient
would give, in a topology the model has never seen. The on-the-fly fit uses another case as the
template (`--fit-template`), so no case is fitted with a template made from itself.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_cli_fit_atlas import subdivide

import incusreg

from conftest import REPO, assert_one_line_error

TEMPLATE = REPO / "models" / "ossicles_template.ply"


def remeshed(V, F, seed=0):
    """Same surface, a new topology: subdivided, vertices permuted, triangles shuffled."""
    rng = np.random.default_rng(seed)
    V2, F2 = subdivide(V, F)
    perm = rng.permutation(len(V2))
    new_index = np.empty_like(perm)
    new_index[perm] = np.arange(len(perm))
    return V2[perm], new_index[F2][rng.permutation(len(F2))]


@pytest.fixture(scope="module")
def case_6742(shared_data, tmp_path_factory):
    """Case 6742's frame, hand mask and camera with a re-meshed segmentation of its ossicles."""
    case = shared_data / "cases" / "6742"
    d = tmp_path_factory.mktemp("case_6742")
    V, F = incusreg.load_mesh(case / "ossicles.obj")
    seg = d / "segmentation.ply"
    incusreg.save_mesh(seg, *remeshed(V, F))
    return case, seg, shared_data / "camera.json", shared_data / "cases" / "5997" / "ossicles.obj"


def pose_of(path):
    doc = json.loads(path.read_text())
    frame = doc["frames"][0]
    return np.array(frame["cam_R_m2c"], float).reshape(3, 3), np.array(frame["cam_t_m2c"], float), frame


def errors_to_truth(path, case, V):
    """(rotation °, |depth error| %) of a `pose -o` file's pose against the case's truth."""
    R, t, frame = pose_of(path)
    T = np.loadtxt(case / "gt_cam_T_obj.txt", comments="#")
    e = incusreg.pose_errors(R, t, T[:3, :3], T[:3, 3], V)
    return e["rotation_deg"], abs(e["dz_percent"]), frame


def test_pose_fits_a_segmentation_on_the_fly_and_caches_the_fit(run_cli, case_6742, tmp_path):
    case, seg, camera, template = case_6742
    V, _ = incusreg.load_mesh(case / "ossicles.obj")
    common = ["--camera", camera, "--mask", case / "hand_mask.png", "--refine", "thorough"]
    given = tmp_path / "given.json"
    proc = run_cli("pose", case / "frame.png", "--mesh", case / "ossicles.obj", *common, "-o", given)
    assert proc.returncode == 0, proc.stderr
    assert "atlas correspondence" not in proc.stderr

    fitted = tmp_path / "fitted.json"
    proc = run_cli("pose", case / "frame.png", "--mesh", seg, *common, "--fit-template", template, "-o", fitted)
    assert proc.returncode == 0, proc.stderr
    assert "not in atlas correspondence: fitted the atlas to it" in proc.stderr, proc.stderr
    cached = sorted(seg.parent.glob("atlas-fit-*.obj"))
    assert len(cached) == 1 and cached[0].with_suffix(".json").exists(), list(seg.parent.iterdir())
    assert not list(seg.parent.glob("*tmp*")), "no temporary files left beside the mesh"
    CV, CF = incusreg.load_mesh(cached[0])
    assert np.array_equal(CF, incusreg.load_mesh(TEMPLATE)[1]), "the cache holds the atlas topology"

    # The same patient: the shipped network's pose from the fitted mesh is about as right as
    # from the given one (measured 9.6° / 2.6 % vs 10.1° / 3.0 %, docs/fit_atlas.md).
    rot_g, dz_g, fg = errors_to_truth(given, case, V)
    rot_f, dz_f, ff = errors_to_truth(fitted, case, V)
    print(f"given mesh {rot_g:.1f}° {dz_g:.1f} %, fitted {rot_f:.1f}° {dz_f:.1f} %")
    assert fg["found"] and ff["found"]
    assert "trusted" in ff and "trust" in ff, "a pose from a fitted mesh carries its quality figures"
    assert rot_f < rot_g + 5.0 and dz_f < dz_g + 2.0, (rot_g, dz_g, rot_f, dz_f)

    again = tmp_path / "again.json"
    proc = run_cli("pose", case / "frame.png", "--mesh", seg, *common, "--fit-template", template, "-o", again)
    assert proc.returncode == 0, proc.stderr
    assert "using its fit cached in" in proc.stderr and str(cached[0]) in proc.stderr
    # The cache holds the fit written as OBJ: the same pose to the round-off of its digits.
    assert np.allclose(pose_of(again)[0], pose_of(fitted)[0], atol=1e-4)
    assert np.allclose(pose_of(again)[1], pose_of(fitted)[1], atol=1e-3)


def test_no_fit_refuses_a_mesh_not_in_correspondence_naming_fit_atlas(run_cli, case_6742, tmp_path):
    case, seg, camera, _ = case_6742
    proc = run_cli(
        "pose", case / "frame.png", "--mesh", seg, "--camera", camera, "--mask", case / "hand_mask.png", "--no-fit"
    )
    assert_one_line_error(proc, 2, "not in atlas correspondence")
    assert "incusreg fit-atlas" in proc.stderr


def test_a_bad_fit_template_is_one_line_bad_input(run_cli, case_6742, tmp_path):
    case, seg, camera, _ = case_6742
    proc = run_cli(
        "pose", case / "frame.png", "--mesh", seg, "--camera", camera, "--mask", case / "hand_mask.png",
        "--fit-template", seg,
    )
    assert_one_line_error(proc, 2, "not in atlas topology")


def test_eval_patient_mesh_measures_the_fitted_mesh_against_the_case_truth(run_cli, case_6742, tmp_path):
    case, seg, _, template = case_6742
    work = tmp_path / "6742"
    work.mkdir()
    for name in ("frame.png", "ossicles.obj", "gt_cam_T_obj.txt", "hand_mask.png"):
        (work / name).symlink_to(case / name)
    (work / "camera.json").symlink_to(case.parent.parent / "camera.json")
    (work / "segmentation.ply").symlink_to(seg)
    report = tmp_path / "eval.json"
    proc = run_cli(
        "eval", work, "--hint", "hand-mask", "--patient-mesh", "segmentation.ply",
        "--fit-template", template, "-o", report,
    )
    assert proc.returncode == 0, proc.stderr
    frame = json.loads(report.read_text())["frames"][0]
    assert frame["fitted_mesh"] and "fitted the atlas to it" in frame["fitted_mesh"]
    assert frame["found"] and frame["pose_errors"]["rotation_deg"] >= 0


def test_python_fit_atlas_returns_the_atlas_topology_on_the_patient(case_6742):
    case, seg, _, template = case_6742
    truth_V, _ = incusreg.load_mesh(case / "ossicles.obj")
    V, F = incusreg.load_mesh(seg)
    fitted, report = incusreg.fit_atlas(V, F, template=incusreg.load_mesh(template))
    atlas_V, atlas_F = incusreg.atlas_template()
    assert fitted.shape == atlas_V.shape == truth_V.shape and fitted.dtype == np.float64
    assert report["verdict"] == "ok" and report["alignment"]["side"] == "left"
    error = np.linalg.norm(fitted - truth_V, axis=1).mean()
    assert error < 0.3, error  # the CLI's fit-atlas bound for another case's template
    with pytest.raises(ValueError, match="side"):
        incusreg.fit_atlas(V, F, side="up")
    with pytest.raises(ValueError, match="open"):
        incusreg.fit_atlas(V, F[1:])
