"""The shipped locator's recipe, in one place (models/README.md, "How the real models were trained").

``python -m incusreg.locator`` keeps its older defaults so that earlier runs reproduce; the shipped
locator is ``--arch effnet --members 2 --max-steps 600 --samples 1200 --p-paste 0.5 --min-scale 0.25
--max-scale 2.5 --p-black 0.5``, and ``python -m incusreg.train``'s locator stage trains one network
of this design.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class LocatorRecipe:
    # The frozen ImageNet encoder, copy-paste augmentation, a wide zoom range and black beyond the
    # frame in half the samples: better boxes on the held-out re-views (docs/results.md, "Where the
    # locator puts the crop").
    arch: str = "effnet"
    p_paste: float = 0.5
    min_scale: float = 0.25
    max_scale: float = 2.5
    p_black: float = 0.5
    # Two seeds, their mean probability as one model: one run's held-out box can be right or
    # hundreds of pixels off depending on its seed.
    members: int = 2
    max_steps: int = 600
    samples: int = 1200


SHIPPED_LOCATOR = LocatorRecipe()
