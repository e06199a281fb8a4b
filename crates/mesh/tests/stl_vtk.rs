//! STL and legacy VTK: round trips, the layouts exporters write, welding, and bad input.

use std::path::Path;

use incusreg_mesh::{Mesh, MeshError, MeshSummary, read_mesh, shapes, stl, vtk, write_mesh};

/// A closed mesh with non-round coordinates (every digit must survive where the format keeps it).
fn sphere() -> Mesh {
    let mut m = shapes::icosphere(2);
    for v in &mut m.vertices {
        v[0] = v[0] * 3.7 + 0.123_456_789_012_3;
        v[2] -= 12.5;
    }
    m
}

/// `b` equals `a` up to a renumbering of the vertices (a soup format numbers them by first use),
/// within `tol` per coordinate; returns the renumbering old → new.
fn same_up_to_renumbering(a: &Mesh, b: &Mesh, tol: f64) -> Vec<u32> {
    assert_eq!(a.num_vertices(), b.num_vertices());
    assert_eq!(a.num_triangles(), b.num_triangles());
    let mut map = vec![u32::MAX; a.num_vertices()];
    for (ta, tb) in a.triangles.iter().zip(&b.triangles) {
        for (&va, &vb) in ta.iter().zip(tb) {
            let (pa, pb) = (a.vertices[va as usize], b.vertices[vb as usize]);
            for d in 0..3 {
                assert!((pa[d] - pb[d]).abs() <= tol, "{pa:?} vs {pb:?}");
            }
            assert!(map[va as usize] == u32::MAX || map[va as usize] == vb);
            map[va as usize] = vb;
        }
    }
    map
}

fn ascii_stl(m: &Mesh, name: &str) -> String {
    let mut s = format!("solid {name}\n");
    for t in 0..m.num_triangles() {
        s.push_str("  facet normal 0 0 0\n    outer loop\n");
        for p in m.triangle_corners(t) {
            s.push_str(&format!("      vertex {:e} {:e} {:e}\n", p[0], p[1], p[2]));
        }
        s.push_str("    endloop\n  endfacet\n");
    }
    s + &format!("endsolid {name}\n")
}

#[test]
fn binary_stl_round_trips_at_f32_and_welds_into_the_same_topology() {
    let m = sphere();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sphere.STL");
    write_mesh(&path, &m).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(bytes.len(), 84 + 50 * m.num_triangles());
    let back = read_mesh(&path).unwrap();
    same_up_to_renumbering(&m, &back, 1e-5);
    let (s, t) = (MeshSummary::of(&m), MeshSummary::of(&back));
    assert!(t.closed && t.manifold && t.components == 1 && t.genus == Some(0));
    assert_eq!(
        (s.edges, s.euler_characteristic),
        (t.edges, t.euler_characteristic)
    );
}

#[test]
fn binary_stl_whose_header_starts_with_solid_is_read_as_binary() {
    let m = sphere();
    let mut bytes = stl::encode_stl(&m);
    bytes[..24].copy_from_slice(b"solid exported by a CAD ");
    let back = stl::parse_stl(&bytes).unwrap();
    same_up_to_renumbering(&m, &back, 1e-5);
}

#[test]
fn ascii_stl_is_read_and_welded() {
    let m = sphere();
    let back = stl::parse_stl(ascii_stl(&m, "ossicles").as_bytes()).unwrap();
    // {:e} prints the shortest exact f64, which rounds to the same f32 for every copy of a corner.
    same_up_to_renumbering(&m, &back, 1e-5);
    assert!(MeshSummary::of(&back).closed);
}

#[test]
fn stl_welds_signed_zeros_and_drops_facets_that_collapse() {
    let text = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\n\
                endloop\nendfacet\nfacet normal 0 0 1\nouter loop\nvertex -0 -0 0\nvertex 0 1 0\n\
                vertex -1 0 0\nendloop\nendfacet\nfacet normal 0 0 0\nouter loop\nvertex 1 0 0\n\
                vertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
    let m = stl::parse_stl(text.as_bytes()).unwrap();
    assert_eq!(m.num_vertices(), 4);
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
}

#[test]
fn vtk_ascii_round_trips_exactly() {
    let m = sphere();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.vtk");
    write_mesh(&path, &m).unwrap();
    assert_eq!(read_mesh(&path).unwrap(), m);
}

/// What `vtkPolyDataWriter` writes in binary (VTK 8, version 4.2): big-endian floats and ints,
/// then attributes, which the reader may stop at.
fn binary_vtk42(m: &Mesh) -> Vec<u8> {
    let mut b =
        b"# vtk DataFile Version 4.2\nvtk output\nBINARY\nDATASET POLYDATA\nFIELD FieldData 1\n\
                  Name 1 2 double\n"
            .to_vec();
    b.extend_from_slice(&1.5f64.to_be_bytes());
    b.extend_from_slice(&2.5f64.to_be_bytes());
    b.extend_from_slice(format!("\nPOINTS {} float\n", m.num_vertices()).as_bytes());
    for v in &m.vertices {
        for c in v {
            b.extend_from_slice(&(*c as f32).to_be_bytes());
        }
    }
    b.extend_from_slice(b"\nMETADATA\nINFORMATION 0\n\n");
    b.extend_from_slice(
        format!("POLYGONS {} {}\n", m.num_triangles(), 4 * m.num_triangles()).as_bytes(),
    );
    for t in &m.triangles {
        b.extend_from_slice(&3i32.to_be_bytes());
        for &v in t {
            b.extend_from_slice(&(v as i32).to_be_bytes());
        }
    }
    b.extend_from_slice(
        format!("\nPOINT_DATA {}\nNORMALS Normals float\n", m.num_vertices()).as_bytes(),
    );
    b
}

#[test]
fn vtk_binary_version_4_with_field_data_and_metadata() {
    let m = sphere();
    let back = vtk::parse_vtk(&binary_vtk42(&m)).unwrap();
    assert_eq!(back.triangles, m.triangles);
    for (a, b) in m.vertices.iter().zip(&back.vertices) {
        for d in 0..3 {
            assert!((a[d] - b[d]).abs() < 1e-5);
        }
    }
}

#[test]
fn vtk_binary_version_5_offsets_and_connectivity() {
    // A quad (split into a fan) and a triangle, as VTK 9 / 3D Slicer 5 write them.
    let mut b =
        b"# vtk DataFile Version 5.1\nvtk output\nBINARY\nDATASET POLYDATA\nPOINTS 5 double\n"
            .to_vec();
    for p in [
        [0.0f64, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.5, 0.5, 1.0],
    ] {
        for c in p {
            b.extend_from_slice(&c.to_be_bytes());
        }
    }
    b.extend_from_slice(b"\nPOLYGONS 3 7\nOFFSETS vtktypeint64\n");
    for o in [0i64, 4, 7] {
        b.extend_from_slice(&o.to_be_bytes());
    }
    b.extend_from_slice(b"\nCONNECTIVITY vtktypeint64\n");
    for i in [0i64, 1, 2, 3, 1, 2, 4] {
        b.extend_from_slice(&i.to_be_bytes());
    }
    b.extend_from_slice(b"\nCELL_DATA 2\n");
    let m = vtk::parse_vtk(&b).unwrap();
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [1, 2, 4]]);
    assert_eq!(m.vertices[4], [0.5, 0.5, 1.0]);
}

#[test]
fn vtk_triangle_strips_keep_one_winding() {
    let text = "# vtk DataFile Version 3.0\nstrip\nASCII\n\nDATASET POLYDATA\nPOINTS 5 float\n\
                0 0 0 1 0 0 0 1 0 1 1 0 0 2 0\nLINES 1 3\n2 0 1\nTRIANGLE_STRIPS 1 6\n5 0 1 2 3 4\n";
    let m = vtk::parse_vtk(text.as_bytes()).unwrap();
    assert_eq!(m.triangles, vec![[0, 1, 2], [2, 1, 3], [2, 3, 4]]);
    assert!(incusreg_mesh::Topology::new(&m).is_consistently_oriented());
}

#[test]
fn the_shared_ossicles_survive_stl_and_vtk() {
    let dir =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/ossicles/cases/5997");
    if !dir.is_dir() {
        eprintln!("skipping: the shared ossicles data is not present");
        return;
    }
    let m = read_mesh(dir.join("ossicles.obj")).unwrap();
    let out = tempfile::tempdir().unwrap();
    let expected = MeshSummary::of(&m);
    for name in ["o.stl", "o.vtk"] {
        let p = out.path().join(name);
        write_mesh(&p, &m).unwrap();
        let back = read_mesh(&p).unwrap();
        let s = MeshSummary::of(&back);
        assert_eq!(
            (s.vertices, s.triangles, s.genus, s.closed, s.manifold),
            (expected.vertices, expected.triangles, Some(1), true, true),
            "{name}"
        );
    }
}

/// The error for `bytes` written as `name`: one line that names the file.
fn error_of(name: &str, bytes: &[u8]) -> String {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join(name);
    std::fs::write(&p, bytes).unwrap();
    let e: MeshError = read_mesh(&p).unwrap_err();
    let s = e.to_string();
    assert!(s.contains(name) && !s.contains('\n'), "{s}");
    s
}

#[test]
fn bad_stl_and_vtk_are_one_line_errors() {
    let m = sphere();
    let full = stl::encode_stl(&m);
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("empty.stl", vec![], "empty"),
        ("cut.stl", full[..full.len() - 30].to_vec(), "truncated"),
        ("noise.stl", b"this is not a mesh at all".to_vec(), "not an STL file"),
        ("no_facets.stl", b"solid x\nendsolid x\n".to_vec(), "no triangles"),
        (
            "bad_vertex.stl",
            b"solid x\nfacet normal 0 0 0\nouter loop\nvertex 0 0\nendloop\nendfacet\nendsolid x\n"
                .to_vec(),
            "ASCII STL",
        ),
        ("empty.vtk", vec![], "empty"),
        ("plain.vtk", b"hello\n".to_vec(), "not a legacy VTK file"),
        (
            "grid.vtk",
            b"# vtk DataFile Version 4.2\nt\nASCII\nDATASET UNSTRUCTURED_GRID\n".to_vec(),
            "only POLYDATA",
        ),
        (
            "index.vtk",
            b"# vtk DataFile Version 4.2\nt\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n0 0 0 1 0 0 0 1 0\nPOLYGONS 1 4\n3 0 1 7\n"
                .to_vec(),
            "vertex 7",
        ),
        (
            "short.vtk",
            b"# vtk DataFile Version 4.2\nt\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n0 0 0 1 0\n".to_vec(),
            "truncated",
        ),
        (
            "huge.vtk",
            b"# vtk DataFile Version 4.2\nt\nBINARY\nDATASET POLYDATA\nPOINTS 4000000000 float\n\0\0".to_vec(),
            "truncated",
        ),
        (
            "word.vtk",
            b"# vtk DataFile Version 4.2\nt\nASCII\nDATASET POLYDATA\nPOINTS 1 float\n0 zero 0\n".to_vec(),
            "not a number",
        ),
        (
            "nopoints.vtk",
            b"# vtk DataFile Version 4.2\nt\nASCII\nDATASET POLYDATA\nPOLYGONS 1 4\n3 0 1 2\n".to_vec(),
            "no POINTS",
        ),
        (
            "nan.vtk",
            b"# vtk DataFile Version 4.2\nt\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n0 0 0 1 nan 0 0 1 0\nPOLYGONS 1 4\n3 0 1 2\n"
                .to_vec(),
            "non-finite",
        ),
    ];
    for (name, bytes, needle) in cases {
        let e = error_of(name, &bytes);
        assert!(e.contains(needle), "{name}: {e}");
    }
}
