"""The documented commands work as written: docs/training.md's quick start runs (train on two shared
cases at the smallest budget, then `incusreg eval` on the third) in a temporary folder laid out like a
fresh clone, and every `python -m incusreg.X` line of the README and docs/training.md names an entry
point and options that exist. A documented command that breaks fails here."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", REPO / "docs" / "training.md"]


def code_blocks(path: Path) -> list[tuple[str, str]]:
    """(the heading above it, its text) of each fenced block of a Markdown file."""
    out, heading, block = [], "", None
    for line in path.read_text().splitlines():
        if line.startswith("```"):
            if block is None:
                block = []
            else:
                out.append((heading, "\n".join(block)))
                block = None
        elif block is not None:
            block.append(line)
        elif line.startswith("#"):
            heading = line.lstrip("# ").strip()
    return out


def quick_start() -> list[str]:
    blocks = [text for heading, text in code_blocks(REPO / "docs" / "training.md") if heading == "Quick start"]
    assert len(blocks) == 1, "docs/training.md has one fenced block under '## Quick start'"
    return [ln for ln in blocks[0].splitlines() if ln.strip() and not ln.startswith("#")]


def documented_python_commands() -> list[tuple[str, str, list[str]]]:
    """(file, module, its --options) of each `python -m incusreg.X` line in the docs' blocks."""
    found = []
    for path in DOCS:
        for _, text in code_blocks(path):
            for line in text.replace("\\\n", " ").splitlines():
                m = re.search(r"python -m (incusreg\.[a-z_]+)(.*)", line)
                if m:
                    rest = m.group(2).split("#")[0].split(" -- ")[0]
                    found.append((path.name, m.group(1), re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", rest)))
    return found


@pytest.mark.parametrize("doc,module,options", documented_python_commands(),
                         ids=lambda x: x if isinstance(x, str) else None)
def test_a_documented_python_command_names_options_that_exist(doc, module, options):
    p = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, f"{doc}: python -m {module} --help: {p.stderr[-500:]}"
    missing = [o for o in options if o not in p.stdout]
    assert not missing, f"{doc}: python -m {module}: options not in its --help: {missing}"


def test_the_training_quick_start_runs_as_written(shared_data, incusreg_bin, tmp_path):
    # A fresh clone's layout: the repository's .venv/ and target/ in a folder with ../shared beside it.
    clone = tmp_path / "incusreg"
    clone.mkdir()
    for name in (".venv", "target"):
        (clone / name).symlink_to(REPO / name, target_is_directory=True)
    (tmp_path / "shared").symlink_to(shared_data.parents[1], target_is_directory=True)
    assert (clone / "../shared/data/ossicles/cases/5997").is_dir()
    for line in quick_start():
        p = subprocess.run(shlex.split(line), cwd=clone, capture_output=True, text=True, timeout=1800)
        assert p.returncode == 0, f"docs/training.md: {line}\n{p.stderr[-3000:]}"
        assert "Traceback" not in p.stderr
    out = clone / "runs" / "quick"
    for f in ("coordmap.onnx", "locator.onnx", "atlas_map.json", "train_summary.json", "MODEL_CARD.md"):
        assert (out / f).is_file(), f
    report = json.loads((out / "eval_6088.json").read_text())
    assert [f["case"] for f in report["frames"]] == ["6088"]
    cases = report["meta"]["training_cases"]
    assert sorted(cases.split(",") if isinstance(cases, str) else cases) == ["5997", "6742"]
