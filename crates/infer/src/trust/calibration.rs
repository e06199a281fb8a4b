//! The trust calibration: a logistic model of "the pose is right" on standardised signals, fit in
//! Python (`python -m incusreg.calibrate`, scikit-learn's `LogisticRegression`) on
//! leave-one-case-out outputs and stored in the coordinate-map model's metadata under
//! `incusreg.trust` (docs/model_contract.md), so that Rust applies it without Python.

use serde::{Deserialize, Serialize};

use super::signals::FEATURES;
use crate::InferError;

/// The metadata key the calibration is stored under.
pub const TRUST_KEY: &str = "incusreg.trust";

/// `P(right) = σ(b + Σ wᵢ (xᵢ − μᵢ)/sᵢ)`; a feature missing on a frame (e.g. the score margin
/// without refinement) is taken at its training mean (zᵢ = 0), as the fit imputed it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrustCalibration {
    /// Names of the features, in the order of `mean`, `scale` and `coef` (see
    /// [`super::signals::FEATURES`]).
    pub features: Vec<String>,
    pub mean: Vec<f64>,
    pub scale: Vec<f64>,
    pub coef: Vec<f64>,
    pub intercept: f64,
    /// A pose is trusted when `P(right) ≥ threshold` (and every physical check passes).
    pub threshold: f64,
    /// The cases whose outputs the fit used (for a leave-one-case-out check: never the scored one).
    #[serde(default)]
    pub fit_cases: Vec<String>,
    /// What "right" meant and how the threshold was chosen, in words.
    #[serde(default)]
    pub note: String,
}

impl TrustCalibration {
    /// Parse and check the JSON of `incusreg.trust`; errors name `origin` (the model).
    pub fn from_json(origin: &str, text: &str) -> Result<TrustCalibration, InferError> {
        let bad = |m: String| InferError::model(origin, format!("metadata {TRUST_KEY}: {m}"));
        let c: TrustCalibration =
            serde_json::from_str(text).map_err(|e| bad(format!("not valid JSON ({e})")))?;
        let n = c.features.len();
        if n == 0 || c.mean.len() != n || c.scale.len() != n || c.coef.len() != n {
            return Err(bad(format!(
                "features, mean, scale and coef must have the same non-zero length (got {}, {}, {}, {})",
                n,
                c.mean.len(),
                c.scale.len(),
                c.coef.len()
            )));
        }
        if let Some(f) = c.features.iter().find(|f| !FEATURES.contains(&f.as_str())) {
            return Err(bad(format!(
                "unknown feature {f:?} (known: {})",
                FEATURES.join(", ")
            )));
        }
        let finite = c
            .mean
            .iter()
            .chain(&c.coef)
            .chain([&c.intercept, &c.threshold])
            .all(|x| x.is_finite());
        if !finite || c.scale.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(bad(
                "non-finite numbers or a scale that is not positive".into()
            ));
        }
        if !(0.0..=1.0).contains(&c.threshold) {
            return Err(bad(format!(
                "threshold {} is not a probability",
                c.threshold
            )));
        }
        Ok(c)
    }

    pub fn to_json_string(&self) -> String {
        serde_json::to_string(self).expect("a calibration serialises")
    }

    /// Whether any pose can pass: a threshold of 1 is the calibration saying that no threshold
    /// met its risk rule on the cases it was fitted on (docs/results.md, "Trust"), so it trusts
    /// no pose, even one whose logistic rounds to exactly 1.
    pub fn trusts_some_pose(&self) -> bool {
        self.threshold < 1.0
    }

    /// The calibrated probability that the pose is right, from the frame's features (by name).
    pub fn p_right(&self, feature: impl Fn(&str) -> Option<f64>) -> f64 {
        let mut logit = self.intercept;
        for (i, name) in self.features.iter().enumerate() {
            if let Some(x) = feature(name).filter(|x| x.is_finite()) {
                logit += self.coef[i] * (x - self.mean[i]) / self.scale[i];
            }
        }
        1.0 / (1.0 + (-logit).exp())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn calibration() -> TrustCalibration {
        TrustCalibration {
            features: vec!["mask_iou".into(), "margin".into()],
            mean: vec![0.5, 0.1],
            scale: vec![0.2, 0.05],
            coef: vec![2.0, 1.0],
            intercept: -0.5,
            threshold: 0.8,
            fit_cases: vec!["6088".into(), "6742".into()],
            note: String::new(),
        }
    }

    #[test]
    fn the_calibration_round_trips_through_its_json() {
        let c = calibration();
        let back = TrustCalibration::from_json("m.onnx", &c.to_json_string()).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn p_right_is_the_logistic_of_the_standardised_features() {
        let c = calibration();
        let p = c.p_right(|n| match n {
            "mask_iou" => Some(0.9),
            _ => None,
        });
        // z = (0.9 − 0.5)/0.2 = 2; the missing margin counts at its mean.
        let expected = 1.0 / (1.0 + (-(-0.5 + 2.0 * 2.0f64)).exp());
        assert!((p - expected).abs() < 1e-12);
    }

    #[test]
    fn a_malformed_calibration_is_an_error_naming_the_model() {
        let mut c = calibration();
        c.features[1] = "luck".into();
        let e = TrustCalibration::from_json("m.onnx", &c.to_json_string())
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.onnx") && e.contains("luck"), "{e}");
        let mut c = calibration();
        c.scale[0] = 0.0;
        assert!(TrustCalibration::from_json("m.onnx", &c.to_json_string()).is_err());
        assert!(TrustCalibration::from_json("m.onnx", "{").is_err());
    }
}
