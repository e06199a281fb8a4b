"""What the entry modules (``python -m incusreg.train``, ``.locator``, ...) share: argument types."""

from __future__ import annotations

import argparse


def size_wh(text: str) -> tuple[int, int]:
    """An argparse type: "W,H" → (W, H), positive integers."""
    try:
        w, h = (int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected W,H (two integers)") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a positive width and height")
    return w, h
