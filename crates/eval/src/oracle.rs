//! Oracle diagnostics: which input limits the pose?
//!
//! On a case with ground truth, the evaluation can hand the pose step parts of the truth in place
//! of what the networks saw, or start a refinement at the true pose, and measure what changes:
//!
//! - `truth-start`: the frame's selection also refines a start at the true pose (outside the
//!   hypotheses, so the reported pose is unchanged) and reports where it ends and its cost. When it
//!   ends as far from the truth as the winner, the score's own minimum is off and a better search
//!   cannot help; when it ends near the truth at a lower cost, the search missed it.
//! - `amodal`: the network's amodal plane becomes the mapped region rendered at the true pose.
//! - `visibility`: its visibility becomes that region ∩ the hand mask (the visible incus).
//! - `map`: its (μ, ν) become the true ones wherever the region is rendered.
//!
//! These numbers bound what a better network would give; they are never a result on their own.

use image::GrayImage;
use incusreg_infer::score::crop_camera;
use incusreg_infer::select::{SelectInputs, SelectResult, refine_from};
use incusreg_infer::{AtlasMap, Crop, FrameProbe, InferError};
use incusreg_mesh::Mesh;
use incusreg_pnp::Pose;
use incusreg_render::{Attributes, RenderOptions, SceneMesh, render};

use crate::EvalError;
use incusreg_infer::prior::rotation_angle;

/// What `incusreg eval --oracle` replaces with the truth.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Oracle {
    pub truth_start: bool,
    pub amodal: bool,
    pub visibility: bool,
    pub map: bool,
}

/// One part of the truth an [`Oracle`] hands over, by name (`eval --oracle`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OraclePart {
    TruthStart,
    Amodal,
    Visibility,
    Map,
}

impl OraclePart {
    /// The parts a user names, with what each does.
    pub const CHOICES: [(&'static str, &'static str); 4] = [
        (
            "truth-start",
            "Also refine a start at the true pose (the reported pose is unchanged): where the score's own minimum lies, i.e. whether the search or the score limits the pose.",
        ),
        (
            "amodal",
            "The network's amodal silhouette becomes the mapped region rendered at the true pose.",
        ),
        (
            "visibility",
            "The network's visibility becomes that region ∩ the hand mask.",
        ),
        (
            "map",
            "The network's (μ, ν) become the true ones wherever the region is rendered.",
        ),
    ];

    pub fn name(self) -> &'static str {
        match self {
            OraclePart::TruthStart => "truth-start",
            OraclePart::Amodal => "amodal",
            OraclePart::Visibility => "visibility",
            OraclePart::Map => "map",
        }
    }
}

impl std::str::FromStr for OraclePart {
    type Err = EvalError;

    fn from_str(s: &str) -> Result<Self, EvalError> {
        match s {
            "truth-start" => Ok(OraclePart::TruthStart),
            "amodal" => Ok(OraclePart::Amodal),
            "visibility" => Ok(OraclePart::Visibility),
            "map" => Ok(OraclePart::Map),
            _ => Err(EvalError::Invalid(format!(
                "oracle {s:?}: expected \"truth-start\", \"amodal\", \"visibility\" or \"map\""
            ))),
        }
    }
}

impl Oracle {
    /// The oracle handing over `parts`.
    pub fn of(parts: &[OraclePart]) -> Oracle {
        let has = |p: OraclePart| parts.contains(&p);
        Oracle {
            truth_start: has(OraclePart::TruthStart),
            amodal: has(OraclePart::Amodal),
            visibility: has(OraclePart::Visibility),
            map: has(OraclePart::Map),
        }
    }

    /// Whether any of the network's output is replaced.
    pub fn replaces_output(&self) -> bool {
        self.amodal || self.visibility || self.map
    }

    /// The names of what is replaced, for reports.
    pub fn names(&self) -> Vec<&'static str> {
        [
            (self.truth_start, OraclePart::TruthStart),
            (self.amodal, OraclePart::Amodal),
            (self.visibility, OraclePart::Visibility),
            (self.map, OraclePart::Map),
        ]
        .into_iter()
        .filter_map(|(on, part)| on.then_some(part.name()))
        .collect()
    }
}

/// Where a refinement started at the true pose ended (`truth-start`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthStart {
    /// Its rotation error (degrees).
    pub rotation_deg: f64,
    /// Its score's cost, and the selected pose's (lower is better).
    pub cost: f64,
    pub winner_cost: f64,
}

/// An atlas map's (μ, ν) per vertex as render attributes (NaN outside the region), once per case:
/// the truth is rendered with it in every frame.
pub fn map_attributes(map: &AtlasMap) -> Vec<f64> {
    (0..map.num_vertices())
        .flat_map(|v| match map.uv(v) {
            Some((mu, nu)) => [mu, nu],
            None => [f64::NAN, f64::NAN],
        })
        .collect()
}

/// The mapped region rendered at a pose inside a crop (the whole ossicles occlude; only the
/// region counts), and which crop pixels lie inside a frame mask.
pub struct TrueMap {
    /// Per crop pixel (row-major), the region's (μ, ν) when rendered there.
    pub uv: Vec<Option<[f64; 2]>>,
    /// Per crop pixel, whether its centre lies inside the mask (all, without a mask).
    pub in_mask: Vec<bool>,
}

impl TrueMap {
    /// `map_uv`: [`map_attributes`] of the map.
    pub fn render(
        ossicles: &Mesh,
        map_uv: &[f64],
        camera: &incusreg_pnp::Intrinsics,
        crop: &Crop,
        pose: &Pose,
        mask: Option<&GrayImage>,
    ) -> Result<TrueMap, String> {
        let s = crop.size;
        let cam = crop_camera(camera, crop);
        let scene = [SceneMesh::new(ossicles, *pose).with_attributes(Attributes::f64(map_uv, 2))];
        let rendered = render(&scene, &cam, None, RenderOptions::default())
            .map_err(|e| format!("cannot render the true map: {e}"))?;
        let a = rendered.attributes();
        let uv = (0..s * s)
            .map(|p| {
                let (mu, nu) = (a[2 * p], a[2 * p + 1]);
                (mu.is_finite() && nu.is_finite()).then_some([mu as f64, nu as f64])
            })
            .collect();
        let in_mask = (0..s * s)
            .map(|p| {
                let Some(m) = mask else { return true };
                let (x, y) = crop.pixel_to_frame((p % s) as f64, (p / s) as f64);
                x >= 0.0
                    && y >= 0.0
                    && (x as u32) < m.width()
                    && (y as u32) < m.height()
                    && m.get_pixel(x as u32, y as u32).0[0] > incusreg_infer::MASK_INSIDE_ABOVE
            })
            .collect();
        Ok(TrueMap { uv, in_mask })
    }
}

/// The probe that plays the oracle for one frame.
pub(crate) struct OracleProbe<'a> {
    pub oracle: Oracle,
    pub ossicles: &'a Mesh,
    /// [`map_attributes`] of the estimator's atlas map.
    pub map_uv: &'a [f64],
    pub camera: &'a incusreg_pnp::Intrinsics,
    pub gt: &'a Pose,
    pub mask: Option<&'a GrayImage>,
    /// Filled by `selected` with `truth_start`.
    pub truth_start: Option<TruthStart>,
}

impl FrameProbe for OracleProbe<'_> {
    fn network_output(&mut self, crop: &Crop, output: &mut [f32]) -> Result<(), InferError> {
        if !self.oracle.replaces_output() {
            return Ok(());
        }
        let truth = TrueMap::render(
            self.ossicles,
            self.map_uv,
            self.camera,
            crop,
            self.gt,
            self.mask,
        )
        .map_err(InferError::InvalidInput)?;
        let plane = crop.size * crop.size;
        let amodal = output.len() == 4 * plane;
        for (p, uv) in truth.uv.iter().enumerate() {
            if self.oracle.amodal && amodal {
                output[3 * plane + p] = uv.is_some() as u8 as f32;
            }
            if self.oracle.visibility {
                output[p] = (uv.is_some() && truth.in_mask[p]) as u8 as f32;
            }
            if let (true, Some([mu, nu])) = (self.oracle.map, uv) {
                output[plane + p] = *mu as f32;
                output[2 * plane + p] = *nu as f32;
            }
        }
        Ok(())
    }

    fn selected(
        &mut self,
        inputs: &SelectInputs<'_>,
        result: &SelectResult,
    ) -> Result<(), InferError> {
        if !self.oracle.truth_start {
            return Ok(());
        }
        self.truth_start = refine_from(inputs, self.gt)?.map(|r| TruthStart {
            rotation_deg: rotation_angle(&r.pose.rotation, &self.gt.rotation).to_degrees(),
            cost: r.score.cost,
            winner_cost: result.score.cost,
        });
        Ok(())
    }
}
