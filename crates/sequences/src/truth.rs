//! The truth written beside a sequence's frames (`truth.json`): the camera, and per frame the
//! pose (BOP: `cam_R_m2c` row-major, `cam_t_m2c` mm, `x_cam = R x_obj + t`), `cam_K`, the
//! flags a tracker is judged on, and what was done to the frame's appearance.

use std::path::Path;

use incusreg_pnp::{Intrinsics, Pose};
use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use crate::SequenceError;

/// Flags of one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Flags {
    /// The synthetic instrument covers part of the visible incus.
    pub occluded: bool,
    /// The first frame after a cut (a jump of the view): a tracker must re-acquire here.
    pub cut: bool,
}

/// What was done to one frame's appearance, for the record.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Appearance {
    /// Multiplier of the RGB values (exposure).
    pub gain: f64,
    /// Gaussian defocus blur, σ in pixels (0: none).
    pub blur_sigma_px: f64,
    /// Gaussian sensor noise, σ in 8-bit levels.
    pub noise_sigma: f64,
}

/// The truth of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameTruth {
    pub index: usize,
    /// The frame's file name in a PNG folder; `None` when only a video was written.
    pub file: Option<String>,
    pub timestamp_s: f64,
    #[serde(rename = "cam_R_m2c")]
    pub cam_r_m2c: [f64; 9],
    pub cam_t_m2c: [f64; 3],
    /// K row-major, as BOP's `cam_K`.
    #[serde(rename = "cam_K")]
    pub cam_k: [f64; 9],
    pub flags: Flags,
    /// Share of the visible incus mask hidden by the instrument (0 when not occluded).
    pub occluded_fraction: f64,
    /// The mesh's vertex centroid projected with the true pose (px, continuous coordinates);
    /// `None` behind the camera.
    pub centroid_px: Option<[f64; 2]>,
    /// Tight box `[x, y, w, h]` of the target's visible mask: the warped hand-drawn incus mask
    /// for re-views, the rendered ossicles for renders; `None` when nothing is visible.
    pub mask_bbox: Option<[u32; 4]>,
    pub mask_pixels: usize,
    pub appearance: Appearance,
}

impl FrameTruth {
    pub fn pose(&self) -> Pose {
        let r = nalgebra::Matrix3::from_row_slice(&self.cam_r_m2c);
        let t = nalgebra::Vector3::from_column_slice(&self.cam_t_m2c);
        Pose::from_matrix_parts(&r, &t).expect("a pose written from a rotation")
    }
}

/// The truth of a whole sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceTruth {
    /// `"review"` (exact re-views of a real frame) or `"render"` (rendered meshes).
    pub kind: String,
    /// Where the frames come from: the case folder, or `"phantom"`.
    pub source: String,
    /// What the pose is of.
    pub object: String,
    pub seed: u64,
    pub fps: u32,
    pub width: u32,
    pub height: u32,
    /// BOP `camera.json` layout.
    pub camera: CameraJson,
    /// The video file, when one was written.
    pub video: Option<String>,
    pub note: String,
    pub frames: Vec<FrameTruth>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraJson {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: u32,
    pub height: u32,
}

impl From<&Intrinsics> for CameraJson {
    fn from(k: &Intrinsics) -> Self {
        CameraJson {
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            width: k.width,
            height: k.height,
        }
    }
}

impl CameraJson {
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics {
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            width: self.width,
            height: self.height,
        }
    }
}

impl SequenceTruth {
    pub fn read(path: impl AsRef<Path>) -> Result<SequenceTruth, SequenceError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| SequenceError::Input {
            path: path.to_path_buf(),
            message: format!("cannot read ({e})"),
        })?;
        serde_json::from_str(&text).map_err(|e| SequenceError::Input {
            path: path.to_path_buf(),
            message: format!("not a sequence truth file ({e})"),
        })
    }
}

/// Row-major R, t and K of a pose and camera.
pub(crate) fn bop_arrays(pose: &Pose, k: &Intrinsics) -> ([f64; 9], [f64; 3], [f64; 9]) {
    let m = pose.rotation.matrix();
    let mut r = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            r[3 * i + j] = m[(i, j)];
        }
    }
    let t = [pose.translation.x, pose.translation.y, pose.translation.z];
    let km = k.matrix();
    let mut kk = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            kk[3 * i + j] = km[(i, j)];
        }
    }
    (r, t, kk)
}

/// The projection of a mesh point through a pose; `None` behind the camera.
pub(crate) fn project(pose: &Pose, k: &Intrinsics, p: &[f64; 3]) -> Option<[f64; 2]> {
    let q = pose.transform(&nalgebra::Point3::new(p[0], p[1], p[2]));
    k.project(&q.coords).map(|uv: Point2<f64>| [uv.x, uv.y])
}
