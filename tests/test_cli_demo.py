"""`incusreg demo`: the whole pipeline on the built-in phantom frame (no outside data needed).

Thresholds come from the shipped phantom models (models/phantom_*.onnx, `python -m incusreg.phantom`, seed 0)
on the shipped demo frame (`python -m incusreg.demo_frame --out models/`, seed 4), measured with
`incusreg demo --out /tmp/demo/out` (locator → crop → UNet → PnP). The models of 2026-12-21 (3,775
coordinate-map and 1,262 locator steps, models/phantom_train_summary.json) give rotation 10.3°, centroid
x −0.02 mm, y +0.09 mm, depth +24.2 mm (+2.7 % of 884 mm), reprojection RMSE 5.0 px, the locator sure
(one blob, mean probability 0.98); the earlier 386-step models gave 20.1°, −0.30 / −0.30 mm, −9.2 %.
The lateral position is what a single view determines well, and is tested tightly. Margins: rotation
15°, lateral 0.3 mm, depth 5 %, RMSE 8 px.

The demo then runs the same frame with `--refine region` (the frame's colours along the mesh's contour
refine the network's pose, docs/pose_refinement.md): 0.10°, x +0.009 mm, y −0.001 mm, depth +0.32 %
(2026-12-21). Its margins are the demo's goals (docs/results.md, "The phantom demo"): 1°, 0.05 mm
lateral, 1 % depth.
"""

from __future__ import annotations

import json
import math

from conftest import REPO


def test_demo_runs_the_pipeline_on_the_builtin_phantom(run_cli, tmp_path):
    out = tmp_path / "demo"
    # cwd = the repository: the binary finds the ONNX Runtime in .venv and, when present, ../shared
    proc = run_cli("demo", "--out", out, cwd=REPO, timeout=120)
    assert proc.returncode == 0, proc.stderr + proc.stdout
    assert "panicked" not in proc.stderr
    assert (out / "overlay.png").stat().st_size > 10_000
    doc = json.loads((out / "pose.json").read_text())
    ph = doc["phantom"]
    assert ph["found"], ph
    # end-to-end: the locator's box, not the fallback to the true one
    assert ph["bbox_from"] == "locator", ph["bbox_from"]
    assert ph["seed"] == 4
    err = ph["errors"]
    assert err["rotation_deg"] < 15.0, err
    assert abs(err["dx_mm"]) < 0.3 and abs(err["dy_mm"]) < 0.3, err
    assert abs(err["dz_percent"]) < 5.0, err
    assert abs(err["translation_norm_mm"] - math.hypot(err["dx_mm"], err["dy_mm"], err["dz_mm"])) < 1e-9, err
    # The truth is written the way every pose is.
    assert set(ph["truth"]) == {"cam_R_m2c", "cam_t_m2c", "cam_T_obj"}
    assert ph["reprojection_rmse_px"] < 8.0, ph
    # The demo states the trust decision the pipeline made (its overlay obeys it).
    assert isinstance(ph["trusted"], bool)
    assert bool(ph["trust"]["reasons"]) != ph["trusted"], ph["trust"]  # untrusted: with reasons
    for line in ("map check: ok", "error vs truth: rotation", "timings:", "trusted: ", "overlay:"):
        assert line in proc.stdout, proc.stdout

    region = ph["refine_region"]
    assert region["found"] and region["bbox_from"] == "locator", region
    e = region["errors"]
    assert e["rotation_deg"] < 1.0, e
    assert abs(e["dx_mm"]) < 0.05 and abs(e["dy_mm"]) < 0.05, e
    assert abs(e["dz_percent"]) < 1.0, e
    assert region["region_term"]["rounds"] >= 1, region["region_term"]
    assert (out / "overlay_region.png").stat().st_size > 10_000
    assert "--refine region" in proc.stdout, proc.stdout


def test_demo_real_case_part_when_shared_data_is_present(run_cli, tmp_path, shared_data):
    out = tmp_path / "demo"
    proc = run_cli("demo", "--out", out, cwd=REPO, timeout=120)
    assert proc.returncode == 0, proc.stderr + proc.stdout
    real = json.loads((out / "pose.json").read_text())["real_case"]
    assert real is not None and real["case"] == "5997", real
    assert "TRAINING-SET" in proc.stdout
    if "error" not in real:
        assert (out / "overlay_5997.png").is_file()
        assert real["training_set"] is True
