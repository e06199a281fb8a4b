"""`incusreg annotate` end to end in a real headless browser (Debian's Chromium, selenium).

A copy of shared case 5997, its pose perturbed by 15° and 3 mm and its mask removed, is registered
again from six clicked point pairs (each frame point at the truth's projection of an incus vertex,
its mesh point where the perturbed pose shows that vertex), a mask polygon is drawn, and the case is
saved; the saved pose must be the truth within 0.5° and 0.05 mm and the mask exactly the polygon's
pixels (centres inside). A second session reopens the case and must find everything again.

The tools, each on a fresh copy of 5997 at its true pose: brush, fill, eraser and Alt+fill give
exactly the pixels their rules give (computed here in numpy), undo/redo walk through them; the pose
drags move and turn by the documented amounts in the documented directions; autosave writes after
its interval and when the page is left. The pipeline: "Run pipeline" starts from its pose and shows
its trust decision; review mode on an `incusreg pose` output accepts a frame into a case and
rejects another.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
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
    rows = [line for line in path.read_text().splitlines() if line.strip() and not line.startswith("#")]
    M = np.array([[float(x) for x in line.split()] for line in rows])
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
        d.execute_script(
            "const o = document.getElementById('opacity'); o.value = 0.7;"
            " o.dispatchEvent(new Event('input')); o.dispatchEvent(new Event('change'));"
        )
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
        a = d.execute_script(
            "const a = window.annotator; return {pose: a.pose, pairs: a.pairs, opacity: a.opacity,"
            " show: a.show, count: a.mask.count(), pnp: a.pnp};"
        )
        shown = d.execute_script(
            "return [...document.querySelectorAll('input[data-mesh]')].map(e => [e.dataset.mesh, e.checked])"
        )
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


# ---------- the tools, one fresh copy of 5997 each (its true pose, no mask) ----------

W, H = 1920, 1080


def rle_to_mask(runs, width=W, height=H):
    flat = np.zeros(width * height, bool)
    i, on = 0, False
    for n in runs:
        flat[i : i + n] = on
        i += n
        on = not on
    assert i == width * height
    return flat.reshape(height, width)


def page_mask(d):
    return rle_to_mask(d.execute_script("return window.annotator.mask.toRle()"))


def capsule(a, b, rad):
    """Pixels whose centre lies within `rad` of segment a-b: the page's brush rule, computed as it is."""
    ys, xs = np.mgrid[0:H, 0:W] + 0.5
    dx, dy = b[0] - a[0], b[1] - a[1]
    len2 = dx * dx + dy * dy
    s = np.clip(((xs - a[0]) * dx + (ys - a[1]) * dy) / len2, 0, 1) if len2 > 0 else np.zeros_like(xs)
    ex, ey = xs - a[0] - s * dx, ys - a[1] - s * dy
    return ex * ex + ey * ey <= rad * rad


def component(mask_value, seed):
    """The 4-connected region of `mask_value` pixels holding pixel `seed` (x, y): the page's fill."""
    import cv2

    n, labels = cv2.connectedComponents(mask_value.astype(np.uint8), connectivity=4)
    return labels == labels[int(seed[1]), int(seed[0])]


@pytest.fixture
def fresh(shared_data, incusreg_bin, tmp_path):
    """A copy of case 5997 (frame, meshes, true pose; no mask) open in the page: (driver, case)."""
    src = shared_data / "cases" / "5997"
    case = tmp_path / "5997"
    case.mkdir()
    for f in ("frame.png", "ossicles.obj", "facial_nerve.obj", "chorda.obj", "gt_cam_T_obj.txt"):
        shutil.copy(src / f, case / f)
    server = drv.Server(incusreg_bin, case)
    d = drv.browser()
    try:
        drv.open_page(d, server.url)
        yield d, case
        assert drv.console_errors(d) == []
    finally:
        d.quit()
        server.stop()


def set_brush(d, size):
    d.execute_script(
        "const b = document.getElementById('brush-size'); b.value = arguments[0]; b.dispatchEvent(new Event('input'));",
        size,
    )


def test_brush_fill_eraser_and_undo_redo_change_the_pixels_a_user_expects(fresh):
    from selenium.webdriver.common.keys import Keys

    d, _ = fresh
    # Frame point (u0, v0) at window pixel (X, Y), one frame pixel per CSS pixel.
    u0, v0 = 600.25, 300.25
    X, Y = drv.place(d, u0, v0, 1.0)
    at = lambda du, dv: (X + du, Y + dv)  # noqa: E731
    fp = lambda du, dv: (u0 + du, v0 + dv)  # noqa: E731

    # Brush: a closed square ring, one straight segment per move.
    drv.key(d, "3")
    set_brush(d, 6)
    corners = [(0, 0), (120, 0), (120, 100), (0, 100), (0, 0)]
    drv.drag(d, [at(*c) for c in corners])
    ring = np.zeros((H, W), bool)
    for p, q in zip(corners, corners[1:]):
        ring |= capsule(fp(*p), fp(*q), 6)
    states = [np.zeros((H, W), bool), ring]
    assert np.array_equal(page_mask(d), ring), (page_mask(d) ^ ring).sum()

    # Fill inside the ring: the hole it encloses joins it.
    drv.key(d, "6")
    drv.click_at(d, *at(60, 50))
    solid = ring | component(~ring, fp(60, 50))
    assert solid.sum() > ring.sum() + 80 * 80
    states.append(solid)
    assert np.array_equal(page_mask(d), solid)

    # Eraser: a vertical cut through the middle, wider than a pixel, splits it in two.
    drv.key(d, "4")
    set_brush(d, 4)
    drv.drag(d, [at(60, -20), at(60, 120)])
    cut = solid & ~capsule(fp(60, -20), fp(60, 120), 4)
    states.append(cut)
    assert np.array_equal(page_mask(d), cut)

    # Alt+fill on the left half clears that half only.
    drv.key(d, "6")
    drv.click_at(d, *at(30, 50), modifier=Keys.ALT)
    right = cut & ~component(cut, fp(30, 50))
    assert 0 < right.sum() < cut.sum() * 0.6
    states.append(right)
    assert np.array_equal(page_mask(d), right)
    assert d.execute_script("return window.annotator.mask.count()") == right.sum()

    # Undo walks back through every edit, redo forward again; the buttons say when they can.
    for want in reversed(states[:-1]):
        drv.chord(d, [Keys.CONTROL], "z")
        assert np.array_equal(page_mask(d), want)
    assert d.execute_script("return document.getElementById('undo').disabled")
    for want in states[1:]:
        drv.chord(d, [Keys.CONTROL, Keys.SHIFT], "z")
        assert np.array_equal(page_mask(d), want)
    assert d.execute_script("return document.getElementById('redo').disabled")


def pose_of(d):
    p = d.execute_script("return window.annotator.pose")
    return np.reshape(p["R"], (3, 3)), np.array(p["t"])


def test_the_pose_drags_move_and_turn_by_the_documented_amounts(fresh):
    from selenium.webdriver.common.keys import Keys

    d, _ = fresh
    c = np.array(d.execute_script("return window.annotator.info.centroid"))
    drv.key(d, "1")
    R0, t0 = pose_of(d)
    start = (R0, t0)
    ccam = R0 @ c + t0
    uc = ccam[:2] / ccam[2] * K[0, 0] + K[:2, 2]
    s = 2.0
    X, Y = drv.place(d, float(uc[0]), float(uc[1]), s)

    # Drag: the ossicles' centroid follows the cursor (40, -30) CSS px = (20, -15) frame px, at its depth.
    drv.drag(d, [(X, Y), (X + 40, Y - 30)])
    R1, t1 = pose_of(d)
    c1 = R1 @ c + t1
    assert np.allclose(R1, R0, atol=1e-12)
    assert c1[2] == pytest.approx(ccam[2], abs=1e-9)
    u1 = c1[:2] / c1[2] * K[0, 0] + K[:2, 2]
    assert np.allclose(u1 - uc, [20, -15], atol=1e-6), u1 - uc

    # Right-drag 50 px right: the meshes turn 15° (0.3°/px) about the camera's y axis through the
    # centroid, the near side following the cursor (to +x).
    drv.drag(d, [(X, Y), (X + 50, Y)], button=2)
    R2, t2 = pose_of(d)
    assert np.allclose(R2, rodrigues([0, 1, 0], -15) @ R1, atol=1e-9)
    assert np.allclose(R2 @ c + t2, c1, atol=1e-9)
    near = np.array([0, 0, -1.0])  # a point 1 mm in front of the centroid, as the camera sees it
    assert (rodrigues([0, 1, 0], -15) @ near)[0] > 0

    # Shift+drag 20 px down: 6° about the camera's x axis, the near side moving down (+y).
    drv.drag(d, [(X, Y), (X, Y + 20)], modifier=Keys.SHIFT)
    R3, t3 = pose_of(d)
    assert np.allclose(R3, rodrigues([1, 0, 0], 6) @ R2, atol=1e-9)
    assert (rodrigues([1, 0, 0], 6) @ near)[1] > 0
    assert np.allclose(R3 @ c + t3, c1, atol=1e-9)

    # Ctrl+drag a quarter turn about the centroid's image: a 90° roll about the line of sight.
    u3 = (R3 @ c + t3)[:2] / (R3 @ c + t3)[2] * K[0, 0] + K[:2, 2]
    Xc, Yc = drv.place(d, float(u3[0]), float(u3[1]), s)
    drv.drag(d, [(Xc + 60, Yc), (Xc, Yc + 60)], modifier=Keys.CONTROL)
    R4, t4 = pose_of(d)
    assert np.allclose(R4, rodrigues([0, 0, 1], 90) @ R3, atol=1e-6)
    assert np.allclose(R4 @ c + t4, c1, atol=1e-6)

    # Alt+wheel: each notch moves the meshes 0.2 % of their depth, away on wheel down.
    d.execute_script(
        "document.getElementById('viewport').dispatchEvent(new WheelEvent('wheel',"
        " {deltaY: 100, altKey: true, clientX: arguments[0], clientY: arguments[1], bubbles: true, cancelable: true}))",
        Xc, Yc,
    )
    R5, t5 = pose_of(d)
    assert np.allclose(R5, R4) and np.allclose(t5 - t4, [0, 0, 0.002 * (R4 @ c + t4)[2]], atol=1e-9)

    # Each drag is one undo step.
    for want in [(R4, t4), (R3, t3), (R2, t2), (R1, t1), start]:
        drv.chord(d, [Keys.CONTROL], "z")
        R, t = pose_of(d)
        assert np.allclose(R, want[0], atol=1e-12) and np.allclose(t, want[1], atol=1e-9)
    fields = d.execute_script("return ['tx','ty','tz'].map(k => parseFloat(document.getElementById(k).value))")
    assert np.allclose(fields, t0, atol=1e-3)


def test_autosave_writes_after_the_interval_and_on_leaving(fresh):
    from selenium.webdriver.common.keys import Keys

    d, case = fresh
    assert not (case / "annotation.json").exists()
    R0, t0 = pose_of(d)
    drv.key(d, Keys.ARROW_RIGHT)  # +0.01 mm in x: a change, not saved by hand
    time.sleep(1.0)
    assert not (case / "annotation.json").exists(), "saved before the autosave interval"
    drv.wait(d, "return document.getElementById('save-state').textContent.startsWith('saved ')", 10)
    R, t = read_pose(case / "gt_cam_T_obj.txt")
    assert np.allclose(t, t0 + [0.01, 0, 0], atol=1e-9) and np.allclose(R, R0, atol=1e-12)

    # A brush dab, then straight off the page: the page sends it as it goes.
    drv.key(d, "3")
    set_brush(d, 5)
    X, Y = drv.place(d, 800.5, 500.5, 1.0)
    drv.click_at(d, X, Y)
    want = page_mask(d)
    assert want.sum() > 50
    d.get("about:blank")
    from PIL import Image

    end = time.time() + 5
    saved = None
    while time.time() < end:
        try:
            saved = np.asarray(Image.open(case / "hand_mask.png").convert("L")) > 127
        except OSError:
            saved = None
        if saved is not None and saved.sum() == want.sum():
            break
        time.sleep(0.1)
    assert saved is not None and np.array_equal(saved, want)


# ---------- the pipeline: "Run pipeline" and review mode, with the trust decision ----------


def shown_trust(d, box_id):
    return d.execute_script(
        "const b = document.getElementById(arguments[0]); return {state: b.dataset.state,"
        " badge: b.querySelector('.trust-badge').textContent,"
        " p: (b.querySelector('.trust-p') || {}).textContent || null,"
        " reasons: [...b.querySelectorAll('.trust-reasons li')].map(e => e.textContent)}",
        box_id,
    )


def banner(d):
    return d.execute_script(
        "const b = document.getElementById('pipeline-banner'); return b.hidden ? null :"
        " {state: b.dataset.state, title: b.querySelector('b').textContent, why: b.querySelector('span').textContent}"
    )


def check_trust_shown(d, box_id, estimate):
    t = shown_trust(d, box_id)
    trusted = estimate["trusted"]
    assert t["state"] == ("trusted" if trusted else "untrusted"), t
    assert t["badge"] == ("trusted" if trusted else "not trusted")
    assert t["reasons"] == estimate["trust"]["reasons"]
    if estimate["trust"]["p_right"] is not None:
        assert t["p"].startswith(f"P(right) {estimate['trust']['p_right']:.2f}"), t
    b = banner(d)
    assert b is not None and b["state"] == t["state"], b
    if not trusted:
        assert "NOT trusted" in b["title"] and b["why"] == "; ".join(estimate["trust"]["reasons"])


def test_run_pipeline_starts_from_its_pose_and_shows_its_trust_decision(fresh):
    from selenium.webdriver.common.keys import Keys

    d, case = fresh
    assert banner(d) is None
    d.find_element("id", "auto").click()
    drv.wait(d, "return window.annotator.auto !== null && document.getElementById('busy').hidden", 240)
    e = d.execute_script("return window.annotator.auto")
    assert e["found"] and e["mode"] == "tta + refine thorough" and e["hint"] == "locator"
    assert isinstance(e["trusted"], bool) and isinstance(e["trust"]["reasons"], list)
    assert e["trusted"] or e["trust"]["reasons"], "an untrusted pose says why"
    R, t = pose_of(d)
    assert np.allclose(R, np.reshape(e["cam_R_m2c"], (3, 3))) and np.allclose(t, e["cam_t_m2c"])
    check_trust_shown(d, "trust", e)
    # Once the annotator moves it, the pose is theirs: the banner goes, the decision stays in the panel.
    drv.key(d, Keys.ARROW_LEFT)
    assert banner(d) is None and shown_trust(d, "trust")["state"] == ("trusted" if e["trusted"] else "untrusted")
    d.find_element("id", "save").click()
    drv.wait(d, "return document.getElementById('save-state').textContent.startsWith('saved ')")
    saved = json.loads((case / "annotation.json").read_text())["auto"]
    assert saved["trusted"] == e["trusted"] and saved["trust"]["reasons"] == e["trust"]["reasons"]


def test_review_accepts_and_rejects_frames_of_a_pose_output(shared_data, incusreg_bin, run_cli, tmp_path):
    from selenium.webdriver.common.keys import Keys

    src = shared_data / "cases" / "5997"
    frames = tmp_path / "frames"
    frames.mkdir()
    for name in ("a.png", "b.png"):
        shutil.copy(src / "frame.png", frames / name)
    out = tmp_path / "out.json"
    r = run_cli("pose", frames / "a.png", frames / "b.png", "--mesh", src / "ossicles.obj", "-o", out)
    assert r.returncode == 0, r.stderr
    listed = json.loads(out.read_text())["frames"]
    review = tmp_path / "review"
    meshes = [src / f for f in ("ossicles.obj", "facial_nerve.obj", "chorda.obj")]
    server = drv.Server(incusreg_bin, review, "--review", out, "--mesh", *meshes)
    d = drv.browser()
    try:
        drv.open_page(d, server.url)
        s = d.execute_script("return window.annotator.session")
        assert [f["status"] for f in s["frames"]] == ["pending", "pending"]
        assert [f["trusted"] for f in s["frames"]] == [f["trusted"] for f in listed]
        tags = d.execute_script(
            "return [...document.querySelectorAll('#review-list li')].map(l => !!l.querySelector('.untrusted'))"
        )
        assert tags == [not f["trusted"] for f in listed]
        # The frame opens at the pipeline's pose, its decision shown in the panel and over the frame.
        R, t = pose_of(d)
        assert np.allclose(R, np.reshape(listed[0]["cam_R_m2c"], (3, 3))) and np.allclose(t, listed[0]["cam_t_m2c"])
        check_trust_shown(d, "review-trust", listed[0])
        # A mask, then accept (Y): the frame becomes a case and the next frame opens.
        drv.key(d, "5")
        for u, v in POLYGON:
            drv.click_frame(d, u, v, scale=1.0)
        drv.key(d, Keys.ENTER)
        drv.key(d, "y")
        drv.wait(d, "return window.annotator.opened === 1 && window.annotator.session.frames[0].status === 'accepted'")
        check_trust_shown(d, "review-trust", listed[1])
        drv.key(d, "n")
        drv.wait(d, "return window.annotator.session.frames[1].status === 'rejected'")
        names = [f["name"] for f in d.execute_script("return window.annotator.session.frames")]
        errors = drv.console_errors(d)
    finally:
        d.quit()
        server.stop()
    assert errors == [], errors
    from incusreg.data.cases import load_case

    accepted = load_case(review / names[0])
    assert np.allclose(accepted.R, np.reshape(listed[0]["cam_R_m2c"], (3, 3)))
    assert np.allclose(accepted.t, listed[0]["cam_t_m2c"])
    assert np.array_equal(accepted.hand_mask > 0, centre_inside(POLYGON, W, H))
    assert not (review / names[1] / "gt_cam_T_obj.txt").exists(), "a rejected frame is no case"
    decisions = json.loads((review / "review.json").read_text())
    assert "accepted" in json.dumps(decisions) and "rejected" in json.dumps(decisions)
