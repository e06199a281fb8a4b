"""`python -m incusreg.evaluate` and the locator's scores: the networks' figures computed in Python, every
pose and every locator box the Rust pipeline's (the same as `incusreg pose` gives)."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from incusreg.data.camera import microscope_K
from incusreg.data.cases import load_inputs
from incusreg.data.crop import bbox_of_mask
from incusreg.evaluation.metrics import score_locator
from incusreg.synthesis.locator import LABEL_THRESHOLD

from conftest import REPO, assert_one_line_error, fake_locator_case

MODELS = REPO / "models"


@pytest.fixture(scope="module")
def shipped():
    for f in ("coordmap.onnx", "locator.onnx", "atlas_map.json"):
        if not (MODELS / f).is_file():
            pytest.skip(f"models/{f} is not present")
    pytest.importorskip("onnxruntime")
    return MODELS


@pytest.fixture(scope="module")
def case_5997(shared_data, shipped):
    from incusreg.synthesis.ground_truth import prepare_case

    cmap, (case,) = load_inputs([shared_data / "cases" / "5997"], shipped / "atlas_map.json")
    return prepare_case(case, cmap)


def pose_cli(run_cli, pc, *args):
    c = pc.case
    proc = run_cli("pose", c.path / "frame.png", "--mesh", c.path / "ossicles.obj", "--model", MODELS / "coordmap.onnx",
                   "--map", MODELS / "atlas_map.json", *args)
    assert proc.returncode == 0, proc.stderr
    (entry,) = json.loads(proc.stdout)["frames"]
    return entry


def test_locator_scores_of_a_box_on_the_incus_none_and_one_far_away():
    pc = fake_locator_case()
    W, H = 256, 144
    gt = cv2.resize(pc.gt_visible.astype(np.float32), (W, H), interpolation=cv2.INTER_AREA)
    prob = (gt > LABEL_THRESHOLD).astype(np.float32)
    s = score_locator(prob, bbox_of_mask(pc.gt_visible), pc)
    assert s["found"] and s["centre_in_hand_box"] and s["centre_err_px"] < 1e-9
    assert s["iou"] > 0.99 and s["pred_px"] == s["gt_px"]
    prob[100:130, 20:50] = 0.6  # a lukewarm blob elsewhere only lowers the mask's IoU
    assert score_locator(prob, bbox_of_mask(pc.gt_visible), pc)["iou"] < 0.5
    e = score_locator(np.zeros((H, W), np.float32), None, pc)
    assert not e["found"] and e["iou"] == 0.0 and e["centre_err_px"] is None
    f = score_locator(prob, (1500.0, 800.0, 75.0, 75.0), pc)
    assert f["found"] and not f["centre_in_hand_box"] and f["centre_err_px"] > 500


def test_the_evaluation_pose_is_incusreg_pose_from_the_same_box(case_5997, shipped, run_cli):
    """The hand-box pose of the evaluation is `incusreg pose --bbox` at the visible incus's box: one
    pipeline. On 5997 (a training case of the shipped models) the network's figures are those of a
    network that sees the incus."""
    from incusreg.evaluation.evaluate import evaluate_models

    pc = case_5997
    assert np.array_equal(pc.case.K, microscope_K())  # so `incusreg pose` needs no --camera
    (row,) = evaluate_models(shipped / "coordmap.onnx", [pc.case.path], tta_both=False)
    assert row["found"] and row["iou"] > 0.5 and row["dmu"] < 0.1 and row["dnu"] < 0.1
    box = bbox_of_mask(pc.gt_visible)
    entry = pose_cli(run_cli, pc, "--bbox", ",".join(map(str, box)))
    assert entry["bbox"] == pytest.approx(list(box))
    assert entry["correspondences"] == row["correspondences"] and entry["inliers"] == row["inliers"]
    R = np.asarray(entry["cam_R_m2c"]).reshape(3, 3)
    c = pc.case.V.mean(axis=0)
    rot = np.degrees(np.arccos(np.clip((np.trace(R.T @ pc.case.R) - 1) / 2, -1, 1)))
    d = (R @ c + np.asarray(entry["cam_t_m2c"])) - (pc.case.R @ c + pc.case.t)
    assert row["rot_deg"] == pytest.approx(rot, abs=1e-3)
    assert [row["dx_mm"], row["dy_mm"], row["dz_mm"]] == pytest.approx(list(d), abs=1e-3)


def test_the_locator_box_is_the_one_incusreg_pose_crops(case_5997, shipped, run_cli):
    from incusreg.evaluation.evaluate import score_locator_model

    (row,) = score_locator_model(shipped / "locator.onnx", [case_5997])
    entry = pose_cli(run_cli, case_5997, "--locator", shipped / "locator.onnx", "--locate-candidates", "1")
    assert entry["bbox_from"] == "locator"
    assert row["found"] and row["box_full"] == pytest.approx(entry["bbox"], abs=0.051)
    assert row["mean_probability"] == pytest.approx(entry["locator"]["mean_probability"], abs=1e-4)
    # 5997 is one of the shipped locator's training frames: the box lies on the incus
    assert row["centre_in_hand_box"] and row["iou"] > 0.5, row


def test_evaluate_refuses_a_missing_model(tmp_path):
    p = subprocess.run([sys.executable, "-m", "incusreg.evaluate", "--model", tmp_path / "none.onnx", "--cases",
                        tmp_path], capture_output=True, text=True)
    assert_one_line_error(p, 2, "none.onnx: no such model")
