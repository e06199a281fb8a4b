"""Do the frames' image edges mark the incus's true contours? (issue 9, item 2: "image edges vs
rendered contours where the patch boundary is a true contour"). Reproduces docs/results.md, "Image
edges".

For each shared case, in the contract's crop of the hand mask's box (scale 1.5, S × S): the true
contour pixels are the ossicles' rendered outline at the ground-truth pose where the neighbour is
background, another mesh or a surface > 0.3 mm deeper (an occluding contour), kept within 2 crop
pixels of the hand mask (visible, not under tissue). Image edges: Gaussian (σ = 1 px) → Sobel →
non-maximum suppression → magnitude above 0.2 × its 99th percentile. The chamfer cost of a pose is
the mean distance (clipped at 3 px) of its true contour pixels to the nearest edge; an informative cue
makes the truth cheaper than random poses near it.

    .venv/bin/python docs/probes/image_edges.py [S]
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


def true_contour(r) -> np.ndarray:
    mesh, depth = r["mesh_id"], r["depth"]
    ossicles = mesh == 0
    out = np.zeros_like(ossicles)
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        nb_mesh = np.roll(mesh, (dy, dx), (0, 1))
        nb_depth = np.roll(depth, (dy, dx), (0, 1))
        out |= ossicles & ((nb_mesh != 0) | (np.abs(nb_depth - depth) > 0.3))
    out[0, :] = out[-1, :] = out[:, 0] = out[:, -1] = False
    return out


def edges(gray: np.ndarray) -> np.ndarray:
    g = ndi.gaussian_filter(gray, 1.0)
    gx, gy = ndi.sobel(g, 1), ndi.sobel(g, 0)
    mag = np.hypot(gx, gy)
    q = (np.round(np.arctan2(gy, gx) / (np.pi / 4)) % 4).astype(int)
    nms = np.zeros_like(mag, bool)
    for k, (dy, dx) in enumerate(((0, 1), (1, 1), (1, 0), (1, -1))):
        a = np.roll(mag, (dy, dx), (0, 1))
        b = np.roll(mag, (-dy, -dx), (0, 1))
        nms |= (q == k) & (mag >= a) & (mag >= b)
    return nms & (mag > 0.2 * np.percentile(mag, 99))


def main(size: int) -> None:
    rng = np.random.default_rng(0)
    for name in ("5997", "6088", "6742"):
        case = load_case(CASES / name)
        win = CropWindow.from_bbox(bbox_of_mask(case.hand_mask), CROP_SCALE)
        K = win.camera(case.K, size)
        gray = crop_image(case.frame, win, size).astype(np.float64).mean(-1)
        jj, ii = np.mgrid[0:size, 0:size]
        fu, fv = win.pixel_to_frame(ii + 0.5, jj + 0.5, size)
        h, w = case.hand_mask.shape
        visible = case.hand_mask[np.clip(fv.astype(int), 0, h - 1), np.clip(fu.astype(int), 0, w - 1)]
        visible = ndi.binary_dilation(visible, iterations=2)
        distance = ndi.distance_transform_edt(~edges(gray))

        def cost(R, t):
            meshes = [(case.V, case.F, R, t, None)] + [(v, f, R, t, None) for v, f in case.occluders]
            c = true_contour(ir.render_scene(meshes, K, (size, size))) & visible
            return (np.mean(np.minimum(distance[c], 3.0)) if c.any() else np.nan), int(c.sum())

        at_truth, n = cost(case.R, case.t)
        centre = case.R @ case.V.mean(0) + case.t
        worse = {}
        for deg in (3, 6, 10):
            hits = []
            for _ in range(30):
                axis = rng.normal(size=3)
                Q = Rotation.from_rotvec(axis / np.linalg.norm(axis) * np.radians(deg)).as_matrix()
                hits.append(cost(Q @ case.R, Q @ (case.t - centre) + centre)[0] > at_truth)
            worse[f"{deg}°"] = f"{np.mean(hits):.0%}"
        print(f"{name}: S = {size}, {n} true contour pixels in view, chamfer at the truth {at_truth:.2f} px; "
              f"random rotations about the centroid scoring worse: {worse}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 64)
