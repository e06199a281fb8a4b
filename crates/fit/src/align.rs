//! Global initial alignment, with no initial guess: the template's and the patient's principal
//! frames (solid moments) matched under every sign choice, each start refined by a coarse
//! similarity ICP, the best kept.
//!
//! The axes of the ossicular chain's inertia ellipsoid are well separated (variances in the
//! ratio ≈ 0.26 : 0.45 : 1 on the shared cases), so matching frames leaves only the signs of the
//! axes open: four proper rotations for a right ear against a right-ear template, four
//! improper ones (rotation × reflection) for a left ear. Each sign choice is also tried turned
//! by ±`TURN` about each axis, which covers a segmentation whose extra or missing bits tilt its
//! frame. All of it is computed from the meshes alone, so the result does not depend on where
//! the patient's CT put the ossicles: the set of starts turns with the input.

use nalgebra::{Matrix3, Rotation3, Vector3};
use rayon::prelude::*;
use serde::Serialize;

use crate::geometry::Similarity;
use crate::icp::{IcpResult, similarity_icp, strided};
use crate::moments::SolidMoments;
use crate::surface::Surface;

/// The extra turn of each start about each principal axis (radians).
const TURN: f64 = std::f64::consts::FRAC_PI_6;
/// Samples per side in the coarse ICP of every start.
const COARSE_SAMPLES: usize = 300;
const COARSE_ITERATIONS: usize = 12;
/// Starts per side refined on the full samples.
const REFINED: usize = 2;
/// Samples per side in the final ICP.
const FULL_SAMPLES: usize = 1500;

/// Which ear the patient's mesh is, relative to the template's (the built-in one is a right
/// ear).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// Same side as the template: proper rotations only.
    Right,
    /// The mirror image: the template is reflected.
    Left,
    /// Both, the better fit wins.
    Auto,
}

impl Side {
    pub fn name(self) -> &'static str {
        match self {
            Side::Right => "right",
            Side::Left => "left",
            Side::Auto => "auto",
        }
    }
}

impl std::str::FromStr for Side {
    type Err = crate::FitError;

    fn from_str(s: &str) -> Result<Side, crate::FitError> {
        match s {
            "right" => Ok(Side::Right),
            "left" => Ok(Side::Left),
            "auto" => Ok(Side::Auto),
            _ => Err(crate::FitError::Input(format!(
                "side {:?}: expected \"right\", \"left\" or \"auto\"",
                s.chars().take(40).collect::<String>()
            ))),
        }
    }
}

/// The alignment found.
#[derive(Debug, Clone, Serialize)]
pub struct Alignment {
    #[serde(skip)]
    pub transform: Similarity,
    /// `right` or `left` (relative to the template).
    pub side: Side,
    /// Mean distance of the trimmed pairs after the similarity ICP (mm).
    pub score_mm: f64,
    /// The best score of the other side, when both were tried (mm).
    pub other_side_score_mm: Option<f64>,
    /// Starts tried.
    pub starts: usize,
}

/// Starts for one side: principal frames matched under each sign choice, times the turns.
fn starts(t: &SolidMoments, p: &SolidMoments, mirror: bool) -> Vec<Similarity> {
    let (et, _) = t.principal_axes();
    let (ep, _) = p.principal_axes();
    let scale = (p.volume / t.volume).cbrt();
    let mut turns = vec![Matrix3::identity()];
    for axis in [Vector3::x_axis(), Vector3::y_axis(), Vector3::z_axis()] {
        for angle in [-TURN, TURN] {
            turns.push(*Rotation3::from_axis_angle(&axis, angle).matrix());
        }
    }
    let mut out = Vec::new();
    for sx in [1.0, -1.0] {
        for sy in [1.0, -1.0] {
            for sz in [1.0, -1.0] {
                let s = Matrix3::from_diagonal(&Vector3::new(sx, sy, sz));
                for q in &turns {
                    // template principal coordinates → (turn, signs) → patient principal axes
                    let r = ep * s * q * et.transpose();
                    if (r.determinant() < 0.0) != mirror {
                        continue;
                    }
                    out.push(Similarity {
                        scale,
                        rotation: r,
                        translation: p.centroid - scale * (r * t.centroid),
                    });
                }
            }
        }
    }
    out
}

/// Align the template to the patient: every start through a coarse ICP, the best few of each
/// side through the full one.
pub fn align(
    template: &Surface,
    template_moments: &SolidMoments,
    patient: &Surface,
    patient_moments: &SolidMoments,
    patient_samples: &[[f64; 3]],
    side: Side,
    full_iterations: usize,
) -> Alignment {
    let coarse_t = strided(&template.vertices, COARSE_SAMPLES);
    let coarse_p = strided(patient_samples, COARSE_SAMPLES);
    let full_t = strided(&template.vertices, FULL_SAMPLES);
    let full_p = strided(patient_samples, FULL_SAMPLES);
    let sides: &[bool] = match side {
        Side::Right => &[false],
        Side::Left => &[true],
        Side::Auto => &[false, true],
    };
    let mut per_side: Vec<(bool, IcpResult)> = Vec::new();
    let mut tried = 0;
    for &mirror in sides {
        let starts = starts(template_moments, patient_moments, mirror);
        tried += starts.len();
        let mut coarse: Vec<IcpResult> = starts
            .into_par_iter()
            .map(|s| {
                similarity_icp(
                    template,
                    &coarse_t,
                    patient,
                    &coarse_p,
                    s,
                    COARSE_ITERATIONS,
                )
            })
            .collect();
        coarse.sort_by(|a, b| a.score.total_cmp(&b.score));
        let best = coarse
            .iter()
            .take(REFINED)
            .map(|c| {
                similarity_icp(
                    template,
                    &full_t,
                    patient,
                    &full_p,
                    c.transform,
                    full_iterations,
                )
            })
            .min_by(|a, b| a.score.total_cmp(&b.score))
            .expect("at least one start per side");
        per_side.push((mirror, best));
    }
    per_side.sort_by(|a, b| a.1.score.total_cmp(&b.1.score));
    let (mirror, best) = per_side[0];
    Alignment {
        transform: best.transform,
        side: if mirror { Side::Left } else { Side::Right },
        score_mm: best.score,
        other_side_score_mm: per_side.get(1).map(|o| o.1.score),
        starts: tried,
    }
}
