"""Every Python entry point's --help shows its options' defaults (argparse's defaults formatter)."""

from __future__ import annotations

import contextlib
import importlib
import io

import pytest

ENTRY = ["train", "locator", "phantom", "export.__main__", "crossval", "evaluate", "ensemble", "demo_frame"]


def _help(module: str) -> str:
    mod = importlib.import_module(f"incusreg.{module}")
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as e:
        mod.main(["--help"])
    assert e.value.code == 0
    return out.getvalue()


@pytest.mark.parametrize("module", ENTRY)
def test_help_shows_defaults(module):
    assert "(default: " in _help(module) or "default: " in _help(module)


def test_train_help_shows_each_default_also_without_a_help_text():
    text = " ".join(_help("train").split())
    assert "--seed SEED default: 0" in text  # no help text of its own, default 0 (== False) shown
    assert "--arch {unet,effnet} default: unet" in text
    assert "(default: 25.0)" in text
