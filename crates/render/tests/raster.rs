//! Behaviour of the rasterizer on synthetic scenes: exactness, watertightness, precision at the
//! microscope's f = 50,000 px, clipping, buffer reuse and bad input.

use incusreg_mesh::shapes::icosphere;
use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::{
    Attributes, RenderError, RenderOptions, Roi, SceneMesh, render, render_into,
};
use nalgebra::{Rotation3, Vector3};

fn microscope() -> Intrinsics {
    Intrinsics::new(50_000.0, 50_000.0, 960.0, 540.0, 1920, 1080).unwrap()
}

fn pose(z: f64) -> Pose {
    Pose::new(
        Rotation3::from_euler_angles(0.3, -0.7, 1.1),
        Vector3::new(0.4, -0.2, z),
    )
}

/// A sphere of radius `r` mm with every other triangle's winding flipped.
fn sphere(r: f64) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let m = icosphere(3);
    let v = m
        .vertices
        .iter()
        .map(|p| [p[0] * r, p[1] * r, p[2] * r])
        .collect();
    let t = m
        .triangles
        .iter()
        .enumerate()
        .map(|(i, t)| if i % 2 == 0 { *t } else { [t[0], t[2], t[1]] })
        .collect();
    (v, t)
}

#[test]
fn affine_attributes_back_project_exactly_to_the_depth() {
    let k = microscope();
    for z in [400.0, 950.0] {
        let (v, t) = sphere(4.0);
        let xyz: Vec<f64> = v.iter().flatten().copied().collect();
        let p = pose(z);
        let m = SceneMesh {
            vertices: &v,
            triangles: &t,
            pose: p,
            attributes: Some(Attributes::f64(&xyz, 3)),
        };
        let r = render(&[m], &k, None, RenderOptions::default()).unwrap();
        assert!(r.covered() > 10_000);
        let mut worst: f64 = 0.0;
        for i in 0..r.roi().len() {
            if !r.is_covered(i) {
                continue;
            }
            let (u, w) = ((i % 1920) as f64 + 0.5, (i / 1920) as f64 + 0.5);
            let d = r.depth()[i] as f64;
            let back = Vector3::new((u - k.cx) / k.fx * d, (w - k.cy) / k.fy * d, d);
            let a = &r.attributes()[3 * i..3 * i + 3];
            let obj = nalgebra::Point3::new(a[0] as f64, a[1] as f64, a[2] as f64);
            let cam = p.transform(&obj).coords;
            worst = worst.max((cam - back).norm());
            let b = r.barycentric()[i];
            assert!((b[0] + b[1] + b[2] - 1.0).abs() < 1e-5);
        }
        // f32 outputs: depth to 1.2e-7 relative (≤ 1.1e-4 mm at 950 mm), attributes to 4e-7 mm.
        assert!(worst < 1.5e-4, "z = {z}: back-projection error {worst} mm");
    }
}

#[test]
fn a_closed_surface_is_watertight_whatever_the_winding() {
    // A fine sphere: many shared edges and vertices; any crack would let the background through.
    let k = Intrinsics::new(2_000.0, 2_000.0, 160.0, 120.0, 320, 240).unwrap();
    let (v, t) = sphere(1.0);
    let p = Pose::new(
        Rotation3::from_euler_angles(0.1, 0.2, 0.3),
        Vector3::new(0.0, 0.0, 20.0),
    );
    let r = render(
        &[SceneMesh {
            vertices: &v,
            triangles: &t,
            pose: p,
            attributes: None,
        }],
        &k,
        None,
        RenderOptions::visibility(),
    )
    .unwrap();
    let mut enclosed = 0;
    for y in 1..239 {
        for x in 1..319 {
            if r.hit_at(x, y).is_none()
                && [(x - 1, y), (x + 1, y), (x, y - 1), (x, y + 1)]
                    .iter()
                    .all(|&(a, b)| r.hit_at(a, b).is_some())
            {
                enclosed += 1;
            }
        }
    }
    assert_eq!(enclosed, 0);
    // The silhouette of a sphere of radius 1 at 20 mm: a disc of radius f·1/√(20²−1) px.
    let radius = 2000.0 / (400.0f64 - 1.0).sqrt();
    let area = std::f64::consts::PI * radius * radius;
    let covered = r.covered() as f64;
    // The icosphere's polygonal silhouette is slightly inside the true one.
    assert!(
        covered < area && covered > 0.98 * area,
        "{covered} vs {area}"
    );
}

#[test]
fn pixel_centres_are_tested_exactly_at_f_50000() {
    // One small triangle at 950 mm; compare each pixel with an exact point-in-triangle test of its
    // centre against the f64 projection of the corners.
    let k = microscope();
    let v = [[-0.3, -0.24, 0.0], [0.36, -0.06, 0.018], [0.0, 0.3, -0.012]];
    let t = [[0u32, 1, 2]];
    let p = Pose::new(Rotation3::identity(), Vector3::new(0.0123, -0.0071, 950.0));
    let r = render(
        &[SceneMesh {
            vertices: &v,
            triangles: &t,
            pose: p,
            attributes: None,
        }],
        &k,
        None,
        RenderOptions::default(),
    )
    .unwrap();
    let proj: Vec<[f64; 2]> = v
        .iter()
        .map(|q| {
            let c = p.transform(&nalgebra::Point3::new(q[0], q[1], q[2]));
            [k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy]
        })
        .collect();
    let edge = |a: [f64; 2], b: [f64; 2], q: [f64; 2]| {
        (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0])
    };
    let mut n = 0;
    for y in 500..580u32 {
        for x in 920..1000u32 {
            let q = [x as f64 + 0.5, y as f64 + 0.5];
            let e = [
                edge(proj[0], proj[1], q),
                edge(proj[1], proj[2], q),
                edge(proj[2], proj[0], q),
            ];
            let inside = e.iter().all(|&e| e > 1e-9) || e.iter().all(|&e| e < -1e-9);
            let near_edge = e.iter().any(|&e| e.abs() <= 1e-9);
            if !near_edge {
                assert_eq!(r.hit_at(x, y).is_some(), inside, "pixel ({x}, {y})");
                n += inside as usize;
            }
        }
    }
    assert!(n > 300, "{n}");
    assert_eq!(r.covered(), n);
}

#[test]
fn nearer_meshes_occlude_farther_ones_and_ids_are_per_mesh() {
    let k = microscope();
    let (v, t) = sphere(2.0);
    let near = SceneMesh {
        vertices: &v,
        triangles: &t,
        pose: pose(500.0),
        attributes: None,
    };
    let far = SceneMesh {
        vertices: &v,
        triangles: &t,
        pose: Pose::new(Rotation3::identity(), Vector3::new(0.5, 0.0, 505.0)),
        attributes: None,
    };
    let r = render(&[far, near], &k, None, RenderOptions::visibility()).unwrap();
    let centre = r.hit_at(968, 536).unwrap();
    assert_eq!(centre.mesh, 1);
    assert!(centre.face < t.len());
    let counts = r.pixels_per_mesh();
    assert!(counts[0] > 0 && counts[1] > counts[0]);
    for i in 0..r.roi().len() {
        if let Some(h) = r.hit(i) {
            let d = r.depth()[i];
            assert!(if h.mesh == 1 { d < 503.0 } else { d > 502.0 });
        }
    }
}

#[test]
fn a_roi_is_the_same_crop_of_the_full_render() {
    let k = microscope();
    let (v, t) = sphere(3.0);
    let xyz: Vec<f32> = v.iter().flatten().map(|&x| x as f32).collect();
    let m = SceneMesh {
        vertices: &v,
        triangles: &t,
        pose: pose(450.0),
        attributes: Some(Attributes::f32(&xyz, 3)),
    };
    let full = render(&[m], &k, None, RenderOptions::default()).unwrap();
    let roi = Roi::new(900, 470, 64, 48);
    let crop = render(&[m], &k, Some(roi), RenderOptions::default()).unwrap();
    for y in 0..48 {
        for x in 0..64 {
            let i = (y * 64 + x) as usize;
            let j = ((y + 470) * 1920 + x + 900) as usize;
            assert_eq!(crop.hit(i), full.hit(j));
            assert_eq!(crop.depth()[i], full.depth()[j]);
            assert_eq!(crop.barycentric()[i], full.barycentric()[j]);
        }
    }
}

#[test]
fn reused_buffers_give_the_same_result_as_a_fresh_render() {
    let k = microscope();
    let (v, t) = sphere(3.0);
    let attrs: Vec<f64> = v.iter().map(|p| p[0]).collect();
    let mk = |z: f64, dx: f64| SceneMesh {
        vertices: &v,
        triangles: &t,
        pose: Pose::new(Rotation3::identity(), Vector3::new(dx, 0.0, z)),
        attributes: Some(Attributes::f64(&attrs, 1)),
    };
    let mut target = render(&[mk(400.0, -4.0)], &k, None, RenderOptions::default()).unwrap();
    render_into(
        &mut target,
        &[mk(420.0, 3.0)],
        &k,
        None,
        RenderOptions::default(),
    )
    .unwrap();
    let fresh = render(&[mk(420.0, 3.0)], &k, None, RenderOptions::default()).unwrap();
    assert_eq!(target.mask(), fresh.mask());
    assert_eq!(target.depth(), fresh.depth());
    assert_eq!(target.barycentric(), fresh.barycentric());
    let same = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .all(|(x, y)| x == y || (x.is_nan() && y.is_nan()))
    };
    assert!(same(target.attributes(), fresh.attributes()));
}

#[test]
fn meshes_behind_or_through_the_camera_do_not_fail() {
    let k = microscope();
    let (v, t) = sphere(3.0);
    let behind = SceneMesh {
        vertices: &v,
        triangles: &t,
        pose: pose(-500.0),
        attributes: None,
    };
    assert_eq!(
        render(&[behind], &k, None, RenderOptions::default())
            .unwrap()
            .covered(),
        0
    );
    // Camera centre inside the sphere: the near plane cuts every triangle fan around the axis and
    // the far half of the sphere fills the whole view.
    let around = SceneMesh {
        vertices: &v,
        triangles: &t,
        pose: Pose::new(Rotation3::identity(), Vector3::new(0.0, 0.0, 0.5)),
        attributes: None,
    };
    let r = render(&[around], &k, None, RenderOptions::default()).unwrap();
    assert_eq!(r.covered(), 1920 * 1080);
    assert!(r.depth().iter().all(|&d| d > 2.0 && d < 3.6));
    // Straddling the camera plane off-axis (vertices with z ≤ 0): clipped, no panic.
    let straddle = SceneMesh {
        vertices: &v,
        triangles: &t,
        pose: Pose::new(Rotation3::identity(), Vector3::new(0.0, 0.01, 1.0)),
        attributes: None,
    };
    let r = render(&[straddle], &k, None, RenderOptions::default()).unwrap();
    assert!(
        r.depth()
            .iter()
            .zip(r.mask())
            .all(|(&d, m)| !m || (d >= 1e-3 && d.is_finite()))
    );
}

#[test]
fn bad_input_gives_typed_errors() {
    let k = microscope();
    let (v, t) = sphere(1.0);
    let m = SceneMesh {
        vertices: &v,
        triangles: &t,
        pose: pose(400.0),
        attributes: None,
    };
    let short = vec![0.0; v.len() * 2 - 1];
    let bad_attr = SceneMesh {
        attributes: Some(Attributes::f64(&short, 2)),
        ..m
    };
    assert!(matches!(
        render(&[bad_attr], &k, None, RenderOptions::default()),
        Err(RenderError::AttributeLength { mesh: 0, .. })
    ));
    let two = vec![0.0; v.len() * 2];
    let three = vec![0.0; v.len() * 3];
    let a = SceneMesh {
        attributes: Some(Attributes::f64(&two, 2)),
        ..m
    };
    let b = SceneMesh {
        attributes: Some(Attributes::f64(&three, 3)),
        ..m
    };
    assert!(matches!(
        render(&[a, b], &k, None, RenderOptions::default()),
        Err(RenderError::AttributeChannels { mesh: 1, .. })
    ));
    let opts = RenderOptions::default();
    assert!(matches!(
        render(&[m], &k, Some(Roi::new(0, 0, 0, 10)), opts),
        Err(RenderError::EmptyRoi { .. })
    ));
    assert!(matches!(
        render(&[m], &k, Some(Roi::new(1900, 0, 64, 64)), opts),
        Err(RenderError::RoiOutside { .. })
    ));
    assert!(matches!(
        render(&[m], &k, Some(Roi::new(u32::MAX, 0, 64, 64)), opts),
        Err(RenderError::RoiOutside { .. })
    ));
    let zero = Intrinsics { width: 0, ..k };
    assert!(matches!(
        render(&[m], &zero, None, opts),
        Err(RenderError::EmptyImage { .. })
    ));
    let nan_pose = SceneMesh {
        pose: Pose::new(Rotation3::identity(), Vector3::new(0.0, f64::NAN, 400.0)),
        ..m
    };
    assert!(matches!(
        render(&[nan_pose], &k, None, opts),
        Err(RenderError::NonFinitePose { mesh: 0 })
    ));
    let bad_k = Intrinsics {
        fx: f64::INFINITY,
        ..k
    };
    assert!(matches!(
        render(&[m], &bad_k, None, opts),
        Err(RenderError::Camera(_))
    ));
    let bad_tri = [[0u32, 1, 99_999]];
    let oob = SceneMesh {
        triangles: &bad_tri,
        ..m
    };
    assert!(matches!(
        render(&[oob], &k, None, opts),
        Err(RenderError::IndexOutOfRange { .. })
    ));
    let nan_v = vec![[f64::NAN, 0.0, 0.0]];
    let nv = SceneMesh {
        vertices: &nan_v,
        triangles: &[],
        ..m
    };
    assert!(matches!(
        render(&[nv], &k, None, opts),
        Err(RenderError::NonFiniteVertex { .. })
    ));
    // An empty scene is an empty image, not an error.
    assert_eq!(render(&[], &k, None, opts).unwrap().covered(), 0);
}
