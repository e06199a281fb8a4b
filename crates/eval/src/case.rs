//! A case folder with ground truth, in the layout of `../shared/data/ossicles/cases/<id>`.

use std::path::{Path, PathBuf};

use image::{GrayImage, RgbImage};
use incusreg_mesh::Mesh;
use incusreg_pnp::{Intrinsics, Pose};

use crate::EvalError;

/// Everything `eval` reads from a case folder.
#[derive(Debug, Clone)]
pub struct Case {
    pub name: String,
    pub dir: PathBuf,
    pub frame_path: PathBuf,
    pub frame: RgbImage,
    pub ossicles: Mesh,
    pub gt: Pose,
    pub camera: Intrinsics,
    /// Where the intrinsics came from: a `camera.json` in the case folder or above it, or the
    /// microscope default for the frame's size.
    pub camera_source: String,
    /// The camera file's `working_range_mm`, when it states one (the trust decision's depth check).
    pub working_range_mm: Option<[f64; 2]>,
    pub hand_mask: Option<GrayImage>,
    pub facial_nerve: Option<Mesh>,
    pub chorda: Option<Mesh>,
}

impl Case {
    /// Load a case folder: `frame.png`, `ossicles.obj`, `gt_cam_T_obj.txt` are required;
    /// `camera.json` (here, or one or two folders up), `hand_mask.png`, `facial_nerve.obj` and
    /// `chorda.obj` are optional. Errors name the case and the file.
    pub fn load(dir: impl AsRef<Path>) -> Result<Case, EvalError> {
        let dir = dir.as_ref().to_path_buf();
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| dir.display().to_string());
        let err = |message: String| EvalError::Case {
            case: name.clone(),
            message,
        };
        if !dir.is_dir() {
            return Err(err(format!("{} is not a folder", dir.display())));
        }
        let required = |file: &str| -> Result<PathBuf, EvalError> {
            let p = dir.join(file);
            if p.is_file() {
                Ok(p)
            } else {
                Err(err(format!("{} is missing", p.display())))
            }
        };
        let frame_path = required("frame.png")?;
        // Decoded under the tool's image limits (issue 32): a frame header claiming 20,000 ×
        // 20,000 pixels is refused before its buffer is made.
        let frame = incusreg_io::open(&frame_path)
            .map_err(|e| err(e.to_string()))?
            .to_rgb8();
        let ossicles =
            incusreg_mesh::read_mesh(required("ossicles.obj")?).map_err(|e| err(e.to_string()))?;
        let gt_path = required("gt_cam_T_obj.txt")?;
        let gt = incusreg_pnp::read_pose(&gt_path).map_err(|e| err(e.to_string()))?;
        // Every error is measured against the truth's view (depth error relative to its depth,
        // MSPD through its projection): a truth with the ossicles behind the camera is no truth.
        if let Some(c) = ossicles.vertex_centroid() {
            let z = gt.transform(&c.into()).z;
            if z.is_nan() || z <= 0.0 {
                return Err(err(format!(
                    "{}: the ground-truth pose puts the ossicles behind the camera (their \
                     centroid at depth {z:.3e} mm)",
                    gt_path.display()
                )));
            }
        }

        // The shared layout keeps one camera.json beside `cases/`, two levels up.
        let (camera, camera_source, working_range_mm) = match [
            dir.join("camera.json"),
            dir.join("..").join("camera.json"),
            dir.join("../..").join("camera.json"),
        ]
        .into_iter()
        .find(|p| p.is_file())
        {
            Some(p) => (
                Intrinsics::read_json(&p).map_err(|e| err(e.to_string()))?,
                p.display().to_string(),
                incusreg_infer::trust::working_range_of_camera_file(&p)
                    .map_err(|e| err(e.to_string()))?,
            ),
            None => (
                Intrinsics::microscope(frame.width(), frame.height()),
                "microscope default (f = 50,000 px, principal point at the image centre)"
                    .to_string(),
                None,
            ),
        };
        if (camera.width, camera.height) != frame.dimensions() {
            return Err(err(format!(
                "{} is {}×{} but the camera ({camera_source}) is {}×{}",
                frame_path.display(),
                frame.width(),
                frame.height(),
                camera.width,
                camera.height
            )));
        }

        let hand_mask = match dir.join("hand_mask.png") {
            p if p.is_file() => {
                let m = incusreg_io::open(&p)
                    .map_err(|e| err(e.to_string()))?
                    .to_luma8();
                if m.dimensions() != frame.dimensions() {
                    return Err(err(format!(
                        "{} is {}×{}, the frame is {}×{}",
                        p.display(),
                        m.width(),
                        m.height(),
                        frame.width(),
                        frame.height()
                    )));
                }
                // An empty mask would measure every mask figure against nothing (IoU 0 of 0 true
                // pixels) and hand the hint no incus: refused, as `pose --mask` refuses it.
                if !incusreg_infer::Mask::from_luma(&m).data.contains(&true) {
                    return Err(err(format!(
                        "{}: the mask is empty (no pixel > {})",
                        p.display(),
                        incusreg_infer::MASK_INSIDE_ABOVE
                    )));
                }
                Some(m)
            }
            _ => None,
        };
        let optional_mesh = |file: &str| -> Result<Option<Mesh>, EvalError> {
            let p = dir.join(file);
            if p.is_file() {
                incusreg_mesh::read_mesh(&p)
                    .map(Some)
                    .map_err(|e| err(e.to_string()))
            } else {
                Ok(None)
            }
        };
        Ok(Case {
            facial_nerve: optional_mesh("facial_nerve.obj")?,
            chorda: optional_mesh("chorda.obj")?,
            name: name.clone(),
            dir,
            frame_path,
            frame,
            ossicles,
            gt,
            camera,
            camera_source,
            working_range_mm,
            hand_mask,
        })
    }

    /// Binary hand mask (> [`MASK_INSIDE_ABOVE`](incusreg_infer::MASK_INSIDE_ABOVE) = inside), if the case has one.
    pub fn hand_mask_pixels(&self) -> Option<impl Iterator<Item = (u32, u32)> + '_> {
        self.hand_mask.as_ref().map(|m| {
            m.enumerate_pixels()
                .filter(|(_, _, p)| p.0[0] > incusreg_infer::MASK_INSIDE_ABOVE)
                .map(|(x, y, _)| (x, y))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shared_case(id: &str) -> Option<PathBuf> {
        let p = incusreg_mesh::shared_data_path().join("cases").join(id);
        if p.is_dir() {
            Some(p)
        } else {
            eprintln!(
                "skipped: the shared ossicles data is not present at {}",
                p.display()
            );
            None
        }
    }

    #[test]
    fn loads_a_shared_case_with_everything() {
        let Some(dir) = shared_case("6088") else {
            return;
        };
        let case = Case::load(&dir).unwrap();
        assert_eq!(case.name, "6088");
        assert_eq!(case.frame.dimensions(), (1920, 1080));
        assert_eq!(case.ossicles.num_vertices(), 2454);
        assert_eq!(case.camera.fx, 50_000.0);
        assert!(case.camera_source.ends_with("camera.json"));
        assert!(case.hand_mask_pixels().unwrap().count() > 40_000);
        assert!(case.facial_nerve.is_some() && case.chorda.is_some());
        assert!((case.gt.translation.z - 500.0).abs() < 100.0);
    }

    #[test]
    fn a_missing_file_names_the_case_and_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let case_dir = dir.path().join("9999");
        std::fs::create_dir(&case_dir).unwrap();
        let e = Case::load(&case_dir).unwrap_err().to_string();
        assert!(
            e.starts_with("case 9999:") && e.contains("frame.png is missing"),
            "{e}"
        );
        let e = Case::load(dir.path().join("nope")).unwrap_err().to_string();
        assert!(e.contains("is not a folder"), "{e}");
    }
}
