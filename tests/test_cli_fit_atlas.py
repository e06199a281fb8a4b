"""End-to-end tests of `incusreg fit-atlas` through the binary.

The patient meshes are made here from an atlas-topology mesh whose true positions are known:
vertices permuted and triangles shuffled, 1-to-4 subdivided, mirrored (a left ear), put in an
arbitrary CT frame, with surface noise. The fitted mesh must come back in the atlas's vertex
order and triangles, in the patient's frame, on the truth.

The source is the built-in template itself (models/ossicles_template.ply: the fit of a template
to a re-meshed copy of itself, always run) and, with ../shared, case 6742 fitted with case 5997
as `--template`, so it is never fitted with a template made from itself. The re-meshed
(voxelised, marching tetrahedra) leave-one-case-out figures are the fit crate's
(`cargo run --release -p incusreg-fit --example measure`, docs/fit_atlas.md).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import incusreg

from conftest import REPO, SHARED_DATA, assert_one_line_error

TEMPLATE = REPO / "models" / "ossicles_template.ply"


def random_frame(rng: np.random.Generator, mirror: bool) -> tuple[np.ndarray, np.ndarray]:
    """A random rotation (a reflection when `mirror`) and a CT-like offset of tens of mm."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    if mirror:
        q = q @ np.diag([-1.0, 1.0, 1.0])
    return q, rng.uniform(-80.0, 80.0, size=3)


def subdivide(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """1-to-4 midpoint subdivision (same surface, a new topology)."""
    edges = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    unique, inverse = np.unique(edges, axis=0, return_inverse=True)
    mid = len(V) + inverse.reshape(3, -1).T  # per face: midpoints of edges 01, 12, 20
    V2 = np.vstack([V, 0.5 * (V[unique[:, 0]] + V[unique[:, 1]])])
    a, b, c = F.T
    ab, bc, ca = mid.T
    F2 = np.concatenate(
        [np.stack(t, axis=1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))]
    )
    return V2, F2


def save(run_cli, path, V, F):
    """Write a mesh; .stl and .vtk go through `incusreg convert` (the binary's own writers)."""
    if path.suffix in (".obj", ".ply"):
        incusreg.save_mesh(path, V, F)
        return
    ply = path.with_suffix(".src.ply")
    incusreg.save_mesh(ply, V, F)
    proc = run_cli("convert", ply, path)
    assert proc.returncode == 0, proc.stderr


def make_patient(V, F, *, seed, mirror=False, subdivided=False, noise_mm=0.0):
    """The patient's mesh (own topology and frame) and the truth in the patient's frame."""
    rng = np.random.default_rng(seed)
    R, t = random_frame(rng, mirror)
    truth = V @ R.T + t
    PV, PF = (subdivide(V, F) if subdivided else (V, F))
    PV = PV @ R.T + t
    if noise_mm > 0:
        PV = PV + rng.normal(scale=noise_mm, size=PV.shape)
    if mirror:
        PF = PF[:, [0, 2, 1]]  # keep the winding outward after the reflection
    perm = rng.permutation(len(PV))
    new_index = np.empty_like(perm)
    new_index[perm] = np.arange(len(perm))
    PV, PF = PV[perm], new_index[PF]
    PF = PF[rng.permutation(len(PF))]
    return PV, PF, truth


@pytest.fixture(scope="module", params=["built-in template", "held-out case"])
def source(request):
    """(truth mesh, --template arguments, what it is, its side relative to the template)."""
    if request.param == "built-in template":
        V, F = incusreg.load_mesh(TEMPLATE)
        return V, F, [], "the built-in template", "right"
    if not SHARED_DATA.is_dir():
        pytest.skip(f"the shared ossicles data is not present at {SHARED_DATA}")
    V, F = incusreg.load_mesh(SHARED_DATA / "cases" / "6742" / "ossicles.obj")
    template = SHARED_DATA / "cases" / "5997" / "ossicles.obj"
    # 6742 is a left ear, 5997 a right one (../shared/data/ossicles/README.md).
    return V, F, ["--template", template], "case 6742 with case 5997 as the template", "left"


VARIANTS = {
    "permuted": dict(seed=1),
    "subdivided": dict(seed=2, subdivided=True),
    "mirrored": dict(seed=3, mirror=True),
    "subdivided_mirrored_noisy": dict(seed=4, subdivided=True, mirror=True, noise_mm=0.03),
}


@pytest.mark.parametrize("variant", VARIANTS)
def test_fit_atlas_brings_a_remeshed_ossicles_into_atlas_correspondence(run_cli, tmp_path, source, variant):
    V, F, template_args, what, side = source
    spec = VARIANTS[variant]
    PV, PF, truth = make_patient(V, F, **spec)
    patient = tmp_path / "patient.stl"
    save(run_cli, patient, PV, PF)
    out, report, overlay = tmp_path / "fit.obj", tmp_path / "fit.json", tmp_path / "fit.ply"
    proc = run_cli(
        "fit-atlas", patient, "-o", out, "--report", report, "--overlay-ply", overlay, *template_args
    )
    assert proc.returncode == 0, proc.stderr
    assert "verdict ok" in proc.stderr and "surface distance" in proc.stderr

    FV, FF = incusreg.load_mesh(out)
    atlas_V, atlas_F = incusreg.load_mesh(TEMPLATE)
    assert FV.shape == atlas_V.shape
    assert np.array_equal(FF, atlas_F), "the output must have the atlas's triangles, in order"
    error = np.linalg.norm(FV - truth, axis=1)
    print(f"{what}, {variant}: mean vertex error {error.mean():.3f} mm, p95 {np.percentile(error, 95):.3f} mm")
    # Same shape as the template: the fit must land on it. Another case's shape: within the
    # patient-to-patient level a rigid fit leaves (0.4 mm rms, docs/results.md), to 0.3 mm mean.
    limit = 0.3 if template_args else 0.1
    assert error.mean() < limit, f"{what}, {variant}: mean vertex error {error.mean():.3f} mm"

    r = json.loads(report.read_text())
    assert r["verdict"] == "ok" and r["folds"] == 0
    other = {"left": "right", "right": "left"}
    assert r["alignment"]["side"] == (other[side] if spec.get("mirror") else side)
    for way in ("fit_to_patient", "patient_to_fit"):
        d = r["surface_distance_mm"][way]
        assert 0 <= d["mean"] <= d["p95"] <= d["max"] and d["mean"] < 0.3
    assert len(r["stretch"]["per_triangle"]) == len(atlas_F)
    OV, OF = incusreg.load_mesh(overlay)
    assert np.allclose(OV, FV, atol=1e-4) and np.array_equal(OF, atlas_F)


def test_a_fit_that_fails_its_checks_exits_1_and_writes_no_mesh(run_cli, tmp_path):
    """A cube of the ossicles' volume: the template folds onto it."""
    V, _ = incusreg.load_mesh(TEMPLATE)
    side = 40.0 ** (1 / 3)
    cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float) * side
    faces = np.array(
        [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
         [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    )
    patient = tmp_path / "cube.obj"
    incusreg.save_mesh(patient, cube + V.mean(axis=0), faces)
    out, report = tmp_path / "fit.obj", tmp_path / "fit.json"
    proc = run_cli("fit-atlas", patient, "-o", out, "--report", report)
    assert proc.returncode == 1, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("incusreg: error:") and "not usable" in last and "--keep-failed-fit" in last
    assert not out.exists()
    assert json.loads(report.read_text())["verdict"].startswith("failed")

    proc = run_cli("fit-atlas", patient, "-o", out, "--keep-failed-fit")
    assert proc.returncode == 0, proc.stderr
    assert "warning" in proc.stderr and "do not use it" in proc.stderr
    assert out.exists()


def write_open(tmp_path):
    V, F = incusreg.load_mesh(TEMPLATE)
    path = tmp_path / "open.ply"
    incusreg.save_mesh(path, V, F[1:])
    return path


def write_metres(tmp_path):
    V, F = incusreg.load_mesh(TEMPLATE)
    path = tmp_path / "metres.ply"
    incusreg.save_mesh(path, V / 1000.0, F)
    return path


def write_single_bone(tmp_path):
    """A third of the chain's volume: what a segmentation of one bone encloses."""
    V, F = incusreg.load_mesh(TEMPLATE)
    path = tmp_path / "incus_only.ply"
    c = V.mean(axis=0)
    incusreg.save_mesh(path, c + 0.7 * (V - c), F)
    return path


def write_empty(tmp_path):
    path = tmp_path / "empty.stl"
    path.write_bytes(b"")
    return path


@pytest.mark.parametrize(
    "make, mention",
    [
        (write_open, "open"),
        (write_metres, "--scale 1000"),
        (write_single_bone, "single bone"),
        (write_empty, "empty"),
    ],
)
def test_bad_segmentations_get_one_line_errors(run_cli, tmp_path, make, mention):
    path = make(tmp_path)
    proc = run_cli("fit-atlas", path, "-o", tmp_path / "out.obj")
    assert_one_line_error(proc, 2, mention)
    assert path.name in proc.stderr
    assert not (tmp_path / "out.obj").exists()


def test_metres_with_scale_fits(run_cli, tmp_path):
    path = write_metres(tmp_path)
    proc = run_cli("fit-atlas", path, "-o", tmp_path / "out.obj", "--scale", "1000")
    assert proc.returncode == 0, proc.stderr


def test_bad_arguments_get_one_line_errors(run_cli, tmp_path):
    V, F = incusreg.load_mesh(TEMPLATE)
    patient = tmp_path / "p.ply"
    incusreg.save_mesh(patient, V, F)
    assert_one_line_error(run_cli("fit-atlas", tmp_path / "missing.stl", "-o", tmp_path / "o.obj"), 2, "missing.stl")
    assert_one_line_error(run_cli("fit-atlas", patient, "-o", tmp_path / "o.xyz"), 2, "o.xyz")
    assert_one_line_error(
        run_cli("fit-atlas", patient, "-o", tmp_path / "o.obj", "--overlay-ply", tmp_path / "o.obj"), 2, ".ply"
    )
    # A template not in atlas topology would give a mesh the atlas map does not apply to.
    SV, SF = subdivide(V, F)
    other = tmp_path / "sub.ply"
    incusreg.save_mesh(other, SV, SF)
    assert_one_line_error(
        run_cli("fit-atlas", patient, "-o", tmp_path / "o.obj", "--template", other), 2, "atlas topology"
    )
    assert_one_line_error(run_cli("fit-atlas", patient, "-o", tmp_path / "o.obj", "--side", "up"), 2)
    assert not (tmp_path / "o.obj").exists()
