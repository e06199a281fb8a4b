//! The viewing prior: where a surgical microscope can be relative to the patient's CT frame.
//!
//! Patient CTs share a standard orientation and a cochlear-implant approach (posterior
//! tympanotomy through the facial recess) fixes the microscope's direction to within a few tens of
//! degrees, so the camera-from-CT rotation `R` of a new case lies near those of the training
//! cases. Left ears are the mirror image of right ears through the CT's left–right axis x; a view
//! of a mirrored scene is the mirrored view, so a left ear's rotation maps onto the right-ear
//! convention by `R → S R S`, `S = diag(−1, 1, 1)` (mirroring both the CT and the camera frame).
//!
//! The prior is an isotropic distribution on SO(3) about a mean rotation `R̄` with angular spread
//! σ: its negative log-density, up to a constant, is `½ (θ/σ)²` with θ the angle of `R R̄ᵀ`. It
//! enters the render-and-compare score (`crate::score`) as a MAP term with a small weight
//! (docs/pose_refinement.md), never as a constraint.

use nalgebra::{Matrix3, Rotation3, Vector3};

/// Which ear a patient's CT shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    Right,
    Left,
}

impl Side {
    /// The side of an ossicles mesh in the atlas's correspondence (one shared triangle list, as
    /// the shared cases and every mesh the coordinate-map model accepts): the left ears' meshes
    /// were built by a reflection, which reverses the sign of the volume enclosed by the shared
    /// triangle list (shared cases: +35.9 and +41.2 mm³ for the right ears 5997 and 6088,
    /// −43.5 mm³ for the left ear 6742). `None` for a mesh enclosing no volume.
    pub fn of_atlas_mesh(vertices: &[[f64; 3]], triangles: &[[u32; 3]]) -> Option<Side> {
        let v = signed_volume(vertices, triangles);
        if !v.is_finite() || v == 0.0 {
            return None;
        }
        Some(if v > 0.0 { Side::Right } else { Side::Left })
    }
}

/// Volume enclosed by a closed triangle mesh with its triangles' winding (divergence theorem).
pub fn signed_volume(vertices: &[[f64; 3]], triangles: &[[u32; 3]]) -> f64 {
    let mut v = 0.0;
    for t in triangles {
        let [a, b, c] = t.map(|i| Vector3::from(vertices[i as usize]));
        v += a.dot(&b.cross(&c));
    }
    v / 6.0
}

/// The angle (radians) of `a b⁻¹`, robust near 0 and π (the trace formula's acos argument is
/// clamped: rounding can push it past ±1, where nalgebra's `angle` gives NaN).
pub fn rotation_angle(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
    let m = a.matrix() * b.matrix().transpose();
    ((m.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
}

/// `S R S` with `S = diag(−1, 1, 1)`: the rotation of the mirrored view of the mirrored object.
pub fn mirror_rotation(r: &Rotation3<f64>) -> Rotation3<f64> {
    let s = Matrix3::from_diagonal(&Vector3::new(-1.0, 1.0, 1.0));
    Rotation3::from_matrix_unchecked(s * r.matrix() * s)
}

/// Isotropic rotation prior in the right-ear convention.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewingPrior {
    /// Mean camera-from-CT rotation of a right ear.
    pub mean: Rotation3<f64>,
    /// Angular spread σ (degrees): the RMS angle of the training rotations to the mean.
    pub spread_deg: f64,
}

impl ViewingPrior {
    /// The prior of the three shared cases (5997, 6088 right; 6742 left, mirrored), as computed by
    /// [`ViewingPrior::from_rotations`] from their `gt_cam_T_obj.txt` (the test
    /// `refine_prior::shared_cases_prior_matches_the_data` recomputes it when the data is present).
    pub fn shared_cases() -> ViewingPrior {
        ViewingPrior {
            mean: Rotation3::from_matrix_unchecked(Matrix3::new(
                SHARED_MEAN[0],
                SHARED_MEAN[1],
                SHARED_MEAN[2],
                SHARED_MEAN[3],
                SHARED_MEAN[4],
                SHARED_MEAN[5],
                SHARED_MEAN[6],
                SHARED_MEAN[7],
                SHARED_MEAN[8],
            )),
            spread_deg: SHARED_SPREAD_DEG,
        }
    }

    /// The chordal L2 mean (Hartley et al., "Rotation averaging", IJCV 2013, §5.3: the projection
    /// of Σ Rᵢ onto SO(3)) of the training rotations, each brought to the right-ear convention, and
    /// their RMS angle to it. `None` for no rotations.
    pub fn from_rotations(rotations: &[(Rotation3<f64>, Side)]) -> Option<ViewingPrior> {
        if rotations.is_empty() {
            return None;
        }
        let right: Vec<Rotation3<f64>> = rotations
            .iter()
            .map(|(r, side)| match side {
                Side::Right => *r,
                Side::Left => mirror_rotation(r),
            })
            .collect();
        let sum: Matrix3<f64> = right.iter().map(|r| *r.matrix()).sum();
        let mean = project_to_rotation(&sum)?;
        let ms = right
            .iter()
            .map(|r| rotation_angle(r, &mean).powi(2))
            .sum::<f64>()
            / right.len() as f64;
        Some(ViewingPrior {
            mean,
            // A single case has no spread; keep σ positive so the prior stays a density.
            spread_deg: ms.sqrt().to_degrees().max(1.0),
        })
    }

    /// The mean rotation for a patient of `side`.
    pub fn mean_for(&self, side: Side) -> Rotation3<f64> {
        match side {
            Side::Right => self.mean,
            Side::Left => mirror_rotation(&self.mean),
        }
    }

    /// Angle (degrees) of `r` to the mean for `side`; with no side, to the nearer of the two.
    pub fn angle_deg(&self, r: &Rotation3<f64>, side: Option<Side>) -> f64 {
        let to = |m: Rotation3<f64>| rotation_angle(r, &m).to_degrees();
        match side {
            Some(s) => to(self.mean_for(s)),
            None => to(self.mean_for(Side::Right)).min(to(self.mean_for(Side::Left))),
        }
    }

    /// The rotation vector (camera frame, radians) from the mean to `r`: `log(R R̄ᵀ)`, whose norm is
    /// θ; the Gauss–Newton residual of the prior term.
    pub fn log_residual(&self, r: &Rotation3<f64>, side: Option<Side>) -> Vector3<f64> {
        let side = side.unwrap_or_else(|| {
            if self.angle_deg(r, Some(Side::Right)) <= self.angle_deg(r, Some(Side::Left)) {
                Side::Right
            } else {
                Side::Left
            }
        });
        (r * self.mean_for(side).inverse()).scaled_axis()
    }
}

/// The rotation nearest (Frobenius) to `m`, `U diag(1, 1, det(UVᵀ)) Vᵀ`.
fn project_to_rotation(m: &Matrix3<f64>) -> Option<Rotation3<f64>> {
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let d = (u * vt).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt;
    r.iter()
        .all(|x| x.is_finite())
        .then(|| Rotation3::from_matrix_unchecked(r))
}

/// Row-major mean rotation of the shared cases (right-ear convention).
const SHARED_MEAN: [f64; 9] = [
    0.0669097129,
    -0.0729376211,
    -0.9950895406,
    0.3732552411,
    0.9267395041,
    -0.0428300892,
    0.9253127122,
    -0.3685566374,
    0.0892322235,
];
/// RMS angle (degrees) of the shared cases' rotations to [`SHARED_MEAN`].
const SHARED_SPREAD_DEG: f64 = 19.72;
