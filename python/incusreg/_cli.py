"""What the entry modules (``python -m incusreg.train``, ``.locator``, ...) share: argument types."""

from __future__ import annotations

import argparse
import copy


def size_wh(text: str) -> tuple[int, int]:
    """An argparse type: "W,H" → (W, H), positive integers."""
    try:
        w, h = (int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected W,H (two integers)") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a positive width and height")
    return w, h


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """argparse's defaults formatter ("(default: X)" after each option's help), also for options
    without a help text, which argparse's own leaves out."""

    def _format_action(self, action):
        # by identity: a default of 0 is shown (0 == False)
        if action.help is None and action.option_strings and all(
                action.default is not x for x in (None, False, argparse.SUPPRESS)):
            action = copy.copy(action)
            action.help = "default: %(default)s"
        return super()._format_action(action)
