use std::path::Path;

use incusreg_io::quoted;
use nalgebra::{Matrix3, Matrix4, Point3, Rotation3, Vector3};
use serde_json::Value;

use crate::PnpError;
use crate::camera::{json_matrix3, json_numbers};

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
        Pose {
            rotation,
            translation,
        }
    }

    /// The largest translation component (mm) a pose given as numbers may have: 10 m, the bound
    /// meshes are held to (`incusreg_mesh::MAX_COORDINATE_MM`). Beyond it the file is in the
    /// wrong unit or corrupt, and every distance computed from it would be meaningless.
    pub const MAX_TRANSLATION_MM: f64 = 10_000.0;

    /// Build from a matrix that must be a rotation (orthonormal, det +1, within `1e-6`) and a
    /// finite translation within ±[`Pose::MAX_TRANSLATION_MM`].
    pub fn from_matrix_parts(r: &Matrix3<f64>, t: &Vector3<f64>) -> Result<Self, PnpError> {
        if !r.iter().chain(t.iter()).all(|x| x.is_finite()) {
            return Err(PnpError::InvalidPose("non-finite entries".into()));
        }
        if let Some(x) = t.iter().find(|x| x.abs() > Self::MAX_TRANSLATION_MM) {
            return Err(PnpError::InvalidPose(format!(
                "a translation of {x:.3e} mm is beyond the ±{} mm (10 m) of a pose in millimetres",
                Self::MAX_TRANSLATION_MM
            )));
        }
        let orth = (r.transpose() * r - Matrix3::identity()).norm();
        let det = r.determinant();
        if orth > 1e-6 || (det - 1.0).abs() > 1e-6 {
            // A determinant of 1e300 in `{:.6}` is 300 digits: large ones in exponent form.
            let det = if det.abs() < 1e6 {
                format!("{det:.6}")
            } else {
                format!("{det:.3e}")
            };
            return Err(PnpError::InvalidPose(format!(
                "the 3×3 block is not a rotation (|RᵀR − I| = {orth:.2e}, det = {det})"
            )));
        }
        // Re-orthonormalise so that accumulated text rounding does not leak into later maths.
        let rotation = nearest_rotation(r)
            .ok_or_else(|| PnpError::InvalidPose("the 3×3 block has no SVD".into()))?;
        Ok(Pose {
            rotation,
            translation: *t,
        })
    }

    /// Build from a homogeneous 4×4 matrix whose last row must be `0 0 0 1`.
    pub fn from_homogeneous(m: &Matrix4<f64>) -> Result<Self, PnpError> {
        let last = m.row(3);
        if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > 1e-9 {
            return Err(PnpError::InvalidPose(
                "the last row of a 4×4 pose must be 0 0 0 1".into(),
            ));
        }
        let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
        let t: Vector3<f64> = m.fixed_view::<3, 1>(0, 3).into_owned();
        Self::from_matrix_parts(&r, &t)
    }

    pub fn to_homogeneous(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(self.rotation.matrix());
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

/// The rotation R maximising tr(Rᵀ H), i.e. the rotation nearest to H in the Frobenius norm
/// (Kabsch; Umeyama 1991, Eq. 39–40 without scale); `None` for a non-finite matrix. Its SVD is
/// capped at [`MAX_DECOMPOSITION_ITERATIONS`](crate::MAX_DECOMPOSITION_ITERATIONS): nalgebra's
/// `Rotation3::from_matrix` iterates until it converges, which on NaN is never (a refinement
/// step of NaN made `pose --refine thorough --depth 5e-324` spin past 40 s).
pub fn nearest_rotation(h: &Matrix3<f64>) -> Option<Rotation3<f64>> {
    if !h.iter().all(|x| x.is_finite()) {
        return None;
    }
    let svd = h.try_svd(
        true,
        true,
        f64::EPSILON,
        crate::MAX_DECOMPOSITION_ITERATIONS,
    )?;
    let u = svd.u?;
    let vt = svd.v_t?;
    let d = (u * vt).determinant().signum();
    let s = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d));
    let r = u * s * vt;
    r.iter()
        .all(|x| x.is_finite())
        .then(|| Rotation3::from_matrix_unchecked(r))
}

fn read_text_file(path: &Path) -> Result<String, PnpError> {
    std::fs::read_to_string(path).map_err(|source| PnpError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn write_text_file(path: &Path, text: &str) -> Result<(), PnpError> {
    std::fs::write(path, text).map_err(|source| PnpError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Pose I/O: the 4×4 text matrix of `gt_cam_T_obj.txt` and BOP JSON.
impl Pose {
    /// Parse a 4×4 text matrix: 16 numbers in 4 rows, whitespace- or comma-separated; blank lines
    /// and lines starting with `#` are ignored. `path` only names the source in errors.
    pub fn from_text(text: &str, path: &Path) -> Result<Self, PnpError> {
        let parse_err = |message: String| PnpError::Parse {
            path: path.to_path_buf(),
            message,
        };
        let mut rows: Vec<Vec<f64>> = Vec::new();
        for (lineno, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let row: Result<Vec<f64>, _> = line
                .split(|c: char| c.is_whitespace() || c == ',')
                .filter(|w| !w.is_empty())
                .map(|w| w.parse::<f64>())
                .collect();
            let row =
                row.map_err(|e| parse_err(format!("line {}: not a number ({e})", lineno + 1)))?;
            if row.len() != 4 {
                return Err(parse_err(format!(
                    "line {}: expected 4 numbers per row of the 4×4 pose, got {}",
                    lineno + 1,
                    row.len()
                )));
            }
            rows.push(row);
        }
        if rows.len() != 4 {
            return Err(parse_err(format!(
                "expected 4 rows of a 4×4 pose, got {}",
                rows.len()
            )));
        }
        let m = Matrix4::from_row_slice(&rows.concat());
        Self::from_homogeneous(&m).map_err(|e| parse_err(e.to_string()))
    }

    /// Read a 4×4 text pose file.
    pub fn read_text(path: impl AsRef<Path>) -> Result<Self, PnpError> {
        let path = path.as_ref();
        Self::from_text(&read_text_file(path)?, path)
    }

    /// The 4×4 text form with a comment line; numbers are printed in Rust's shortest
    /// round-tripping form, so `from_text(to_text())` is exact.
    pub fn to_text(&self) -> String {
        let m = self.to_homogeneous();
        let mut s =
            String::from("# camera-from-object pose: X_cam = R X_obj + t (mm, OpenCV axes)\n");
        for i in 0..4 {
            let row: Vec<String> = (0..4).map(|j| format!("{}", m[(i, j)])).collect();
            s.push_str(&row.join(" "));
            s.push('\n');
        }
        s
    }

    /// Write the 4×4 text form.
    pub fn write_text(&self, path: impl AsRef<Path>) -> Result<(), PnpError> {
        write_text_file(path.as_ref(), &self.to_text())
    }

    /// The rows of the homogeneous 4×4 matrix `[R t; 0 0 0 1]`.
    pub fn homogeneous_rows(&self) -> [[f64; 4]; 4] {
        let m = self.to_homogeneous();
        std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
    }

    /// The pose as every output of the project writes it: the BOP object `{"cam_R_m2c": [9,
    /// row-major], "cam_t_m2c": [3, mm]}` plus `"cam_T_obj"`, the same pose as 4×4 rows
    /// ([`Pose::homogeneous_rows`]). Readers of BOP files ignore the extra key.
    pub fn to_bop_json(&self) -> Value {
        let r = self.rotation.matrix();
        let rv: Vec<f64> = (0..3)
            .flat_map(|i| (0..3).map(move |j| r[(i, j)]))
            .collect();
        incusreg_io::json!({
            "cam_R_m2c": rv,
            "cam_t_m2c": [self.translation.x, self.translation.y, self.translation.z],
            "cam_T_obj": self.homogeneous_rows(),
        })
    }

    /// Write the BOP JSON object.
    pub fn write_bop_json(&self, path: impl AsRef<Path>) -> Result<(), PnpError> {
        let text = serde_json::to_string_pretty(&self.to_bop_json())
            .expect("a JSON object always serialises");
        write_text_file(path.as_ref(), &(text + "\n"))
    }

    /// A pose from a BOP JSON value: the object `{"cam_R_m2c", "cam_t_m2c"}` itself, a list holding
    /// exactly one such object (BOP `scene_gt.json` entries), or an object whose values are such
    /// entries (like `gt_bop_style.json`, keyed by case) — then `key` picks the entry, and may be
    /// omitted when there is only one.
    pub fn from_bop_value(v: &Value, key: Option<&str>, path: &Path) -> Result<Self, PnpError> {
        Self::from_bop_entry(bop_entry(v, key, path)?, path)
    }

    /// The pose of one BOP object `{"cam_R_m2c", "cam_t_m2c"}`.
    fn from_bop_entry(entry: &Value, path: &Path) -> Result<Self, PnpError> {
        let parse_err = |message: String| PnpError::Parse {
            path: path.to_path_buf(),
            message,
        };
        let r = entry
            .get("cam_R_m2c")
            .and_then(json_matrix3)
            .ok_or_else(|| {
                parse_err("\"cam_R_m2c\" must be 9 numbers (row-major) or 3 rows of 3".into())
            })?;
        let t = entry
            .get("cam_t_m2c")
            .and_then(json_numbers)
            .filter(|t| t.len() == 3)
            .ok_or_else(|| parse_err("\"cam_t_m2c\" must be 3 numbers (mm)".into()))?;
        Self::from_matrix_parts(&r, &Vector3::new(t[0], t[1], t[2]))
            .map_err(|e| parse_err(e.to_string()))
    }

    /// Parse BOP JSON text (see [`Pose::from_bop_value`]).
    pub fn from_bop_json_str(text: &str, key: Option<&str>, path: &Path) -> Result<Self, PnpError> {
        Self::from_bop_value(&parse_json(text, path)?, key, path)
    }

    /// Read a BOP JSON pose file (see [`Pose::from_bop_value`]).
    pub fn read_bop_json(path: impl AsRef<Path>, key: Option<&str>) -> Result<Self, PnpError> {
        let path = path.as_ref();
        Self::from_bop_json_str(&read_text_file(path)?, key, path)
    }
}

fn parse_json(text: &str, path: &Path) -> Result<Value, PnpError> {
    serde_json::from_str(text).map_err(|e| PnpError::Parse {
        path: path.to_path_buf(),
        message: format!("not valid JSON: {e}"),
    })
}

/// The object of `v` that holds the pose (see [`Pose::from_bop_value`] for the layouts `key`
/// chooses among).
fn bop_entry<'a>(v: &'a Value, key: Option<&str>, path: &Path) -> Result<&'a Value, PnpError> {
    let parse_err = |message: String| PnpError::Parse {
        path: path.to_path_buf(),
        message,
    };
    if let Some(obj) = v.as_object() {
        if obj.contains_key("cam_R_m2c") || obj.contains_key("cam_t_m2c") {
            // A key on a file of one pose chooses nothing: said, not ignored (`FILE:frames/7`
            // would otherwise draw the one pose as if it were frame 7).
            if let Some(k) = key {
                return Err(parse_err(format!(
                    "holds a single pose, so there is nothing to choose by {}: give the file without the key",
                    quoted(k)
                )));
            }
            return Ok(v);
        }
        // `incusreg pose -o` / `track -o` output: {"frames": [entry, ...], "model", "pipeline"}.
        // A key `frames/N` picks a frame; without one, a file of one frame gives its pose.
        if let Some(frames) = obj.get("frames").and_then(Value::as_array) {
            let index = match key {
                Some(k) => Some(k.strip_prefix("frames/").and_then(|n| n.parse::<usize>().ok()).ok_or_else(
                    || parse_err(format!("no pose {}: a pose output's frames are chosen as frames/N (N from 0 to {})", quoted(k), frames.len().saturating_sub(1))),
                )?),
                None if frames.len() == 1 => Some(0),
                None => {
                    return Err(parse_err(format!(
                        "the file holds {} frames; choose one as FILE:frames/N (N from 0 to {})",
                        frames.len(),
                        frames.len().saturating_sub(1)
                    )));
                }
            };
            let i = index.expect("set above");
            let frame = frames.get(i).ok_or_else(|| {
                parse_err(format!(
                    "no frame {i}: the file holds {} frames",
                    frames.len()
                ))
            })?;
            if frame.get("found").and_then(Value::as_bool) == Some(false) {
                let why = frame
                    .get("reason")
                    .and_then(Value::as_str)
                    .unwrap_or("no reason given");
                return Err(parse_err(format!("frame {i} has no pose ({why})")));
            }
            return bop_entry(frame, None, path);
        }
        let entry = match key {
            Some(k) => obj.get(k).ok_or_else(|| {
                parse_err(format!(
                    "no pose {} (keys: {})",
                    quoted(k),
                    key_list(obj.keys())
                ))
            })?,
            None if obj.len() == 1 => obj.values().next().expect("one entry"),
            None if obj.is_empty() => {
                return Err(parse_err("the JSON object holds no pose".into()));
            }
            None => {
                return Err(parse_err(format!(
                    "the file holds {} poses ({}); choose one by its key",
                    obj.len(),
                    key_list(obj.keys())
                )));
            }
        };
        return bop_entry(entry, None, path);
    }
    if let Some(list) = v.as_array() {
        return match list.len() {
            1 => bop_entry(&list[0], None, path),
            n => Err(parse_err(format!(
                "expected a list with exactly one pose, got {n} entries"
            ))),
        };
    }
    Err(parse_err(
        "expected a BOP pose object with \"cam_R_m2c\" and \"cam_t_m2c\"".into(),
    ))
}

/// The keys of a JSON object as a message lists them: each quoted short, the first few only, so a
/// file of many (or long) keys still gives one line.
fn key_list<'a>(keys: impl ExactSizeIterator<Item = &'a String>) -> String {
    const SHOWN: usize = 5;
    let n = keys.len();
    let mut list: Vec<String> = keys.take(SHOWN).map(|k| quoted(k)).collect();
    if n > SHOWN {
        list.push(format!("… {} more", n - SHOWN));
    }
    list.join(", ")
}

/// Read a pose file of either format, told apart by content, not by extension: JSON when the first
/// non-blank character is `{` or `[`, the 4×4 text matrix otherwise.
pub fn read_pose(path: impl AsRef<Path>) -> Result<Pose, PnpError> {
    read_pose_keyed(path, None)
}

/// A pose named on a command line as `FILE` or `FILE:KEY`: KEY picks one pose of a JSON file that
/// holds several (a case key of `gt_bop_style.json`, `frames/N` of `incusreg pose -o` output). The
/// whole argument is taken as the file when it names one, so a path with a colon still works.
pub fn read_pose_arg(arg: &str) -> Result<Pose, PnpError> {
    read_pose_entry(arg).map(|e| e.pose)
}

/// A pose read from a file, with what the file says of its trust.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseEntry {
    pub pose: Pose,
    /// A frame of `incusreg pose` / `track` output that says `"trusted": false`: its first reason
    /// (`trust.reasons`). `None` for a trusted one and for a pose without a trust decision (a 4×4
    /// text, a BOP ground truth).
    pub untrusted: Option<String>,
}

/// [`read_pose_arg`] with the entry's trust, so that a reader which draws the pose can say that
/// it is not trusted.
pub fn read_pose_entry(arg: &str) -> Result<PoseEntry, PnpError> {
    if !Path::new(arg).exists()
        && let Some((file, key)) = arg.rsplit_once(':')
        && Path::new(file).is_file()
    {
        return read_entry_keyed(file, Some(key));
    }
    read_entry_keyed(arg, None)
}

/// [`read_pose`], with `key` choosing one pose of a JSON file that holds several.
pub fn read_pose_keyed(path: impl AsRef<Path>, key: Option<&str>) -> Result<Pose, PnpError> {
    read_entry_keyed(path, key).map(|e| e.pose)
}

fn read_entry_keyed(path: impl AsRef<Path>, key: Option<&str>) -> Result<PoseEntry, PnpError> {
    let path = path.as_ref();
    let text = read_text_file(path)?;
    match text.trim_start().chars().next() {
        Some('{') | Some('[') => {
            let v = parse_json(&text, path)?;
            let entry = bop_entry(&v, key, path)?;
            let untrusted =
                (entry.get("trusted").and_then(Value::as_bool) == Some(false)).then(|| {
                    entry
                        .pointer("/trust/reasons/0")
                        .and_then(Value::as_str)
                        .unwrap_or("not trusted")
                        .to_string()
                });
            Ok(PoseEntry {
                pose: Pose::from_bop_entry(entry, path)?,
                untrusted,
            })
        }
        Some(_) if key.is_some() => Err(PnpError::Parse {
            path: path.to_path_buf(),
            message: format!(
                "a 4×4 text pose holds a single pose, so there is nothing to choose by {}: give the file without the key",
                quoted(key.unwrap_or_default())
            ),
        }),
        Some(_) => Ok(PoseEntry {
            pose: Pose::from_text(&text, path)?,
            untrusted: None,
        }),
        None => Err(PnpError::Parse {
            path: path.to_path_buf(),
            message: "empty file".into(),
        }),
    }
}
