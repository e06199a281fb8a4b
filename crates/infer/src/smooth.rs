//! Temporal smoothing of a pose sequence (`incusreg pose --smooth`).
//!
//! First-order exponential smoothing on SE(3): the rotation moves from the smoothed one towards
//! each new estimate by the fraction `alpha` along the geodesic (quaternion slerp), the translation
//! linearly. A frame without a pose leaves the state unchanged, so one miss does not reset it.
//! `alpha` = 1 is no smoothing; smaller values average over about `1 / alpha` frames at the cost
//! of that much lag behind real motion.

use incusreg_pnp::Pose;
use nalgebra::UnitQuaternion;

use crate::InferError;

#[derive(Debug, Clone)]
pub struct PoseSmoother {
    alpha: f64,
    state: Option<Pose>,
}

impl PoseSmoother {
    /// Errors unless `alpha` lies in (0, 1].
    pub fn new(alpha: f64) -> Result<PoseSmoother, InferError> {
        if !(alpha > 0.0 && alpha <= 1.0) {
            return Err(InferError::InvalidOption {
                option: "smooth_alpha",
                value: crate::shown(alpha),
                expected: "a fraction in (0, 1]",
            });
        }
        Ok(PoseSmoother { alpha, state: None })
    }

    /// Feed the next frame's estimate; returns the smoothed pose.
    pub fn update(&mut self, pose: &Pose) -> Pose {
        let next = match &self.state {
            None => *pose,
            Some(prev) => {
                let q0 = UnitQuaternion::from_rotation_matrix(&prev.rotation);
                let q1 = UnitQuaternion::from_rotation_matrix(&pose.rotation);
                // slerp takes the short way round (q and −q are the same rotation).
                let q = q0.try_slerp(&q1, self.alpha, 1e-12).unwrap_or(q1);
                Pose::new(
                    q.to_rotation_matrix(),
                    prev.translation + (pose.translation - prev.translation) * self.alpha,
                )
            }
        };
        self.state = Some(next);
        next
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    #[test]
    fn smoothing_halves_the_step_and_converges() {
        let a = Pose::new(Rotation3::identity(), Vector3::new(0.0, 0.0, 100.0));
        let b = Pose::new(
            Rotation3::from_axis_angle(&Vector3::z_axis(), 0.2),
            Vector3::new(2.0, 0.0, 100.0),
        );
        let mut s = PoseSmoother::new(0.5).unwrap();
        assert_eq!(s.update(&a), a);
        let m = s.update(&b);
        assert!((m.rotation.angle() - 0.1).abs() < 1e-12);
        assert!((m.translation.x - 1.0).abs() < 1e-12);
        for _ in 0..60 {
            s.update(&b);
        }
        let end = s.update(&b);
        assert!(
            (end.rotation.angle() - 0.2).abs() < 1e-9 && (end.translation.x - 2.0).abs() < 1e-9
        );
        assert_eq!(PoseSmoother::new(1.0).unwrap().update(&b), b);
        for bad in [0.0, -0.5, 1.5, f64::NAN] {
            assert!(PoseSmoother::new(bad).is_err());
        }
    }
}
