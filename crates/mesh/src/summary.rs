//! The figures `incusreg mesh-info` prints, computed in one place so that the CLI and the Python
//! bindings report the same numbers.

use crate::{Mesh, Topology, quality};

/// Statistics and topology of a mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshSummary {
    pub vertices: usize,
    pub triangles: usize,
    pub edges: usize,
    /// Vertices no triangle uses.
    pub unreferenced_vertices: usize,
    /// Connected components (faces joined through shared vertices).
    pub components: usize,
    /// χ = V − E + F over referenced vertices.
    pub euler_characteristic: i64,
    /// Sum of the components' genera; `None` when some component is not an orientable manifold.
    pub genus: Option<i64>,
    /// Genus of each component, in component order.
    pub component_genus: Vec<Option<i64>>,
    pub boundary_loops: usize,
    pub boundary_edges: usize,
    pub closed: bool,
    pub manifold: bool,
    pub non_manifold_edges: usize,
    pub non_manifold_vertices: usize,
    pub orientable: bool,
    pub consistently_oriented: bool,
    /// `(min, max)` in the file's units (mm).
    pub bounding_box: Option<([f64; 3], [f64; 3])>,
    pub surface_area: f64,
    pub obtuse_fraction: f64,
    pub degenerate_triangles: usize,
}

impl MeshSummary {
    pub fn of(mesh: &Mesh) -> MeshSummary {
        let topo = Topology::new(mesh);
        let components = topo.components();
        let component_genus: Vec<Option<i64>> = components.iter().map(|c| c.genus).collect();
        let genus = component_genus.iter().copied().sum::<Option<i64>>();
        let non_manifold_edges = topo.non_manifold_edges().len();
        let non_manifold_vertices = topo.non_manifold_vertices().len();
        MeshSummary {
            vertices: mesh.num_vertices(),
            triangles: mesh.num_triangles(),
            edges: topo.num_edges(),
            unreferenced_vertices: topo.unreferenced_vertices().len(),
            components: components.len(),
            euler_characteristic: topo.euler_characteristic(),
            genus,
            component_genus,
            boundary_loops: topo.boundary_loops().len(),
            boundary_edges: topo.boundary_edges().len(),
            closed: topo.is_closed(),
            manifold: non_manifold_edges == 0 && non_manifold_vertices == 0,
            non_manifold_edges,
            non_manifold_vertices,
            orientable: components.iter().all(|c| c.orientable),
            consistently_oriented: components.iter().all(|c| c.consistently_oriented),
            bounding_box: mesh.bounding_box(),
            surface_area: quality::surface_area(mesh),
            obtuse_fraction: quality::obtuse_fraction(mesh),
            degenerate_triangles: quality::degenerate_triangles(mesh).len(),
        }
    }
}
