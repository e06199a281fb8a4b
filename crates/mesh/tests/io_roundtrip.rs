//! Small files written by the tests: round trips and the OBJ features the reader promises.

use incusreg_mesh::ply::{PlyFormat, encode_ply, parse_ply, write_ply_as};
use incusreg_mesh::{Mesh, obj, read_mesh, shapes, write_mesh};

fn colored_mesh() -> Mesh {
    let mut m = shapes::icosphere(1);
    for v in &mut m.vertices {
        // Non-round values, to see every digit survive.
        v[0] = v[0] * 3.7 + 0.1234567890123;
    }
    m.colors = Some(
        (0..m.num_vertices())
            .map(|i| {
                [
                    (i * 7 % 256) as u8,
                    (i * 13 % 256) as u8,
                    (255 - i % 256) as u8,
                ]
            })
            .collect(),
    );
    m.normals = Some(m.vertices.iter().map(|v| [v[2], v[0], -v[1]]).collect());
    m
}

#[test]
fn ply_round_trips_exactly_in_every_encoding() {
    let m = colored_mesh();
    let dir = tempfile::tempdir().unwrap();
    for format in [
        PlyFormat::Ascii,
        PlyFormat::BinaryLittleEndian,
        PlyFormat::BinaryBigEndian,
    ] {
        let path = dir.path().join(format!("{format:?}.ply"));
        write_ply_as(&path, &m, format).unwrap();
        let back = read_mesh(&path).unwrap();
        assert_eq!(back, m, "{format:?}");
    }
    // write_mesh picks binary little-endian PLY from the extension (any case).
    let path = dir.path().join("out.PLY");
    write_mesh(&path, &m).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert!(bytes.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
    assert_eq!(read_mesh(&path).unwrap(), m);
}

#[test]
fn obj_round_trips_positions_and_colours() {
    let mut m = colored_mesh();
    m.normals = None; // OBJ normals are per corner; the reader does not keep them
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.obj");
    write_mesh(&path, &m).unwrap();
    let back = read_mesh(&path).unwrap();
    assert_eq!(back.vertices, m.vertices); // shortest round-trip decimals: bit-exact
    assert_eq!(back.triangles, m.triangles);
    assert_eq!(back.colors, m.colors);
}

#[test]
fn ply_reads_bop_style_float_models_with_extra_properties() {
    // A BOP-like model: float xyz, normals, uchar colours, an extra per-vertex property and an
    // extra element, a uchar/uint face list named vertex_indices, a quad.
    let mut body = Vec::new();
    let verts: [[f32; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    for (i, v) in verts.iter().enumerate() {
        for c in v {
            body.extend_from_slice(&c.to_le_bytes());
        }
        for c in [0.0f32, 0.0, 1.0] {
            body.extend_from_slice(&c.to_le_bytes());
        }
        body.extend_from_slice(&[10 * i as u8, 20, 30]);
        body.extend_from_slice(&0.5f64.to_le_bytes()); // "quality", skipped
    }
    body.push(4);
    for i in [0u32, 1, 2, 3] {
        body.extend_from_slice(&i.to_le_bytes());
    }
    body.extend_from_slice(&7i16.to_le_bytes()); // element "extra", skipped
    let header = "ply\nformat binary_little_endian 1.0\ncomment BOP-like\n\
        element vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
        property float nx\nproperty float ny\nproperty float nz\n\
        property uchar red\nproperty uchar green\nproperty uchar blue\nproperty double quality\n\
        element face 1\nproperty list uchar uint vertex_indices\n\
        element extra 1\nproperty short value\nend_header\n";
    let mut bytes = header.as_bytes().to_vec();
    bytes.extend_from_slice(&body);
    let m = parse_ply(&bytes).unwrap();
    assert_eq!(m.num_vertices(), 4);
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(m.colors.as_ref().unwrap()[3], [30, 20, 30]);
    assert_eq!(m.normals.as_ref().unwrap()[0], [0.0, 0.0, 1.0]);
}

#[test]
fn ply_ascii_with_vertex_index_and_int_counts() {
    let text = "ply\r\nformat ascii 1.0\r\nelement vertex 3\r\nproperty double x\r\n\
        property double y\r\nproperty double z\r\nelement face 1\r\n\
        property list int int vertex_index\r\nend_header\r\n0 0 0\r\n1 0 0\r\n0 1 0\r\n3 0 1 2\r\n";
    let m = parse_ply(text.as_bytes()).unwrap();
    assert_eq!(m.triangles, vec![[0, 1, 2]]);
    assert_eq!(m.colors, None);
}

#[test]
fn encoded_ply_parses_back() {
    let m = shapes::torus(2.0, 0.5, 10, 6);
    for format in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian] {
        assert_eq!(parse_ply(&encode_ply(&m, format)).unwrap(), m);
    }
}

#[test]
fn obj_quads_polygons_negative_indices_and_groups() {
    let text = "\
# a unit cube as quads, in two groups, with relative indices for the second group
o cube
g bottom
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
vt 0 0
vn 0 0 -1
f 1/1/1 4/1/1 3/1/1 2/1/1
g top
v 0 0 1
v 1 0 1
v 1 1 1
v 0 1 1
f -4 -3 -2 -1
f 1//1 2//1 6//1 5//1
f 2 3 7 6
f 3 4 8 7
f -1 -5 -8 -4
";
    let m = obj::parse_obj(text.as_bytes()).unwrap();
    assert_eq!(m.num_vertices(), 8);
    assert_eq!(m.num_triangles(), 12);
    assert_eq!(m.vertices[4], [0.0, 0.0, 1.0]); // file order kept
    assert_eq!(m.triangles[0], [0, 3, 2]);
    assert_eq!(m.triangles[2], [4, 5, 6]); // -4 -3 -2 after 8 vertices
    assert_eq!(m.triangles[10], [7, 3, 0]);
    let s = incusreg_mesh::MeshSummary::of(&m);
    assert!(s.closed && s.manifold);
    assert_eq!(s.genus, Some(0));
}

#[test]
fn obj_pentagon_is_fan_triangulated() {
    let text = "v 0 0 0\nv 1 0 0\nv 1.5 1 0\nv 0.5 1.5 0\nv -0.5 1 0\nf 1 2 3 4 5\n";
    let m = obj::parse_obj(text.as_bytes()).unwrap();
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
}

#[test]
fn unreferenced_obj_vertices_are_kept_in_place() {
    let text = "v 9 9 9\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 2 3 4\n";
    let m = obj::parse_obj(text.as_bytes()).unwrap();
    assert_eq!(m.num_vertices(), 4);
    assert_eq!(m.triangles, vec![[1, 2, 3]]);
}
