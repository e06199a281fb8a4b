//! The shared-data fixtures of the render tests, the criterion bench and the `render_timing`
//! example (included by the latter two with `#[path]`).

#![allow(dead_code)]

use std::path::{Path, PathBuf};

use incusreg_mesh::Mesh;
use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::Roi;

/// `../shared/data/ossicles` (or `INCUSREG_DATA`, e.g. on a benchmark machine); `None`, saying so,
/// when it is absent.
pub fn data_dir() -> Option<PathBuf> {
    let d = incusreg_mesh::shared_data_path();
    if d.is_dir() {
        Some(d)
    } else {
        eprintln!(
            "SKIPPED: the shared ossicles data is not present at {}",
            d.display()
        );
        None
    }
}

/// A case's ground-truth pose.
pub fn gt_pose(data: &Path, case: &str) -> Pose {
    Pose::read_text(data.join("cases").join(case).join("gt_cam_T_obj.txt")).unwrap()
}

/// The authors' v2 (μ, ν) per vertex, interleaved, NaN off their incus patch (−1 in the file).
pub fn authors_uv(data: &Path) -> Vec<f64> {
    let text =
        std::fs::read_to_string(data.join("coordmap/ossiclesCoordinateMapping_v2.json")).unwrap();
    let map: serde_json::Value = serde_json::from_str(&text).unwrap();
    let values = |key: &str| -> Vec<f64> {
        map[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .map(|v| if v < 0.0 { f64::NAN } else { v })
            .collect()
    };
    let (lat, lon) = (values("latitude"), values("longitude"));
    lat.iter().zip(&lon).flat_map(|(&a, &b)| [a, b]).collect()
}

/// The incus crop of the criterion bench: the microscope camera zoomed so that the incus patch
/// spans ~56 px (as the 64×64 training crops see it), the 64×64 window on it and the (μ, ν)
/// attributes of [`authors_uv`].
pub fn incus_crop(data: &Path, mesh: &Mesh, pose: &Pose) -> (Intrinsics, Roi, Vec<f64>) {
    let attrs = authors_uv(data);
    let full = Intrinsics::new(50_000.0, 50_000.0, 960.0, 540.0, 1920, 1080).unwrap();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for (i, v) in mesh.vertices.iter().enumerate() {
        if attrs[2 * i].is_finite() {
            let p = pose.transform(&nalgebra::Point3::new(v[0], v[1], v[2]));
            let q = full.project(&p.coords).unwrap();
            lo = [lo[0].min(q.x), lo[1].min(q.y)];
            hi = [hi[0].max(q.x), hi[1].max(q.y)];
        }
    }
    let scale = 56.0 / (hi[0] - lo[0]).max(hi[1] - lo[1]);
    let (w, h) = ((1920.0 * scale) as u32, (1080.0 * scale) as u32);
    let zoomed = Intrinsics::new(
        50_000.0 * scale,
        50_000.0 * scale,
        960.0 * scale,
        540.0 * scale,
        w,
        h,
    )
    .unwrap();
    let centre = [(lo[0] + hi[0]) / 2.0 * scale, (lo[1] + hi[1]) / 2.0 * scale];
    let roi = Roi::new(
        (centre[0] - 32.0).round().clamp(0.0, (w - 64) as f64) as u32,
        (centre[1] - 32.0).round().clamp(0.0, (h - 64) as f64) as u32,
        64,
        64,
    );
    (zoomed, roi, attrs)
}
