"""Phantom default path (issue 29): where does the phantom network's (mu, nu) error sit, and does PnP on
the interior of its mask (eroded 1-3 px) help? ``python docs/probes/phantom_interior.py 2000 2010``
(render_demo seeds; prints one JSON line per view, then |median| and median of every figure). The crop,
normalisation and inversion replicate the pipeline's default path (its own pose is ``ref_rot``);
``etruth`` is PnP through the true (mu, nu) at the same pixels.
"""

import json
import sys
from pathlib import Path

import cv2
import numpy as np

import incusreg
from incusreg.data.crop import CropWindow, crop_image
from incusreg.demo.frame import render_demo
from incusreg.demo.phantom import K_DEMO

MODELS = Path(__file__).resolve().parents[2] / "models"
S = 64


def main(first: int, last: int) -> None:
    est = incusreg.Estimator(model=str(MODELS / "phantom_coordmap.onnx"), locator=str(MODELS / "phantom_locator.onnx"),
                             map=str(MODELS / "phantom_map.json"))
    amap = json.loads((MODELS / "phantom_map.json").read_text())
    V, F = incusreg.ossicles_phantom()
    V, F = np.asarray(V, float), np.asarray(F, np.int64)
    lat = np.array([np.nan if x is None else x for x in amap["latitude"]])
    lon = np.array([np.nan if x is None else x for x in amap["longitude"]])
    rows = []
    for seed in range(first, last):
        frame, R, t, _, bbox = render_demo(seed)
        ref = est.estimate(frame, V, F, K_DEMO, bbox=tuple(bbox))
        res = {"seed": seed}
        if ref.get("found"):
            e = incusreg.pose_errors(np.reshape(ref["cam_R_m2c"], (3, 3)), ref["cam_t_m2c"], R, t, V)
            res |= {"ref_rot": e["rotation_deg"], "ref_dz": e["dz_percent"]}
        win = CropWindow.from_bbox(tuple(bbox), 1.5)
        x = ((crop_image(frame, win, S) / 255.0 - 0.5) / 0.25).transpose(2, 0, 1)[None].astype(np.float32)
        vis, mu, nu = est.run_coordmap(x)[0][:3]
        truth = incusreg.render(V, F, win.camera(K_DEMO, S), R, t, (S, S),
                                attributes=np.stack([np.nan_to_num(lat, nan=-1), np.nan_to_num(lon, nan=-1)], 1))
        tmu, tnu = truth["attributes"][..., 0], truth["attributes"][..., 1]
        region = truth["mask"] & (tmu >= 0)
        mask = vis > 0.5
        dist = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 3)
        err = np.hypot(mu - tmu, nu - tnu)
        res["iou"] = float((mask & region).sum() / max(1, (mask | region).sum()))
        for d0, d1 in ((0, 1.5), (1.5, 3), (3, 99)):
            sel = mask & region & (dist > d0) & (dist <= d1)
            res[f"err_{d0}"] = float(np.median(err[sel])) if sel.any() else None
        for erode in (0, 1, 2, 3, "truth"):
            sel, m, n = (mask & region, tmu, tnu) if erode == "truth" else (mask & (dist > erode), mu, nu)
            j, i = np.nonzero(sel)
            P, ok = incusreg.map_to_points(V, F, lat, lon, amap["north"], amap["south"], m[sel], n[sel], 0.01)
            u, v = win.pixel_to_frame(i, j, S)
            try:
                p = incusreg.solve_pnp(P[ok], np.stack([u, v], 1)[ok], K_DEMO)
            except ValueError:
                res[f"rot_e{erode}"] = None
                continue
            e = incusreg.pose_errors(p["cam_R_m2c"], p["cam_t_m2c"], R, t, V)
            res |= {f"rot_e{erode}": e["rotation_deg"], f"dz_e{erode}": e["dz_percent"], f"n_e{erode}": int(ok.sum())}
        rows.append(res)
        print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in res.items()}), flush=True)
    for k in rows[0]:
        vals = [r[k] for r in rows if r.get(k) is not None]
        if k != "seed" and vals:
            print(k, "|median|", round(float(np.median(np.abs(vals))), 3), "median", round(float(np.median(vals)), 3))


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]))
