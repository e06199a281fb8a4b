//! The JSON of a frame's estimate (the entries of `incusreg pose`'s `frames`, the Python
//! `Estimator.estimate` dict; keys in docs/model_contract.md, "Outputs") and of the pipeline's
//! settings (`pipeline` in the reports).

use incusreg_io::json;

use super::{Estimator, FrameEstimate, Located, Refinement, RegionSummary};
use crate::select::SelectOptions;

impl Located {
    /// The `locator` entry of the pose JSON.
    pub fn to_json(&self) -> serde_json::Value {
        json!({
            "blobs": self.blobs,
            "chosen": self.chosen,
            "mean_probability": self.mean_probability,
            "runner_up_mean_probability": self.runner_up_mean_probability,
            "unsure": self.unsure(),
        })
    }
}

impl Refinement {
    /// The `hypothesis` entry of the pose JSON (non-finite numbers as null).
    pub fn to_json(&self) -> serde_json::Value {
        let num = |x: f64| {
            if x.is_finite() {
                json!(x)
            } else {
                serde_json::Value::Null
            }
        };
        json!({
            "winner": self.source,
            "score": num(self.score),
            "runner_up_score": self.runner_up_score.map(num),
            "margin": num(self.margin),
            "flagged": self.flagged,
            "flags": self.flags(),
            "hypotheses": self.hypotheses,
            "prior_deg": self.prior_deg.map(num),
            "recess": self.recess.map(num),
            "depth_sigmas": self.depth_sigmas.map(num),
        })
    }
}

impl RegionSummary {
    /// The `region_term` entry of the pose JSON (non-finite numbers as null).
    pub fn to_json(&self) -> serde_json::Value {
        json!({
            "rounds": self.rounds,
            "lines": self.lines,
            "rms_sigmas": self.rms_sigmas.is_finite().then_some(self.rms_sigmas),
            "moved_deg": self.moved_deg,
            "moved_mm": self.moved_mm,
        })
    }
}

impl FrameEstimate {
    /// The frame's entry of the `incusreg pose` JSON (without the frame's name and decoding
    /// time, which the caller knows): the pose with its quality figures, or `found: false` and
    /// the reason, and the per-stage timings (ms).
    pub fn to_json(&self) -> serde_json::Value {
        let t = &self.timings;
        let mut e = json!({
            "found": self.outcome.is_ok(),
            "bbox": self.bbox.map(|b| vec![b.x, b.y, b.w, b.h]),
            "visible_pixels": self.mask_pixels,
            "locator": self.located.map(|l| l.to_json()),
            "correspondences": self.correspondences.image.len(),
            "timings_ms": {
                "locate": t.locate,
                "unet": t.unet,
                "correspond": t.correspond,
                "pnp": t.pnp,
                "total": t.total,
            },
        });
        match &self.outcome {
            Err(nf) => e["reason"] = json!(nf.reason),
            Ok(r) => {
                if let serde_json::Value::Object(pose) = r.pose.to_bop_json() {
                    e.as_object_mut().expect("an object").extend(pose);
                }
                e["inliers"] = json!(r.inlier_count);
                e["reprojection_rmse_px"] = json!(r.rmse_px);
                e["std_rot_deg"] = json!(r.std_rot_deg);
                e["std_t_mm"] = json!(r.std_t_mm);
                e["std_centroid_mm"] = json!(r.std_centroid_mm);
                e["mirror_chosen"] = json!(r.mirror_chosen);
            }
        }
        if self.refinement.is_some() || t.refine > 0.0 {
            e["timings_ms"]["refine"] = json!(t.refine);
        }
        if let Some(f) = &self.refinement {
            e["hypothesis"] = f.to_json();
        }
        if let Some(g) = &self.region {
            e["region_term"] = g.to_json();
        }
        e["trusted"] = json!(self.trust.trusted);
        e["trust"] = self.trust.to_json();
        e
    }
}

impl Estimator {
    /// The pipeline's settings as the reports state them (`pipeline` in `incusreg pose` and
    /// `eval` JSON, the Python `Estimator.pipeline`). `per_frame_depth`: every frame had its own
    /// measured depth (`eval --measured-depth`), which the report states apart.
    pub fn settings_json(&self, per_frame_depth: bool) -> serde_json::Value {
        let o = &self.options;
        let measured = |r: &SelectOptions| per_frame_depth || r.score.depth.is_some();
        json!({
            "refine": match (&o.refine, &o.region) {
                (Some(_), Some(_)) => "region".to_string(),
                (Some(r), None) => format!("{:?}", r.mode).to_lowercase(),
                (None, _) => "off".into(),
            },
            "tta": o.tta,
            "locate_candidates": o.locate_candidates,
            "mask_is_silhouette": o.mask_is_silhouette,
            "mask_threshold": o.mask_threshold,
            "uv_tolerance": o.uv_tolerance,
            "prior_weight": o.refine.as_ref().map(|r| r.score.prior_weight),
            "refine_top": o.refine.as_ref().map(|r| r.refine_top),
            "silhouette_weight": o.refine.as_ref().map(|r| r.refine.silhouette_weight),
            "rendered_beyond_weight": o.refine.as_ref().map(|r| r.score.rendered_beyond_weight),
            "silhouette": o.refine.as_ref().map(|r| if r.score.uses_amodal_with(measured(r)) && self.coordmap.meta.amodal { "amodal" } else { "visible" }),
            "depth": o.refine.as_ref().and_then(|r| r.score.depth).filter(|_| !per_frame_depth).map(|d| json!({"mm": d.depth_mm, "sigma": d.sigma})),
            "prior": self.prior().filter(|_| o.refine.is_some()).map(|p| {
                let mut j = p.to_json();
                j["source"] = json!(o.prior.name());
                j
            }),
        })
    }
}
