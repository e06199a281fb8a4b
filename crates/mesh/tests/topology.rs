//! Topology on shapes whose answers are known.

use incusreg_mesh::topology::NONE;
use incusreg_mesh::{Mesh, MeshSummary, Topology, orient, quality, shapes};

fn mesh(vertices: Vec<[f64; 3]>, triangles: Vec<[u32; 3]>) -> Mesh {
    Mesh::new(vertices, triangles).unwrap()
}

#[test]
fn icosphere_is_a_closed_genus_0_manifold() {
    let m = shapes::icosphere(2);
    let t = Topology::new(&m);
    assert_eq!(t.num_edges(), 3 * m.num_triangles() / 2);
    assert_eq!(t.euler_characteristic(), 2);
    assert!(t.is_closed() && t.is_manifold());
    assert!(t.boundary_loops().is_empty());
    let c = t.components();
    assert_eq!(c.len(), 1);
    assert_eq!(c[0].genus, Some(0));
    assert!(c[0].orientable && c[0].consistently_oriented);
    // Every vertex of a closed manifold has as many faces as neighbours.
    for v in 0..m.num_vertices() {
        assert_eq!(t.vertex_faces(v).len(), t.vertex_neighbors(v).count());
    }
    // Every face has exactly three neighbours across manifold edges.
    assert!(
        t.face_adjacency()
            .iter()
            .all(|a| a.iter().all(|&g| g != NONE))
    );
}

#[test]
fn torus_has_genus_1() {
    let m = shapes::torus(3.0, 1.0, 24, 12);
    let s = MeshSummary::of(&m);
    assert_eq!(s.euler_characteristic, 0);
    assert_eq!(s.genus, Some(1));
    assert!(s.closed && s.manifold && s.consistently_oriented);
    assert_eq!(s.degenerate_triangles, 0);
}

#[test]
fn removing_faces_opens_boundary_loops() {
    let mut m = shapes::icosphere(2);
    // Two faces far apart: two holes, each a loop of 3 vertices.
    let far = m.triangles.len() - 1;
    let (a, b) = (m.triangles[0], m.triangles[far]);
    assert!(a.iter().all(|v| !b.contains(v)));
    m.triangles.remove(far);
    m.triangles.remove(0);
    let t = Topology::new(&m);
    assert!(!t.is_closed());
    let loops = t.boundary_loops();
    assert_eq!(loops.len(), 2);
    assert!(loops.iter().all(|l| l.len() == 3));
    let mut l0 = loops[0].clone();
    l0.sort();
    let mut a = a.to_vec();
    a.sort();
    assert_eq!(l0, a);
    // A sphere with two holes is an annulus: χ = 0, b = 2, genus 0.
    let c = t.components();
    assert_eq!(
        (c[0].euler_characteristic, c[0].boundary_loops, c[0].genus),
        (0, 2, Some(0))
    );
}

#[test]
fn separate_shapes_are_separate_components() {
    let a = shapes::icosphere(1);
    let b = shapes::torus(3.0, 1.0, 12, 8);
    let offset = a.num_vertices() as u32;
    let mut vertices = a.vertices.clone();
    vertices.extend(b.vertices.iter().map(|v| [v[0] + 10.0, v[1], v[2]]));
    vertices.push([100.0, 0.0, 0.0]); // unreferenced
    let mut triangles = a.triangles.clone();
    triangles.extend(b.triangles.iter().map(|t| t.map(|v| v + offset)));
    let m = mesh(vertices, triangles);
    let t = Topology::new(&m);
    let labels = t.vertex_components();
    assert_eq!(labels.count, 2);
    assert_eq!(*labels.label.last().unwrap(), NONE);
    assert_eq!(t.unreferenced_vertices(), vec![m.num_vertices() as u32 - 1]);
    let s = MeshSummary::of(&m);
    assert_eq!(s.components, 2);
    assert_eq!(s.component_genus, vec![Some(0), Some(1)]);
    assert_eq!(s.genus, Some(1));
    assert_eq!(t.face_components().count, 2);
    assert_eq!(t.edge_connected_face_components().count, 2);
}

#[test]
fn three_faces_on_one_edge_are_non_manifold() {
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    let m = mesh(v, vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]]);
    let t = Topology::new(&m);
    let e = t.edge_index(1, 0).unwrap();
    assert_eq!(t.non_manifold_edges(), vec![e as u32]);
    assert_eq!(t.edge_faces(e).len(), 3);
    assert!(!t.is_manifold());
    assert_eq!(t.orientation(), None);
    let c = t.components();
    assert!(!c[0].manifold);
    assert_eq!(c[0].genus, None);
}

#[test]
fn two_fans_touching_at_a_vertex_are_non_manifold() {
    // A bowtie: two triangles sharing only vertex 0.
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [-1.0, 0.0, 0.0],
        [-1.0, -1.0, 0.0],
    ];
    let m = mesh(v, vec![[0, 1, 2], [0, 3, 4]]);
    let t = Topology::new(&m);
    assert!(t.non_manifold_edges().is_empty());
    assert_eq!(t.non_manifold_vertices(), vec![0]);
    // Joined through the vertex: one component, but two edge-connected pieces.
    assert_eq!(t.vertex_components().count, 1);
    assert_eq!(t.edge_connected_face_components().count, 2);
}

#[test]
fn a_mobius_strip_is_not_orientable() {
    // Five quads around a loop, the last one joined with a half twist.
    let n = 5u32;
    let mut v = Vec::new();
    for i in 0..n {
        let a = std::f64::consts::TAU * i as f64 / n as f64;
        let tw = a / 2.0;
        for s in [-0.3, 0.3] {
            let r = 2.0 + s * tw.cos();
            v.push([r * a.cos(), r * a.sin(), s * tw.sin()]);
        }
    }
    let mut f = Vec::new();
    for i in 0..n {
        let (a, b) = (2 * i, 2 * i + 1);
        let (c, d) = if i + 1 < n {
            (2 * i + 2, 2 * i + 3)
        } else {
            (1, 0)
        };
        f.push([a, c, b]);
        f.push([b, c, d]);
    }
    let m = mesh(v, f);
    let t = Topology::new(&m);
    assert!(t.is_manifold());
    assert_eq!(t.orientation(), None);
    assert_eq!(t.boundary_loops().len(), 1);
    assert_eq!(t.euler_characteristic(), 0);
    let c = t.components();
    assert!(!c[0].orientable);
    assert_eq!(c[0].genus, None);
}

#[test]
fn inconsistent_winding_is_detected_and_repaired() {
    let mut m = shapes::icosphere(1);
    for t in m.triangles.iter_mut().step_by(3) {
        t.swap(1, 2);
    }
    let t = Topology::new(&m);
    assert!(!t.is_consistently_oriented());
    let flip = t.orientation().expect("a sphere is orientable");
    for (tri, f) in m.triangles.iter_mut().zip(flip) {
        if f {
            tri.swap(1, 2);
        }
    }
    assert!(Topology::new(&m).is_consistently_oriented());
}

#[test]
fn orient_outward_fixes_mixed_and_inverted_winding() {
    let sphere = shapes::icosphere(2);
    let volume = orient::signed_volume(&sphere, 0..sphere.num_triangles());
    // A unit icosphere, wound outward by construction, encloses a bit less than 4π/3.
    assert!(
        volume > 3.9 && volume < 4.0 * std::f64::consts::PI / 3.0,
        "{volume}"
    );
    let mut m = sphere.clone();
    for t in m.triangles.iter_mut() {
        t.swap(0, 1); // all inverted
    }
    for t in m.triangles.iter_mut().step_by(5) {
        t.swap(0, 1); // and some put back: mixed
    }
    assert!(orient::orient_outward(&mut m));
    assert!(Topology::new(&m).is_consistently_oriented());
    let after = orient::signed_volume(&m, 0..m.num_triangles());
    assert!((after - volume).abs() < 1e-12);
    // Non-orientable input is left alone.
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    let mut nm = mesh(v, vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]]);
    let before = nm.clone();
    assert!(!orient::orient_outward(&mut nm));
    assert_eq!(nm, before);
}

#[test]
fn repeated_index_and_zero_area_triangles_are_degenerate() {
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [2.0, 0.0, 0.0],
    ];
    // Face 1 repeats a vertex; face 2 is collinear (0, 1, 3 on the x axis).
    let m = mesh(v, vec![[0, 1, 2], [0, 0, 2], [0, 1, 3]]);
    assert_eq!(quality::degenerate_triangles(&m), vec![1, 2]);
    let t = Topology::new(&m);
    assert_eq!(t.skipped_faces(), &[1]);
    assert_eq!(t.face_edges(1), [NONE; 3]);
}

#[test]
fn obtuse_fraction_counts_angles_above_90_degrees() {
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0], // right angle at 0: not obtuse
        [0.5, 0.1, 0.0], // 0-1-3 is obtuse at 3
        [0.5, 0.9, 0.0], // 0-1-4 is acute
    ];
    let m = mesh(v, vec![[0, 1, 2], [0, 1, 3], [0, 1, 4]]);
    assert!(!quality::is_obtuse(&m, 0));
    assert!(quality::is_obtuse(&m, 1));
    assert!(!quality::is_obtuse(&m, 2));
    assert!((quality::obtuse_fraction(&m) - 1.0 / 3.0).abs() < 1e-12);
    assert!((quality::triangle_area(&m, 0) - 0.5).abs() < 1e-12);
}

#[test]
fn ossicles_phantom_is_one_closed_manifold_of_ossicle_size() {
    let m = shapes::ossicles_phantom();
    m.validate().unwrap();
    let s = MeshSummary::of(&m);
    assert_eq!(s.components, 1);
    assert!(s.closed && s.manifold && s.consistently_oriented);
    assert!(matches!(s.genus, Some(0) | Some(1)), "{:?}", s.genus);
    assert_eq!(s.degenerate_triangles, 0);
    assert!((2000..8000).contains(&s.vertices), "{}", s.vertices);
    let (lo, hi) = s.bounding_box.unwrap();
    for i in 0..3 {
        assert!(
            (4.0..10.0).contains(&(hi[i] - lo[i])),
            "axis {i}: {}",
            hi[i] - lo[i]
        );
    }
    // Outward winding: positive signed volume.
    let volume = orient::signed_volume(&m, 0..m.num_triangles());
    assert!(volume > 20.0, "{volume}");
    // Smooth: the relaxation leaves no sliver below 5°.
    let min_angle = (0..m.num_triangles())
        .flat_map(|t| {
            let c = m.triangle_corners(t);
            (0..3).map(move |k| {
                let (a, b, d) = (c[k], c[(k + 1) % 3], c[(k + 2) % 3]);
                let u: [f64; 3] = std::array::from_fn(|i| b[i] - a[i]);
                let w: [f64; 3] = std::array::from_fn(|i| d[i] - a[i]);
                let dot: f64 = (0..3).map(|i| u[i] * w[i]).sum();
                let nu = u.iter().map(|x| x * x).sum::<f64>().sqrt();
                let nw = w.iter().map(|x| x * x).sum::<f64>().sqrt();
                (dot / (nu * nw)).clamp(-1.0, 1.0).acos().to_degrees()
            })
        })
        .fold(180.0, f64::min);
    assert!(min_angle > 5.0, "{min_angle}");
    // Deterministic.
    assert_eq!(shapes::ossicles_phantom(), m);
}
