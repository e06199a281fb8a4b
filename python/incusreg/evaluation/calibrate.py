"""The trust calibration (issue 27): a logistic model of "the pose is right" on the signals the Rust
pipeline writes for every frame (``trust.signals.features`` of the ``incusreg eval -o`` report),
fit with scikit-learn's ``LogisticRegression`` on standardised features, and stored in the
coordinate-map model's metadata under ``incusreg.trust`` (docs/model_contract.md), which the Rust
side applies (``crates/infer/src/trust``). Python never decides trust itself.

"Right" is the issue's: rotation ≤ 25°, |dx|, |dy| ≤ 2 mm at the ossicles' centroid, depth ≤ 10 %
(the report's ``pose_errors``). A feature missing on a frame (the score margin without refinement)
is imputed at its training mean, as the Rust side does (zᵢ = 0).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

TRUST_KEY = "incusreg.trust"
# The Rust side's features (crates/infer/src/trust/signals.rs, FEATURES).
FEATURES_DEFAULT = ["mask_iou", "abs_log_size_ratio", "inlier_ratio", "rmse_px", "log_std_rot_deg",
                    "log_std_centroid_mm", "margin", "locator_mean_probability", "locator_unsure",
                    "prior_sigmas", "log_visible_pixels"]
RIGHT_ROTATION_DEG = 25.0
RIGHT_SHIFT_MM = 2.0
RIGHT_DEPTH_PERCENT = 10.0


@dataclass
class Frame:
    case: str
    frame: str
    source: str
    found: bool
    right: bool
    trusted_physically: bool
    features: dict[str, float | None]
    p_right: float | None


def is_right(errors: dict | None) -> bool:
    """The issue's "right" from a report frame's ``pose_errors``."""
    if not errors:
        return False
    vals = [errors.get(k) for k in ("rotation_deg", "dx_mm", "dy_mm", "dz_percent")]
    if any(v is None for v in vals):
        return False
    rot, dx, dy, dz = vals
    return rot <= RIGHT_ROTATION_DEG and abs(dx) <= RIGHT_SHIFT_MM and abs(dy) <= RIGHT_SHIFT_MM \
        and abs(dz) <= RIGHT_DEPTH_PERCENT


def physical_ok(trust: dict) -> bool:
    """Whether the Rust side's physical checks passed: its reasons other than the calibration's."""
    calibration_reasons = ("the calibrated probability", "the model carries no trust calibration",
                           "the locator was unsure")
    return not any(not r.startswith(calibration_reasons) for r in trust.get("reasons", []))


def load_frames(paths: list[Path]) -> list[Frame]:
    """Every frame of ``incusreg eval -o`` reports (frames without a pose included), once: a frame
    two reports share (the real frame of runs with other re-view seeds) counts once."""
    out, seen = [], set()
    for p in paths:
        report = json.loads(Path(p).read_text())
        for f in report["frames"]:
            trust = f.get("trust")
            if trust is None:
                raise ValueError(f"{p}: frame {f.get('case')} {f.get('frame')} has no trust entry "
                                 "(a report of an incusreg without the trust decision)")
            signals = trust.get("signals") or {}
            key = (str(f["case"]), str(f["frame"]), json.dumps(f.get("cam_T_obj")), json.dumps(signals.get("features")))
            if key in seen:
                continue
            seen.add(key)
            out.append(Frame(case=str(f["case"]), frame=str(f["frame"]), source=str(p),
                             found=bool(f["found"]), right=bool(f["found"]) and is_right(f.get("pose_errors")),
                             trusted_physically=bool(f["found"]) and physical_ok(trust),
                             features=signals.get("features") or {}, p_right=trust.get("p_right")))
    return out


def design(frames: list[Frame], names: list[str], mean: np.ndarray | None = None):
    """The feature matrix (NaN where missing), imputed at ``mean`` (the column means when None)."""
    x = np.array([[np.nan if f.features.get(n) is None else float(f.features[n]) for n in names]
                  for f in frames], dtype=float).reshape(len(frames), len(names))
    if mean is None:
        mean = np.array([np.nanmean(c) if np.isfinite(c).any() else 0.0 for c in x.T])
    x = np.where(np.isfinite(x), x, mean)
    return x, mean


def fit(frames: list[Frame], names: list[str], max_risk: float = 0.05, c: float = 1.0) -> dict:
    """Fit the calibration on frames with a pose; the threshold is the lowest P at which the
    trusted poses (P ≥ threshold and the physical checks passed) are at most ``max_risk`` wrong."""
    from sklearn.linear_model import LogisticRegression

    posed = [f for f in frames if f.found]
    if len({f.right for f in posed}) < 2:
        raise ValueError("the calibration needs right and wrong poses among the frames")
    # Features that never vary (or are never measured) carry nothing; leave them out.
    x_all, _ = design(posed, names)
    keep = [n for n, col in zip(names, x_all.T) if np.nanstd(col) > 1e-9]
    x, mean = design(posed, keep)
    scale = x.std(axis=0)
    z = (x - mean) / scale
    y = np.array([f.right for f in posed], dtype=int)
    model = LogisticRegression(C=c, max_iter=1000).fit(z, y)
    cal = {
        "features": keep,
        "mean": mean.tolist(),
        "scale": scale.tolist(),
        "coef": model.coef_[0].tolist(),
        "intercept": float(model.intercept_[0]),
        "threshold": 1.0,
        "fit_cases": sorted({f.case for f in posed}),
        "note": "",
    }
    p = predict(cal, posed)
    cal["threshold"] = choose_threshold(p, y.astype(bool), np.array([f.trusted_physically for f in posed]), max_risk)
    cal["note"] = (f"logistic regression (scikit-learn, C={c}) on {len(posed)} poses of cases "
                   f"{', '.join(cal['fit_cases'])} ({int(y.sum())} right: rotation <= 25 deg, |dx|, |dy| <= 2 mm, "
                   f"depth <= 10 %); threshold: the lowest P with <= {100 * max_risk:.0f} % of the trusted poses "
                   f"wrong, at least {int(np.ceil(1 / max_risk))} trusted, on these fit poses (1: none qualifies)")
    return cal


def predict(cal: dict, frames: list[Frame]) -> np.ndarray:
    """P(right) of each frame by ``cal`` — the same formula as the Rust side, for scoring folds;
    the pipeline's own P (``trust.p_right``) comes from Rust."""
    x, _ = design(frames, cal["features"], np.array(cal["mean"]))
    z = (x - np.array(cal["mean"])) / np.array(cal["scale"])
    return 1.0 / (1.0 + np.exp(-(cal["intercept"] + z @ np.array(cal["coef"]))))


def choose_threshold(p: np.ndarray, right: np.ndarray, physical: np.ndarray, max_risk: float) -> float:
    """The lowest threshold whose trusted set (P ≥ t, physical checks passed) is at most
    ``max_risk`` wrong and holds at least 1 / ``max_risk`` poses (fewer cannot show a risk that
    small: one right pose alone is "0 % wrong"); 1.0, which trusts no pose (``passes``), when none is.
    A qualifying set of poses whose P all round to 1 is kept by the largest threshold below 1."""
    need = int(np.ceil(1.0 / max_risk))
    for t in np.unique(p):
        trusted = (p >= t) & physical
        if trusted.sum() >= need and (~right[trusted]).mean() <= max_risk:
            return float(min(t, np.nextafter(1.0, 0.0)))
    return 1.0


def auroc_wrong(p: np.ndarray, right: np.ndarray) -> float | None:
    """AUROC of 1 − P for "wrong" (None unless both classes occur)."""
    from sklearn.metrics import roc_auc_score

    if len(set(right.tolist())) < 2:
        return None
    return float(roc_auc_score(~right, 1.0 - p))


def passes(p: np.ndarray, threshold) -> np.ndarray:
    """P at or above the threshold, as the Rust decision reads it: a threshold of 1 (no threshold met the
    risk rule) passes nothing, even a P that rounds to 1."""
    threshold = np.asarray(threshold)
    return (p >= threshold) & (threshold < 1.0)


def operating_point(p: np.ndarray, right: np.ndarray, physical: np.ndarray, threshold: float) -> dict:
    """At ``threshold``: share of poses trusted, share of trusted that are wrong, share of right trusted."""
    trusted = passes(p, threshold) & physical
    n_right = int(right.sum())
    return {
        "poses": int(len(p)),
        "right": n_right,
        "trusted": int(trusted.sum()),
        "coverage": float(trusted.mean()) if len(p) else None,
        "risk": float((~right[trusted]).mean()) if trusted.any() else None,
        "right_trusted": float(trusted[right].mean()) if n_right else None,
    }


def leave_one_case_out(frames: list[Frame], names: list[str], max_risk: float = 0.05) -> dict:
    """Per case: the calibration fit on the other cases' frames scores this case's. Frames without
    a pose count as untrusted wrong poses in the operating point (they are never shown)."""
    cases = sorted({f.case for f in frames})
    per_case, pooled_p, pooled_right, pooled_phys = {}, [], [], []
    for c in cases:
        train = [f for f in frames if f.case != c]
        test = [f for f in frames if f.case == c]
        posed = [f for f in test if f.found]
        try:
            cal = fit(train, names, max_risk)
            p = predict(cal, posed) if posed else np.zeros(0)
        except ValueError:
            # The other cases hold no right pose (or no wrong one): nothing to fit, nothing trusted.
            cal = {"fit_cases": sorted({f.case for f in train}), "threshold": 1.0, "features": [], "coef": []}
            p = np.zeros(len(posed))
        # Not-found frames: never trusted (P = 0 for the curve), wrong.
        p_all = np.concatenate([p, np.zeros(len(test) - len(posed))])
        right = np.array([f.right for f in posed] + [False] * (len(test) - len(posed)))
        phys = np.array([f.trusted_physically for f in posed] + [False] * (len(test) - len(posed)))
        per_case[c] = {"fit_cases": cal["fit_cases"], "threshold": cal["threshold"],
                       "auroc_wrong": auroc_wrong(p_all, right),
                       **operating_point(p_all, right, phys, cal["threshold"]),
                       "coef": dict(zip(cal["features"], cal["coef"]))}
        pooled_p.append(p_all)
        pooled_right.append(right)
        pooled_phys.append(phys)
        per_case[c]["_p"] = p_all
    p = np.concatenate(pooled_p)
    right = np.concatenate(pooled_right)
    phys = np.concatenate(pooled_phys)
    thresholds = np.concatenate([np.full(len(v["_p"]), v["threshold"]) for v in per_case.values()])
    trusted = passes(p, thresholds) & phys
    for v in per_case.values():
        del v["_p"]
    pooled = {"auroc_wrong": auroc_wrong(p, right), "poses": int(len(p)), "right": int(right.sum()),
              "trusted": int(trusted.sum()),
              "risk": float((~right[trusted]).mean()) if trusted.any() else None,
              "right_trusted": float(trusted[right].mean()) if right.any() else None,
              "physical_rejects_right": int((right & ~phys).sum())}
    return {"per_case": per_case, "pooled": pooled}


def single_feature_auroc(frames: list[Frame], names: list[str]) -> dict[str, float | None]:
    """AUROC for "wrong" of each feature alone (its better sign), over the frames with a pose:
    which signal carries the separation."""
    from sklearn.metrics import roc_auc_score

    posed = [f for f in frames if f.found]
    right = np.array([f.right for f in posed])
    out = {}
    for n in names:
        vals = [f.features.get(n) for f in posed]
        ok = np.array([v is not None for v in vals])
        if ok.sum() < 2 or len(set(right[ok].tolist())) < 2:
            out[n] = None
            continue
        a = roc_auc_score(~right[ok], np.array([v for v in vals if v is not None], dtype=float))
        out[n] = float(max(a, 1 - a))
    return out


def write_into_model(model_in: Path, model_out: Path, cal: dict) -> None:
    """Store ``cal`` in a model's metadata under ``incusreg.trust`` (replacing one there)."""
    import onnx

    m = onnx.load(str(model_in))
    kept = [(p.key, p.value) for p in m.metadata_props if p.key != TRUST_KEY]
    del m.metadata_props[:]
    for k, v in kept + [(TRUST_KEY, json.dumps(cal))]:
        q = m.metadata_props.add()
        q.key, q.value = k, v
    onnx.save(m, str(model_out))
