"""The recipe constants' one home agrees with what the shipped models were trained with (their
summaries and metadata in models/)."""

from __future__ import annotations

import dataclasses
import json

import pytest

from incusreg.data.crop import CROP_SCALE
from incusreg.training.recipes import SHIPPED_LOCATOR

from conftest import REPO

MODELS = REPO / "models"


def test_the_shipped_locator_recipe_is_the_one_models_locator_was_trained_with():
    path = MODELS / "locator_train_summary.json"
    if not path.is_file():
        pytest.skip("models/locator_train_summary.json is not present")
    s = json.loads(path.read_text())
    synth = s["config"]["locator"]
    for k in ("p_paste", "min_scale", "max_scale", "p_black"):
        assert synth[k] == getattr(SHIPPED_LOCATOR, k), k
    assert s["arch"] == SHIPPED_LOCATOR.arch and s["config"]["net"]["freeze_encoder"]
    assert len(s["members"]) == SHIPPED_LOCATOR.members
    assert [m["steps"] for m in s["members"]] == [SHIPPED_LOCATOR.max_steps] * SHIPPED_LOCATOR.members
    assert all(m["samples"] == SHIPPED_LOCATOR.samples for m in s["members"])
    with pytest.raises(dataclasses.FrozenInstanceError):
        SHIPPED_LOCATOR.p_paste = 0.0


def test_the_crop_scale_is_the_shipped_models():
    pytest.importorskip("onnx")
    from incusreg.export.reader import read_metadata

    if not (MODELS / "coordmap.onnx").is_file():
        pytest.skip("models/coordmap.onnx is not present")
    assert float(read_metadata(MODELS / "coordmap.onnx")["incusreg.crop_scale"]) == CROP_SCALE
    summary = json.loads((MODELS / "train_summary.json").read_text())
    assert summary["coordmap"]["config"]["synth"]["crop_scale"] == CROP_SCALE
