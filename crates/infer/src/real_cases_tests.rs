//! The whole pipeline on the three shared real cases with an *oracle* network: each frame is the
//! rendered coordinate map of the patient's ossicles at the ground-truth pose (authors' v2 incus
//! patch map), encoded as a network output would be. What remains is the real geometry — the
//! 1920×1080 frame, f = 50,000 px at 400–935 mm (near-orthographic), the small patch — through the
//! locator, the crop, the inversion and the PnP: the accuracy this pipeline reaches with a perfect
//! network. Skipped, saying so, when ../shared/data/ossicles is absent.

use std::path::{Path, PathBuf};

use image::RgbImage;
use incusreg_pnp::{Intrinsics, Pose, pose_errors};
use incusreg_render::SceneMesh;
use incusreg_render::coordmap::render_coordinate_map;
use nalgebra::Point3;

use crate::onnx_fixture::{identity_coordmap, max_locator};
use crate::{AtlasMap, Estimator, EstimatorOptions, Hint, ModelSource, coordmap_id};

fn shared() -> Option<PathBuf> {
    let p = incusreg_mesh::shared_data_path();
    p.is_dir().then_some(p)
}

/// The authors' incus-patch map (−1 outside) with its poles (data README).
fn authors_map(dir: &Path) -> AtlasMap {
    let v: serde_json::Value = serde_json::from_slice(
        &std::fs::read(dir.join("coordmap/ossiclesCoordinateMapping_v2.json")).unwrap(),
    )
    .unwrap();
    let get = |k: &str| -> Vec<Option<f64>> {
        v[k].as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().filter(|&x| x >= 0.0))
            .collect()
    };
    AtlasMap {
        north: 2315,
        south: 1084,
        latitude: get("latitude"),
        longitude: get("longitude"),
    }
}

#[test]
fn oracle_network_on_the_real_cases() {
    let Some(dir) = shared() else {
        eprintln!("skipping: the shared ossicles data is not present");
        return;
    };
    if !crate::library_available() {
        eprintln!(
            "skipping: no ONNX Runtime library found (set ORT_DYLIB_PATH or run `make setup`)"
        );
        return;
    }
    let map = authors_map(&dir);
    let k = Intrinsics::read_json(dir.join("camera.json")).unwrap();
    let lat: Vec<f64> = map.latitude.iter().map(|x| x.unwrap_or(f64::NAN)).collect();
    let lon: Vec<f64> = map
        .longitude
        .iter()
        .map(|x| x.unwrap_or(f64::NAN))
        .collect();
    for case in ["5997", "6088", "6742"] {
        let mesh =
            incusreg_mesh::read_mesh(dir.join(format!("cases/{case}/ossicles.obj"))).unwrap();
        let gt: Pose = Pose::read_text(dir.join(format!("cases/{case}/gt_cam_T_obj.txt"))).unwrap();
        let id = coordmap_id(&mesh.triangles, map.north, map.south, &map.region());
        let files: Vec<tempfile::NamedTempFile> =
            [identity_coordmap(64, 1.3, &id), max_locator(192, 108)]
                .iter()
                .map(|b| {
                    let mut f = tempfile::Builder::new().suffix(".onnx").tempfile().unwrap();
                    std::io::Write::write_all(&mut f, b).unwrap();
                    f
                })
                .collect();
        let mut est = Estimator::new(
            &ModelSource::File(files[0].path().into()),
            Some(ModelSource::File(files[1].path().into())),
            (map.clone(), "v2 map".into()),
            EstimatorOptions::default(),
        )
        .unwrap();
        let patient = est.prepare(&mesh, case).unwrap();
        let cm =
            render_coordinate_map(&[SceneMesh::new(&mesh, gt)], 0, &lat, &lon, &k, None).unwrap();
        let frame = RgbImage::from_fn(k.width, k.height, |x, y| {
            let i = (y * k.width + x) as usize;
            if cm.mask[i] {
                image::Rgb([
                    255,
                    (cm.mu[i] * 255.0).round() as u8,
                    (cm.nu[i] * 255.0).round() as u8,
                ])
            } else {
                image::Rgb([0, 0, 0])
            }
        });
        let r = est.estimate(&frame, &patient, &k, Hint::Locate).unwrap();
        let res = r
            .outcome
            .as_ref()
            .unwrap_or_else(|e| panic!("{case}: {}", e.reason));
        let pts: Vec<Point3<f64>> = mesh
            .vertices
            .iter()
            .map(|v| Point3::new(v[0], v[1], v[2]))
            .collect();
        let e = pose_errors(&res.pose, &gt, Some(&pts), None).unwrap();
        eprintln!(
            "{case}: visible {} px, {} correspondences, {} inliers, rotation {:.3}°, x/y/z {:.4} {:.4} {:.3} mm, \
             total {:.2} ms (locate {:.2}, unet {:.2}, correspond {:.2}, pnp {:.2})",
            cm.mask.iter().filter(|&&m| m).count(),
            r.correspondences.image.len(),
            res.inlier_count,
            e.rotation_deg,
            e.translation_mm[0],
            e.translation_mm[1],
            e.translation_mm[2],
            r.timings.total,
            r.timings.locate,
            r.timings.unet,
            r.timings.correspond,
            r.timings.pnp
        );
        // A perfect network leaves only 8-bit quantisation of (μ, ν) and the crop's resampling;
        // the pose must then be far inside the paper's < 25° / < 2 mm.
        assert!(e.rotation_deg < 2.0, "{case}: rotation {}°", e.rotation_deg);
        assert!(
            e.translation_mm[0].abs() < 0.05 && e.translation_mm[1].abs() < 0.05,
            "{case}: {e:?}"
        );
    }
}
