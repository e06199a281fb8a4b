//! No reader panics, whatever the bytes: random input and mutations of valid files.
//!
//! Every successful parse must also be a valid mesh (finite, in-range indices).

use incusreg_mesh::ply::{PlyFormat, encode_ply};
use incusreg_mesh::{Mesh, MeshFormat, MeshSummary, Topology, obj, parse_mesh, shapes, stl, vtk};
use proptest::prelude::*;

const FORMATS: [MeshFormat; 5] = [
    MeshFormat::Obj,
    MeshFormat::Ply,
    MeshFormat::Vanderbilt,
    MeshFormat::Stl,
    MeshFormat::Vtk,
];

fn check_all(bytes: &[u8]) {
    for format in FORMATS {
        if let Ok(m) = parse_mesh(bytes, format) {
            m.validate().unwrap();
            assert!(m.num_triangles() > 0);
            // Whatever parses must also survive the topology code.
            MeshSummary::of(&m);
        }
    }
}

/// Valid seeds of each format, small enough for many cases per second.
fn seeds() -> Vec<Vec<u8>> {
    let m = shapes::icosphere(0);
    let mut colored = m.clone();
    colored.colors = Some(vec![[1, 2, 3]; m.num_vertices()]);
    let mut vanderbilt = Vec::new();
    for x in [1, 12, 20, -1, 1, 2, -3, 16, 16, 16] {
        vanderbilt.extend_from_slice(&i32::to_le_bytes(x));
    }
    for s in [0.5f32, 0.5, 0.25] {
        vanderbilt.extend_from_slice(&s.to_le_bytes());
    }
    for c in [255, 0, 0] {
        vanderbilt.extend_from_slice(&i32::to_le_bytes(c));
    }
    for v in &m.vertices {
        for c in v {
            vanderbilt.extend_from_slice(&((*c as f32 + 1.0) * 4.0).to_le_bytes());
        }
    }
    for t in &m.triangles {
        for &i in t {
            vanderbilt.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    vec![
        obj::format_obj(&m).into_bytes(),
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1 2/2 3/3 4/4\nf -1 -2 -3\n".into(),
        encode_ply(&colored, PlyFormat::Ascii),
        encode_ply(&colored, PlyFormat::BinaryLittleEndian),
        encode_ply(&m, PlyFormat::BinaryBigEndian),
        vanderbilt,
        stl::encode_stl(&m),
        ascii_stl(&m).into_bytes(),
        vtk::format_vtk(&m).into_bytes(),
        vtk51(&m).into_bytes(),
    ]
}

fn ascii_stl(m: &Mesh) -> String {
    let mut s = String::from("solid seed\n");
    for t in 0..m.num_triangles() {
        s.push_str("facet normal 0 0 0\nouter loop\n");
        for p in m.triangle_corners(t) {
            s.push_str(&format!("vertex {} {} {}\n", p[0], p[1], p[2]));
        }
        s.push_str("endloop\nendfacet\n");
    }
    s + "endsolid seed\n"
}

/// The version 5.1 layout (OFFSETS / CONNECTIVITY) that VTK 9 writes.
fn vtk51(m: &Mesh) -> String {
    let mut s = format!(
        "# vtk DataFile Version 5.1\nseed\nASCII\nDATASET POLYDATA\nPOINTS {} float\n",
        m.num_vertices()
    );
    for v in &m.vertices {
        s.push_str(&format!("{} {} {}\n", v[0], v[1], v[2]));
    }
    let n = m.num_triangles();
    s.push_str(&format!(
        "POLYGONS {} {}\nOFFSETS vtktypeint64\n",
        n + 1,
        3 * n
    ));
    for i in 0..=n {
        s.push_str(&format!("{} ", 3 * i));
    }
    s.push_str("\nCONNECTIVITY vtktypeint64\n");
    for t in &m.triangles {
        s.push_str(&format!("{} {} {}\n", t[0], t[1], t[2]));
    }
    s
}

#[derive(Debug, Clone)]
enum Edit {
    Set(usize, u8),
    Insert(usize, Vec<u8>),
    Remove(usize, usize),
    Truncate(usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Edit::Set(i, b)),
        (any::<usize>(), prop::collection::vec(any::<u8>(), 1..8))
            .prop_map(|(i, b)| Edit::Insert(i, b)),
        (any::<usize>(), 1usize..16).prop_map(|(i, n)| Edit::Remove(i, n)),
        any::<usize>().prop_map(Edit::Truncate),
    ]
}

fn apply(mut bytes: Vec<u8>, edits: &[Edit]) -> Vec<u8> {
    for e in edits {
        let n = bytes.len().max(1);
        match e {
            Edit::Set(i, b) if !bytes.is_empty() => bytes[i % n] = *b,
            Edit::Insert(i, b) => {
                let at = i % (bytes.len() + 1);
                bytes.splice(at..at, b.iter().copied());
            }
            Edit::Remove(i, k) if !bytes.is_empty() => {
                let at = i % n;
                let end = (at + k).min(bytes.len());
                bytes.drain(at..end);
            }
            Edit::Truncate(i) => bytes.truncate(i % (bytes.len() + 1)),
            _ => {}
        }
    }
    bytes
}

/// Tokens that make text formats interesting: numbers at the edges of the types.
fn text_token() -> impl Strategy<Value = &'static str> {
    prop::sample::select(vec![
        "v",
        "f",
        "vt",
        "vn",
        "o",
        "g",
        "#",
        "\n",
        " ",
        "/",
        "//",
        "-1",
        "0",
        "1",
        "2",
        "3",
        "-4294967297",
        "4294967296",
        "99999999999999999999",
        "nan",
        "inf",
        "1e308",
        "1e-320",
        "ply",
        "format",
        "ascii",
        "binary_little_endian",
        "1.0",
        "element",
        "vertex",
        "face",
        "property",
        "list",
        "uchar",
        "int",
        "float",
        "double",
        "x",
        "y",
        "z",
        "red",
        "vertex_indices",
        "end_header",
        "comment",
        "solid",
        "facet",
        "normal",
        "outer",
        "loop",
        "endloop",
        "endfacet",
        "endsolid",
        "# vtk DataFile Version 4.2\n",
        "# vtk DataFile Version 5.1\n",
        "ASCII\n",
        "BINARY\n",
        "DATASET POLYDATA\n",
        "POINTS",
        "POLYGONS",
        "TRIANGLE_STRIPS",
        "OFFSETS",
        "CONNECTIVITY",
        "vtktypeint64",
        "FIELD",
        "METADATA",
        "POINT_DATA",
    ])
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        check_all(&bytes);
    }

    #[test]
    fn random_token_soup_never_panics(tokens in prop::collection::vec(text_token(), 0..200)) {
        check_all(tokens.join(" ").as_bytes());
        check_all(tokens.concat().as_bytes());
    }

    /// Random soups of triangles over a few vertices: non-manifold edges, bowties, repeated
    /// indices, duplicates. The topology must stay self-consistent.
    #[test]
    fn topology_invariants_hold_on_random_triangle_soups(
        tris in prop::collection::vec(prop::array::uniform3(0u32..12), 1..40),
        jitter in prop::collection::vec(-1.0f64..1.0, 36),
    ) {
        let vertices: Vec<[f64; 3]> = (0..12).map(|i| [jitter[3 * i], jitter[3 * i + 1], jitter[3 * i + 2]]).collect();
        let m = Mesh::new(vertices, tris).unwrap();
        let t = Topology::new(&m);
        let comps = t.components();
        let s = MeshSummary::of(&m);
        // χ is additive over components.
        prop_assert_eq!(comps.iter().map(|c| c.euler_characteristic).sum::<i64>(), t.euler_characteristic());
        // Faces are partitioned among components (skipped faces excepted).
        prop_assert_eq!(comps.iter().map(|c| c.faces.len()).sum::<usize>(), m.num_triangles() - t.skipped_faces().len());
        // On a manifold every boundary edge lies on exactly one closed loop (elsewhere a walk
        // can end as an open chain at a non-manifold edge).
        let loop_edges: usize = t.boundary_loops().iter().map(|l| l.len()).sum();
        if s.manifold {
            prop_assert_eq!(loop_edges, s.boundary_edges);
        }
        // Handshake: Σ faces per edge = 3 · proper faces.
        let incidences: usize = (0..t.num_edges()).map(|e| t.edge_faces(e).len()).sum();
        prop_assert_eq!(incidences, 3 * (m.num_triangles() - t.skipped_faces().len()));
        for v in 0..m.num_vertices() {
            for &f in t.vertex_faces(v) {
                prop_assert!(m.triangles[f as usize].contains(&(v as u32)));
            }
        }
        if let Some(flip) = t.orientation() {
            let mut fixed = m.clone();
            for (tri, f) in fixed.triangles.iter_mut().zip(flip) {
                if f { tri.swap(1, 2); }
            }
            prop_assert!(Topology::new(&fixed).is_consistently_oriented());
        }
    }

    #[test]
    fn mutated_valid_files_never_panic(seed in 0usize..10, edits in prop::collection::vec(edit(), 1..6)) {
        let bytes = apply(seeds()[seed].clone(), &edits);
        check_all(&bytes);
    }
}

#[test]
fn seeds_are_valid() {
    let s = seeds();
    assert!(parse_mesh(&s[0], MeshFormat::Obj).is_ok());
    assert!(parse_mesh(&s[1], MeshFormat::Obj).is_ok());
    for b in &s[2..5] {
        assert_eq!(parse_mesh(b, MeshFormat::Ply).unwrap().num_triangles(), 20);
    }
    assert_eq!(
        parse_mesh(&s[5], MeshFormat::Vanderbilt)
            .unwrap()
            .num_triangles(),
        20
    );
    for (b, format) in s[6..].iter().zip([
        MeshFormat::Stl,
        MeshFormat::Stl,
        MeshFormat::Vtk,
        MeshFormat::Vtk,
    ]) {
        assert_eq!(parse_mesh(b, format).unwrap().num_triangles(), 20);
    }
}
