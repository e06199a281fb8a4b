"""The surgical microscope of the shared cases, the default camera of the pipeline: f = 50,000 px,
principal point at the image centre, 1920×1080 frames (Rust: ``Intrinsics::MICROSCOPE_FOCAL_PX``,
``Intrinsics::microscope``)."""

from __future__ import annotations

import numpy as np

MICROSCOPE_FOCAL_PX = 50_000.0
FRAME_WH = (1920, 1080)


def microscope_K(width: int = FRAME_WH[0], height: int = FRAME_WH[1]) -> np.ndarray:
    """The microscope's intrinsics for an image of ``width`` × ``height`` pixels."""
    f = MICROSCOPE_FOCAL_PX
    return np.array([[f, 0.0, width / 2], [0.0, f, height / 2], [0.0, 0.0, 1.0]])
