"""Where the shared real data lives: ``../shared/data/ossicles`` beside the repository, or the folder
named by ``INCUSREG_DATA`` (read the same way by the Rust tests, e.g. on a benchmark machine).

The data is read in place and never copied into the repository; callers that need it say so plainly
and skip when the folder is absent.
"""

from __future__ import annotations

import os
from pathlib import Path

# python/incusreg/data/shared.py → the repository root
REPO = Path(__file__).resolve().parents[3]
ENV = "INCUSREG_DATA"


def data_root() -> Path:
    """The shared ossicles data folder (``$INCUSREG_DATA``, else ``REPO/../shared/data/ossicles``);
    it may not exist."""
    env = os.environ.get(ENV)
    return Path(env) if env else REPO.parent / "shared" / "data" / "ossicles"


def cases_dir() -> Path:
    """The folder of the shared case folders (5997, 6088, 6742)."""
    return data_root() / "cases"
