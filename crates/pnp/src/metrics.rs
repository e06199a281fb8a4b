//! Pose error metrics used by evaluation.
//!
//! - Rotation: the angle of `R_est R_gtᵀ` (degrees).
//! - Translation at the object's centroid c: `(R c + t) − (R_gt c + t_gt)` per camera axis (mm),
//!   and the depth error as a percentage of the true centroid depth. A CT-frame mesh sits 20–40 mm
//!   from the CT origin, so the raw `t − t_gt` (also reported) is mostly the rotation error times
//!   that lever arm.
//! - ADD (Hinterstoisser et al., ACCV 2012): mean distance between corresponding model points;
//!   ADD-S: mean distance from each true point to the nearest estimated one.
//! - MSSD and MSPD (Hodaň et al., BOP 2020; bop_toolkit `pose_error.py`, functions `mssd` and
//!   `mspd`), here without symmetries: the maximum 3D distance (mm) and the maximum 2D distance
//!   of the projections (px) between corresponding model points.

use incusreg_io::json;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Point3, Vector3};
use serde_json::Value;

use crate::{Intrinsics, PnpError, Pose};

/// Errors of an estimated pose against ground truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseErrors {
    pub rotation_deg: f64,
    /// The object point at which translation is measured (mean of the model points, or the origin
    /// when none were given).
    pub centroid: Point3<f64>,
    /// Camera-frame error of the centroid's position per axis (mm).
    pub translation_mm: [f64; 3],
    pub translation_norm_mm: f64,
    /// Signed depth error of the centroid, % of its true depth.
    pub depth_error_pct: f64,
    /// `t − t_gt` per axis (mm).
    pub raw_translation_mm: [f64; 3],
    pub raw_translation_norm_mm: f64,
    pub add_mm: Option<f64>,
    pub adds_mm: Option<f64>,
    pub mssd_mm: Option<f64>,
    pub mspd_px: Option<f64>,
}

impl PoseErrors {
    /// The errors as the reports write them (`incusreg pose`'s demo, `incusreg eval`; keys in
    /// docs/model_contract.md, "Pose errors"): `rotation_deg`; the signed camera-frame error of the
    /// centroid, estimate − truth, `dx_mm`, `dy_mm`, `dz_mm` and `dz_percent` (of its true depth);
    /// `translation_norm_mm` (its length) and `raw_translation_norm_mm` (|t − t_gt|); `add_mm`,
    /// `adds_mm`, `mssd_mm`, `mspd_px` (null when not computed). Non-finite numbers are null.
    pub fn to_json(&self) -> Value {
        let num = |x: f64| if x.is_finite() { json!(x) } else { Value::Null };
        let [dx, dy, dz] = self.translation_mm;
        json!({
            "rotation_deg": num(self.rotation_deg),
            "dx_mm": num(dx),
            "dy_mm": num(dy),
            "dz_mm": num(dz),
            "dz_percent": num(self.depth_error_pct),
            "translation_norm_mm": num(self.translation_norm_mm),
            "raw_translation_norm_mm": num(self.raw_translation_norm_mm),
            "add_mm": self.add_mm.map(num),
            "adds_mm": self.adds_mm.map(num),
            "mssd_mm": self.mssd_mm.map(num),
            "mspd_px": self.mspd_px.map(num),
        })
    }
}

/// The angle (degrees) of the rotation taking `b` to `a`, accurate near 0 and near 180°:
/// atan2(‖vee(M − Mᵀ)‖/2, (tr M − 1)/2) with M = a bᵀ.
pub fn rotation_error_deg(a: &nalgebra::Rotation3<f64>, b: &nalgebra::Rotation3<f64>) -> f64 {
    let m = a.matrix() * b.matrix().transpose();
    let s = Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    )
    .norm()
        / 2.0;
    let c = (m.trace() - 1.0) / 2.0;
    s.atan2(c).to_degrees()
}

/// Mean distance between corresponding transformed points (mm).
pub fn add(est: &Pose, gt: &Pose, points: &[Point3<f64>]) -> f64 {
    points
        .iter()
        .map(|p| (est.transform(p) - gt.transform(p)).norm())
        .sum::<f64>()
        / points.len() as f64
}

/// Mean distance from each point under the true pose to the nearest point under the estimate (mm);
/// a k-d tree keeps it O(n log n).
pub fn adds(est: &Pose, gt: &Pose, points: &[Point3<f64>]) -> f64 {
    let moved: Vec<[f64; 3]> = points
        .iter()
        .map(|p| {
            let q = est.transform(p);
            [q.x, q.y, q.z]
        })
        .collect();
    let tree: ImmutableKdTree<f64, 3> =
        ImmutableKdTree::new_from_slice(&moved).expect("a non-empty point set");
    points
        .iter()
        .map(|p| {
            let q = gt.transform(p);
            tree.query(&[q.x, q.y, q.z])
                .nearest_one::<SquaredEuclidean<f64>>()
                .execute()
                .distance
                .sqrt()
        })
        .sum::<f64>()
        / points.len() as f64
}

/// Maximum distance between corresponding transformed points (mm): bop_toolkit `mssd` with the
/// identity as the only symmetry.
pub fn mssd(est: &Pose, gt: &Pose, points: &[Point3<f64>]) -> f64 {
    points
        .iter()
        .map(|p| (est.transform(p) - gt.transform(p)).norm())
        .fold(0.0, f64::max)
}

/// Maximum distance between the projections of corresponding points (px): bop_toolkit `mspd`
/// with the identity as the only symmetry. Errors when a point is not in front of the camera
/// under either pose (its projection is undefined).
pub fn mspd(
    est: &Pose,
    gt: &Pose,
    points: &[Point3<f64>],
    k: &Intrinsics,
) -> Result<f64, PnpError> {
    let mut worst: f64 = 0.0;
    for (i, p) in points.iter().enumerate() {
        let (Some(a), Some(b)) = (
            k.project(&est.transform(p).coords),
            k.project(&gt.transform(p).coords),
        ) else {
            return Err(PnpError::InvalidPose(format!(
                "model point {i} is not in front of the camera, so MSPD is undefined"
            )));
        };
        worst = worst.max((a - b).norm());
    }
    Ok(worst)
}

/// All errors of `est` against `gt`. With `points` (model vertices, object frame) translation is
/// measured at their mean and ADD, ADD-S and MSSD are computed; with `k` too, MSPD.
pub fn pose_errors(
    est: &Pose,
    gt: &Pose,
    points: Option<&[Point3<f64>]>,
    k: Option<&Intrinsics>,
) -> Result<PoseErrors, PnpError> {
    for (name, p) in [("estimated", est), ("ground-truth", gt)] {
        if !p
            .rotation
            .matrix()
            .iter()
            .chain(p.translation.iter())
            .all(|x| x.is_finite())
        {
            return Err(PnpError::InvalidPose(format!(
                "the {name} pose has non-finite entries"
            )));
        }
    }
    let points = points.filter(|p| !p.is_empty());
    if let Some(pts) = points
        && let Some(i) = pts.iter().position(|p| !p.iter().all(|x| x.is_finite()))
    {
        return Err(PnpError::InvalidInput(format!(
            "model point {i} is not finite"
        )));
    }
    let centroid = match points {
        Some(pts) => {
            Point3::from(pts.iter().map(|p| p.coords).sum::<Vector3<f64>>() / pts.len() as f64)
        }
        None => Point3::origin(),
    };
    let d = est.transform(&centroid) - gt.transform(&centroid);
    let z_gt = gt.transform(&centroid).z;
    if z_gt.is_nan() || z_gt <= 0.0 {
        return Err(PnpError::InvalidPose(format!(
            "the ground truth puts the object's centroid at depth {z_gt:.3e} mm, not in front of the camera"
        )));
    }
    let raw = est.translation - gt.translation;
    let mspd_px = match (points, k) {
        (Some(pts), Some(k)) => {
            k.validate()?;
            Some(mspd(est, gt, pts, k)?)
        }
        _ => None,
    };
    Ok(PoseErrors {
        rotation_deg: rotation_error_deg(&est.rotation, &gt.rotation),
        centroid,
        translation_mm: [d.x, d.y, d.z],
        translation_norm_mm: d.norm(),
        depth_error_pct: 100.0 * d.z / z_gt,
        raw_translation_mm: [raw.x, raw.y, raw.z],
        raw_translation_norm_mm: raw.norm(),
        add_mm: points.map(|p| add(est, gt, p)),
        adds_mm: points.map(|p| adds(est, gt, p)),
        mssd_mm: points.map(|p| mssd(est, gt, p)),
        mspd_px,
    })
}
