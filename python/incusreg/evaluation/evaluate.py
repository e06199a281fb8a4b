"""Evaluation of trained models on cases with ground truth.

Per case, in the contract's crop of the visible incus's box (a perfect locator, isolating the
coordinate-map network): the network's mask IoU and mean |Δμ|, |Δν| over the visible incus (through
ONNX Runtime here), and the pose of the Rust pipeline from that box (``incusreg.Estimator``, what
``incusreg pose --bbox`` gives), without and with test-time augmentation. With a locator model: the
locator's mask IoU, the box the Rust pipeline crops from its blobs, and the pose of the whole
pipeline from the frame alone (``incusreg pose`` without a hint).

Poses come only from the Rust pipeline, at its defaults; what else limits them (the pose from the
true (μ, ν), exact re-views, the refinement, the network's figures with TTA) is ``incusreg eval``'s.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from incusreg._incusreg import Estimator
from incusreg.data.cases import load_inputs
from incusreg.data.crop import bbox_of_mask, downscale
from incusreg.evaluation.metrics import map_metrics, pose_figures, score_locator
from incusreg.export.reader import OnnxModel
from incusreg.synthesis.ground_truth import PreparedCase, prepare_case, real_eval_crop


def evaluate_case(model: OnnxModel, pc: PreparedCase, cmap, estimator: Estimator | None, tta: bool = False,
                  locator: OnnxModel | None = None) -> dict:
    """One row: the network's figures (without TTA), the pose from the visible incus's box by
    ``estimator`` (built with ``tta``; None: the Rust pipeline cannot run this model), and with
    ``locator`` the locator's figures and the whole pipeline's pose (by ``estimator``, which then
    needs the locator)."""
    case = pc.case
    S = model.wh[0]
    crop_scale = float(model.md["incusreg.crop_scale"])
    mode = "zoom" if np.isfinite(crop_scale) else "paper"
    img, mask, mu, nu, _ = real_eval_crop(pc, cmap, S, crop_scale, mode)
    r = {"case": case.name, "tta": tta, "visible_px_crop": int(mask.sum())}
    if not tta:
        r.update(map_metrics(model(img[None])[0], mask, mu, nu))
    if estimator is None:
        r["reason"] = "no pose: the Rust pipeline needs a zoom-mode model (incusreg.crop_scale is NaN)"
        return r
    # the box real_eval_crop placed the crop at (in zoom mode: the same crop)
    result = estimator.estimate(case.frame, case.V, case.F, case.K, bbox=bbox_of_mask(pc.gt_visible))
    r.update(pose_figures(result, case))
    if locator is not None:
        r.update(evaluate_locator(locator, estimator, pc))
    return r


def evaluate_locator(locator: OnnxModel, estimator: Estimator, pc: PreparedCase) -> dict:
    """The locator's mask IoU, whether the Rust pipeline found a blob to crop, the distance of that
    crop's box centre from the visible incus's, and the pose of the pipeline from the frame alone
    (``pipeline_*``)."""
    case = pc.case
    prob = locator(downscale(case.frame, locator.wh)[None])[0, 0]
    result = estimator.estimate(case.frame, case.V, case.F, case.K)
    s = score_locator(prob, result["bbox"], pc)
    out = {"locator_iou": s["iou"], "locator_found": s["found"]}
    if not s["found"]:
        return out
    out["locator_centre_err_px"] = s["centre_err_px"]
    out.update({f"pipeline_{k}": v for k, v in pose_figures(result, case).items()})
    return out


def score_locator_model(path: Path, prepared: list[PreparedCase]) -> list[dict]:
    """The locator ``path`` on each case through ONNX Runtime, the way inference sees it: its scores
    (``score_locator``) with the box of its most confident blob as the Rust pipeline finds it (the
    built-in coordinate-map network and map, one candidate) and that blob's mean probability."""
    model = OnnxModel(path)
    estimator = Estimator(locator=str(path), locate_candidates=1)
    rows = []
    for pc in prepared:
        case = pc.case
        prob = model(downscale(case.frame, model.wh)[None])[0, 0]
        result = estimator.estimate(case.frame, case.V, case.F, case.K)
        row = score_locator(prob, result["bbox"], pc)
        row["mean_probability"] = (result.get("locator") or {}).get("mean_probability")
        rows.append(row)
    return rows


def evaluate_models(coordmap_path: Path, case_dirs, locator_path: Path | None = None, tta_both: bool = True,
                    map_path: Path | None = None) -> list[dict]:
    """Rows of ``evaluate_case`` per case (without, and with ``tta_both`` also with, TTA). The map is
    ``map_path``, else the model's ATLAS_MAP.json beside it (``coordmap.onnx`` → ``atlas_map.json``),
    else the project's atlas map."""
    coordmap_path = Path(coordmap_path)
    model = OnnxModel(coordmap_path)
    loc = OnnxModel(locator_path) if locator_path and Path(locator_path).is_file() else None
    atlas = Path(map_path) if map_path else coordmap_path.parent / coordmap_path.name.replace("coordmap.onnx",
                                                                                              "atlas_map.json")
    cmap, cases = load_inputs(case_dirs, atlas if atlas.is_file() else None)
    if model.md.get("incusreg.coordmap_id") != cmap.id:
        raise ValueError(f"{coordmap_path}: coordmap_id {model.md.get('incusreg.coordmap_id')} does not match the map "
                         f"{cmap.id}")
    with tempfile.TemporaryDirectory() as tmp:
        if not atlas.is_file():
            atlas = Path(tmp) / "atlas_map.json"
            cmap.to_json(atlas)
        estimators: dict[bool, Estimator | None] = {False: None, True: None}
        if np.isfinite(float(model.md["incusreg.crop_scale"])):
            for tta in (False, True):
                estimators[tta] = Estimator(model=str(coordmap_path), map=str(atlas), tta=tta,
                                            locator=str(locator_path) if loc is not None and not tta else None)
        rows = []
        for c in cases:
            pc = prepare_case(c, cmap)
            for tta in ((False, True) if tta_both else (False,)):
                rows.append(evaluate_case(model, pc, cmap, estimators[tta], tta=tta,
                                          locator=loc if not tta and estimators[tta] is not None else None))
    return rows
