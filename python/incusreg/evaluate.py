"""Evaluation on held-out cases, and leave-one-case-out (LOO) over a set of cases.

    python -m incusreg.evaluate --model models/coordmap.onnx [--locator-model models/locator.onnx] --cases DIR [DIR...]
    python -m incusreg.evaluate --loo --cases DIR DIR DIR --out runs/loo --budget-min 8 [train options]

Per case: mask IoU and mean |Δμ|, |Δν| over the visible incus (the ground truth crop placed from the
hand-mask box: a perfect locator, isolating the coordinate-map network), and the pose from
``incusreg.solve_pnp`` (EPnP-RANSAC + LM) on the predicted correspondences: rotation error (°) and the
error of the ossicles' centroid in camera x / y / depth (mm). With a locator model the same is reported
for the full pipeline (crop placed from the locator's box).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from incusreg.atlas import CoordMap
from incusreg.crop import CropWindow
from incusreg.decode import MapDecoder
from incusreg.geometry import rotation_angle_deg


class OnnxModel:
    def __init__(self, path: Path):
        import onnxruntime as ort

        from incusreg.export import read_metadata

        self.path = Path(path)
        self.md = read_metadata(path)
        so = ort.SessionOptions()
        so.intra_op_num_threads = 2
        so.log_severity_level = 3  # not the amodal switch's "cannot constant-fold" warning
        self.sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        self.wh = tuple(int(x) for x in self.md["incusreg.input_size"].split(","))
        self.mean = np.array([float(x) for x in self.md["incusreg.normalize_mean"].split(",")], np.float32)
        self.std = np.array([float(x) for x in self.md["incusreg.normalize_std"].split(",")], np.float32)

    def __call__(self, imgs_u8: np.ndarray) -> np.ndarray:
        x = (imgs_u8.astype(np.float32) / 255 - self.mean) / self.std
        return self.sess.run(["output"], {"image": np.ascontiguousarray(x.transpose(0, 3, 1, 2))})[0]


def predict_tta(model, img_u8: np.ndarray, tta: bool) -> np.ndarray:
    """Output 3×S×S; with ``tta`` the mean over the 8 rotations/flips of the crop, each mapped back.
    (μ, ν) are coordinates on the bone, unchanged by rotating or mirroring the image (training uses
    the same flips), so the back-mapped predictions can be averaged."""
    if not tta:
        return model(img_u8[None])[0]
    variants = []
    for k in range(4):
        for flip in (False, True):
            im = np.rot90(img_u8, k, axes=(0, 1))
            if flip:
                im = im[:, ::-1]
            variants.append((k, flip, np.ascontiguousarray(im)))
    out = model(np.stack([v[2] for v in variants]))
    acc = np.zeros_like(out[0])
    for (k, flip, _), o in zip(variants, out):
        if flip:
            o = o[:, :, ::-1]
        acc += np.rot90(o, -k, axes=(1, 2))
    return acc / len(variants)


def pose_from_prediction(pred, win: CropWindow, K, V, dec: MapDecoder, thr: float = 0.5):
    import incusreg

    S = pred.shape[-1]
    m = pred[0] > thr
    if m.sum() < 6:
        return None, int(m.sum())
    j, i = np.nonzero(m)
    P, ok = dec.points(V, pred[1][m], pred[2][m])
    u, v = win.pixel_to_frame(i, j, S)
    img_pts = np.stack([u, v], axis=1)[ok]
    if ok.sum() < 6:
        return None, int(ok.sum())
    try:
        res = incusreg.solve_pnp(P[ok], img_pts, K, ransac=True, threshold_px=4.0 * win.s / S)  # 4 crop pixels: the map error is several pixels
    except ValueError:
        return None, int(ok.sum())
    return res, int(ok.sum())


def pose_errors(R, t, Rg, tg, V):
    c = V.mean(axis=0)
    d = (R @ c + t) - (Rg @ c + tg)
    return {"rot_deg": rotation_angle_deg(R, Rg), "dx_mm": float(d[0]), "dy_mm": float(d[1]), "dz_mm": float(d[2])}


def evaluate_case(model: OnnxModel, pc, cmap: CoordMap, tta: bool = False, locator=None) -> dict:
    from incusreg.synthesis import real_eval_crop

    case = pc.case
    S = model.wh[0]
    crop_scale = float(model.md.get("incusreg.crop_scale", "1.5"))
    mode = "paper" if not np.isfinite(crop_scale) else "zoom"
    img, mask, mu, nu, win = real_eval_crop(pc, cmap, S, crop_scale if mode == "zoom" else 1.5, mode)
    pred = predict_tta(model, img, tta)
    dec = MapDecoder(cmap.lat, cmap.lon, cmap.F, cmap.north, cmap.south)
    r = {"case": case.name, "tta": tta, "visible_px_crop": int(mask.sum())}
    r.update(map_metrics(pred, mask, mu, nu))
    res, n = pose_from_prediction(pred, win, case.K, case.V, dec)
    r["correspondences"] = n
    if res is not None:
        r.update(pose_errors(np.asarray(res["R"]), np.asarray(res["t"]), case.R, case.t, case.V))
        r["inliers"] = int(res["inlier_count"])
    # the same PnP on the true (μ, ν): what perfect map regression would give through this pipeline
    gt = np.stack([mask.astype(np.float32), mu, nu])
    res_gt, _ = pose_from_prediction(gt, win, case.K, case.V, dec)
    if res_gt is not None:
        r["oracle_rot_deg"] = pose_errors(np.asarray(res_gt["R"]), np.asarray(res_gt["t"]), case.R, case.t, case.V)["rot_deg"]
    if locator is not None:
        r.update(evaluate_locator(locator, model, pc, cmap, dec, tta))
    return r


def map_metrics(pred, mask, mu, nu) -> dict:
    pm = pred[0] > 0.5
    inter = (pm & mask).sum()
    union = (pm | mask).sum()
    out = {"iou": float(inter / union) if union else float("nan")}
    if mask.any():
        out["dmu"] = float(np.abs(pred[1][mask] - mu[mask]).mean())
        out["dnu"] = float(np.abs(pred[2][mask] - nu[mask]).mean())
    return out


def evaluate_locator(locator: OnnxModel, model: OnnxModel, pc, cmap, dec, tta) -> dict:
    from incusreg.crop import crop_image
    from incusreg.locator import downscale, locator_box, score_locator

    case = pc.case
    prob = locator(downscale(case.frame, locator.wh)[None])[0, 0]
    # the locator's own scores (mask IoU, centre error) and the crop where the Rust pipeline puts it
    s = score_locator(prob, pc)
    out = {"locator_iou": s["iou"], "locator_found": s["found"]}
    bb_full = locator_box(prob, case.frame.shape)
    if bb_full is None:
        return out
    out["locator_centre_err_px"] = s["centre_err_px"]
    S = model.wh[0]
    win = CropWindow.from_bbox(bb_full, float(model.md.get("incusreg.crop_scale", "1.5")))
    img = (crop_image(case.frame, win, S) + 0.5).clip(0, 255).astype(np.uint8)
    pred = predict_tta(model, img, tta)
    res, n = pose_from_prediction(pred, win, case.K, case.V, dec)
    if res is not None:
        e = pose_errors(np.asarray(res["R"]), np.asarray(res["t"]), case.R, case.t, case.V)
        out.update({f"pipeline_{k}": v for k, v in e.items()})
    return out


def evaluate_models(coordmap_path: Path, case_dirs, locator_path: Path | None = None, tta_both: bool = True, map_path: Path | None = None):
    from incusreg.train import load_inputs
    from incusreg.synthesis import prepare_case

    model = OnnxModel(coordmap_path)
    loc = OnnxModel(locator_path) if locator_path and Path(locator_path).is_file() else None
    atlas = map_path or coordmap_path.parent / (coordmap_path.name.replace("coordmap.onnx", "atlas_map.json"))
    cmap, cases = load_inputs(case_dirs, atlas if atlas.is_file() else None)
    if model.md.get("incusreg.coordmap_id") != cmap.id:
        raise ValueError(f"{coordmap_path}: coordmap_id {model.md.get('incusreg.coordmap_id')} does not match the map {cmap.id}")
    rows = []
    for c in cases:
        pc = prepare_case(c, cmap)
        for tta in ((False, True) if tta_both else (False,)):
            rows.append(evaluate_case(model, pc, cmap, tta=tta, locator=loc if not tta else None))
    return rows


def fmt_row(r: dict) -> str:
    keys = ["iou", "dmu", "dnu", "rot_deg", "dx_mm", "dy_mm", "dz_mm", "oracle_rot_deg", "correspondences"]
    parts = [f"{r['case']}{' tta' if r.get('tta') else ''}:"]
    for k in keys:
        if k in r:
            v = r[k]
            parts.append(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}")
    for k in ("locator_iou", "locator_centre_err_px", "pipeline_rot_deg", "pipeline_dx_mm", "pipeline_dy_mm"):
        if k in r:
            parts.append(f"{k}={r[k]:.3f}")
    return " ".join(parts)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m incusreg.evaluate", description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", type=Path, required=True)
    ap.add_argument("--model", type=Path, help="coordmap ONNX model to evaluate")
    ap.add_argument("--locator-model", type=Path, default=None, help="locator ONNX model (full-pipeline numbers)")
    ap.add_argument("--loo", action="store_true", help="leave-one-case-out: train on the others, test on each")
    ap.add_argument("--out", type=Path, default=Path("runs/loo"))
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    a, rest = ap.parse_known_args(argv)
    rows = []
    if a.loo:
        from incusreg import train

        for held in a.cases:
            others = [c for c in a.cases if c != held]
            fold = a.out / f"holdout_{held.name}"
            targs = train.parse_args(["--cases", *map(str, others), "--out", str(fold), *rest])
            train.run(targs)
            loc = fold / "locator.onnx"
            for r in evaluate_models(fold / "coordmap.onnx", [held], loc if loc.is_file() else None):
                r["fold"] = f"train {'+'.join(o.name for o in others)} / test {held.name}"
                rows.append(r)
                print(fmt_row(r), flush=True)
    else:
        if a.model is None:
            ap.error("--model is required without --loo")
        for r in evaluate_models(a.model, a.cases, a.locator_model):
            rows.append(r)
            print(fmt_row(r), flush=True)
    if a.json or a.loo:
        path = a.json or a.out / "loo_results.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(rows, indent=1))
        print(f"results: {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
