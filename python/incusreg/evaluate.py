"""Evaluate a coordinate-map model (and a locator) on cases with ground truth.

    python -m incusreg.evaluate --model models/coordmap.onnx [--locator-model models/locator.onnx] \\
        --cases DIR [DIR...] [--json OUT.json]

Per case (``incusreg.evaluation.evaluate``): the network's mask IoU and |Δμ|, |Δν| in the crop of the
visible incus's box, the Rust pipeline's pose from that box without and with TTA (rotation error,
centroid error x / y / depth), and with a locator its mask IoU, box centre error and the whole
pipeline's pose. Leave one case out: ``python -m incusreg.crossval``; exact re-views, the refinement
and the oracle figures: ``incusreg eval``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from incusreg._cli import DefaultsHelpFormatter
from incusreg.data.cases import CaseError
from incusreg.evaluation.evaluate import evaluate_models

KEYS = ["iou", "dmu", "dnu", "rot_deg", "dx_mm", "dy_mm", "dz_mm", "correspondences", "inliers"]
LOCATOR_KEYS = ["locator_iou", "locator_centre_err_px", "pipeline_rot_deg", "pipeline_dx_mm", "pipeline_dy_mm"]


def fmt_row(r: dict) -> str:
    parts = [f"{r['case']}{' tta' if r.get('tta') else ''}:"]
    for k in KEYS + LOCATOR_KEYS:
        if r.get(k) is not None:
            v = r[k]
            parts.append(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}")
    if "reason" in r:
        parts.append(f"({r['reason']})")
    return " ".join(parts)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m incusreg.evaluate", description=__doc__.splitlines()[0],
                                 formatter_class=DefaultsHelpFormatter)
    ap.add_argument("--cases", nargs="+", type=Path, required=True)
    ap.add_argument("--model", type=Path, required=True, help="coordmap ONNX model to evaluate")
    ap.add_argument("--locator-model", type=Path, default=None, help="locator ONNX model (full-pipeline numbers)")
    ap.add_argument("--map", type=Path, default=None,
                    help="the model's atlas map JSON (default: atlas_map.json beside it, else the atlas map)")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    a = ap.parse_args(argv)
    for p in (a.model, a.locator_model):
        if p is not None and not p.is_file():
            print(f"incusreg.evaluate: error: {p}: no such model", file=sys.stderr)
            return 2
    try:
        rows = evaluate_models(a.model, a.cases, a.locator_model, map_path=a.map)
    except (CaseError, ValueError) as e:
        print(f"incusreg.evaluate: error: {e}", file=sys.stderr)
        return 2
    for r in rows:
        print(fmt_row(r), flush=True)
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(rows, indent=1, allow_nan=False))
        print(f"results: {a.json}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
