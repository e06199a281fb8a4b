//! PnP-guided registration: the annotator's 2D–3D pairs through the project's solver
//! ([`incusreg_pnp::solve_pnp`]), every pair fitted (no RANSAC: four to a few dozen pairs picked
//! by hand, each one shown with its residual so a wrong one is seen and deleted).

use incusreg_io::json;
use incusreg_pnp::{Intrinsics, PnpOptions, Pose, solve_pnp};
use nalgebra::{Point2, Point3};
use serde_json::Value;

use crate::AnnotateError;
use crate::case::{Pair, Scene};

/// Reprojection error (px) of each pair at `pose`.
pub fn residuals(pairs: &[Pair], scene: &Scene, pose: &Pose, k: &Intrinsics) -> Vec<Option<f64>> {
    pairs
        .iter()
        .map(|p| {
            let x = p.point(scene)?;
            let q = k.project(&pose.transform(&Point3::from(x)).coords)?;
            Some((q - Point2::from(p.uv)).norm())
        })
        .collect()
}

/// Solve for the pose from the pairs; the figures the page shows with it.
pub fn solve(
    pairs: &[Pair],
    scene: &Scene,
    k: &Intrinsics,
) -> Result<(Pose, Value), AnnotateError> {
    let obj: Vec<Point3<f64>> = pairs
        .iter()
        .map(|p| p.point(scene).map(Point3::from))
        .collect::<Option<_>>()
        .ok_or_else(|| AnnotateError::Input("a pair names a mesh that is not loaded".into()))?;
    let img: Vec<Point2<f64>> = pairs.iter().map(|p| Point2::from(p.uv)).collect();
    let options = PnpOptions {
        ransac: false,
        ..PnpOptions::default()
    };
    let r = solve_pnp(&obj, &img, k, &options)
        .map_err(|e| AnnotateError::Input(format!("PnP: {e}")))?;
    let res = residuals(pairs, scene, &r.pose, k);
    let figures = json!({
        "pairs": pairs.len(),
        "residuals_px": res,
        "rmse_px": r.rmse_px,
        "std_rot_deg": r.std_rot_deg,
        "std_centroid_mm": r.std_centroid_mm,
        "mirror_chosen": r.mirror_chosen,
    });
    Ok((r.pose, figures))
}
