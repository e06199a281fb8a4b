"""`incusreg eval`: the report, the box plot and the bad-input contract."""

from __future__ import annotations

import json
import math
import shutil

import pytest

from conftest import CASES, REPO, assert_one_line_error

MODELS = REPO / "models"


def _model_args():
    if not (MODELS / "coordmap.onnx").exists():
        pytest.skip("models/coordmap.onnx is not present")
    return ["--model", MODELS / "coordmap.onnx", "--map", MODELS / "atlas_map.json"]


def test_eval_reports_every_frame_with_its_errors(run_cli, shared_data, tmp_path):
    report, plot = tmp_path / "report.json", tmp_path / "errors.png"
    cases = [shared_data / "cases" / c for c in CASES]
    p = run_cli("eval", *cases, *_model_args(), "--hint", "hand-mask", "--views", "2", "-o", report, "--plot", plot)
    assert p.returncode == 0, p.stderr
    # The terminal table, plain text (Markdown is for report files: no `|`, no `\|` escapes): the
    # header, one real-frame row and one re-view row per case, the paper's line; then how many frames
    # had a pose, counted over all of them, and the trust decision's operating point (the shipped
    # model carries a calibration).
    lines = p.stdout.splitlines()
    assert not any(ln.startswith("|") for ln in lines) and "\\|" not in p.stdout, p.stdout
    top = next(i for i, ln in enumerate(lines) if ln.startswith("case "))
    assert "|Δμ|" in lines[top] and "rotation (°)" in lines[top], lines[top]
    table = lines[top : top + 2 + 2 * len(CASES)]
    assert table[-1].startswith("Zhang et al. (paper)") and "mean 0.55" in table[-1], p.stdout
    assert sum(ln.split()[2] == "views" for ln in table[1:-1]) == len(CASES), table
    assert plot.stat().st_size > 10_000
    assert (tmp_path / "errors_risk_coverage.png").stat().st_size > 5_000
    r = json.loads(report.read_text())
    t = r["trust"]
    assert t["frames"] == 3 * len(CASES) and len(t["risk_coverage"]) >= 2
    assert t["trusted"] == sum(f["trusted"] for f in r["frames"])
    for f in r["frames"]:
        assert isinstance(f["trusted"], bool) and f["trust"]["threshold"] is not None
        assert f["trusted"] or f["trust"]["reasons"]
    assert len(r["frames"]) == 3 * len(CASES)
    assert r["meta"]["hint"] == "hand-mask" and r["meta"]["views_per_case"] == 2
    assert r["meta"]["locator"] is None  # the hand mask places the crop
    for f in r["frames"]:
        assert f["case"] in CASES and f["frame"] in ("real", "view 1", "view 2")
        assert len(f["gt_cam_T_obj"]) == 4
        m = f["coordinate_map"]
        assert 0.0 <= m["mask_iou"] <= 1.0 and m["true_pixels"] > 0
        # Without the render-and-compare score the amodal decoders run only for a trust calibration
        # that can trust a pose; the shipped one's threshold is 1 (it trusts none), so they are
        # skipped and the amodal IoU is not measured (docs/output.md; with --refine it is, below).
        assert (m["amodal_iou"] is None) == (f["trust"]["threshold"] >= 1.0)
        # The hand mask placed the crop: its box is the true box.
        b = f["incus_box"]
        assert b["iou"] == 1.0 and b["centre_px"] == 0.0 and b["side_ratio"] == 1.0
        assert 0.9 <= b["incus_in_crop"] <= 1.0
        if f["found"]:
            e = f["pose_errors"]
            assert 0.0 <= e["rotation_deg"] <= 180.0
            assert e["add_mm"] >= 0 and e["mssd_mm"] >= e["add_mm"]
            # Signed per-axis errors at the centroid, and their length.
            assert abs(e["translation_norm_mm"] - math.hypot(e["dx_mm"], e["dy_mm"], e["dz_mm"])) < 1e-9, e
            assert f["targets"]["facial_nerve"]["max_mm"] >= f["targets"]["facial_nerve"]["mean_mm"] >= 0
        else:
            assert f["not_found_reason"]
    real = r["summary"]["real"]
    assert real["frames"] == len(CASES) and real["found"] <= len(CASES)
    # The summaries are of the absolute errors.
    dx = sorted(abs(f["pose_errors"]["dx_mm"]) for f in r["frames"] if f["frame"] == "real" and f["found"])
    if dx:
        assert real["abs_dx_mm"]["max"] == dx[-1], real["abs_dx_mm"]
    assert r["summary"]["views"]["frames"] == 2 * len(CASES)
    found = sum(f["found"] for f in r["frames"])
    real_found = sum(f["found"] for f in r["frames"] if f["frame"] == "real")
    assert (
        f"poses found in {found} of {3 * len(CASES)} frames ({real_found} of {len(CASES)} real frames, "
        f"{found - real_found} of {2 * len(CASES)} re-views)"
    ) in lines, p.stdout
    assert next(ln for ln in lines if ln.startswith("trust (P ≥ ")), p.stdout
    assert "located box" not in p.stdout


def test_end_to_end_the_located_box_is_measured_against_the_hand_mask(run_cli, shared_data, tmp_path):
    # The shipped locator was trained on 5997: on its real frame the box must be on the incus (its
    # box is about 290 × 380 px) and the crop hold all of it.
    report = tmp_path / "report.json"
    p = run_cli("eval", shared_data / "cases" / "5997", *_model_args(), "--locator", MODELS / "locator.onnx",
                "--views", "1", "-o", report)
    assert p.returncode == 0, p.stderr
    r = json.loads(report.read_text())
    assert r["meta"]["locator"] is not None
    real = r["frames"][0]["incus_box"]
    assert real["iou"] > 0.4 and real["centre_px"] < 100 and real["incus_in_crop"] > 0.9, real
    view = r["frames"][1]["incus_box"]
    assert 0.0 <= view["iou"] <= 1.0 and view["centre_px"] >= 0.0 and view["side_ratio"] > 0.0
    assert r["summary"]["real"]["box_iou"]["median"] == real["iou"]
    lines = [ln for ln in p.stdout.splitlines() if "located box IoU" in ln]
    assert len(lines) == 2 and lines[0].startswith("5997 real frame:") and "in 1/1" in lines[0], p.stdout
    # the locator's choice: on its own training frame it is sure of the incus
    loc = r["frames"][0]["locator"]
    assert loc["chosen"] == 0 and loc["mean_probability"] > 0.75 and not loc["unsure"], loc
    assert r["summary"]["real"]["locator_probability"]["median"] == loc["mean_probability"]
    assert "the locator unsure in 0/1" in lines[0], lines[0]


def test_a_case_folder_missing_a_file_is_one_line_naming_it(run_cli, shared_data, tmp_path):
    case = tmp_path / "7777"
    case.mkdir()
    for f in ("frame.png", "gt_cam_T_obj.txt"):
        shutil.copy(shared_data / "cases" / "5997" / f, case / f)
    p = run_cli("eval", case, *_model_args())
    assert_one_line_error(p, 2, mention="ossicles.obj is missing")
    assert "case 7777" in p.stderr


def test_a_missing_folder_is_bad_input(run_cli, tmp_path):
    p = run_cli("eval", tmp_path / "nope")
    assert_one_line_error(p, 2, mention="is not a folder")


def test_refinement_with_the_prior_and_the_recess_cue_is_reported(run_cli, shared_data, tmp_path):
    report = tmp_path / "report.json"
    case = shared_data / "cases" / "5997"
    p = run_cli("eval", case, *_model_args(), "--hint", "hand-mask", "--refine", "fast", "--tta", "--recess",
                "-o", report)
    assert p.returncode == 0, p.stderr
    r = json.loads(report.read_text())
    pipe = r["meta"]["pipeline"]
    assert pipe["refine"] == "fast" and pipe["tta"] is True and pipe["prior"]["source"] == "model"
    assert r["meta"]["recess"] == 0.2
    # The shipped model predicts the amodal silhouette, and the score compares the render with it.
    assert pipe["silhouette"] == "amodal"
    (f,) = r["frames"]
    assert 0.0 < f["coordinate_map"]["amodal_iou"] <= 1.0
    h = f["hypothesis"]
    assert h["winner"] and h["score"] is not None and 0 <= h["prior_deg"] <= 180
    # 5997's nerve and chorda are in view at any pose near the truth: the cue is defined.
    assert h["recess"] is not None and 0 < h["recess"] < 2
    p = run_cli("eval", case, *_model_args(), "--hint", "hand-mask", "--refine", "fast", "--visible-silhouette",
                "-o", report)
    assert p.returncode == 0, p.stderr
    assert json.loads(report.read_text())["meta"]["pipeline"]["silhouette"] == "visible"


def test_the_recess_cue_needs_the_nerve_and_chorda(run_cli, shared_data, tmp_path):
    case = tmp_path / "5997"
    case.mkdir()
    for f in ("frame.png", "gt_cam_T_obj.txt", "ossicles.obj", "hand_mask.png"):
        shutil.copy(shared_data / "cases" / "5997" / f, case / f)
    p = run_cli("eval", case, *_model_args(), "--hint", "hand-mask", "--refine", "fast", "--recess")
    assert_one_line_error(p, 2, mention="facial_nerve.obj and chorda.obj")


def test_a_simulated_measured_depth_is_followed_and_reported(run_cli, shared_data, tmp_path):
    report = tmp_path / "report.json"
    case = shared_data / "cases" / "6088"
    p = run_cli("eval", case, *_model_args(), "--hint", "hand-mask", "--refine", "fast",
                "--measured-depth", "0.02,0.05", "-o", report)
    assert p.returncode == 0, p.stderr
    r = json.loads(report.read_text())
    assert r["meta"]["measured_depth"] == {"sigma": 0.02, "bias": 0.05}
    assert r["meta"]["pipeline"]["depth"] is None
    # With the depth measured, the score uses the visible silhouette.
    assert r["meta"]["pipeline"]["silhouette"] == "visible"
    (f,) = r["frames"]
    # The measurement is 5 % too far and known to ±2 %: the pose follows it.
    assert 3.0 < f["pose_errors"]["dz_percent"] < 7.0, f["pose_errors"]
    p = run_cli("eval", case, *_model_args(), "--hint", "hand-mask", "--measured-depth", "0.1")
    assert_one_line_error(p, 2, mention="--measured-depth needs --refine")
    p = run_cli("eval", case, *_model_args(), "--refine", "fast", "--measured-depth", "0")
    assert_one_line_error(p, 2, mention="--measured-depth")


def test_the_oracle_hands_the_pose_step_the_truth_and_says_so(run_cli, shared_data, tmp_path):
    report = tmp_path / "report.json"
    case = shared_data / "cases" / "5997"
    base = ["eval", case, *_model_args(), "--hint", "hand-mask", "--refine", "fast", "-o", report]
    p = run_cli(*base)
    assert p.returncode == 0, p.stderr
    (plain,) = json.loads(report.read_text())["frames"]
    # A refinement started at the truth is reported beside the pose, which it does not change.
    p = run_cli(*base, "--oracle", "truth-start")
    assert p.returncode == 0, p.stderr
    r = json.loads(report.read_text())
    assert r["meta"]["oracle"] == ["truth-start"]
    (f,) = r["frames"]
    assert f["cam_T_obj"] == plain["cam_T_obj"]
    t = f["truth_start"]
    assert 0 <= t["rotation_deg"] <= 180 and t["cost"] is not None and t["winner_cost"] == f["hypothesis"]["score"]
    assert "5997 real frame: refined from the truth" in p.stdout
    # With the true map and amodal silhouette in place of the network's, the pose is the truth.
    p = run_cli(*base, "--oracle", "map,amodal,truth-start")
    assert p.returncode == 0, p.stderr
    r = json.loads(report.read_text())
    assert r["meta"]["oracle"] == ["truth-start", "amodal", "map"]
    (f,) = r["frames"]
    assert f["coordinate_map"]["amodal_iou"] == 1.0
    assert f["pose_errors"]["rotation_deg"] < 1.0 and f["truth_start"]["rotation_deg"] < 1.0, f
    p = run_cli("eval", case, *_model_args(), "--hint", "hand-mask", "--oracle", "truth-start")
    assert_one_line_error(p, 2, mention="--oracle truth-start needs --refine")
    p = run_cli(*base, "--visible-silhouette", "--oracle", "amodal")
    assert_one_line_error(p, 2, mention="--oracle amodal needs a score that uses the amodal silhouette")
