"""`incusreg annotate` end to end in a real headless browser (Debian's Chromium, selenium).

A copy of shared case 5997, its pose perturbed by 15° and 3 mm and its mask removed, is registered
again from six clicked point pairs (each frame point at the truth's projection of an incus vertex,
its mesh point where the perturbed pose shows that vertex), a mask polygon is drawn, and the case is
saved; the saved pose must be the truth within 0.5° and 0.05 mm and the mask exactly the polygon's
pixels (centres inside). A second session reopens the case and must find everything again.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "browser"))
import annotate_driver as drv  # noqa: E402

pytestmark = pytest.mark.skipif(drv.missing() is not None, reason=drv.missing() or "")

K = np.array([[50000.0, 0, 960], [0, 50000.0, 540], [0, 0, 1]])
POLYGON = [(300.25, 120.75), (420.4, 150.3), (470.8, 300.1), (360.6, 390.45), (270.3, 260.9)]


def rodrigues(axis, deg):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    th = np.radians(deg)
    S = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(th) * S + (1 - np.cos(th)) * S @ S


def project(V, R, t):
    X = V @ R.T + t
    return X[:, :2] / X[:, 2:] * K[0, 0] + K[:2, 2], X[:, 2]


def read_pose(path: Path):
    M = np.array([[float(x) for x in l.split()] for l in path.read_text().splitlines() if l.strip() and not l.startswith("#")])
    return M[:3, :3], M[:3, 3]


def centre_inside(poly, width, height):
    """Pixels whose centre lies inside the polygon (even-odd): the page's polygon rule."""
    m = np.zeros((height, width), bool)
    ys = np.arange(height) + 0.5
    for j, y in enumerate(ys):
        cuts = []
        for (x0, y0), (x1, y1) in zip(poly, poly[1:] + poly[:1]):
            if (y0 <= y < y1) or (y1 <= y < y0):
                cuts.append(x0 + (y - y0) * (x1 - x0) / (y1 - y0))
        cuts.sort()
        for a, b in zip(cuts[0::2], cuts[1::2]):
            xs = np.arange(width) + 0.5
            m[j] |= (xs >= a) & (xs < b)
    return m


def seen_vertices(V, F, R, t, size):
    """Vertices whose own pixel shows one of their triangles at pose (R, t): a click there picks
    the vertex itself."""
    import incusreg

    r = incusreg.render(V, F, K, R, t, size)
    uv, _ = project(V, R, t)
    ij = np.floor(uv).astype(int)
    ok = (ij[:, 0] >= 0) & (ij[:, 0] < size[0]) & (ij[:, 1] >= 0) & (ij[:, 1] < size[1])
    face = np.full(len(V), -1)
    face[ok] = r["face_id"][ij[ok, 1], ij[ok, 0]]
    return np.array([f >= 0 and i in F[f] for i, f in enumerate(face)]), uv


@pytest.fixture(scope="module")
def session(shared_data, incusreg_bin, tmp_path_factory):
    """The first session: perturb, pair, solve, draw, save. Returns what the tests check."""
    src = shared_data / "cases" / "5997"
    case = tmp_path_factory.mktemp("annotate") / "5997"
    case.mkdir()
    for f in ("frame.png", "ossicles.obj", "facial_nerve.obj", "chorda.obj"):
        shutil.copy(src / f, case / f)
    R_gt, t_gt = read_pose(src / "gt_cam_T_obj.txt")
    from incusreg.data.cases import read_mesh

    V, F = read_mesh(case / "ossicles.obj", "5997")
    c = V.mean(0)
    D = rodrigues([0.3, -0.5, 0.8], 15.0)
    R_p = D @ R_gt
    shift = np.array([2.0, -1.0, 2.0])  # 3 mm
    # Turned 15° about the ossicles' centroid, which then moves by `shift`.
    t_p = (R_gt @ c + t_gt) + shift - R_p @ c
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R_p, t_p
    (case / "gt_cam_T_obj.txt").write_text("\n".join(" ".join(f"{x:.12g}" for x in r) for r in M) + "\n")
    frame_bytes = (case / "frame.png").read_bytes()
    obj_bytes = (case / "ossicles.obj").read_bytes()

    # Six incus vertices seen at both poses, spread out (farthest-point order).
    from PIL import Image

    hand = np.asarray(Image.open(src / "hand_mask.png").convert("L")) > 127
    seen_gt, uv_gt = seen_vertices(V, F, R_gt, t_gt, (1920, 1080))
    seen_p, uv_p = seen_vertices(V, F, R_p, t_p, (1920, 1080))
    ij = np.floor(uv_gt).astype(int)
    inside = (ij[:, 0] >= 0) & (ij[:, 0] < 1920) & (ij[:, 1] >= 0) & (ij[:, 1] < 1080)
    in_hand = np.zeros(len(V), bool)
    in_hand[inside] = hand[ij[inside, 1], ij[inside, 0]]
    cand = np.where(seen_gt & seen_p & in_hand)[0]
    assert len(cand) >= 6, len(cand)
    chosen = [cand[0]]
    for _ in range(5):
        d = np.min(np.linalg.norm(uv_gt[cand][:, None] - uv_gt[chosen][None], axis=2), axis=1)
        chosen.append(cand[int(np.argmax(d))])

    server = drv.Server(incusreg_bin, case)
    d = drv.browser()
    try:
        drv.open_page(d, server.url)
        start = d.execute_script("return window.annotator.pose")
        assert np.allclose(np.reshape(start["R"], (3, 3)), R_p, atol=1e-9)
        # Pick on the ossicles only; the view settings are restored on reopening.
        for role in ("facial_nerve", "chorda"):
            d.find_element("css selector", f"input[data-mesh={role}]").click()
        d.execute_script("const o = document.getElementById('opacity'); o.value = 0.7; o.dispatchEvent(new Event('input')); o.dispatchEvent(new Event('change'));")
        drv.key(d, "2")
        for n, i in enumerate(chosen, 1):
            drv.click_frame(d, *uv_gt[i])
            drv.click_frame(d, *uv_p[i])
            drv.wait(d, f"return window.annotator.pairs.length === {n}")
        pairs = d.execute_script("return window.annotator.pairs")
        assert all(p["mesh"] == "ossicles" for p in pairs)
        picked = np.array([p["point"] for p in pairs])
        assert np.abs(picked - V[chosen]).max() < 1e-6, "the pick is the clicked vertex"
        d.find_element("id", "solve").click()
        drv.wait(d, "return window.annotator.pnp !== null")
        residuals = d.execute_script("return window.annotator.pnp.residuals_px")
        drv.key(d, "5")
        for u, v in POLYGON:
            drv.click_frame(d, u, v, scale=1.0)
        from selenium.webdriver.common.keys import Keys

        drv.key(d, Keys.ENTER)
        mask_count = d.execute_script("return window.annotator.mask.count()")
        d.find_element("id", "save").click()
        drv.wait(d, "return document.getElementById('save-state').textContent.startsWith('saved ')")
        errors = drv.console_errors(d)
    finally:
        d.quit()
        code, out = server.stop()
    return {
        "case": case, "R_gt": R_gt, "t_gt": t_gt, "c": c, "V": V, "residuals": residuals,
        "mask_count": mask_count, "errors": errors, "stop": (code, out),
        "frame_bytes": frame_bytes, "obj_bytes": obj_bytes, "pairs": pairs,
    }


def test_six_pairs_and_a_polygon_give_the_truth_and_the_mask(session):
    case = session["case"]
    R, t = read_pose(case / "gt_cam_T_obj.txt")
    R_gt, t_gt = session["R_gt"], session["t_gt"]
    angle = np.degrees(np.arccos(np.clip((np.trace(R.T @ R_gt) - 1) / 2, -1, 1)))
    assert angle < 0.5, angle
    assert np.abs(t - t_gt).max() < 0.05, t - t_gt
    assert max(session["residuals"]) < 0.05, session["residuals"]
    bop = json.loads((case / "gt_bop.json").read_text())
    assert np.allclose(np.reshape(bop["cam_R_m2c"], (3, 3)), R) and np.allclose(bop["cam_t_m2c"], t)
    assert bop["cam_K"] == K.ravel().tolist() and (bop["width"], bop["height"]) == (1920, 1080)

    from PIL import Image

    mask = np.asarray(Image.open(case / "hand_mask.png").convert("L")) > 127
    expected = centre_inside(POLYGON, 1920, 1080)
    assert expected.sum() > 20_000
    assert np.array_equal(mask, expected), (mask.sum(), expected.sum(), (mask ^ expected).sum())
    assert session["mask_count"] == expected.sum()

    # The meshes and frame already in the folder are left as they are.
    assert (case / "frame.png").read_bytes() == session["frame_bytes"]
    assert (case / "ossicles.obj").read_bytes() == session["obj_bytes"]
    # The case is one the training code reads.
    from incusreg.data.cases import load_case

    loaded = load_case(case)
    assert np.allclose(loaded.R, R) and np.allclose(loaded.t, t) and loaded.hand_mask.sum() == expected.sum()
    assert np.allclose(loaded.K, K)
    assert session["errors"] == [], session["errors"]
    code, out = session["stop"]
    assert code == 0 and "stopped" in out, (code, out)


def test_reopening_restores_pose_pairs_mask_and_view(session, incusreg_bin):
    case = session["case"]
    R, t = read_pose(case / "gt_cam_T_obj.txt")
    server = drv.Server(incusreg_bin, case)
    d = drv.browser()
    try:
        drv.open_page(d, server.url)
        a = d.execute_script("const a = window.annotator; return {pose: a.pose, pairs: a.pairs, opacity: a.opacity, show: a.show, count: a.mask.count(), pnp: a.pnp};")
        shown = d.execute_script("return [...document.querySelectorAll('input[data-mesh]')].map(e => [e.dataset.mesh, e.checked])")
        fields = d.execute_script("return ['tx','ty','tz'].map(k => parseFloat(document.getElementById(k).value))")
        rows = len(d.find_elements("css selector", "#pairs tbody tr"))
        errors = drv.console_errors(d)
    finally:
        d.quit()
        server.stop()
    assert np.allclose(np.reshape(a["pose"]["R"], (3, 3)), R, atol=1e-12) and np.allclose(a["pose"]["t"], t, atol=1e-9)
    assert np.allclose(fields, t, atol=1e-3)
    assert len(a["pairs"]) == 6 and rows == 6
    for p, q in zip(a["pairs"], session["pairs"]):
        assert p["face"] == q["face"] and np.allclose(p["uv"], q["uv"]) and np.allclose(p["point"], q["point"])
    assert a["count"] == session["mask_count"]
    assert a["opacity"] == pytest.approx(0.7)
    assert a["show"] == {"ossicles": True, "facial_nerve": False, "chorda": False}
    assert dict(shown) == a["show"]
    assert a["pnp"] is not None and len(a["pnp"]["residuals_px"]) == 6
    assert errors == [], errors
