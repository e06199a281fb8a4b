//! The binary Vanderbilt `.mesh` format of the ossicles data (little-endian), as described in
//! `../shared/data/ossicles/README.md`:
//!
//! ```text
//! int32 id, int32 numverts, int32 numtris, int32 n
//! if n == -1: int32[3] orient, int32[3] dim, float32[3] sz (voxel size, mm), int32[3] color
//! else:       color = [n, int32, int32]            (no orient block: coordinates used as stored)
//! float32[3 * numverts] vertices (voxel units), int32[3 * numtris] 0-based triangles
//! [float32 opacity]                                 (optional)
//! ```
//!
//! To reach the frame of the matching OBJ: for each axis i with `orient[i] != i + 1`,
//! v_i = (dim_i − 1) − v_i; then v *= sz (per axis).

use std::path::Path;

use crate::{Mesh, MeshError, check_vertex};

/// The header fields of a `.mesh` file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VanderbiltHeader {
    pub id: i32,
    pub num_vertices: usize,
    pub num_triangles: usize,
    /// orient, dim and voxel size, when the file has the n == −1 block.
    pub volume: Option<VolumeFrame>,
    pub color: [i32; 3],
    /// The optional trailing float (an opacity).
    pub opacity: Option<f32>,
}

/// The voxel grid the vertices are expressed in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VolumeFrame {
    pub orient: [i32; 3],
    pub dim: [i32; 3],
    pub voxel_size: [f32; 3],
}

impl VolumeFrame {
    /// Voxel coordinates → millimetres in the OBJ frame (README: flip, then scale).
    pub fn to_mm(&self, v: [f32; 3]) -> [f64; 3] {
        let mut out = [0.0; 3];
        for i in 0..3 {
            let mut c = v[i] as f64;
            if self.orient[i] != i as i32 + 1 {
                c = (self.dim[i] as f64 - 1.0) - c;
            }
            out[i] = c * self.voxel_size[i] as f64;
        }
        out
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl Reader<'_> {
    fn word(&mut self, what: &str) -> Result<[u8; 4], MeshError> {
        let rest = self.bytes.len() - self.pos;
        if rest < 4 {
            return Err(MeshError::Truncated {
                what: what.to_string(),
                needed: 4,
                available: rest as u64,
            });
        }
        let w = [
            self.bytes[self.pos],
            self.bytes[self.pos + 1],
            self.bytes[self.pos + 2],
            self.bytes[self.pos + 3],
        ];
        self.pos += 4;
        Ok(w)
    }
    fn i32(&mut self, what: &str) -> Result<i32, MeshError> {
        Ok(i32::from_le_bytes(self.word(what)?))
    }
    fn f32(&mut self, what: &str) -> Result<f32, MeshError> {
        Ok(f32::from_le_bytes(self.word(what)?))
    }
    fn i32x3(&mut self, what: &str) -> Result<[i32; 3], MeshError> {
        Ok([self.i32(what)?, self.i32(what)?, self.i32(what)?])
    }
}

/// Parse `.mesh` bytes into the header and the mesh (in millimetres when the file has the
/// orient/dim/sz block). Errors carry no path; see [`read_vanderbilt`].
pub fn parse_vanderbilt(bytes: &[u8]) -> Result<(VanderbiltHeader, Mesh), MeshError> {
    let mut r = Reader { bytes, pos: 0 };
    let id = r.i32("the header")?;
    let nv = r.i32("the header")?;
    let nt = r.i32("the header")?;
    let n = r.i32("the header")?;
    if nv < 0 || nt < 0 {
        return Err(MeshError::Invalid(format!(
            "header claims {nv} vertices and {nt} triangles"
        )));
    }
    let (volume, color) = if n == -1 {
        let orient = r.i32x3("the orient block")?;
        let dim = r.i32x3("the orient block")?;
        let voxel_size = [
            r.f32("the orient block")?,
            r.f32("the orient block")?,
            r.f32("the orient block")?,
        ];
        let color = r.i32x3("the orient block")?;
        if !voxel_size.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(MeshError::Invalid(format!(
                "voxel size {voxel_size:?} is not positive"
            )));
        }
        (
            Some(VolumeFrame {
                orient,
                dim,
                voxel_size,
            }),
            color,
        )
    } else {
        (None, [n, r.i32("the header")?, r.i32("the header")?])
    };
    let (nv, nt) = (nv as usize, nt as usize);
    // Check the claimed sizes against the file before allocating (u64: no overflow).
    let body = 12 * nv as u64 + 12 * nt as u64;
    let rest = (bytes.len() - r.pos) as u64;
    let opacity_present = match rest.checked_sub(body) {
        Some(0) => false,
        Some(4) => true,
        Some(extra) => {
            return Err(MeshError::Invalid(format!(
                "{extra} bytes after {nv} vertices and {nt} triangles (expected 0 or 4)"
            )));
        }
        None => {
            return Err(MeshError::Truncated {
                what: format!("{nv} vertices and {nt} triangles"),
                needed: body,
                available: rest,
            });
        }
    };
    if nt == 0 {
        return Err(MeshError::Empty);
    }
    let mut vertices = Vec::with_capacity(nv);
    for i in 0..nv {
        let v = [r.f32("vertices")?, r.f32("vertices")?, r.f32("vertices")?];
        let mm = match &volume {
            Some(frame) => frame.to_mm(v),
            None => v.map(|c| c as f64),
        };
        check_vertex(i, mm)?;
        vertices.push(mm);
    }
    let mut triangles = Vec::with_capacity(nt);
    for t in 0..nt {
        let tri = r.i32x3("triangles")?;
        let mut out = [0u32; 3];
        for k in 0..3 {
            if tri[k] < 0 || tri[k] as usize >= nv {
                return Err(MeshError::IndexOutOfRange {
                    triangle: t,
                    vertex: tri[k] as i64,
                    num_vertices: nv,
                });
            }
            out[k] = tri[k] as u32;
        }
        triangles.push(out);
    }
    let opacity = if opacity_present {
        Some(r.f32("the opacity")?)
    } else {
        None
    };
    let header = VanderbiltHeader {
        id,
        num_vertices: nv,
        num_triangles: nt,
        volume,
        color,
        opacity,
    };
    Ok((header, Mesh::new(vertices, triangles)?))
}

/// Read a `.mesh` file (vertices in millimetres in the OBJ frame when it has the orient block).
pub fn read_vanderbilt(path: impl AsRef<Path>) -> Result<Mesh, MeshError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| MeshError::io(path, e))?;
    parse_vanderbilt(&bytes)
        .map(|(_, mesh)| mesh)
        .map_err(|e| e.in_file(path))
}
