"""Does the frame's brightness over the visible incus follow the bone's shading? Reproduces
docs/results.md, "Tried and not kept": a shading term.

A microscope lights the field along its optical axis, so a Lambertian bone is brightest where its
surface faces the camera: at the true pose the intensity of the visible incus should correlate with
|n·d̂| (n the mesh's normal at the pixel, d̂ the pixel's ray). For each shared case, in the contract's
crop of the hand mask's box (scale 1.5, S × S, Gaussian σ px): the Pearson correlation of one colour
channel with |n·d̂| over the hand mask ∩ the rendered ossicles (face normals, as rendered), at the
ground-truth pose and at random rotations about the ossicles' centroid. An informative cue makes the
truth correlate better than most of them.

    .venv/bin/python docs/probes/shading.py [S] [σ]
"""

import sys

import numpy as np
from scipy import ndimage as ndi
from scipy.spatial.transform import Rotation

import incusreg._incusreg as ir
from incusreg.data.cases import load_case
from incusreg.data.crop import CROP_SCALE, CropWindow, bbox_of_mask, crop_image
from incusreg.data.shared import cases_dir

CASES = cases_dir()


def main(size: int, sigma: float) -> None:
    rng = np.random.default_rng(0)
    for name in ("5997", "6088", "6742"):
        case = load_case(CASES / name)
        win = CropWindow.from_bbox(bbox_of_mask(case.hand_mask), CROP_SCALE)
        K = win.camera(case.K, size)
        img = crop_image(case.frame, win, size).astype(np.float64)
        jj, ii = np.mgrid[0:size, 0:size]
        fu, fv = win.pixel_to_frame(ii + 0.5, jj + 0.5, size)
        h, w = case.hand_mask.shape
        visible = case.hand_mask[np.clip(fv.astype(int), 0, h - 1), np.clip(fu.astype(int), 0, w - 1)]
        visible = ndi.binary_erosion(visible, iterations=1)
        V, F = np.asarray(case.V, float), np.asarray(case.F, int)
        n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
        n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
        rays = np.stack([ii + 0.5, jj + 0.5, np.ones_like(ii, float)], -1) @ np.linalg.inv(K).T
        rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
        channels = {"red": img[..., 0], "green": img[..., 1], "blue": img[..., 2], "mean": img.mean(-1)}
        channels = {k: ndi.gaussian_filter(v, sigma) for k, v in channels.items()}

        def shading(R, t):
            meshes = [(case.V, case.F, R, t, None)] + [(v, f, R, t, None) for v, f in case.occluders]
            r = ir.render_scene(meshes, K, (size, size))
            sel = visible & (r["mesh_id"] == 0)
            return sel, np.abs(np.sum((n[r["face_id"][sel]] @ np.asarray(R).T) * rays[sel], -1))

        def corr(sel, s, lum):
            return np.corrcoef(s, lum[sel])[0, 1] if sel.sum() >= 10 else -2.0

        draws = {}
        centre = case.R @ case.V.mean(0) + case.t
        for deg in (3, 6, 10, 20):
            for _ in range(40):
                axis = rng.normal(size=3)
                Q = Rotation.from_rotvec(axis / np.linalg.norm(axis) * np.radians(deg)).as_matrix()
                draws.setdefault(deg, []).append(shading(Q @ case.R, Q @ (case.t - centre) + centre))
        at_truth = shading(case.R, case.t)
        for ch, lum in channels.items():
            c0 = corr(*at_truth, lum)
            worse = {f"{d}°": f"{np.mean([corr(*x, lum) < c0 for x in xs]):.0%}" for d, xs in draws.items()}
            print(f"{name} {ch:5s}: {int(at_truth[0].sum())} px, correlation at the truth {c0:.2f}; "
                  f"random rotations correlating worse: {worse}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 64, float(sys.argv[2]) if len(sys.argv) > 2 else 1.0)
