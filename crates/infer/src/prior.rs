//! The viewing prior: where a surgical microscope can be relative to the patient's CT frame.
//!
//! Patient CTs share a standard orientation and a cochlear-implant approach (posterior
//! tympanotomy through the facial recess) fixes the microscope's direction to within a few tens of
//! degrees, so the camera-from-CT rotation `R` of a new case lies near those of the training
//! cases. Left ears are the mirror image of right ears through the CT's left–right axis x; a view
//! of a mirrored scene is the mirrored view, so a left ear's rotation maps onto the right-ear
//! convention by `R → S R S`, `S = diag(−1, 1, 1)` (mirroring both the CT and the camera frame).
//!
//! The prior constrains the direction of view (the optical axis in the CT frame), with roll about
//! the axis free unless a roll spread is given ([`ViewingPrior`]). It is computed from the training
//! cases when a model is trained and ships in the model's metadata, so that a model never carries
//! the prior of a case it did not train on. It enters the render-and-compare score
//! (`crate::score`) as a MAP term (docs/pose_refinement.md), never as a constraint.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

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

/// The viewing prior in the right-ear convention: a Gaussian on the angle θ_d between the camera's
/// optical axis and the mean axis (both in the CT frame), and optionally one on the roll ψ about
/// the axis. Negative log-density, up to a constant: `½ (θ_d/σ_d)² + ½ (ψ/σ_r)²`.
///
/// Roll is free by default ([`ViewingPrior::roll_spread_deg`] `None`): the microscope's image can
/// be turned about its axis at will (and the exact re-views of the evaluation roll it by up to
/// ±180°), whereas the direction of view is fixed by the approach through the facial recess.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewingPrior {
    /// Mean camera-from-CT rotation of a right ear: its third row is the mean optical axis.
    pub mean: Rotation3<f64>,
    /// σ_d (degrees) of the viewing direction.
    pub spread_deg: f64,
    /// σ_r (degrees) of the roll about the optical axis; `None`: roll is free.
    pub roll_spread_deg: Option<f64>,
}

/// The spread a few training cases are shrunk towards (degrees): two or three views
/// under-estimate a spread badly (two cases 8° apart would claim σ = 4°), so the estimate is
/// pooled with [`PRIOR_SPREAD_WEIGHT`] pseudo-cases at this spread (docs/pose_refinement.md).
pub const PRIOR_SPREAD_DEG: f64 = 20.0;
/// Pseudo-case count of [`PRIOR_SPREAD_DEG`].
pub const PRIOR_SPREAD_WEIGHT: f64 = 2.0;

/// Swing–twist split of the camera-frame rotation `q` about the optical axis z: the swing's
/// rotation vector (⊥ z; its norm is the angle between z and `q z`) and the twist angle (radians,
/// in (−π, π]) with `q = swing · twist`.
pub fn swing_twist(q: &Rotation3<f64>) -> (Vector3<f64>, f64) {
    let uq = UnitQuaternion::from_rotation_matrix(q);
    let (w, k) = (uq.w, uq.k);
    let psi = if w == 0.0 && k == 0.0 {
        0.0
    } else {
        2.0 * k.atan2(w)
    };
    let psi = (psi + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    let twist = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), psi);
    let swing = uq * twist.inverse();
    (swing.scaled_axis(), psi)
}

impl ViewingPrior {
    /// The prior of training views: the chordal L2 mean (Hartley et al., "Rotation averaging",
    /// IJCV 2013, §5.3: the projection of Σ Rᵢ onto SO(3)) of their rotations, each brought to the
    /// right-ear convention, turned so that its optical axis is the normalised mean of theirs; the
    /// direction spread is their RMS axis angle to it, pooled with the default spread
    /// (`σ² = (n σ̂² + n₀ σ₀²) / (n + n₀)`, [`PRIOR_SPREAD_DEG`]); roll is free. `None` for no
    /// rotations.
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
        let chordal = project_to_rotation(&sum)?;
        let axis = |r: &Rotation3<f64>| r.inverse() * Vector3::z();
        let axis_sum: Vector3<f64> = right.iter().map(axis).sum();
        let mean_axis = axis_sum.try_normalize(1e-9)?;
        // The smallest CT-frame rotation taking the chordal mean's axis onto the mean axis.
        let turn = Rotation3::rotation_between(&axis(&chordal), &mean_axis)
            .unwrap_or_else(Rotation3::identity);
        let mean = chordal * turn.inverse();
        let n = right.len() as f64;
        let ms = right
            .iter()
            .map(|r| axis(r).angle(&mean_axis).powi(2))
            .sum::<f64>()
            / n;
        let s0 = PRIOR_SPREAD_DEG.to_radians();
        let pooled = (n * ms + PRIOR_SPREAD_WEIGHT * s0 * s0) / (n + PRIOR_SPREAD_WEIGHT);
        Some(ViewingPrior {
            mean,
            spread_deg: pooled.sqrt().to_degrees(),
            roll_spread_deg: None,
        })
    }

    /// `{"rotation": mean row-major, "spread_deg": σ_d}`, as reports state the prior.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "rotation": self.mean.matrix().transpose().iter().copied().collect::<Vec<f64>>(),
            "spread_deg": self.spread_deg,
        })
    }

    /// The mean rotation for a patient of `side`.
    pub fn mean_for(&self, side: Side) -> Rotation3<f64> {
        match side {
            Side::Right => self.mean,
            Side::Left => mirror_rotation(&self.mean),
        }
    }

    /// The side whose mean is nearer `r` (`side` when known).
    fn side_of(&self, r: &Rotation3<f64>, side: Option<Side>) -> Side {
        side.unwrap_or_else(|| {
            if self.angle_deg(r, Some(Side::Right)) <= self.angle_deg(r, Some(Side::Left)) {
                Side::Right
            } else {
                Side::Left
            }
        })
    }

    /// Full rotation angle (degrees) of `r` to the mean for `side`; with no side, to the nearer
    /// of the two.
    pub fn angle_deg(&self, r: &Rotation3<f64>, side: Option<Side>) -> f64 {
        let to = |m: Rotation3<f64>| rotation_angle(r, &m).to_degrees();
        match side {
            Some(s) => to(self.mean_for(s)),
            None => to(self.mean_for(Side::Right)).min(to(self.mean_for(Side::Left))),
        }
    }

    /// Angle (degrees) between the optical axis of `r` and the mean axis, and the roll (degrees)
    /// about it, both of `r R̄ᵀ` ([`swing_twist`]).
    pub fn direction_and_roll_deg(&self, r: &Rotation3<f64>, side: Option<Side>) -> (f64, f64) {
        let m = self.mean_for(self.side_of(r, side));
        let (swing, psi) = swing_twist(&(r * m.inverse()));
        (swing.norm().to_degrees(), psi.to_degrees())
    }

    /// The negative log-density `½ (θ_d/σ_d)² (+ ½ (ψ/σ_r)²)`.
    pub fn cost(&self, r: &Rotation3<f64>, side: Option<Side>) -> f64 {
        let (d, psi) = self.direction_and_roll_deg(r, side);
        let mut c = 0.5 * (d / self.spread_deg).powi(2);
        if let Some(sr) = self.roll_spread_deg {
            c += 0.5 * (psi / sr).powi(2);
        }
        c
    }

    /// The whitened Gauss–Newton residual `e` (camera frame, `cost = ½|e|²`) and the diagonal of
    /// its Jacobian under `R ← exp(ω) R` (first order: swing ≈ (ω_x, ω_y), twist ≈ ω_z).
    pub fn whitened_residual(
        &self,
        r: &Rotation3<f64>,
        side: Option<Side>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let m = self.mean_for(self.side_of(r, side));
        let (swing, psi) = swing_twist(&(r * m.inverse()));
        let inv_d = 1.0 / self.spread_deg.to_radians();
        let inv_r = self.roll_spread_deg.map_or(0.0, |s| 1.0 / s.to_radians());
        let e = Vector3::new(swing.x * inv_d, swing.y * inv_d, psi * inv_r);
        (e, Vector3::new(inv_d, inv_d, inv_r))
    }
}

/// The rotation nearest (Frobenius) to `m`, `U diag(1, 1, det(UVᵀ)) Vᵀ`.
fn project_to_rotation(m: &Matrix3<f64>) -> Option<Rotation3<f64>> {
    incusreg_pnp::nearest_rotation(m)
}
