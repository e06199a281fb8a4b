"""Figures of one case: the coordinate-map network's output against the truth in the same crop, the
locator's probability map and box against the visible incus, and a pose of the Rust pipeline
(``incusreg.Estimator.estimate``'s result) against the ground-truth pose."""

from __future__ import annotations

import numpy as np

from incusreg._incusreg import pose_errors
from incusreg.data.crop import bbox_of_mask, downscale
from incusreg.synthesis.ground_truth import PreparedCase
from incusreg.synthesis.locator import LABEL_THRESHOLD

# A pixel is the (visible) incus above this probability, in the coordinate-map network's visibility
# and in the locator's map (Rust: EstimatorOptions::default().mask_threshold).
VISIBLE_THRESHOLD = 0.5


def map_metrics(pred: np.ndarray, mask: np.ndarray, mu: np.ndarray, nu: np.ndarray) -> dict:
    """Mask IoU of the network's visibility (``pred[0]``) against the visible incus ``mask``, and the
    mean |Δμ|, |Δν| of ``pred[1:3]`` over the visible incus (a crop with none has no |Δμ|, |Δν|)."""
    pm = pred[0] > VISIBLE_THRESHOLD
    inter = (pm & mask).sum()
    union = (pm | mask).sum()
    out = {"iou": float(inter / union) if union else float("nan")}
    if mask.any():
        out["dmu"] = float(np.abs(pred[1][mask] - mu[mask]).mean())
        out["dnu"] = float(np.abs(pred[2][mask] - nu[mask]).mean())
    return out


def score_locator(prob: np.ndarray, box, pc: PreparedCase) -> dict:
    """Scores of the locator on one case: the mask IoU of its W×H probability map against the visible
    incus on that grid (area-averaged, above ``LABEL_THRESHOLD``, as the locator is trained), and of
    ``box`` — (x, y, w, h) in frame pixels where the Rust pipeline places the crop from the locator's
    blobs, None when it found none — the distance of its centre from the centre of the visible incus's
    box and whether it lies inside the hand mask's box."""
    case = pc.case
    H, W = prob.shape
    gt_small = downscale(pc.gt_visible.astype(np.float32), (W, H)) > LABEL_THRESHOLD
    pm = prob > VISIBLE_THRESHOLD
    out = {"case": case.name, "iou": float((pm & gt_small).sum() / max((pm | gt_small).sum(), 1)),
           "pred_px": int(pm.sum()), "gt_px": int(gt_small.sum())}
    if box is None:
        out.update(found=False, centre_err_px=None, centre_in_hand_box=False)
        return out
    cx, cy = box[0] + box[2] / 2, box[1] + box[3] / 2
    gx, gy, gw, gh = bbox_of_mask(pc.gt_visible)
    hx, hy, hw, hh = bbox_of_mask(case.hand_mask)
    out.update(found=True, box_full=[round(float(v), 1) for v in box],
               centre_err_px=float(np.hypot(cx - gx - gw / 2, cy - gy - gh / 2)),
               centre_in_hand_box=bool(hx <= cx <= hx + hw and hy <= cy <= hy + hh))
    return out


def pose_figures(result: dict, case) -> dict:
    """A pose of the Rust pipeline against the case's truth: rotation error (°) and the error of the
    ossicles' centroid in camera x / y / depth (mm, signed), with the pose's own quality figures
    (inliers, reprojection RMSE, rotation standard deviation); without a pose, why."""
    out = {"found": bool(result["found"]), "correspondences": int(result["correspondences"])}
    if not result["found"]:
        out["reason"] = result["reason"]
        return out
    R = np.asarray(result["cam_R_m2c"], dtype=np.float64).reshape(3, 3)
    t = np.asarray(result["cam_t_m2c"], dtype=np.float64)
    e = pose_errors(R, t, case.R, case.t, points=case.V)
    d = np.asarray(e["translation_mm"], dtype=np.float64)
    out.update(rot_deg=float(e["rotation_deg"]), dx_mm=float(d[0]), dy_mm=float(d[1]), dz_mm=float(d[2]),
               inliers=int(result["inliers"]), reprojection_rmse_px=float(result["reprojection_rmse_px"]),
               std_rot_deg=float(result["std_rot_deg"]))
    return out
