//! The trust decision: the physical checks, then the calibrated probability against the model's
//! threshold.

use incusreg_io::json;

use super::calibration::TrustCalibration;
use super::checks::physical_reasons;
use super::signals::Signals;

/// The reason a model without a calibration gives: an uncalibrated P would be a guess, and a guess
/// is not a reason to draw anatomy over a patient.
pub const NO_CALIBRATION: &str = "the model carries no trust calibration";

/// Whether a frame's pose may be shown as right, and why not.
#[derive(Debug, Clone, PartialEq)]
pub struct Trust {
    pub trusted: bool,
    /// The calibrated probability that the pose is right (`None`: no pose, or no calibration).
    pub p_right: Option<f64>,
    /// The model's threshold on `p_right`.
    pub threshold: Option<f64>,
    /// Every failed check, physical ones first (empty when trusted).
    pub reasons: Vec<String>,
    /// What the decision was made from (`None` for a frame without a pose).
    pub signals: Option<Signals>,
}

impl Trust {
    /// A frame without a pose: untrusted, with the reason it has none.
    pub fn not_found(reason: &str) -> Trust {
        Trust {
            trusted: false,
            p_right: None,
            threshold: None,
            reasons: vec![format!("no pose: {reason}")],
            signals: None,
        }
    }

    /// No decision was made (`Estimator::estimate_undecided`): untrusted until one is.
    pub fn undecided() -> Trust {
        Trust {
            trusted: false,
            p_right: None,
            threshold: None,
            reasons: vec!["the trust decision was not made on this pose".into()],
            signals: None,
        }
    }

    /// Refuse the pose for `reason` beside any the decision gave (first: it is the deciding
    /// one), e.g. a tracker that lost the track on the frame.
    pub fn refuse(&mut self, reason: String) {
        self.trusted = false;
        self.reasons.insert(0, reason);
    }

    /// The decision on a pose's signals.
    pub fn decide(
        signals: Signals,
        calibration: Option<&TrustCalibration>,
        working_range_mm: [f64; 2],
    ) -> Trust {
        let mut reasons = physical_reasons(&signals, working_range_mm);
        let p_right = calibration.map(|c| c.p_right(|n| signals.feature(n)));
        match (calibration, p_right) {
            (Some(c), Some(p)) if !c.trusts_some_pose() => reasons.push(format!(
                "the model's calibration trusts no pose (threshold {:.2}: no threshold met its \
                 risk rule on the cases it was fitted on); the calibrated probability that the \
                 pose is right is {p:.2}",
                c.threshold
            )),
            (Some(c), Some(p)) if p < c.threshold => reasons.push(format!(
                "the calibrated probability that the pose is right, {p:.2}, is below the model's threshold {:.2}",
                c.threshold
            )),
            (None, _) => reasons.push(NO_CALIBRATION.into()),
            _ => {}
        }
        if !reasons.is_empty() && signals.locator_unsure == Some(true) {
            reasons.push("the locator was unsure where the incus is".into());
        }
        Trust {
            trusted: reasons.is_empty(),
            p_right,
            threshold: calibration.map(|c| c.threshold),
            reasons,
            signals: Some(signals),
        }
    }

    /// The `trust` entry of the pose JSON (the frame's `trusted` sits beside it). Every number is
    /// written through `incusreg_io`'s `json!`, so a non-finite one is refused by the writer (naming
    /// it) like the rest of the output. `null` means not measured: an absent signal (no
    /// refinement's margin, no locator), a σ the pose's singular Jacobian leaves unbounded, a
    /// calibration feature that cannot be formed (docs/output.md).
    pub fn to_json(&self) -> serde_json::Value {
        let signals = self.signals.map(|s| {
            let mut j = serde_json::to_value(s).expect("signals serialise");
            // serde_json wrote a NaN as null: every number is put back through `json!`.
            for (k, v) in [
                ("depth_mm", Some(s.depth_mm)),
                ("mask_iou", s.mask_iou),
                ("size_ratio", s.size_ratio),
                ("visible_size_ratio", s.visible_size_ratio),
                ("inlier_ratio", Some(s.inlier_ratio)),
                ("rmse_px", Some(s.rmse_px)),
                // Infinite without a distinct runner-up (signals.rs): nothing to measure.
                ("margin", s.margin.filter(|m| *m != f64::INFINITY)),
                ("locator_mean_probability", s.locator_mean_probability),
                ("prior_deg", s.prior_deg),
                ("prior_spread_deg", s.prior_spread_deg),
            ] {
                j[k] = json!(v);
            }
            // LM's covariance is infinite where JᵀJ is singular: the σ is not measured.
            let sigma = |x: f64| (x != f64::INFINITY).then_some(x);
            j["std_rot_deg"] = json!(sigma(s.std_rot_deg));
            j["std_centroid_mm"] = json!(sigma(s.std_centroid_mm));
            j["features"] = s.features_json();
            j
        });
        json!({
            "p_right": self.p_right,
            "threshold": self.threshold,
            "reasons": self.reasons,
            "signals": signals,
        })
    }

    /// The first reason, for a banner.
    pub fn first_reason(&self) -> Option<&str> {
        self.reasons.first().map(String::as_str)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trust::checks::DEFAULT_WORKING_RANGE_MM;

    fn signals() -> Signals {
        crate::trust::checks::tests::plausible()
    }

    /// A calibration that trusts everything (P ≈ 1 at threshold 0): only the physical checks can
    /// refuse.
    fn trusting() -> TrustCalibration {
        TrustCalibration {
            features: vec!["mask_iou".into()],
            mean: vec![0.0],
            scale: vec![1.0],
            coef: vec![0.0],
            intercept: 50.0,
            threshold: 0.0,
            fit_cases: vec![],
            note: String::new(),
        }
    }

    #[test]
    fn a_calibration_with_threshold_one_trusts_no_pose_even_at_p_one() {
        let c = TrustCalibration {
            threshold: 1.0,
            ..trusting()
        };
        // The trusting calibration's logit is 50: P rounds to exactly 1.
        assert_eq!(c.p_right(|_| None), 1.0);
        let t = Trust::decide(signals(), Some(&c), DEFAULT_WORKING_RANGE_MM);
        assert!(!t.trusted);
        assert!(
            t.reasons[0].contains("calibration trusts no pose (threshold 1.00:"),
            "{:?}",
            t.reasons
        );
    }

    #[test]
    fn a_physically_impossible_pose_is_never_trusted_whatever_p_says() {
        let c = trusting();
        assert!(Trust::decide(signals(), Some(&c), DEFAULT_WORKING_RANGE_MM).trusted);
        for s in [
            Signals {
                depth_mm: 1500.0,
                ..signals()
            },
            Signals {
                depth_mm: 100.0,
                ..signals()
            },
            Signals {
                depth_mm: -5.0,
                ..signals()
            },
            Signals {
                size_ratio: Some(1.6),
                ..signals()
            },
            Signals {
                size_ratio: Some(0.5),
                ..signals()
            },
        ] {
            let t = Trust::decide(s, Some(&c), DEFAULT_WORKING_RANGE_MM);
            assert!(!t.trusted && t.p_right.unwrap() > 0.99, "{t:?}");
            assert!(!t.reasons.is_empty());
        }
    }

    #[test]
    fn without_a_calibration_nothing_is_trusted() {
        let t = Trust::decide(signals(), None, DEFAULT_WORKING_RANGE_MM);
        assert!(!t.trusted && t.p_right.is_none());
        assert_eq!(t.reasons, [NO_CALIBRATION]);
        let j = t.to_json();
        assert!(j["p_right"].is_null() && j["signals"]["features"]["mask_iou"] == 0.8);
    }

    #[test]
    fn a_non_finite_signal_is_refused_by_the_writer_and_an_unmeasured_one_is_null() {
        // A singular Jacobian: σ unbounded, not measured; written as null.
        let unmeasured = Signals {
            std_rot_deg: f64::INFINITY,
            std_centroid_mm: f64::INFINITY,
            margin: Some(f64::INFINITY),
            ..signals()
        };
        let j = Trust::decide(unmeasured, None, DEFAULT_WORKING_RANGE_MM).to_json();
        let text = incusreg_io::to_string(&json!({ "trust": j })).unwrap();
        let back: serde_json::Value = serde_json::from_str(&text).unwrap();
        let s = &back["trust"]["signals"];
        assert!(
            s["std_rot_deg"].is_null() && s["std_centroid_mm"].is_null() && s["margin"].is_null()
        );
        assert!(s["features"]["log_std_rot_deg"].is_null(), "{s}");
        assert_eq!(s["rmse_px"], unmeasured.rmse_px);
        // A NaN where a number was measured is no "null": the writer names it.
        for (field, bad) in [
            (
                "rmse_px",
                Signals {
                    rmse_px: f64::NAN,
                    ..signals()
                },
            ),
            (
                "mask_iou",
                Signals {
                    mask_iou: Some(f64::NAN),
                    ..signals()
                },
            ),
            (
                "std_rot_deg",
                Signals {
                    std_rot_deg: f64::NAN,
                    ..signals()
                },
            ),
            (
                "depth_mm",
                Signals {
                    depth_mm: f64::NEG_INFINITY,
                    ..signals()
                },
            ),
        ] {
            let j = Trust::decide(bad, None, DEFAULT_WORKING_RANGE_MM).to_json();
            let e = incusreg_io::to_string(&j).unwrap_err();
            assert_eq!(e.field, format!("signals.{field}"), "{e}");
        }
    }

    #[test]
    fn a_low_probability_is_a_reason() {
        let mut c = trusting();
        c.threshold = 0.9;
        c.intercept = -1.0;
        let t = Trust::decide(signals(), Some(&c), DEFAULT_WORKING_RANGE_MM);
        assert!(!t.trusted && t.reasons[0].contains("below the model's threshold 0.90"));
    }

    #[test]
    fn a_frame_without_a_pose_is_untrusted_with_the_reason() {
        let t = Trust::not_found("the network sees no incus in the crop");
        assert!(!t.trusted);
        assert_eq!(
            t.first_reason(),
            Some("no pose: the network sees no incus in the crop")
        );
    }
}
