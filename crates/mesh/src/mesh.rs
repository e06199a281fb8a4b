use crate::MeshError;

/// The largest coordinate magnitude (mm) a mesh may have: 10 m. Meshes are in millimetres and
/// the anatomy is a few centimetres across, so a coordinate beyond this is a wrong unit or a
/// corrupt file; the bound also keeps every product of two coordinate differences (areas,
/// cross products, squared distances) far from overflowing an f64.
pub const MAX_COORDINATE_MM: f64 = 10_000.0;

/// Check one vertex position read from a file: every coordinate finite and within
/// ±[`MAX_COORDINATE_MM`]. `index` is the vertex's 0-based position, for the message. Every mesh
/// reader calls this for each vertex as it reads it (so the error can name the line or element),
/// and [`Mesh::validate`] applies it to every vertex of a mesh built any other way.
pub fn check_vertex(index: usize, position: [f64; 3]) -> Result<(), MeshError> {
    if !position.iter().all(|c| c.is_finite()) {
        return Err(MeshError::NonFiniteVertex { index });
    }
    if let Some(&coordinate) = position.iter().find(|c| c.abs() > MAX_COORDINATE_MM) {
        return Err(MeshError::VertexOutOfRange { index, coordinate });
    }
    Ok(())
}

/// An indexed triangle mesh.
///
/// Invariants, checked by [`Mesh::new`]: every coordinate is finite and within
/// ±[`MAX_COORDINATE_MM`] (see [`check_vertex`]), every triangle index is below `vertices.len()`,
/// and the optional per-vertex arrays have one entry per vertex.
/// Triangle winding is not assumed consistent (the shared ossicles meshes were reflected).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    pub vertices: Vec<[f64; 3]>,
    pub triangles: Vec<[u32; 3]>,
    /// Per-vertex normals, when the file carried them.
    pub normals: Option<Vec<[f64; 3]>>,
    /// Per-vertex RGB colours, when the file carried them.
    pub colors: Option<Vec<[u8; 3]>>,
}

impl Mesh {
    /// Build a mesh from vertices and triangles, validating both.
    pub fn new(vertices: Vec<[f64; 3]>, triangles: Vec<[u32; 3]>) -> Result<Mesh, MeshError> {
        let mesh = Mesh {
            vertices,
            triangles,
            normals: None,
            colors: None,
        };
        mesh.validate()?;
        Ok(mesh)
    }

    /// Check the invariants listed on [`Mesh`].
    pub fn validate(&self) -> Result<(), MeshError> {
        for (index, &v) in self.vertices.iter().enumerate() {
            check_vertex(index, v)?;
        }
        let n = self.vertices.len();
        for (t, tri) in self.triangles.iter().enumerate() {
            if let Some(&v) = tri.iter().find(|&&v| v as usize >= n) {
                return Err(MeshError::IndexOutOfRange {
                    triangle: t,
                    vertex: v as i64,
                    num_vertices: n,
                });
            }
        }
        if let Some(normals) = &self.normals
            && normals.len() != n
        {
            return Err(MeshError::Invalid(format!(
                "{} normals for {} vertices",
                normals.len(),
                n
            )));
        }
        if let Some(colors) = &self.colors
            && colors.len() != n
        {
            return Err(MeshError::Invalid(format!(
                "{} colours for {} vertices",
                colors.len(),
                n
            )));
        }
        Ok(())
    }

    pub fn num_vertices(&self) -> usize {
        self.vertices.len()
    }

    pub fn num_triangles(&self) -> usize {
        self.triangles.len()
    }

    /// Axis-aligned bounding box `(min, max)`; `None` for a mesh without vertices.
    pub fn bounding_box(&self) -> Option<([f64; 3], [f64; 3])> {
        let first = *self.vertices.first()?;
        Some(self.vertices.iter().fold((first, first), |(lo, hi), v| {
            (
                [lo[0].min(v[0]), lo[1].min(v[1]), lo[2].min(v[2])],
                [hi[0].max(v[0]), hi[1].max(v[1]), hi[2].max(v[2])],
            )
        }))
    }

    /// Mean of the vertex positions (the "centroid" the pose metrics use); `None` when empty.
    pub fn vertex_centroid(&self) -> Option<[f64; 3]> {
        if self.vertices.is_empty() {
            return None;
        }
        let s = self
            .vertices
            .iter()
            .fold([0.0; 3], |a, v| [a[0] + v[0], a[1] + v[1], a[2] + v[2]]);
        let n = self.vertices.len() as f64;
        Some([s[0] / n, s[1] / n, s[2] / n])
    }

    /// The three corner positions of triangle `t`.
    pub fn triangle_corners(&self, t: usize) -> [[f64; 3]; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.vertices[a as usize],
            self.vertices[b as usize],
            self.vertices[c as usize],
        ]
    }
}
