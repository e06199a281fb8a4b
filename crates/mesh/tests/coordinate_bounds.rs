//! Every reader refuses a vertex that is not finite or lies beyond ±10 m, naming the line (OBJ)
//! or the vertex (PLY, `.mesh`) and the file; a mesh up to the bound has finite figures
//! (issue 32: `mesh-info` printed `surface area inf` for a cube with a vertex at z = −1e200).

use std::path::{Path, PathBuf};

use incusreg_mesh::{MAX_COORDINATE_MM, Mesh, MeshError, MeshSummary, check_vertex, read_mesh};

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// The unit cube as OBJ text, vertex 8 (line 8) at `z8`.
fn cube_obj(z8: &str) -> String {
    let mut s = String::new();
    for v in [
        [0, 0, 0],
        [1, 0, 0],
        [1, 1, 0],
        [0, 1, 0],
        [0, 0, 1],
        [1, 0, 1],
        [1, 1, 1],
    ] {
        s += &format!("v {} {} {}\n", v[0], v[1], v[2]);
    }
    s += &format!("v 0 1 {z8}\n");
    for f in [
        [1, 3, 2],
        [1, 4, 3],
        [5, 6, 7],
        [5, 7, 8],
        [1, 2, 6],
        [1, 6, 5],
        [2, 3, 7],
        [2, 7, 6],
        [3, 4, 8],
        [3, 8, 7],
        [4, 1, 5],
        [4, 5, 8],
    ] {
        s += &format!("f {} {} {}\n", f[0], f[1], f[2]);
    }
    s
}

fn error_of(name: &str, bytes: &[u8]) -> MeshError {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), name, bytes);
    let e = read_mesh(&p).unwrap_err();
    let message = e.to_string();
    assert!(message.contains(name), "{message}");
    assert!(!message.contains('\n'), "{message}");
    assert!(message.len() < 200, "{message}");
    e
}

#[test]
fn obj_refuses_a_coordinate_beyond_10_m_naming_the_line_and_vertex() {
    for z in ["-1e200", "10000.5", "1e300000"] {
        let e = error_of("cube.obj", cube_obj(z).as_bytes());
        let message = e.to_string();
        assert!(message.contains("line 8: vertex 7"), "{message}");
        if z == "1e300000" {
            // Parses to +inf.
            assert!(
                matches!(e.cause(), MeshError::NonFiniteVertex { index: 7 }),
                "{message}"
            );
        } else {
            assert!(
                matches!(e.cause(), MeshError::VertexOutOfRange { index: 7, .. }),
                "{message}"
            );
            assert!(message.contains("10 m"), "{message}");
        }
    }
    // The bound itself is a coordinate, not a refusal.
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "edge.obj", cube_obj("-10000").as_bytes());
    assert_eq!(read_mesh(&p).unwrap().vertices[7][2], -10_000.0);
}

#[test]
fn ply_refuses_a_coordinate_beyond_10_m_naming_the_vertex() {
    let ascii = "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\n\
                 property double z\nelement face 1\nproperty list uchar int vertex_indices\n\
                 end_header\n0 0 0\n1 0 -1e200\n0 1 0\n3 0 1 2\n";
    let e = error_of("far.ply", ascii.as_bytes());
    assert!(
        matches!(e.cause(), MeshError::VertexOutOfRange { index: 1, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("vertex 1"), "{e}");

    let mut binary = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n\
                       property float y\nproperty float z\nelement face 1\n\
                       property list uchar int vertex_indices\nend_header\n"
        .to_vec();
    for c in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 3.0e38, 0.0] {
        binary.extend_from_slice(&c.to_le_bytes());
    }
    binary.push(3);
    for i in [0i32, 1, 2] {
        binary.extend_from_slice(&i.to_le_bytes());
    }
    let e = error_of("far_binary.ply", &binary);
    assert!(
        matches!(e.cause(), MeshError::VertexOutOfRange { index: 2, .. }),
        "{e}"
    );
}

#[test]
fn vanderbilt_checks_the_coordinates_in_millimetres() {
    // Voxel coordinates of 1 become 4e4 mm with a voxel size of 4e4 mm: beyond the bound only
    // after the conversion, which is where the check is made.
    let mut b = Vec::new();
    for x in [7, 3, 1, -1, 1, 2, 3, 10, 10, 10] {
        b.extend_from_slice(&i32::to_le_bytes(x));
    }
    for s in [4.0e4f32, 1.0, 1.0] {
        b.extend_from_slice(&s.to_le_bytes());
    }
    for c in [255, 0, 0] {
        b.extend_from_slice(&i32::to_le_bytes(c));
    }
    for v in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    for i in [0i32, 1, 2] {
        b.extend_from_slice(&i.to_le_bytes());
    }
    let e = error_of("far.mesh", &b);
    assert!(
        matches!(e.cause(), MeshError::VertexOutOfRange { index: 1, coordinate } if *coordinate == 4.0e4),
        "{e}"
    );
}

#[test]
fn the_message_keeps_a_300_digit_coordinate_short() {
    let huge = format!("1{}", "0".repeat(300));
    let e = error_of("long.obj", cube_obj(&huge).as_bytes());
    assert!(e.to_string().contains("1.000e300"), "{e}");
}

#[test]
fn mesh_new_and_check_vertex_hold_every_mesh_to_the_bound() {
    let tri = vec![[0, 1, 2]];
    assert!(matches!(
        Mesh::new(
            vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 2e4, 0.0]],
            tri.clone()
        ),
        Err(MeshError::VertexOutOfRange { index: 2, .. })
    ));
    assert!(matches!(
        Mesh::new(vec![[0.0; 3], [f64::NAN, 0.0, 0.0], [0.0, 1.0, 0.0]], tri),
        Err(MeshError::NonFiniteVertex { index: 1 })
    ));
    assert!(check_vertex(0, [MAX_COORDINATE_MM, -MAX_COORDINATE_MM, 0.0]).is_ok());
    assert!(check_vertex(0, [0.0, 0.0, -MAX_COORDINATE_MM * (1.0 + 1e-15)]).is_err());
}

#[test]
fn a_mesh_at_the_bound_has_finite_figures() {
    // The cube stretched to ±10 m: the largest areas a mesh can have stay finite.
    let dir = tempfile::tempdir().unwrap();
    let text = cube_obj("1")
        .lines()
        .map(|l| {
            if let Some(rest) = l.strip_prefix("v ") {
                let c: Vec<String> = rest
                    .split_whitespace()
                    .map(|x| format!("{}", (x.parse::<f64>().unwrap() * 2.0 - 1.0) * 1e4))
                    .collect();
                format!("v {}\n", c.join(" "))
            } else {
                format!("{l}\n")
            }
        })
        .collect::<String>();
    let m = read_mesh(write(dir.path(), "big.obj", text.as_bytes())).unwrap();
    let s = MeshSummary::of(&m);
    assert_eq!(s.surface_area, 6.0 * 2e4 * 2e4);
    assert!(s.obtuse_fraction.is_finite());
}
