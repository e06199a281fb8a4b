"""Screenshots of `incusreg annotate` for docs/images (headless Chromium):

    .venv/bin/python tests/browser/screenshots.py [--out docs/images]

On a temporary copy of shared case 5997 with its pose turned 15° and moved 3 mm: the
registration half-way (four pairs, their residuals), then after solving with the mask drawn
(annotate_pairs.png, annotate_solved.png). Then review mode on an `incusreg pose` output of two
copies of 5997's frame, the first frame open at the pipeline's pose with its trust decision
(annotate_review.png).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(REPO / "tests"))
import annotate_driver as drv  # noqa: E402
import test_annotate_browser as t  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(REPO / "docs" / "images"))
    ap.add_argument("--bin", default=str(REPO / "target" / "release" / "incusreg"))
    args = ap.parse_args()
    why = drv.missing()
    if why:
        sys.exit(why)
    src = REPO.parent / "shared" / "data" / "ossicles" / "cases" / "5997"
    out = Path(args.out)
    with tempfile.TemporaryDirectory() as tmp:
        case = Path(tmp) / "5997"
        case.mkdir()
        for f in ("frame.png", "ossicles.obj", "facial_nerve.obj", "chorda.obj"):
            shutil.copy(src / f, case / f)
        R_gt, t_gt = t.read_pose(src / "gt_cam_T_obj.txt")
        from incusreg.data.cases import read_mesh

        V, F = read_mesh(case / "ossicles.obj", "5997")
        c = V.mean(0)
        R_p = t.rodrigues([0.3, -0.5, 0.8], 15.0) @ R_gt
        t_p = (R_gt @ c + t_gt) + np.array([2.0, -1.0, 2.0]) - R_p @ c
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = R_p, t_p
        (case / "gt_cam_T_obj.txt").write_text("\n".join(" ".join(f"{x:.12g}" for x in r) for r in M) + "\n")
        seen_gt, uv_gt = t.seen_vertices(V, F, R_gt, t_gt, (1920, 1080))
        seen_p, uv_p = t.seen_vertices(V, F, R_p, t_p, (1920, 1080))
        from PIL import Image

        hand = np.asarray(Image.open(src / "hand_mask.png").convert("L")) > 127
        ij = np.clip(np.floor(uv_gt).astype(int), 0, [1919, 1079])
        cand = np.where(seen_gt & seen_p & hand[ij[:, 1], ij[:, 0]])[0]
        chosen = [cand[0]]
        for _ in range(5):
            d = np.min(np.linalg.norm(uv_gt[cand][:, None] - uv_gt[chosen][None], axis=2), axis=1)
            chosen.append(cand[int(np.argmax(d))])

        server = drv.Server(Path(args.bin), case)
        d = drv.browser(1680, 960)
        try:
            drv.open_page(d, server.url)
            drv.key(d, "2")
            for n, i in enumerate(chosen[:4], 1):
                drv.click_frame(d, *uv_gt[i])
                drv.click_frame(d, *uv_p[i])
                drv.wait(d, f"return window.annotator.pairs.length === {n}")
            d.execute_script("window.annotator.view.fit([140, 20, 860, 500])")
            time.sleep(0.8)
            d.save_screenshot(str(out / "annotate_pairs.png"))
            for n, i in enumerate(chosen[4:], 5):
                drv.click_frame(d, *uv_gt[i])
                drv.click_frame(d, *uv_p[i])
                drv.wait(d, f"return window.annotator.pairs.length === {n}")
            d.find_element("id", "solve").click()
            drv.wait(d, "return window.annotator.pnp !== null")
            # The hand-drawn mask's outline as a polygon, as an annotator would trace it.
            import cv2

            contours, _ = cv2.findContours(hand.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            poly = cv2.approxPolyDP(max(contours, key=len), 2.0, True)[:, 0, :] + 0.5
            drv.key(d, "5")
            for u, v in poly:
                drv.click_frame(d, float(u), float(v), scale=1.0)
            from selenium.webdriver.common.keys import Keys

            drv.key(d, Keys.ENTER)
            d.execute_script(
                "const o = document.getElementById('opacity'); o.value = 0.35; o.dispatchEvent(new Event('input'));"
            )
            drv.key(d, "1")
            drv.chord(d, [Keys.CONTROL], "s")
            drv.wait(d, "return document.getElementById('save-state').textContent.startsWith('saved ')")
            d.execute_script("window.annotator.view.fit([140, 20, 860, 500])")
            time.sleep(0.8)
            d.save_screenshot(str(out / "annotate_solved.png"))
        finally:
            d.quit()
            server.stop()
        review_shot(Path(args.bin), src, Path(tmp), out)
    print("wrote", *(out / f"annotate_{n}.png" for n in ("pairs", "solved", "review")))


def review_shot(binary: Path, src: Path, tmp: Path, out: Path) -> None:
    frames = tmp / "frames"
    frames.mkdir()
    for name in ("5997_0001.png", "5997_0002.png"):
        shutil.copy(src / "frame.png", frames / name)
    poses = tmp / "out.json"
    subprocess.run([str(binary), "pose", *sorted(map(str, frames.iterdir())), "--mesh", str(src / "ossicles.obj"),
                    "-o", str(poses)], check=True, capture_output=True)
    meshes = [src / f for f in ("ossicles.obj", "facial_nerve.obj", "chorda.obj")]
    server = drv.Server(binary, tmp / "review", "--review", poses, "--mesh", *meshes)
    d = drv.browser(1680, 960)
    try:
        drv.open_page(d, server.url)
        d.execute_script(
            "const o = document.getElementById('opacity'); o.value = 0.4; o.dispatchEvent(new Event('input'));"
        )
        d.execute_script("window.annotator.view.fit([0, 0, 1100, 620])")
        time.sleep(0.8)
        d.save_screenshot(str(out / "annotate_review.png"))
    finally:
        d.quit()
        server.stop()


if __name__ == "__main__":
    main()
