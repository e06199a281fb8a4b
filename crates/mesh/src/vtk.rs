//! Legacy VTK polydata (`.vtk`), the format 3D Slicer and VTK's `vtkPolyDataWriter` write.
//!
//! A hand reader rather than the `vtkio` crate: the only current `vtkio` is a release candidate
//! (0.7.0-rc2) and its last release (0.6.3) depends on a nom three majors old; what a surface
//! needs from the format is small. The file is a version line, a title, `ASCII` or `BINARY`,
//! `DATASET POLYDATA`, then sections in any order:
//!
//! * `POINTS n type` — 3n coordinates (`float` or `double`, any integer type too);
//! * `POLYGONS` / `TRIANGLE_STRIPS` — cells, in one of two layouts: before version 5,
//!   `POLYGONS n size` and n records `k i₁ … i_k` (size values in all); from version 5.1,
//!   `POLYGONS n_offsets n_connectivity` then `OFFSETS type` (n_offsets values) and
//!   `CONNECTIVITY type` (n_connectivity indices);
//! * `VERTICES` / `LINES` (skipped), `FIELD` arrays and `METADATA` blocks (skipped);
//! * `POINT_DATA` / `CELL_DATA` (attributes: reading stops there, the geometry is complete).
//!
//! BINARY data is big-endian and follows its keyword line directly. Polygons with more than
//! three corners are split into fans, strips into their triangles (alternate ones flipped, so
//! the strip keeps one winding).

use std::path::Path;

use incusreg_io::{quoted, shown};

use crate::{Mesh, MeshError};

/// Parse a legacy VTK polydata file.
pub fn parse_vtk(bytes: &[u8]) -> Result<Mesh, MeshError> {
    let mut r = Reader {
        bytes,
        pos: 0,
        binary: false,
    };
    let version_line = r.line()?;
    let version = version_line
        .strip_prefix("# vtk DataFile Version ")
        .ok_or_else(|| {
            MeshError::Invalid(
                "not a legacy VTK file (the first line is not \"# vtk DataFile Version …\")".into(),
            )
        })?;
    let major: u32 = version
        .trim()
        .split('.')
        .next()
        .and_then(|m| m.parse().ok())
        .ok_or_else(|| MeshError::Invalid(format!("unreadable VTK version {}", quoted(version))))?;
    r.line()?; // title
    let encoding = r.line()?;
    let binary = match encoding.trim().to_ascii_uppercase().as_str() {
        "ASCII" => false,
        "BINARY" => true,
        other => {
            return Err(MeshError::Invalid(format!(
                "VTK encoding {} (expected ASCII or BINARY)",
                quoted(other)
            )));
        }
    };
    r.binary = binary;
    let dataset = r.nonblank_line()?;
    let mut words = dataset.split_whitespace();
    if words.next().map(str::to_ascii_uppercase).as_deref() != Some("DATASET") {
        return Err(MeshError::Invalid(format!(
            "expected a DATASET line, found {}",
            quoted(&dataset)
        )));
    }
    let kind = words.next().unwrap_or("").to_ascii_uppercase();
    if kind != "POLYDATA" {
        return Err(MeshError::Invalid(format!(
            "VTK dataset {kind} is not a surface (only POLYDATA is read; export the model as \
             polydata, or as STL / OBJ / PLY)"
        )));
    }
    let mut vertices: Option<Vec<[f64; 3]>> = None;
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    while let Some(line) = r.next_keyword_line()? {
        let fields: Vec<&str> = line.split_whitespace().collect();
        let keyword = fields[0].to_ascii_uppercase();
        match keyword.as_str() {
            "POINTS" => {
                let n = count(&fields, 1, &line)?;
                let ty = fields.get(2).copied().unwrap_or("float");
                let values = r.numbers(n.checked_mul(3).ok_or_else(too_large)?, ty)?;
                vertices = Some(values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect());
            }
            "POLYGONS" | "TRIANGLE_STRIPS" | "VERTICES" | "LINES" => {
                let cells = r.cells(&fields, &line, major)?;
                match keyword.as_str() {
                    "POLYGONS" => {
                        for c in &cells {
                            for k in 1..c.len().saturating_sub(1) {
                                triangles.push([c[0], c[k], c[k + 1]]);
                            }
                        }
                    }
                    "TRIANGLE_STRIPS" => {
                        for c in &cells {
                            for k in 0..c.len().saturating_sub(2) {
                                triangles.push(if k % 2 == 0 {
                                    [c[k], c[k + 1], c[k + 2]]
                                } else {
                                    [c[k + 1], c[k], c[k + 2]]
                                });
                            }
                        }
                    }
                    _ => {}
                }
            }
            "FIELD" => r.skip_field(&fields, &line)?,
            "METADATA" => r.skip_metadata()?,
            "POINT_DATA" | "CELL_DATA" => break,
            _ => {
                return Err(MeshError::Invalid(format!(
                    "unexpected VTK section {}",
                    quoted(fields[0])
                )));
            }
        }
    }
    let vertices = vertices.ok_or_else(|| MeshError::Invalid("no POINTS section".into()))?;
    triangles.retain(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2]);
    if triangles.is_empty() {
        return Err(MeshError::Empty);
    }
    Mesh::new(vertices, triangles)
}

fn too_large() -> MeshError {
    MeshError::Invalid("a VTK section count is too large".into())
}

/// The non-negative integer at `fields[i]` of a section line.
fn count(fields: &[&str], i: usize, line: &str) -> Result<usize, MeshError> {
    fields
        .get(i)
        .and_then(|s| s.parse::<usize>().ok())
        .ok_or_else(|| {
            MeshError::Invalid(format!("VTK section line {} lacks its count", quoted(line)))
        })
}

/// Bytes per value of a VTK data type (binary), `None` for a type the format does not have.
fn type_size(ty: &str) -> Option<usize> {
    Some(match ty.to_ascii_lowercase().as_str() {
        "bit" => return None,
        "unsigned_char" | "char" => 1,
        "unsigned_short" | "short" => 2,
        "unsigned_int" | "int" | "float" | "vtktypeint32" | "vtktypeuint32" => 4,
        "unsigned_long" | "long" | "double" | "vtktypeint64" | "vtktypeuint64" | "vtkidtype" => 8,
        _ => return None,
    })
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    binary: bool,
}

impl<'a> Reader<'a> {
    /// The next line (without its end of line); an error at the end of the file.
    fn line(&mut self) -> Result<String, MeshError> {
        self.try_line()?
            .ok_or_else(|| MeshError::Invalid("the VTK file ends before its header does".into()))
    }

    fn try_line(&mut self) -> Result<Option<String>, MeshError> {
        if self.pos >= self.bytes.len() {
            return Ok(None);
        }
        let rest = &self.bytes[self.pos..];
        let end = rest.iter().position(|&b| b == b'\n').unwrap_or(rest.len());
        self.pos += (end + 1).min(rest.len());
        let text = std::str::from_utf8(&rest[..end])
            .map_err(|_| MeshError::Invalid("a VTK header line is not text".into()))?;
        Ok(Some(text.trim_end_matches('\r').to_string()))
    }

    fn nonblank_line(&mut self) -> Result<String, MeshError> {
        loop {
            let l = self.line()?;
            if !l.trim().is_empty() {
                return Ok(l);
            }
        }
    }

    /// The next section line, skipping blank lines; `None` at the end of the file.
    fn next_keyword_line(&mut self) -> Result<Option<String>, MeshError> {
        while let Some(l) = self.try_line()? {
            if !l.trim().is_empty() {
                return Ok(Some(l));
            }
        }
        Ok(None)
    }

    /// `n` values of type `ty`, as text tokens or big-endian binary.
    fn numbers(&mut self, n: usize, ty: &str) -> Result<Vec<f64>, MeshError> {
        let size = type_size(ty).ok_or_else(|| {
            MeshError::Invalid(format!("unsupported VTK data type {}", quoted(ty)))
        })?;
        if self.binary {
            self.binary_numbers(n, size, &ty.to_ascii_lowercase())
        } else {
            self.text_numbers(n)
        }
    }

    fn text_numbers(&mut self, n: usize) -> Result<Vec<f64>, MeshError> {
        // No reservation from n: a corrupt count must not allocate.
        let mut out = Vec::new();
        while out.len() < n {
            while self.pos < self.bytes.len() && self.bytes[self.pos].is_ascii_whitespace() {
                self.pos += 1;
            }
            if self.pos >= self.bytes.len() {
                return Err(MeshError::Invalid(format!(
                    "truncated: the VTK file ends after {} of {n} values",
                    out.len()
                )));
            }
            let start = self.pos;
            while self.pos < self.bytes.len() && !self.bytes[self.pos].is_ascii_whitespace() {
                self.pos += 1;
            }
            let token = std::str::from_utf8(&self.bytes[start..self.pos]).unwrap_or("?");
            let value: f64 = token
                .parse()
                .map_err(|_| MeshError::Invalid(format!("{} is not a number", quoted(token))))?;
            out.push(value);
        }
        Ok(out)
    }

    fn binary_numbers(&mut self, n: usize, size: usize, ty: &str) -> Result<Vec<f64>, MeshError> {
        let needed = n.checked_mul(size).ok_or_else(too_large)?;
        let available = self.bytes.len() - self.pos;
        if needed > available {
            return Err(MeshError::Truncated {
                what: format!("{n} binary VTK values of type {ty}"),
                needed: needed as u64,
                available: available as u64,
            });
        }
        let data = &self.bytes[self.pos..self.pos + needed];
        self.pos += needed;
        let value = |c: &[u8]| -> f64 {
            match (ty, size) {
                ("float", _) => f32::from_be_bytes(c.try_into().expect("4 bytes")) as f64,
                ("double", _) => f64::from_be_bytes(c.try_into().expect("8 bytes")),
                (t, 1) if t.starts_with("unsigned") => c[0] as f64,
                (_, 1) => c[0] as i8 as f64,
                (t, 2) if t.starts_with("unsigned") => {
                    u16::from_be_bytes(c.try_into().expect("2 bytes")) as f64
                }
                (_, 2) => i16::from_be_bytes(c.try_into().expect("2 bytes")) as f64,
                (t, 4) if t.contains("uint") || t.starts_with("unsigned") => {
                    u32::from_be_bytes(c.try_into().expect("4 bytes")) as f64
                }
                (_, 4) => i32::from_be_bytes(c.try_into().expect("4 bytes")) as f64,
                (t, _) if t.contains("uint") || t.starts_with("unsigned") => {
                    u64::from_be_bytes(c.try_into().expect("8 bytes")) as f64
                }
                _ => i64::from_be_bytes(c.try_into().expect("8 bytes")) as f64,
            }
        };
        Ok(data.chunks_exact(size).map(value).collect())
    }

    /// The cells of a `POLYGONS`-like section whose line is `fields`, as vertex lists.
    fn cells(
        &mut self,
        fields: &[&str],
        line: &str,
        major: u32,
    ) -> Result<Vec<Vec<u32>>, MeshError> {
        let first = count(fields, 1, line)?;
        let second = count(fields, 2, line)?;
        let as_index = |x: f64| -> Result<u32, MeshError> {
            if x >= 0.0 && x.fract() == 0.0 && x < u32::MAX as f64 {
                Ok(x as u32)
            } else {
                Err(MeshError::Invalid(format!("invalid VTK point index {x}")))
            }
        };
        if major >= 5 {
            // OFFSETS (first values) then CONNECTIVITY (second values).
            let mut offsets = Vec::new();
            let mut connectivity = Vec::new();
            for (what, n) in [("OFFSETS", first), ("CONNECTIVITY", second)] {
                let l = self.next_keyword_line()?.unwrap_or_default();
                let f: Vec<&str> = l.split_whitespace().collect();
                if f.first().map(|s| s.to_ascii_uppercase()).as_deref() != Some(what) {
                    return Err(MeshError::Invalid(format!(
                        "expected {what} after {}, found {}",
                        quoted(line),
                        quoted(&l)
                    )));
                }
                let ty = f.get(1).copied().unwrap_or("vtktypeint64");
                let values = self.numbers(n, ty)?;
                if what == "OFFSETS" {
                    offsets = values;
                } else {
                    connectivity = values.into_iter().map(as_index).collect::<Result<_, _>>()?;
                }
            }
            let mut cells = Vec::new();
            for w in offsets.windows(2) {
                let (a, b) = (w[0] as usize, w[1] as usize);
                if a > b || b > connectivity.len() {
                    return Err(MeshError::Invalid(format!(
                        "VTK offsets {a}..{b} outside the {} connectivity entries",
                        connectivity.len()
                    )));
                }
                cells.push(connectivity[a..b].to_vec());
            }
            Ok(cells)
        } else {
            let values = self.numbers(second, "int")?;
            let mut cells = Vec::new();
            let mut i = 0;
            while i < values.len() {
                let k = values[i];
                // Compared as f64 against what is left: `i + 1 + k as usize` overflows for a
                // count such as 1e30 (found by the `vtk` fuzz target's regression input).
                let left = values.len() - i - 1;
                if !(k >= 0.0 && k.fract() == 0.0 && k <= left as f64) {
                    return Err(MeshError::Invalid(format!(
                        "VTK cell {} declares {} points past the end of its section",
                        cells.len(),
                        shown(k)
                    )));
                }
                let k = k as usize;
                cells.push(
                    values[i + 1..i + 1 + k]
                        .iter()
                        .map(|&x| as_index(x))
                        .collect::<Result<_, _>>()?,
                );
                i += 1 + k;
            }
            if cells.len() != first {
                return Err(MeshError::Invalid(format!(
                    "{} declares {first} cells but its data holds {}",
                    quoted(line),
                    cells.len()
                )));
            }
            Ok(cells)
        }
    }

    /// Skip `FIELD name n` and its n arrays (`name components tuples type`, then the values).
    fn skip_field(&mut self, fields: &[&str], line: &str) -> Result<(), MeshError> {
        let arrays = count(fields, 2, line)?;
        for _ in 0..arrays {
            let l = self.nonblank_line()?;
            let f: Vec<&str> = l.split_whitespace().collect();
            let components = count(&f, 1, &l)?;
            let tuples = count(&f, 2, &l)?;
            let ty = f.get(3).copied().unwrap_or("float");
            let n = components.checked_mul(tuples).ok_or_else(too_large)?;
            self.numbers(n, ty)?;
        }
        Ok(())
    }

    /// A `METADATA` block runs to the next blank line.
    fn skip_metadata(&mut self) -> Result<(), MeshError> {
        while let Some(l) = self.try_line()? {
            if l.trim().is_empty() {
                break;
            }
        }
        Ok(())
    }
}

/// Encode a mesh as ASCII legacy VTK polydata (version 4.2 layout, `double` points).
pub fn format_vtk(mesh: &Mesh) -> String {
    use std::fmt::Write;
    let mut s =
        String::from("# vtk DataFile Version 4.2\nincusreg mesh\nASCII\nDATASET POLYDATA\n");
    let _ = writeln!(s, "POINTS {} double", mesh.num_vertices());
    for v in &mesh.vertices {
        let _ = writeln!(s, "{} {} {}", v[0], v[1], v[2]);
    }
    let _ = writeln!(
        s,
        "POLYGONS {} {}",
        mesh.num_triangles(),
        4 * mesh.num_triangles()
    );
    for t in &mesh.triangles {
        let _ = writeln!(s, "3 {} {} {}", t[0], t[1], t[2]);
    }
    s
}

/// Write a mesh as ASCII legacy VTK polydata (see [`format_vtk`]).
pub fn write_vtk(path: impl AsRef<Path>, mesh: &Mesh) -> Result<(), MeshError> {
    use std::io::Write;
    let path = path.as_ref();
    mesh.validate().map_err(|e| e.in_file(path))?;
    let text = format_vtk(mesh);
    let mut file = std::fs::File::create(path).map_err(|e| MeshError::io(path, e))?;
    file.write_all(text.as_bytes())
        .map_err(|e| MeshError::io(path, e))
}
