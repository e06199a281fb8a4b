use super::window::SCRATCH;
use super::*;
use incusreg_pnp::{Intrinsics, Pose};
use nalgebra::{Rotation3, Vector3};

/// Set to run the x86-64 baseline builds of the hot loops on an AVX2 machine (the results
/// are bit-identical either way; `baseline_and_avx2_builds_agree` checks it).
pub(crate) static BASELINE_ONLY: std::sync::atomic::AtomicBool =
    std::sync::atomic::AtomicBool::new(false);

fn bits(r: &Render) -> (Vec<u32>, Vec<u32>, Vec<u32>, Vec<u32>) {
    (
        r.hit.clone(),
        r.depth.iter().map(|x| x.to_bits()).collect(),
        r.barycentric
            .iter()
            .flatten()
            .map(|x| x.to_bits())
            .collect(),
        r.attributes.iter().map(|x| x.to_bits()).collect(),
    )
}

#[test]
fn baseline_and_avx2_builds_agree() {
    // Tiny and large triangles at random (a fixed LCG), some crossing the near plane, in
    // random windings, with attributes; a crop (the fused one-band path) and the full image
    // (banded, in parallel when the pool has threads).
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    let mut rand = || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut vertices = Vec::new();
    for i in 0..6000 {
        let size = if i % 50 == 0 { 3.0 } else { 0.05 };
        let c = [rand() * 8.0 - 4.0, rand() * 6.0 - 3.0, 6.0 + rand() * 4.0];
        vertices.push([
            c[0] + size * (rand() - 0.5),
            c[1] + size * (rand() - 0.5),
            if i % 997 == 0 { -1.0 } else { c[2] },
        ]);
    }
    let triangles: Vec<[u32; 3]> = (0..vertices.len() as u32 / 3)
        .map(|t| [3 * t, 3 * t + 1 + (t & 1), 3 * t + 2 - (t & 1)])
        .collect();
    let attrs: Vec<f64> = (0..vertices.len() * 2).map(|_| rand()).collect();
    let pose = Pose::new(
        Rotation3::from_euler_angles(0.1, -0.2, 0.3),
        Vector3::new(0.0, 0.0, 0.5),
    );
    let mesh = SceneMesh {
        vertices: &vertices,
        triangles: &triangles,
        pose,
        attributes: Some(Attributes::f64(&attrs, 2)),
    };
    // A closed sphere with inconsistent file winding, in front of the camera: the culled
    // path (rendered once before, so that its windings are known).
    let sphere = incusreg_mesh::shapes::icosphere(3);
    let tilted: Vec<[u32; 3]> = sphere
        .triangles
        .iter()
        .enumerate()
        .map(|(i, t)| if i % 3 == 0 { [t[0], t[2], t[1]] } else { *t })
        .collect();
    let ball = SceneMesh {
        vertices: &sphere.vertices,
        triangles: &tilted,
        pose: Pose::new(
            Rotation3::from_euler_angles(0.4, 0.2, -0.3),
            Vector3::new(0.3, 0.1, 7.0),
        ),
        attributes: Some(Attributes::f64(&attrs[..sphere.vertices.len() * 2], 2)),
    };
    let camera = Intrinsics::new(400.0, 400.0, 200.0, 150.0, 400, 300).unwrap();
    for roi in [
        Some(Roi::new(150, 100, 64, 64)),
        Some(Roi::new(7, 9, 3, 40)),
        Some(Roi::new(180, 140, 64, 64)),
        None,
    ] {
        let run = |baseline: bool| {
            BASELINE_ONLY.store(baseline, std::sync::atomic::Ordering::Relaxed);
            render(&[mesh, ball], &camera, roi, RenderOptions::visibility()).unwrap();
            let r = render(&[mesh, ball], &camera, roi, RenderOptions::default()).unwrap();
            BASELINE_ONLY.store(false, std::sync::atomic::Ordering::Relaxed);
            r
        };
        let (fast, base) = (run(false), run(true));
        assert!(fast.covered() > 100, "{roi:?}: the scene is seen");
        assert!(bits(&fast) == bits(&base), "{roi:?}: the builds differ");
    }
}

/// The number of setups the last render on this thread kept for its resolve.
fn kept() -> usize {
    SCRATCH.with(|s| s.borrow().len())
}

#[test]
fn back_faces_of_a_closed_mesh_are_culled_from_the_second_render_on() {
    // A sphere of 1280 faces, every fourth reversed in the file, filling most of a crop.
    let sphere = incusreg_mesh::shapes::icosphere(3);
    let triangles: Vec<[u32; 3]> = sphere
        .triangles
        .iter()
        .enumerate()
        .map(|(i, t)| if i % 4 == 0 { [t[0], t[2], t[1]] } else { *t })
        .collect();
    let camera = Intrinsics::new(150.0, 150.0, 32.0, 32.0, 64, 64).unwrap();
    let mirror = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
        -1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0,
    ));
    for (rotation, z, culls) in [
        (Rotation3::from_euler_angles(0.1, 0.3, 0.0), 6.0, true),
        (Rotation3::from_euler_angles(1.2, -0.4, 2.0), 4.0, true),
        // A mirrored pose (det R = −1) turns the outward winding inward on screen.
        (mirror, 5.0, true),
        // The camera inside the sphere (vertices behind it): the inside is what is seen.
        (Rotation3::identity(), 0.0, false),
    ] {
        let mesh = SceneMesh {
            vertices: &sphere.vertices,
            triangles: &triangles,
            pose: Pose::new(rotation, Vector3::new(0.02, -0.01, z)),
            attributes: None,
        };
        crate::facing::tests::clear_cache();
        let plain = render(&[mesh], &camera, None, RenderOptions::default()).unwrap();
        let all = kept();
        let culled = render(&[mesh], &camera, None, RenderOptions::default()).unwrap();
        let front = kept();
        if culls {
            // Without culling the far side also wins pixels before the near side
            // overwrites them (scene order is not depth order); with it, only the near
            // side is set up.
            assert!(front * 10 < all * 7, "z {z}: {front} of {all} setups kept");
        } else {
            assert_eq!(front, all, "z {z}: nothing culled");
            assert_eq!(culled.covered(), 64 * 64);
        }
        assert!(culled.covered() > 1000);
        assert_eq!(plain.face_ids(), culled.face_ids(), "z {z}");
        assert_eq!(plain.depth(), culled.depth(), "z {z}");
        assert_eq!(plain.barycentric(), culled.barycentric(), "z {z}");
    }
}

#[test]
fn attribute_values_beyond_the_limit_are_refused_before_the_buffer_is_made() {
    let vertices = [[0.0, 0.0, 10.0], [1.0, 0.0, 10.0], [0.0, 1.0, 10.0]];
    let triangles = [[0u32, 1, 2]];
    let channels = 1000;
    let attrs = vec![0.5; vertices.len() * channels];
    let mesh = SceneMesh {
        vertices: &vertices,
        triangles: &triangles,
        pose: Pose::new(Rotation3::identity(), Vector3::zeros()),
        attributes: Some(Attributes::f64(&attrs, channels)),
    };
    // 4,000² pixels pass the pixel limit; with 1,000 channels they would be 64 GB of values.
    let camera = Intrinsics::new(1000.0, 1000.0, 2000.0, 2000.0, 4000, 4000).unwrap();
    match render(&[mesh], &camera, None, RenderOptions::default()) {
        Err(RenderError::InvalidInput(m)) => {
            assert!(m.contains("1000 attribute channels"), "{m}")
        }
        other => panic!("{:?}", other.map(|r| r.channels())),
    }
    // A window of the same image within the limit renders.
    let r = render(
        &[mesh],
        &camera,
        Some(Roi::new(1900, 1900, 200, 200)),
        RenderOptions::default(),
    )
    .unwrap();
    assert_eq!(r.channels(), channels);
}
