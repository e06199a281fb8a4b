//! Wavefront OBJ: a reader that keeps the file's vertex order, and a writer.
//!
//! The reader is our own rather than `tobj` (4.0.5), which renumbers vertices in first-reference
//! order per object (`f -1 -2 -3` after three vertices comes back with the positions reversed),
//! drops unreferenced vertices, splits a position used with different texture/normal indices in
//! single-index mode, and overflows on an out-of-range relative texture index (`f 1/-5 2/1 3/1`
//! panics in debug builds). The ossicles meshes share one vertex order across patients (a
//! per-vertex coordinate map is computed once), so the order in the file must be the order in the
//! [`Mesh`]. `tobj` stays a dev-dependency that cross-checks this reader on the real files.
//!
//! Supported: `v x y z [w]` and `v x y z r g b` (colours in [0, 1]), `f` with `v`, `v/vt`,
//! `v//vn` or `v/vt/vn` corners, 1-based and negative (relative) indices, polygons of any size
//! (fan-triangulated). Objects, groups, materials, normals, texture coordinates, lines and points
//! are ignored; all objects and groups share the file's single vertex numbering, so they merge
//! into one mesh as written.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

use incusreg_io::quoted;

use crate::{Mesh, MeshError, check_vertex};

/// Parse OBJ text. Errors carry no path; see [`read_obj`].
pub fn parse_obj(bytes: &[u8]) -> Result<Mesh, MeshError> {
    // Comments and names may hold any bytes; the numbers we read are ASCII.
    let text = String::from_utf8_lossy(bytes);
    let mut vertices: Vec<[f64; 3]> = Vec::new();
    let mut colors: Vec<[u8; 3]> = Vec::new();
    let mut all_colored = true;
    // (line, 0-based index) per corner: positive indices may refer forward and are checked at the
    // end against the final vertex count; negative ones are resolved against the count so far.
    let mut triangles: Vec<[i64; 3]> = Vec::new();
    let mut corner_lines: Vec<usize> = Vec::new();
    let mut corners: Vec<i64> = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line_no = n + 1;
        let line = raw.split('#').next().unwrap_or("");
        let mut words = line.split_whitespace();
        let Some(keyword) = words.next() else {
            continue;
        };
        let syntax = |message: String| MeshError::Syntax {
            line: line_no,
            message,
        };
        match keyword {
            "v" => {
                let values: Vec<f64> = words
                    .map(|w| {
                        w.parse::<f64>().map_err(|_| {
                            syntax(format!("{} is not a number in a vertex", quoted(w)))
                        })
                    })
                    .collect::<Result<_, _>>()?;
                if values.len() < 3 {
                    return Err(syntax(format!(
                        "a vertex needs 3 coordinates, found {}",
                        values.len()
                    )));
                }
                let p = [values[0], values[1], values[2]];
                check_vertex(vertices.len(), p).map_err(|e| e.at_line(line_no))?;
                vertices.push(p);
                if values.len() == 6 {
                    colors.push([
                        unit_to_u8(values[3]),
                        unit_to_u8(values[4]),
                        unit_to_u8(values[5]),
                    ]);
                } else {
                    all_colored = false;
                }
            }
            "f" => {
                corners.clear();
                for w in words {
                    let first = w.split('/').next().unwrap_or("");
                    let i: i64 = first
                        .parse()
                        .map_err(|_| syntax(format!("{} is not a face corner", quoted(w))))?;
                    let resolved = match i {
                        0 => return Err(syntax("face index 0 (OBJ indices start at 1)".into())),
                        i if i > 0 => i - 1,
                        i => {
                            let r = vertices.len() as i64 + i;
                            if r < 0 {
                                return Err(syntax(format!(
                                    "relative face index {i} reaches before the first vertex \
                                     ({} vertices defined so far)",
                                    vertices.len()
                                )));
                            }
                            r
                        }
                    };
                    corners.push(resolved);
                }
                if corners.len() < 3 {
                    return Err(syntax(format!(
                        "a face needs at least 3 corners, found {}",
                        corners.len()
                    )));
                }
                // Fan triangulation: exact for the convex polygons OBJ exporters write.
                for k in 1..corners.len() - 1 {
                    triangles.push([corners[0], corners[k], corners[k + 1]]);
                    corner_lines.push(line_no);
                }
            }
            _ => {}
        }
    }
    if triangles.is_empty() {
        return Err(MeshError::Empty);
    }
    let triangles = to_u32_triangles(&triangles, vertices.len(), |t| corner_lines[t])?;
    let mut mesh = Mesh::new(vertices, triangles)?;
    if all_colored && !colors.is_empty() {
        mesh.colors = Some(colors);
    }
    Ok(mesh)
}

/// Check 0-based i64 triangles against `num_vertices` and narrow them to u32.
pub(crate) fn to_u32_triangles(
    triangles: &[[i64; 3]],
    num_vertices: usize,
    line_of: impl Fn(usize) -> usize,
) -> Result<Vec<[u32; 3]>, MeshError> {
    if num_vertices > u32::MAX as usize {
        return Err(MeshError::Invalid(format!(
            "{num_vertices} vertices exceed the 2^32 limit of u32 indices"
        )));
    }
    triangles
        .iter()
        .enumerate()
        .map(|(t, tri)| {
            let mut out = [0u32; 3];
            for k in 0..3 {
                let v = tri[k];
                if v < 0 || v as u64 >= num_vertices as u64 {
                    return Err(MeshError::Syntax {
                        line: line_of(t),
                        message: MeshError::IndexOutOfRange {
                            triangle: t,
                            vertex: v,
                            num_vertices,
                        }
                        .to_string(),
                    });
                }
                out[k] = v as u32;
            }
            Ok(out)
        })
        .collect()
}

fn unit_to_u8(c: f64) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// Read an OBJ file.
pub fn read_obj(path: impl AsRef<Path>) -> Result<Mesh, MeshError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| MeshError::io(path, e))?;
    parse_obj(&bytes).map_err(|e| e.in_file(path))
}

/// Format a mesh as OBJ text: `v x y z [r g b]` (shortest round-trip decimals, so no precision
/// is lost), `vn` when the mesh has normals, and 1-based `f` lines.
pub fn format_obj(mesh: &Mesh) -> String {
    let mut s = String::with_capacity(32 * (mesh.vertices.len() + mesh.triangles.len()) + 64);
    s.push_str("# written by incusreg\n");
    for (i, v) in mesh.vertices.iter().enumerate() {
        let _ = write!(s, "v {} {} {}", v[0], v[1], v[2]);
        if let Some(c) = &mesh.colors {
            let c = c[i];
            let _ = write!(
                s,
                " {} {} {}",
                c[0] as f64 / 255.0,
                c[1] as f64 / 255.0,
                c[2] as f64 / 255.0
            );
        }
        s.push('\n');
    }
    if let Some(normals) = &mesh.normals {
        for n in normals {
            let _ = writeln!(s, "vn {} {} {}", n[0], n[1], n[2]);
        }
    }
    for t in &mesh.triangles {
        let [a, b, c] = [t[0] + 1, t[1] + 1, t[2] + 1];
        if mesh.normals.is_some() {
            let _ = writeln!(s, "f {a}//{a} {b}//{b} {c}//{c}");
        } else {
            let _ = writeln!(s, "f {a} {b} {c}");
        }
    }
    s
}

/// Write a mesh as OBJ (see [`format_obj`]).
pub fn write_obj(path: impl AsRef<Path>, mesh: &Mesh) -> Result<(), MeshError> {
    let path = path.as_ref();
    mesh.validate().map_err(|e| e.in_file(path))?;
    let text = format_obj(mesh);
    let mut file = std::fs::File::create(path).map_err(|e| MeshError::io(path, e))?;
    file.write_all(text.as_bytes())
        .map_err(|e| MeshError::io(path, e))
}
