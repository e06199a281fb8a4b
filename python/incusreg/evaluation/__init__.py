"""Evaluation on cases with ground truth: the networks' own figures (mask IoU, |Δμ|, |Δν|, the
locator's mask and box) computed here, and the poses of the Rust pipeline (``incusreg.Estimator``)."""
