"""How exact is the ground truth? The authors registered each shared frame more than once
(`poses.json`, `versions`; the one marked `recommended` is `gt_cam_T_obj.txt`). For every other
version of a case, against the recommended one: the rotation between them, the ossicles' centroid
moved in the recommended camera (x / y mm, depth %), and how alike the two look in the frame: the IoU
of the rendered ossicles and of the rendered mapped region (the incus patch the networks regress),
and the share of the hand-drawn visible incus that each covers. Reproduces docs/results.md, "How
exact the ground truth is".

    .venv/bin/python docs/probes/gt_versions.py
"""

import json

import numpy as np

import incusreg._incusreg as ir
from incusreg.data.atlas import atlas_map
from incusreg.data.cases import load_case
from incusreg.data.geometry import rotation_angle_deg
from incusreg.data.shared import cases_dir

CASES = cases_dir()
RIGID = "cam_T_obj_rigid (R orthonormal, t/scale; identical projections)"


def main() -> None:
    cmap, _ = atlas_map()
    mapped_face = cmap.face_in_region
    for name in ("5997", "6088", "6742"):
        case = load_case(CASES / name)
        h, w = case.hand_mask.shape
        versions = json.loads((CASES / name / "poses.json").read_text())["versions"]

        def render(R, t):
            r = ir.render_scene([(case.V, case.F, R, t, None)], case.K, (w, h))
            ossicles = np.asarray(r["mesh_id"]) == 0
            face = np.asarray(r["face_id"])
            return ossicles, ossicles & mapped_face[np.clip(face, 0, len(mapped_face) - 1)]

        def iou(a, b):
            return float((a & b).sum() / max((a | b).sum(), 1))

        oss_gt, map_gt = render(case.R, case.t)
        hand = case.hand_mask.astype(bool)
        c_gt = case.R @ case.V.mean(0) + case.t
        print(f"{name}: recommended version covers {hand[map_gt].sum() / hand.sum():.3f} of the hand mask "
              f"with the mapped region, {hand[oss_gt].sum() / hand.sum():.3f} with the ossicles")
        for v in versions:
            if v["recommended"]:
                continue
            M = np.asarray(v[RIGID], dtype=np.float64)
            R, t = M[:3, :3], M[:3, 3]
            c = R @ case.V.mean(0) + t
            oss, mapped = render(R, t)
            print(f"  version {v['id']:>2} ({v['regime']}): rotation {rotation_angle_deg(R, case.R):5.1f} deg, "
                  f"centroid x {c[0] - c_gt[0]:+6.2f} y {c[1] - c_gt[1]:+6.2f} mm, "
                  f"depth {100 * (c[2] - c_gt[2]) / c_gt[2]:+5.1f} %; IoU ossicles {iou(oss, oss_gt):.3f}, "
                  f"mapped region {iou(mapped, map_gt):.3f}; hand mask covered {hand[mapped].sum() / hand.sum():.3f} "
                  f"(ossicles {hand[oss].sum() / hand.sum():.3f})")


if __name__ == "__main__":
    main()
