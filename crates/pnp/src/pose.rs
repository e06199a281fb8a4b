use nalgebra::{Matrix3, Matrix4, Point3, Rotation3, Vector3};

use crate::PnpError;

/// A rigid camera-from-object transform, `X_cam = R X_obj + t` (millimetres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub rotation: Rotation3<f64>,
    pub translation: Vector3<f64>,
}

impl Pose {
    pub fn identity() -> Self {
        Pose {
            rotation: Rotation3::identity(),
            translation: Vector3::zeros(),
        }
    }

    pub fn new(rotation: Rotation3<f64>, translation: Vector3<f64>) -> Self {
        Pose { rotation, translation }
    }

    /// Build from a matrix that must be a rotation (orthonormal, det +1, within `1e-6`) and a
    /// finite translation.
    pub fn from_matrix_parts(r: &Matrix3<f64>, t: &Vector3<f64>) -> Result<Self, PnpError> {
        if !r.iter().chain(t.iter()).all(|x| x.is_finite()) {
            return Err(PnpError::InvalidPose("non-finite entries".into()));
        }
        let orth = (r.transpose() * r - Matrix3::identity()).norm();
        let det = r.determinant();
        if orth > 1e-6 || (det - 1.0).abs() > 1e-6 {
            return Err(PnpError::InvalidPose(format!(
                "the 3×3 block is not a rotation (|RᵀR − I| = {orth:.2e}, det = {det:.6})"
            )));
        }
        // Re-orthonormalise so that accumulated text rounding does not leak into later maths.
        let rotation = Rotation3::from_matrix_eps(r, 1e-12, 100, Rotation3::identity());
        Ok(Pose { rotation, translation: *t })
    }

    /// Build from a homogeneous 4×4 matrix whose last row must be `0 0 0 1`.
    pub fn from_homogeneous(m: &Matrix4<f64>) -> Result<Self, PnpError> {
        let last = m.row(3);
        if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > 1e-9 {
            return Err(PnpError::InvalidPose("the last row of a 4×4 pose must be 0 0 0 1".into()));
        }
        let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
        let t: Vector3<f64> = m.fixed_view::<3, 1>(0, 3).into_owned();
        Self::from_matrix_parts(&r, &t)
    }

    pub fn to_homogeneous(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(self.rotation.matrix());
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }

    /// Map an object-frame point into the camera frame.
    pub fn transform(&self, p: &Point3<f64>) -> Point3<f64> {
        self.rotation * p + self.translation
    }

    /// Map an object-frame vector (direction) into the camera frame.
    pub fn transform_vector(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * v
    }

    pub fn inverse(&self) -> Pose {
        let rt = self.rotation.inverse();
        Pose {
            rotation: rt,
            translation: -(rt * self.translation),
        }
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }
}
