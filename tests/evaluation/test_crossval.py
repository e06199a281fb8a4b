"""`python -m incusreg.crossval`: the fold plumbing and the results table (training is skipped by
placing a model in each fold's folder; the training command itself is tested in test_train*)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest

from conftest import CASES, REPO


def test_crossval_evaluates_each_fold_and_writes_the_table(shared_data, incusreg_bin, tmp_path):
    models = REPO / "models"
    if not (models / "coordmap.onnx").exists():
        pytest.skip("models/coordmap.onnx is not present")
    out = tmp_path / "cv"
    for c in CASES[:2]:
        d = out / f"holdout_{c}"
        d.mkdir(parents=True)
        for f in ("coordmap.onnx", "atlas_map.json"):
            shutil.copy(models / f, d / f)
    results = tmp_path / "results.md"
    cases = [shared_data / "cases" / c for c in CASES[:2]]
    p = subprocess.run(
        [sys.executable, "-m", "incusreg.crossval", "--cases", *cases, "--out", out, "--views", "1",
         "--results", results],
        capture_output=True, text=True, env={**os.environ, "INCUSREG_BIN": str(incusreg_bin)}, timeout=600,
    )
    assert p.returncode == 0, p.stderr
    rows = [ln for ln in p.stdout.splitlines() if ln.startswith(("| 5997", "| 6088"))]
    assert len(rows) == 4, p.stdout  # real frame + re-views per fold
    assert (out / "holdout_5997" / "report.json").exists() and (out / "holdout_6088" / "errors.png").exists()
    text = results.read_text()
    assert "python -m incusreg.crossval" in text and "Zhang et al." in text


def test_crossval_rejects_a_single_case(tmp_path):
    p = subprocess.run([sys.executable, "-m", "incusreg.crossval", "--cases", tmp_path, "--out", tmp_path],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "at least two cases" in p.stderr
