//! The motion model and filter: an error-state Kalman filter (Solà, "Quaternion kinematics for
//! the error-state Kalman filter", 2017, §5–7) on the pose with a constant-velocity model.
//!
//! The nominal state is the incus's rotation R (camera from CT), the camera-frame position p of a
//! fixed reference point c on the incus (p = R c + t: the point the PnP covariance is about, so its
//! large depth uncertainty stays on the depth axis), and the per-frame velocities ω (rad/frame,
//! camera frame) and v (mm/frame). The error state is δx = [δθ, δp, δω, δv] ∈ ℝ¹² with
//! R = exp(δθ) R̂. Prediction is R ← exp(ω) R, p ← p + v with white-noise acceleration as the
//! process noise (the velocities random-walk); a measured pose updates the error state through
//! H = [I₆ 0] and is injected back. The innovation's Mahalanobis distance is the tracker's
//! residual: a measurement the motion model cannot explain is a loss, not an update.

use incusreg_pnp::Pose;
use nalgebra::{Matrix6, Point3, Rotation3, SMatrix, SVector, Vector3, Vector6};

type Matrix12 = SMatrix<f64, 12, 12>;
type Matrix6x12 = SMatrix<f64, 6, 12>;

/// The filter's noise settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterOptions {
    /// Standard deviation of the rotational acceleration, degrees per frame².
    pub rotation_accel_deg: f64,
    /// Standard deviation of the reference point's acceleration, mm per frame².
    pub position_accel_mm: f64,
    /// Floor of a measurement's rotation standard deviation, degrees: the PnP covariance states
    /// the fit's noise only, not the network's frame-to-frame disagreement (2–13° between
    /// consecutive re-views 0.3° apart of case 5997 with the built-in model, 2026-12-20).
    pub min_rotation_std_deg: f64,
    /// Floor of a measurement's position standard deviation per axis, mm.
    pub min_position_std_mm: f64,
    /// Standard deviations of the velocities at acquisition (the first motion is unknown).
    pub initial_rotation_speed_deg: f64,
    pub initial_speed_mm: f64,
}

impl Default for FilterOptions {
    fn default() -> Self {
        FilterOptions {
            rotation_accel_deg: 0.5,
            position_accel_mm: 0.2,
            min_rotation_std_deg: 8.0,
            min_position_std_mm: 5.0,
            initial_rotation_speed_deg: 2.0,
            initial_speed_mm: 1.0,
        }
    }
}

/// One measured pose for the filter: the pose with the covariance of (ω [rad, camera frame],
/// reference-point position [mm]).
#[derive(Debug, Clone, Copy)]
pub struct Measurement {
    pub pose: Pose,
    pub covariance: Matrix6<f64>,
}

/// What an update did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Innovation {
    /// √(rᵀ S⁻¹ r): the measurement's distance from the prediction in standard deviations
    /// (χ with 6 degrees of freedom).
    pub mahalanobis: f64,
    /// The rotation between the measurement and the prediction, degrees.
    pub rotation_deg: f64,
}

/// The constant-velocity error-state Kalman filter on the incus pose.
#[derive(Debug, Clone)]
pub struct PoseFilter {
    options: FilterOptions,
    /// The reference point c (CT frame, mm).
    reference: Point3<f64>,
    rotation: Rotation3<f64>,
    position: Vector3<f64>,
    omega: Vector3<f64>,
    velocity: Vector3<f64>,
    covariance: Matrix12,
}

impl PoseFilter {
    /// Start from a measured pose at rest (velocities zero, with the initial uncertainty).
    pub fn new(reference: Point3<f64>, m: &Measurement, options: FilterOptions) -> PoseFilter {
        let mut covariance = Matrix12::zeros();
        covariance
            .fixed_view_mut::<6, 6>(0, 0)
            .copy_from(&floored(&m.covariance, &options));
        let (w, v) = (
            options.initial_rotation_speed_deg.to_radians().powi(2),
            options.initial_speed_mm.powi(2),
        );
        for i in 0..3 {
            covariance[(6 + i, 6 + i)] = w;
            covariance[(9 + i, 9 + i)] = v;
        }
        PoseFilter {
            options,
            reference,
            rotation: m.pose.rotation,
            position: m.pose.transform(&reference).coords,
            omega: Vector3::zeros(),
            velocity: Vector3::zeros(),
            covariance,
        }
    }

    /// The current pose (camera from CT).
    pub fn pose(&self) -> Pose {
        Pose::new(
            self.rotation,
            self.position - self.rotation * self.reference.coords,
        )
    }

    /// The reference point (CT frame).
    pub fn reference(&self) -> Point3<f64> {
        self.reference
    }

    /// Standard deviation of the current rotation, degrees (√tr of its covariance block).
    pub fn rotation_std_deg(&self) -> f64 {
        let c = &self.covariance;
        (c[(0, 0)] + c[(1, 1)] + c[(2, 2)])
            .max(0.0)
            .sqrt()
            .to_degrees()
    }

    /// Standard deviations of the reference point's position, mm (camera axes).
    pub fn position_std_mm(&self) -> [f64; 3] {
        let c = &self.covariance;
        [3, 4, 5].map(|i| c[(i, i)].max(0.0).sqrt())
    }

    /// Advance one frame: the pose moves by the velocities, the uncertainty grows by the
    /// process noise. Returns the predicted pose.
    pub fn predict(&mut self) -> Pose {
        self.rotation = Rotation3::new(self.omega) * self.rotation;
        self.position += self.velocity;
        // F = [[I, I], [0, I]] per (pose, velocity) pair, to first order in ω.
        let mut f = Matrix12::identity();
        for i in 0..6 {
            f[(i, 6 + i)] = 1.0;
        }
        let mut q = Matrix12::zeros();
        let a = [
            self.options.rotation_accel_deg.to_radians(),
            self.options.position_accel_mm,
        ];
        // Discrete white-noise acceleration (one frame): [[a²/4, a²/2], [a²/2, a²]].
        for i in 0..6 {
            let a2 = a[i / 3].powi(2);
            q[(i, i)] = a2 / 4.0;
            q[(i, 6 + i)] = a2 / 2.0;
            q[(6 + i, i)] = a2 / 2.0;
            q[(6 + i, 6 + i)] = a2;
        }
        self.covariance = f * self.covariance * f.transpose() + q;
        self.pose()
    }

    /// The innovation a measurement would have against the current (predicted) state, without
    /// taking it: the residual the tracker decides a loss on.
    pub fn innovation(&self, m: &Measurement) -> Innovation {
        let (r, s) = self.residual(m);
        Innovation {
            mahalanobis: chi(&r, &s),
            rotation_deg: r.fixed_rows::<3>(0).norm().to_degrees(),
        }
    }

    /// The rotation part of [`PoseFilter::innovation`] (χ over its 3 dof), with the measurement
    /// floors of `floors` in place of the filter's own: a measurement the filter does not take,
    /// checked as what it is.
    pub fn rotation_innovation(&self, m: &Measurement, floors: &FilterOptions) -> Innovation {
        let (r, s) = self.residual_floored(m, floors);
        let (r, s) = (
            r.fixed_rows::<3>(0).into_owned(),
            s.fixed_view::<3, 3>(0, 0).into_owned(),
        );
        Innovation {
            mahalanobis: chi(&r, &s),
            rotation_deg: r.norm().to_degrees(),
        }
    }

    /// Take a measurement (after [`PoseFilter::predict`]).
    pub fn update(&mut self, m: &Measurement) -> Innovation {
        let innovation = self.innovation(m);
        let (r, s) = self.residual(m);
        let Some(si) = s.try_inverse() else {
            return innovation;
        };
        let h = observation();
        let p = self.covariance;
        let gain = p * h.transpose() * si;
        let dx: SVector<f64, 12> = gain * r;
        self.rotation = Rotation3::new(dx.fixed_rows::<3>(0).into_owned()) * self.rotation;
        self.position += dx.fixed_rows::<3>(3);
        self.omega += dx.fixed_rows::<3>(6);
        self.velocity += dx.fixed_rows::<3>(9);
        // Joseph form: stays symmetric positive semi-definite.
        let ikh = Matrix12::identity() - gain * h;
        let rm = floored(&m.covariance, &self.options);
        self.covariance = ikh * p * ikh.transpose() + gain * rm * gain.transpose();
        innovation
    }

    /// r = [log(R_m R̂ᵀ), p_m − p̂] and S = H P Hᵀ + R_m.
    fn residual(&self, m: &Measurement) -> (Vector6<f64>, Matrix6<f64>) {
        self.residual_floored(m, &self.options)
    }

    fn residual_floored(
        &self,
        m: &Measurement,
        floors: &FilterOptions,
    ) -> (Vector6<f64>, Matrix6<f64>) {
        let dr = (m.pose.rotation * self.rotation.inverse()).scaled_axis();
        let dp = m.pose.transform(&self.reference).coords - self.position;
        let r = Vector6::new(dr.x, dr.y, dr.z, dp.x, dp.y, dp.z);
        let s =
            self.covariance.fixed_view::<6, 6>(0, 0).into_owned() + floored(&m.covariance, floors);
        (r, s)
    }
}

fn observation() -> Matrix6x12 {
    let mut h = Matrix6x12::zeros();
    for i in 0..6 {
        h[(i, i)] = 1.0;
    }
    h
}

/// `√(rᵀ S⁻¹ r)`, the residual's distance in standard deviations (∞ for a singular `S`).
fn chi<const N: usize>(r: &SVector<f64, N>, s: &SMatrix<f64, N, N>) -> f64 {
    s.try_inverse()
        .map(|si| (r.transpose() * si * r)[(0, 0)].max(0.0).sqrt())
        .unwrap_or(f64::INFINITY)
}

/// The measurement covariance with the floors added to its diagonal (a non-finite one is
/// replaced by the floors alone).
fn floored(c: &Matrix6<f64>, o: &FilterOptions) -> Matrix6<f64> {
    let mut c = if c.iter().all(|x| x.is_finite()) {
        (c + c.transpose()) / 2.0
    } else {
        Matrix6::zeros()
    };
    let r = (o.min_rotation_std_deg.to_radians() / 3f64.sqrt()).powi(2);
    let p = o.min_position_std_mm.powi(2);
    for i in 0..3 {
        c[(i, i)] += r;
        c[(3 + i, 3 + i)] += p;
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use incusreg_pnp::metrics::rotation_error_deg;

    fn measured(pose: Pose) -> Measurement {
        Measurement {
            pose,
            covariance: Matrix6::identity() * 1e-6,
        }
    }

    #[test]
    fn constant_motion_is_predicted_after_a_few_frames() {
        let c = Point3::new(1.0, 2.0, 3.0);
        let step = Rotation3::from_euler_angles(0.0, 0.0, 1f64.to_radians());
        let at = |i: i32| {
            Pose::new(
                step.powf(i as f64),
                Vector3::new(0.1 * i as f64, 0.0, 400.0),
            )
        };
        let mut f = PoseFilter::new(c, &measured(at(0)), FilterOptions::default());
        for i in 1..20 {
            f.predict();
            f.update(&measured(at(i)));
        }
        let predicted = f.predict();
        let truth = at(20);
        assert!(rotation_error_deg(&predicted.rotation, &truth.rotation) < 0.1);
        assert!((predicted.transform(&c) - truth.transform(&c)).norm() < 0.05);
    }

    #[test]
    fn a_jump_is_many_standard_deviations_away_and_a_step_is_not() {
        let c = Point3::origin();
        let p0 = Pose::new(Rotation3::identity(), Vector3::new(0.0, 0.0, 400.0));
        let mut f = PoseFilter::new(c, &measured(p0), FilterOptions::default());
        for _ in 0..10 {
            f.predict();
            f.update(&measured(p0));
        }
        f.predict();
        let small = Pose::new(
            Rotation3::from_euler_angles(1f64.to_radians(), 0.0, 0.0),
            p0.translation,
        );
        let cut = Pose::new(
            Rotation3::from_euler_angles(0.0, 0.0, 60f64.to_radians()),
            p0.translation,
        );
        // The cut must be called a jump by the lost rule (its default threshold), a 1° step not.
        let jump = crate::lost::LostOptions::default().max_innovation_sigmas;
        assert!(f.innovation(&measured(small)).mahalanobis < 3.0);
        let cut_sigmas = f.innovation(&measured(cut)).mahalanobis;
        assert!(cut_sigmas > jump, "a 60° cut is {cut_sigmas:.1} σ");
    }

    /// The region term's floors (1°) in the filter; the network's rotation checked with a floor
    /// of its own (8° here, the filter's without the term): its frame-to-frame disagreement of 10°
    /// and a depth 50 mm off are not a jump, a 60° cut is.
    #[test]
    fn the_networks_rotation_is_checked_with_its_own_floor() {
        let c = Point3::origin();
        let p0 = Pose::new(Rotation3::identity(), Vector3::new(0.0, 0.0, 400.0));
        let region = FilterOptions {
            min_rotation_std_deg: 1.0,
            min_position_std_mm: 0.05,
            ..FilterOptions::default()
        };
        let mut f = PoseFilter::new(c, &measured(p0), region);
        for _ in 0..10 {
            f.predict();
            f.update(&measured(p0));
        }
        f.predict();
        let network = FilterOptions::default();
        let jump = crate::lost::LostOptions::default().max_innovation_sigmas;
        let disagreeing = Pose::new(
            Rotation3::from_euler_angles(0.0, 10f64.to_radians(), 0.0),
            p0.translation + Vector3::new(0.0, 0.0, 50.0),
        );
        let i = f.rotation_innovation(&measured(disagreeing), &network);
        assert!(i.mahalanobis < jump, "{:.1} σ", i.mahalanobis);
        assert!((i.rotation_deg - 10.0).abs() < 1e-6);
        // The filter's own floors would call it a jump.
        assert!(f.innovation(&measured(disagreeing)).mahalanobis > jump);
        let cut = Pose::new(
            Rotation3::from_euler_angles(0.0, 0.0, 60f64.to_radians()),
            p0.translation,
        );
        let i = f.rotation_innovation(&measured(cut), &network);
        assert!(
            i.mahalanobis > 2.0 * jump,
            "a 60° cut is {:.1} σ",
            i.mahalanobis
        );
    }
}
