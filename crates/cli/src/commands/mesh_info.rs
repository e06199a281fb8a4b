//! `incusreg mesh-info MESH [--json]`: statistics and topology of a mesh.

use std::path::PathBuf;

use incusreg_mesh::MeshSummary;

use crate::CliError;

#[derive(clap::Args)]
pub struct Args {
    /// Mesh file (.obj, .ply, .stl, .vtk or .mesh).
    pub mesh: PathBuf,
    /// Print machine-readable JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<(), CliError> {
    let mesh = incusreg_mesh::read_mesh(&args.mesh).map_err(CliError::input)?;
    let s = MeshSummary::of(&mesh);
    // Coordinates are bounded (±10 m), so only a mesh of absurdly many huge triangles gets
    // here: its area is bad input, not a number to print.
    if !s.surface_area.is_finite() {
        return Err(CliError::input(format!(
            "{}: the surface area overflows ({}): not a mesh of the ossicles",
            args.mesh.display(),
            s.surface_area
        )));
    }
    if args.json {
        let text = incusreg_io::to_string(&to_json(&args.mesh, &s)).map_err(CliError::runtime)?;
        println!("{text}");
    } else {
        print!("{}", table(&args.mesh, &s));
    }
    Ok(())
}

fn to_json(path: &std::path::Path, s: &MeshSummary) -> serde_json::Value {
    let (lo, hi) = s.bounding_box.unwrap_or(([0.0; 3], [0.0; 3]));
    let size = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
    incusreg_io::json!({
        "path": path.display().to_string(),
        "vertices": s.vertices,
        "triangles": s.triangles,
        "edges": s.edges,
        "unreferenced_vertices": s.unreferenced_vertices,
        "components": s.components,
        "euler_characteristic": s.euler_characteristic,
        "genus": s.genus,
        "component_genus": s.component_genus,
        "boundary_loops": s.boundary_loops,
        "boundary_edges": s.boundary_edges,
        "closed": s.closed,
        "manifold": s.manifold,
        "non_manifold_edges": s.non_manifold_edges,
        "non_manifold_vertices": s.non_manifold_vertices,
        "orientable": s.orientable,
        "consistently_oriented": s.consistently_oriented,
        "bbox_min_mm": lo,
        "bbox_max_mm": hi,
        "bbox_size_mm": size,
        "surface_area_mm2": s.surface_area,
        "obtuse_fraction": s.obtuse_fraction,
        "degenerate_triangles": s.degenerate_triangles,
    })
}

fn yes_no(b: bool) -> &'static str {
    if b { "yes" } else { "no" }
}

fn table(path: &std::path::Path, s: &MeshSummary) -> String {
    let (lo, hi) = s.bounding_box.unwrap_or(([0.0; 3], [0.0; 3]));
    let genus = match (&s.genus, s.components) {
        (Some(g), 1) => g.to_string(),
        (Some(g), _) => format!(
            "{g} (per component: {})",
            s.component_genus
                .iter()
                .map(|g| g.map_or("-".into(), |g| g.to_string()))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        (None, _) => "undefined (not an orientable manifold)".into(),
    };
    let rows: Vec<(&str, String)> = vec![
        ("file", path.display().to_string()),
        ("vertices", s.vertices.to_string()),
        ("triangles", s.triangles.to_string()),
        ("edges", s.edges.to_string()),
        ("unreferenced vertices", s.unreferenced_vertices.to_string()),
        ("components", s.components.to_string()),
        ("euler characteristic", s.euler_characteristic.to_string()),
        ("genus", genus),
        ("boundary loops", s.boundary_loops.to_string()),
        ("closed", yes_no(s.closed).into()),
        (
            "manifold",
            if s.manifold {
                "yes".into()
            } else {
                format!(
                    "no ({} non-manifold edges, {} non-manifold vertices)",
                    s.non_manifold_edges, s.non_manifold_vertices
                )
            },
        ),
        ("orientable", yes_no(s.orientable).into()),
        (
            "consistently oriented",
            yes_no(s.consistently_oriented).into(),
        ),
        (
            "bbox min (mm)",
            format!("{:.3} {:.3} {:.3}", lo[0], lo[1], lo[2]),
        ),
        (
            "bbox max (mm)",
            format!("{:.3} {:.3} {:.3}", hi[0], hi[1], hi[2]),
        ),
        (
            "bbox size (mm)",
            format!(
                "{:.3} {:.3} {:.3}",
                hi[0] - lo[0],
                hi[1] - lo[1],
                hi[2] - lo[2]
            ),
        ),
        ("surface area (mm^2)", format!("{:.3}", s.surface_area)),
        (
            "obtuse triangles",
            format!("{:.1} %", 100.0 * s.obtuse_fraction),
        ),
        ("degenerate triangles", s.degenerate_triangles.to_string()),
    ];
    let width = rows.iter().map(|(k, _)| k.len()).max().unwrap_or(0);
    rows.iter()
        .map(|(k, v)| format!("{k:<width$}  {v}\n"))
        .collect()
}
