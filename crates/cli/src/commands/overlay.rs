//! What the commands that draw an AR overlay share (`pose --overlay`, `track --overlay-dir`,
//! `demo`): the meshes and the planned trajectory drawn beside the ossicles, the trust decision an
//! overlay is drawn by, and writing it.

use std::path::{Path, PathBuf};

use image::RgbImage;
use incusreg_infer::{FrameEstimate, quoted};
use incusreg_mesh::Mesh;
use incusreg_render::ar::Verdict;

use super::common::parse_numbers;
use crate::CliError;

/// A planned trajectory: its two ends (CT frame, mm).
pub(crate) type Trajectory = [[f64; 3]; 2];

/// `--anatomy` meshes and the `--trajectory`, read before the first frame.
pub(crate) fn read_extras(
    anatomy: &[PathBuf],
    trajectory: Option<&str>,
) -> Result<(Vec<Mesh>, Option<Trajectory>), CliError> {
    let meshes = anatomy
        .iter()
        .map(|p| incusreg_mesh::read_mesh(p).map_err(CliError::input))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((meshes, trajectory.map(parse_trajectory).transpose()?))
}

fn parse_trajectory(s: &str) -> Result<Trajectory, CliError> {
    let v = parse_numbers(s).ok_or_else(|| {
        CliError::input(format!(
            "--trajectory {}: expected six numbers x,y,z,x,y,z",
            quoted(s)
        ))
    })?;
    if v.len() != 6 || !v.iter().all(|x| x.is_finite()) {
        return Err(CliError::input(format!(
            "--trajectory {}: expected six finite numbers x,y,z,x,y,z",
            quoted(s)
        )));
    }
    Ok([[v[0], v[1], v[2]], [v[3], v[4], v[5]]])
}

/// The trust decision of a frame's estimate, as an overlay reads it: the first reason, and the box
/// the incus was sought in.
pub(crate) fn verdict_of(est: &FrameEstimate) -> Verdict<'_> {
    Verdict {
        trusted: est.trust.trusted,
        reason: est.trust.first_reason().unwrap_or(""),
        bbox: est.bbox.map(|b| [b.x, b.y, b.w, b.h]),
    }
}

pub(crate) fn save_overlay(frame: &RgbImage, path: &Path) -> Result<(), CliError> {
    frame.save(path).map_err(|e| {
        CliError::runtime(format!(
            "{}: cannot write the overlay ({e})",
            path.display()
        ))
    })
}
