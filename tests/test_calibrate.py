"""The trust calibration's threshold rule (python -m incusreg.calibrate), as the Rust decision reads it."""

from __future__ import annotations

import numpy as np

from incusreg.evaluation.calibrate import choose_threshold, operating_point, passes


def test_a_threshold_of_one_trusts_no_pose_even_at_p_one():
    p = np.array([0.2, 0.9, 1.0, 1.0])
    assert passes(p, 1.0).tolist() == [False] * 4
    assert passes(p, 0.9).tolist() == [False, True, True, True]
    point = operating_point(p, np.array([False, True, True, True]), np.ones(4, bool), 1.0)
    assert point["trusted"] == 0 and point["risk"] is None


def test_the_threshold_is_one_when_no_set_meets_the_risk_and_below_one_when_one_does():
    physical = np.ones(40, bool)
    # 40 poses, every other one wrong whatever its P: no threshold reaches 5 % wrong.
    p = np.linspace(0.0, 1.0, 40)
    right = np.arange(40) % 2 == 0
    assert choose_threshold(p, right, physical, 0.05) == 1.0
    # The 20 right poses all at P = 1 (a logistic that saturates): they qualify, and the threshold
    # chosen keeps them trusted rather than meaning "none".
    p = np.where(right, 1.0, 0.1)
    t = choose_threshold(p, right, physical, 0.05)
    assert t < 1.0 and passes(p, t).tolist() == right.tolist()
