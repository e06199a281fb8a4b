"""The locator's training samples: deterministic, label on the incus wherever the warp (and a paste)
put it, black beyond the frame on request (no shared data: a synthetic frame stands in for a case)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from incusreg.synthesis.locator import LocatorConfig, generate_locator

from conftest import fake_locator_case


@pytest.mark.parametrize("p_paste", [0.0, 1.0])
def test_locator_samples_are_deterministic_and_aligned(p_paste):
    pcs = [fake_locator_case("a"), fake_locator_case("b", cx=1500, cy=800, r=90)]
    cfg = LocatorConfig(width=128, height=72, seed=3, p_paste=p_paste)
    i1, t1 = generate_locator(pcs, cfg, 6)
    i2, t2 = generate_locator(pcs, cfg, 6)
    assert np.array_equal(i1, i2) and np.array_equal(t1, t2)
    for img, t in zip(i1, t1):
        m = t[0] > 0.5
        assert m.any()
        # the label lies on the bright disc wherever the warp (and a paste) put it
        lum = img.astype(np.float32).mean(axis=-1)
        assert lum[m].mean() > lum[~m].mean() + 40
    if p_paste:
        # every sample holds a pasted incus: usually a second blob besides the host's own
        ncomp = [cv2.connectedComponents((t[0] > 0.5).astype(np.uint8))[0] - 1 for t in t1]
        assert max(ncomp) >= 2


def test_black_borders_replace_the_reflected_frame_beyond_its_edges():
    """p_black: a zoomed-out sample shows black (a vignette, a warped view) beyond the frame instead
    of its reflection, with the label still on the disc; p_black = 0 draws the samples it always did."""
    pcs = [fake_locator_case("a"), fake_locator_case("b", cx=1500, cy=800, r=90)]
    dark = {}
    for p_black in (0.0, 1.0):
        cfg = LocatorConfig(width=128, height=72, seed=3, p_black=p_black, min_scale=0.4, max_scale=0.4)
        imgs, tgts = generate_locator(pcs, cfg, 6)
        lum = imgs.astype(np.float32).mean(axis=-1)
        dark[p_black] = [(lm < 20).mean() for lm in lum]
        for lm, t in zip(lum, tgts):
            m = t[0] > 0.5
            # the label lies on the bright disc, brighter than the rest of the frame
            assert m.any() and lm[m].mean() > lm[~m & (lm >= 20)].mean() + 30
    # the frame covers a fifth of each sample's width: the rest is reflected or black
    assert max(dark[0.0]) < 0.01 and min(dark[1.0]) > 0.5, dark
    old = generate_locator(pcs, LocatorConfig(width=128, height=72, seed=3), 4)
    new = generate_locator(pcs, LocatorConfig(width=128, height=72, seed=3, p_black=0.0), 4)
    assert all(np.array_equal(a, b) for a, b in zip(old, new))
