"""Shared fixtures of the end-to-end tests (binary and Python package)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data" / "ossicles"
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
    """../shared/data/ossicles; tests that need it are skipped, saying so, when it is absent."""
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
    lines = [l for l in proc.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, proc.stderr
    assert "panicked" not in proc.stderr and "RUST_BACKTRACE" not in proc.stderr
    if mention is not None:
        assert mention in lines[0], lines[0]
