"""Fit the trust calibration on ``incusreg eval -o`` reports and store it in a model (issue 27).

    python -m incusreg.calibrate REPORT.json [REPORT.json ...] [--out trust.json] [--loo LOO.json]
        [--model IN.onnx --model-out OUT.onnx] [--max-risk 0.05]

Fits a logistic model of "the pose is right" (rotation <= 25 deg, |dx|, |dy| <= 2 mm, depth <= 10 %) on
the per-frame signals the Rust pipeline wrote (``incusreg.evaluation.calibrate``), with the threshold
chosen for at most ``--max-risk`` of the trusted poses wrong on the fit poses. ``--loo`` scores it leave
one case out (each case by a calibration fit on the others only). ``--model`` writes the calibration
into the model's metadata (``incusreg.trust``), which ``incusreg pose``/``eval`` and the Python
``Estimator`` then apply.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from incusreg.evaluation.calibrate import (
    FEATURES_DEFAULT,
    fit,
    leave_one_case_out,
    load_frames,
    single_feature_auroc,
    write_into_model,
)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m incusreg.calibrate", description=__doc__.split("\n\n")[0])
    ap.add_argument("reports", nargs="+", type=Path, help="incusreg eval -o JSON reports")
    ap.add_argument("--out", type=Path, help="write the calibration JSON here")
    ap.add_argument("--loo", type=Path, help="write the leave-one-case-out scores here (JSON)")
    ap.add_argument("--model", type=Path, help="a coordinate-map model to store the calibration in")
    ap.add_argument("--model-out", type=Path, help="where to write that model (default: in place)")
    ap.add_argument("--max-risk", type=float, default=0.05, help="largest share of trusted poses wrong")
    ap.add_argument("--features", default=",".join(FEATURES_DEFAULT), help="comma-separated feature names")
    a = ap.parse_args(argv)
    if not 0.0 < a.max_risk < 1.0:
        ap.error(f"--max-risk {a.max_risk}: expected a share between 0 and 1")
    names = [n for n in a.features.split(",") if n]
    try:
        frames = load_frames(a.reports)
    except (OSError, ValueError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        if a.loo:
            loo = leave_one_case_out(frames, names, a.max_risk)
            loo["single_feature_auroc"] = single_feature_auroc(frames, names)
            loo["reports"] = [str(p) for p in a.reports]
            a.loo.write_text(json.dumps(loo, indent=1))
            print(json.dumps(loo["pooled"]))
        cal = fit(frames, names, a.max_risk)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    cal["reports"] = [p.name for p in a.reports]
    if a.out:
        a.out.write_text(json.dumps(cal, indent=1))
    if a.model:
        write_into_model(a.model, a.model_out or a.model, cal)
    print(json.dumps({k: cal[k] for k in ("features", "threshold", "fit_cases")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
