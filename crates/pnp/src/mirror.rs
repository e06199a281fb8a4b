//! The mirror (Necker-reversal) ambiguity of near-orthographic views.
//!
//! Under weak perspective, a flat object and its reflection in depth about the plane through its
//! centroid perpendicular to the line of sight project to the same image. The rigid motion that
//! realises that reflection is `R′ = H R D`, with `H = I − 2vvᵀ` the reflection across the plane
//! perpendicular to the viewing direction v of the centroid (camera frame) and `D = I − 2nnᵀ` the
//! reflection across the object's plane of least spread (normal n, object frame): for points on
//! that plane `R′X = H R X`, and `det R′ = (−1)(+1)(−1) = +1`. For the curved incus patch the two
//! poses are distinct local minima of the reprojection error, of nearly equal depth at f = 50,000 px;
//! a local solver started in the wrong basin stays there (OpenCV's ITERATIVE flips this way), so the
//! solver refines both and keeps the lower cost.

use nalgebra::{Matrix3, Vector3};

use crate::Pose;
use crate::epnp::PrincipalFrame;
use crate::pose::nearest_rotation;

/// The mirrored pose of `pose` for object points with principal frame `frame` (same object frame
/// as `pose`), keeping the camera-frame position of their centroid.
pub(crate) fn mirror_pose(pose: &Pose, frame: &PrincipalFrame) -> Pose {
    let n = frame.axes.column(2).into_owned();
    let c_obj = frame.centroid;
    let c_cam = pose.rotation * c_obj + pose.translation;
    let v = c_cam.normalize();
    let h = Matrix3::identity() - 2.0 * v * v.transpose();
    let d = Matrix3::identity() - 2.0 * n * n.transpose();
    let r = h * pose.rotation.matrix() * d;
    // H R D is a rotation in exact arithmetic; project to SO(3) against rounding.
    let rotation = nearest_rotation(&r).unwrap_or(pose.rotation);
    let translation: Vector3<f64> = c_cam - rotation * c_obj;
    Pose::new(rotation, translation)
}
