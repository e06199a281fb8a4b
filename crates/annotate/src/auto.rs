//! "Auto": the project's pipeline ([`incusreg_infer::Estimator`] with the built-in networks) on
//! the frame, in its accuracy mode (`--tta --refine thorough`: an annotator waits a second for the
//! best start there is), with the annotator's mask as the hint when one is drawn and the locator
//! otherwise. The networks load on first use, so a session that never asks needs no ONNX Runtime.

use image::{GrayImage, RgbImage};
use std::path::Path;

use incusreg_infer::{
    AtlasFit, Estimator, EstimatorSettings, Hint, Mask, Patient, RefineMode, SessionOptions,
};
use incusreg_io::json;
use incusreg_pnp::{Intrinsics, Pose};
use serde_json::Value;

use crate::AnnotateError;
use crate::case::{MeshRole, Scene};

pub const MODE: &str = "tta + refine thorough";

#[derive(Default)]
pub struct Auto {
    loaded: Option<(Estimator, Patient)>,
}

fn runtime(e: incusreg_infer::InferError) -> AnnotateError {
    if e.is_input() {
        AnnotateError::Input(e.to_string())
    } else {
        AnnotateError::Runtime(e.to_string())
    }
}

impl Auto {
    fn load(
        &mut self,
        scene: &Scene,
        cache_dir: &Path,
    ) -> Result<&mut (Estimator, Patient), AnnotateError> {
        if self.loaded.is_none() {
            let options = EstimatorSettings {
                refine: RefineMode::Thorough,
                tta: true,
                ..EstimatorSettings::default()
            }
            .options(SessionOptions::default())
            .map_err(runtime)?;
            let estimator = Estimator::new(
                &Estimator::builtin_coordmap().map_err(runtime)?,
                None,
                Estimator::builtin_map().map_err(runtime)?,
                options,
            )
            .map_err(runtime)?;
            let ossicles = scene
                .mesh(MeshRole::Ossicles)
                .expect("a scene has the ossicles");
            // A segmentation in its own topology is fitted to the atlas; the fit is cached in
            // the case folder, the one place the server writes.
            let mut patient = estimator
                .prepare_fitted(
                    &ossicles.mesh,
                    &ossicles.origin,
                    cache_dir,
                    &AtlasFit::builtin(),
                    &mut |_| {},
                )
                .map_err(runtime)?
                .patient;
            if let (Some(n), Some(c)) = (
                scene.mesh(MeshRole::FacialNerve),
                scene.mesh(MeshRole::Chorda),
            ) {
                patient = patient.with_recess(&n.mesh, &c.mesh);
            }
            self.loaded = Some((estimator, patient));
        }
        Ok(self.loaded.as_mut().expect("loaded above"))
    }

    /// The pipeline's pose (`None` when the incus is not found) and its JSON entry, with the
    /// quality figures `incusreg pose` reports and the hint and mode used.
    pub fn estimate(
        &mut self,
        scene: &Scene,
        frame: &RgbImage,
        k: &Intrinsics,
        mask: Option<&GrayImage>,
        cache_dir: &Path,
    ) -> Result<(Option<Pose>, Value), AnnotateError> {
        let (estimator, patient) = self.load(scene, cache_dir)?;
        let mask = mask.map(Mask::from_luma).filter(|m| m.count() > 0);
        let hint = match &mask {
            Some(m) => Hint::Mask(m),
            None => {
                estimator.load_locator().map_err(runtime)?;
                Hint::Locate
            }
        };
        let est = estimator
            .estimate(frame, patient, k, hint)
            .map_err(runtime)?;
        let mut e = est.to_json();
        e["hint"] = json!(if mask.is_some() { "mask" } else { "locator" });
        e["mode"] = json!(MODE);
        Ok((est.outcome.as_ref().ok().map(|r| r.pose), e))
    }
}
