//! STL (binary and ASCII) through the `stl_io` crate, welding the corners it repeats per facet.
//!
//! An STL file is a triangle soup: every facet stores its three corners, so a closed surface
//! comes back with each vertex written once per incident facet. Corners with the same f32
//! coordinates are welded into one vertex (that is how exporters — 3D Slicer, ITK-SNAP, marching
//! cubes — write a shared vertex), which restores the topology that components, genus and the
//! atlas fit need. Facet normals are ignored: they are often zero or stale, and winding is not
//! trusted anyway (see [`crate::orient`]).

use std::collections::HashMap;
use std::io::{Cursor, Write};
use std::path::Path;

use crate::{Mesh, MeshError};

/// Bytes in a binary STL header (80) plus the facet count (4), and per facet (12 f32 + 2).
const BINARY_HEADER: usize = 84;
const BINARY_FACET: usize = 50;

/// Whether `bytes` is a binary STL by its size: 84 + 50 × the facet count it declares.
///
/// Many binary exporters start their 80-byte header with "solid", the ASCII keyword; the size
/// rule is what tells them apart (an ASCII file of exactly that size is not plausible).
fn is_binary(bytes: &[u8]) -> bool {
    if bytes.len() < BINARY_HEADER {
        return false;
    }
    let count = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
    count
        .checked_mul(BINARY_FACET)
        .and_then(|n| n.checked_add(BINARY_HEADER))
        == Some(bytes.len())
}

/// Parse an STL file (binary or ASCII), welding identical corners.
pub fn parse_stl(bytes: &[u8]) -> Result<Mesh, MeshError> {
    let binary = is_binary(bytes);
    let mut owned;
    let data: &[u8] = if binary && bytes.starts_with(b"solid") {
        // stl_io probes for ASCII by the leading "solid "; the binary header carries no data,
        // so blanking it sends such a file to the binary reader.
        owned = bytes.to_vec();
        owned[..5].fill(0);
        &owned
    } else {
        bytes
    };
    if !binary && !data.starts_with(b"solid") {
        if bytes.len() >= BINARY_HEADER {
            let count = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
            let needed = BINARY_HEADER as u64 + BINARY_FACET as u64 * count;
            if (bytes.len() as u64) < needed {
                return Err(MeshError::Truncated {
                    what: format!("a binary STL of {count} facets"),
                    needed,
                    available: bytes.len() as u64,
                });
            }
        }
        return Err(MeshError::Invalid(format!(
            "not an STL file: not ASCII (no leading \"solid\") and not binary ({} bytes, but a \
             binary STL is 84 + 50 × its facet count)",
            bytes.len()
        )));
    }
    let mut cursor = Cursor::new(data);
    let reader = stl_io::create_stl_reader(&mut cursor).map_err(|e| stl_error(&e, binary))?;
    let mut vertices: Vec<[f64; 3]> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    for (facet, t) in reader.enumerate() {
        let t = t.map_err(|e| stl_error(&e, binary))?;
        let mut tri = [0u32; 3];
        for (k, v) in t.vertices.iter().enumerate() {
            let p = v.0;
            if !p.iter().all(|c| c.is_finite()) {
                return Err(MeshError::Invalid(format!(
                    "facet {facet} has a non-finite coordinate"
                )));
            }
            // +0.0 and −0.0 are the same point but not the same bits.
            let key = p.map(|c| if c == 0.0 { 0 } else { c.to_bits() });
            tri[k] = *index.entry(key).or_insert_with(|| {
                vertices.push(p.map(f64::from));
                (vertices.len() - 1) as u32
            });
        }
        // A facet whose corners weld together has no area and no edges of its own.
        if tri[0] != tri[1] && tri[1] != tri[2] && tri[0] != tri[2] {
            triangles.push(tri);
        }
    }
    if triangles.is_empty() {
        return Err(MeshError::Empty);
    }
    Mesh::new(vertices, triangles)
}

/// stl_io reports everything as `std::io::Error`; a short read is a truncated file.
fn stl_error(e: &std::io::Error, binary: bool) -> MeshError {
    let kind = if binary { "binary" } else { "ASCII" };
    if e.kind() == std::io::ErrorKind::UnexpectedEof {
        MeshError::Invalid(format!("truncated {kind} STL ({e})"))
    } else {
        MeshError::Invalid(format!("invalid {kind} STL ({e})"))
    }
}

/// Encode a mesh as binary STL (f32 corners, facet normals from the winding).
pub fn encode_stl(mesh: &Mesh) -> Vec<u8> {
    let facets: Vec<stl_io::Triangle> = (0..mesh.num_triangles())
        .map(|t| {
            let [a, b, c] = mesh.triangle_corners(t);
            let u: [f64; 3] = std::array::from_fn(|d| b[d] - a[d]);
            let w: [f64; 3] = std::array::from_fn(|d| c[d] - a[d]);
            let n = [
                u[1] * w[2] - u[2] * w[1],
                u[2] * w[0] - u[0] * w[2],
                u[0] * w[1] - u[1] * w[0],
            ];
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            let n = if len > 0.0 {
                n.map(|x| (x / len) as f32)
            } else {
                [0.0; 3]
            };
            stl_io::Triangle {
                normal: stl_io::Normal::new(n),
                vertices: [a, b, c].map(|p| stl_io::Vertex::new(p.map(|x| x as f32))),
            }
        })
        .collect();
    let mut out = Vec::with_capacity(BINARY_HEADER + BINARY_FACET * facets.len());
    stl_io::write_stl(&mut out, facets.iter()).expect("writing into a Vec cannot fail");
    out
}

/// Write a mesh as binary STL (see [`encode_stl`]); coordinates are rounded to f32.
pub fn write_stl(path: impl AsRef<Path>, mesh: &Mesh) -> Result<(), MeshError> {
    let path = path.as_ref();
    mesh.validate().map_err(|e| e.in_file(path))?;
    if mesh.triangles.len() > u32::MAX as usize {
        return Err(MeshError::Invalid("too many triangles for STL".into()).in_file(path));
    }
    let bytes = encode_stl(mesh);
    let mut file = std::fs::File::create(path).map_err(|e| MeshError::io(path, e))?;
    file.write_all(&bytes).map_err(|e| MeshError::io(path, e))
}
