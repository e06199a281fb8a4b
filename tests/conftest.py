"""Shared fixtures of the end-to-end tests (binary and Python package)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from incusreg.data import shared
from incusreg.data.atlas import atlas_map, find_v2

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = shared.data_root()
CASES = ("5997", "6088", "6742")


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO


@pytest.fixture(scope="session")
def incusreg_bin() -> Path:
    """The release binary (`make setup` builds it); INCUSREG_BIN overrides."""
    path = Path(os.environ.get("INCUSREG_BIN", REPO / "target" / "release" / "incusreg"))
    if not path.exists():
        pytest.fail(f"{path} does not exist: run `make setup` (or cargo build --release -p incusreg-cli)")
    return path


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """../shared/data/ossicles (or $INCUSREG_DATA); tests that need it are skipped, saying so, when it
    is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"the shared ossicles data is not present at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture(scope="session")
def run_cli(incusreg_bin):
    """Run the binary; returns the CompletedProcess (text mode, never raises on exit status)."""

    def run(*args, cwd=None, timeout=600, **kw):
        return subprocess.run(
            [str(incusreg_bin), *map(str, args)],
            capture_output=True,
            text=True,
            cwd=cwd,
            timeout=timeout,
            **kw,
        )

    return run


def assert_one_line_error(proc, code: int = 2, mention: str | None = None) -> None:
    """The bad-input contract: the given exit code, one line on stderr, no panic or backtrace."""
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert "panicked" not in proc.stderr and "RUST_BACKTRACE" not in proc.stderr
    if mention is not None:
        assert mention in lines[0], lines[0]


@pytest.fixture(scope="session")
def atlas(shared_data):
    """The project's atlas map (from the authors' v2 file in the shared data)."""
    cmap, _ = atlas_map(find_v2())
    return cmap


@pytest.fixture()
def one_torch_thread():
    """Tiny tensors: one thread avoids OpenMP spin-waiting against other jobs on a busy CPU."""
    torch = pytest.importorskip("torch")
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def fake_locator_case(name="fake", cx=700, cy=300, r=60):
    """A stand-in for a prepared case: a 1920×1080 frame of dim noise with a bright disc, the disc
    being the visible incus, inside a slightly larger hand mask."""
    rng = np.random.default_rng(1)
    H, W = 1080, 1920
    frame = rng.integers(40, 90, (H, W, 3)).astype(np.uint8)
    jj, ii = np.mgrid[0:H, 0:W]
    disc = (ii - cx) ** 2 + (jj - cy) ** 2 < r * r
    frame[disc] = (230, 220, 200)
    hand = (ii - cx) ** 2 + (jj - cy) ** 2 < (r + 8) ** 2
    return SimpleNamespace(case=SimpleNamespace(name=name, frame=frame, hand_mask=hand), gt_visible=disc)


def tiny_data(n=8, S=32, seed=0):
    """Coordinate-map training data: discs whose (μ, ν) are linear ramps (learnable structure)."""
    rng = np.random.default_rng(seed)
    imgs = np.zeros((n, S, S, 3), np.uint8)
    tgts = np.zeros((n, 3, S, S), np.float16)
    jj, ii = np.mgrid[0:S, 0:S]
    for k in range(n):
        cx, cy, r = rng.uniform(10, 22, 2).tolist() + [rng.uniform(5, 9)]
        m = (ii - cx) ** 2 + (jj - cy) ** 2 < r * r
        imgs[k] = rng.integers(0, 60, (S, S, 3))
        imgs[k][m] = (200 * (ii[m] / S))[:, None].astype(np.uint8) + 40
        tgts[k, 0] = m
        tgts[k, 1] = np.where(m, ii / S, 0)
        tgts[k, 2] = np.where(m, jj / S, 0)
    return imgs, tgts
