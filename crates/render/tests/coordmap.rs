//! Coordinate-map images: undefined triangles occlude but are masked out, and the 16-bit PNG and
//! `.npy` encodings round-trip.

use incusreg_mesh::shapes::icosphere;
use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::coordmap::{CoordMapImage, render_coordinate_map};
use incusreg_render::{RenderError, SceneMesh};
use nalgebra::{Rotation3, Vector3};

fn setup() -> (incusreg_mesh::Mesh, Intrinsics, Pose) {
    let mut m = icosphere(3);
    for v in &mut m.vertices {
        *v = [v[0] * 2.0, v[1] * 2.0, v[2] * 2.0];
    }
    let k = Intrinsics::new(20_000.0, 20_000.0, 64.0, 48.0, 128, 96).unwrap();
    (
        m,
        k,
        Pose::new(Rotation3::identity(), Vector3::new(0.0, 0.0, 500.0)),
    )
}

#[test]
fn undefined_corners_mask_triangles_out_and_other_meshes_occlude() {
    let (m, k, pose) = setup();
    // μ from x, ν from y; undefined where x > 1.
    let lat: Vec<f64> = m
        .vertices
        .iter()
        .map(|v| {
            if v[0] > 1.0 {
                f64::NAN
            } else {
                (v[0] + 2.0) / 4.0
            }
        })
        .collect();
    let lon: Vec<f64> = m.vertices.iter().map(|v| (v[1] + 2.0) / 4.0).collect();
    let img = render_coordinate_map(&[SceneMesh::new(&m, pose)], 0, &lat, &lon, &k, None).unwrap();
    let mut inside = 0;
    for y in 0..96u32 {
        for x in 0..128u32 {
            let i = (y * 128 + x) as usize;
            let u = (x as f64 + 0.5 - 64.0) / 20_000.0 * 500.0;
            if img.mask[i] {
                inside += 1;
                // μ is affine in x over each triangle: exact up to the sphere's slight depth.
                assert!((img.mu[i] as f64 - (u + 2.0) / 4.0).abs() < 0.01);
                assert!(u < 1.0 + 0.15);
            } else {
                assert!(img.mu[i].is_nan() && img.nu[i].is_nan());
            }
        }
    }
    assert!(inside > 3000, "{inside}");
    // A blocker in front hides the map but is never part of it.
    let blocker = incusreg_mesh::Mesh::new(
        vec![
            [-3.0, -3.0, 0.0],
            [0.0, -3.0, 0.0],
            [0.0, 3.0, 0.0],
            [-3.0, 3.0, 0.0],
        ],
        vec![[0, 1, 2], [0, 3, 2]],
    )
    .unwrap();
    let front = Pose::new(Rotation3::identity(), Vector3::new(0.0, 0.0, 490.0));
    let occluded = render_coordinate_map(
        &[SceneMesh::new(&m, pose), SceneMesh::new(&blocker, front)],
        0,
        &lat,
        &lon,
        &k,
        None,
    )
    .unwrap();
    let left = occluded.mask.iter().filter(|&&b| b).count();
    assert!(left < inside / 2 && left > 0, "{left} of {inside}");
}

#[test]
fn encodings_round_trip() {
    let (m, k, pose) = setup();
    let lat: Vec<f64> = m.vertices.iter().map(|v| (v[0] + 2.0) / 4.0).collect();
    let lon: Vec<f64> = m
        .vertices
        .iter()
        .map(|v| {
            if v[1] < -1.5 {
                f64::NAN
            } else {
                (v[1] + 2.0) / 4.0
            }
        })
        .collect();
    let img = render_coordinate_map(&[SceneMesh::new(&m, pose)], 0, &lat, &lon, &k, None).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("map.png");
    img.save_png16(&png).unwrap();
    let back = CoordMapImage::read_png16(&png).unwrap();
    assert_eq!(back.mask, img.mask);
    for i in 0..img.mask.len() {
        if img.mask[i] {
            assert!((back.mu[i] - img.mu[i]).abs() <= 0.5 / 65535.0 + 1e-7);
            assert!((back.nu[i] - img.nu[i]).abs() <= 0.5 / 65535.0 + 1e-7);
        }
    }
    let npy = dir.path().join("map.npy");
    img.save_npy(&npy).unwrap();
    let bytes = std::fs::read(&npy).unwrap();
    assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
    let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    assert_eq!((10 + header_len) % 64, 0);
    let header = std::str::from_utf8(&bytes[10..10 + header_len]).unwrap();
    assert!(header.contains("'shape': (96, 128, 3)") && header.contains("'<f4'"));
    assert_eq!(bytes.len(), 10 + header_len + 96 * 128 * 3 * 4);
    let preview = img.preview();
    let i = img.mask.iter().position(|&b| b).unwrap();
    let px = preview.get_pixel((i % 128) as u32, (i / 128) as u32);
    assert_eq!(px.0[0], (img.mu[i] * 255.0).round() as u8);
    assert_eq!(px.0[2], 0);
    // Out-of-range or mis-sized maps are rejected.
    let bad: Vec<f64> = lat.iter().map(|x| x * 2.0).collect();
    assert!(matches!(
        render_coordinate_map(&[SceneMesh::new(&m, pose)], 0, &bad, &lon, &k, None),
        Err(RenderError::InvalidInput(_))
    ));
    assert!(
        render_coordinate_map(&[SceneMesh::new(&m, pose)], 0, &lat[1..], &lon, &k, None).is_err()
    );
    assert!(render_coordinate_map(&[SceneMesh::new(&m, pose)], 3, &lat, &lon, &k, None).is_err());
}
