//! Review mode: the frames of an `incusreg pose` output (its `frames` entries: `frame`,
//! `found`, `cam_R_m2c`, `cam_t_m2c` and the quality figures), each accepted, corrected or
//! rejected; an accepted or corrected frame becomes a case folder inside the review's folder, and
//! the decisions are kept in its `review.json`, so a review can be left and taken up again.

use std::path::{Path, PathBuf};

use incusreg_io::json;
use incusreg_pnp::Pose;
use serde_json::Value;

use crate::AnnotateError;
use crate::case::pose_from_json;
use crate::folder::{CaseFile, CaseFolder, safe_name};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    Pending,
    Accepted,
    Corrected,
    Rejected,
}

impl Status {
    pub fn key(self) -> &'static str {
        match self {
            Status::Pending => "pending",
            Status::Accepted => "accepted",
            Status::Corrected => "corrected",
            Status::Rejected => "rejected",
        }
    }

    pub fn from_key(s: &str) -> Option<Status> {
        [
            Status::Pending,
            Status::Accepted,
            Status::Corrected,
            Status::Rejected,
        ]
        .into_iter()
        .find(|x| x.key() == s)
    }
}

/// One frame of the review.
#[derive(Debug, Clone)]
pub struct ReviewFrame {
    /// The frame as the `pose` output names it.
    pub listed: String,
    /// Where it is read from.
    pub path: PathBuf,
    /// The case folder's name inside the review's folder.
    pub case: String,
    /// The pipeline's pose, `None` when it found nothing.
    pub pose: Option<Pose>,
    /// The pipeline's entry for the frame (its quality figures), as shown.
    pub estimate: Value,
    pub status: Status,
}

/// Read the `pose` output; a relative frame path is taken from the current folder, or else from
/// the output's folder.
pub fn read_pose_output(path: &Path) -> Result<Vec<ReviewFrame>, AnnotateError> {
    let bad = |m: String| AnnotateError::Input(format!("{}: {m}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read ({e})")))?;
    let doc: Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("not valid JSON ({e})")))?;
    let frames = doc["frames"]
        .as_array()
        .ok_or_else(|| bad("no \"frames\" list (expected the JSON of `incusreg pose`)".into()))?;
    if frames.is_empty() {
        return Err(bad("the \"frames\" list is empty".into()));
    }
    let base = path.parent().unwrap_or(Path::new("."));
    let mut out: Vec<ReviewFrame> = Vec::with_capacity(frames.len());
    for (i, f) in frames.iter().enumerate() {
        let listed = f["frame"]
            .as_str()
            .ok_or_else(|| bad(format!("frames[{i}] has no \"frame\" path")))?
            .to_string();
        let given = PathBuf::from(&listed);
        let path = if given.is_absolute() || given.is_file() {
            given
        } else {
            base.join(&given)
        };
        let found = f["found"].as_bool().unwrap_or(false);
        let pose = if found {
            Some(pose_from_json(f).map_err(|e| bad(format!("frames[{i}]: {e}")))?)
        } else {
            None
        };
        let stem = Path::new(&listed)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut case = safe_name(&stem);
        if out.iter().any(|o| o.case == case) {
            case = format!("{case}_{i:04}");
        }
        out.push(ReviewFrame {
            listed,
            path,
            case,
            pose,
            estimate: f.clone(),
            status: Status::Pending,
        });
    }
    Ok(out)
}

/// Take up the decisions of an earlier review of the same frames.
pub fn restore_decisions(
    root: &CaseFolder,
    frames: &mut [ReviewFrame],
) -> Result<(), AnnotateError> {
    let Some(bytes) = root.read(CaseFile::Review)? else {
        return Ok(());
    };
    let p = root.path(CaseFile::Review);
    let v: Value = serde_json::from_slice(&bytes)
        .map_err(|e| AnnotateError::Input(format!("{}: not valid JSON ({e})", p.display())))?;
    for entry in v["frames"].as_array().into_iter().flatten() {
        let (Some(listed), Some(status)) = (
            entry["frame"].as_str(),
            entry["status"].as_str().and_then(Status::from_key),
        ) else {
            continue;
        };
        if let Some(f) = frames.iter_mut().find(|f| f.listed == listed) {
            f.status = status;
        }
    }
    Ok(())
}

pub fn decisions_json(source: &Path, frames: &[ReviewFrame]) -> Value {
    json!({
        "source": source.display().to_string(),
        "frames": frames.iter().map(|f| json!({
            "frame": f.listed, "case": f.case, "status": f.status.key(),
        })).collect::<Vec<_>>(),
    })
}
