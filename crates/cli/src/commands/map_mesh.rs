//! `incusreg map-mesh MESH [--north V] [--south V] [--region FILE | --disk V,R_MM] [-o map.json]
//! [--ply map.ply]`: the geodesic (μ, ν) coordinate map of a mesh (docs/coordinate_map.md).

use std::path::{Path, PathBuf};

use incusreg_geodesic::{
    CoordinateMap, GeodesicError, LongitudeSides, PoleSource, Region, coordinate_map,
};

use crate::CliError;

#[derive(clap::Args)]
#[command(
    after_help = "Latitude μ = dα/(dα+dβ) runs from 0 at the north pole to 1 at the south pole; \
longitude ν = dl/(dl+dr) from 0 on the left side of the prime meridian (walking from the south pole \
to the north pole, seen from outside) round to 1 on its right side. With a region, the sides are the \
two arcs of the region's boundary between the points nearest the poles. Without poles, the two ends \
of the geodesic diameter are used (and printed)."
)]
pub struct Args {
    /// Mesh file (.obj, .ply, .stl, .vtk or .mesh).
    pub mesh: PathBuf,
    /// North pole α (0-based vertex index; μ = 0 there).
    #[arg(long, value_name = "V", allow_hyphen_values = true)]
    pub north: Option<String>,
    /// South pole β (0-based vertex index; μ = 1 there).
    #[arg(long, value_name = "V", allow_hyphen_values = true)]
    pub south: Option<String>,
    /// Restrict the map to these vertices: a text file of 0-based indices, one per line
    /// (blank lines and `#` comments allowed).
    #[arg(long, value_name = "FILE")]
    pub region: Option<PathBuf>,
    /// Restrict the map to a geodesic disk: centre vertex and radius in mm, e.g. `--disk 1200,2.5`.
    #[arg(long, value_name = "V,R_MM", allow_hyphen_values = true)]
    pub disk: Option<String>,
    /// Where to write the map as JSON (null where undefined, one entry per vertex).
    #[arg(
        short = 'o',
        long = "output",
        value_name = "JSON",
        default_value = "map.json"
    )]
    pub output: PathBuf,
    /// Also write the mesh as PLY with vertex colours R = μ, G = ν (grey where undefined).
    #[arg(long, value_name = "PLY")]
    pub ply: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<(), CliError> {
    // Both outputs before the work: a --ply into a missing folder failed after the JSON was
    // written, leaving half the answer.
    for path in std::iter::once(&args.output).chain(&args.ply) {
        super::common::check_output(path, super::common::OutputKind::Text)?;
    }
    let mesh = incusreg_mesh::read_mesh(&args.mesh).map_err(CliError::input)?;
    let n = mesh.vertices.len();
    let north = args
        .north
        .as_deref()
        .map(|s| parse_vertex("--north", s, n))
        .transpose()?;
    let south = args
        .south
        .as_deref()
        .map(|s| parse_vertex("--south", s, n))
        .transpose()?;
    let region = match (&args.region, &args.disk) {
        // Checked here rather than by clap so that the error stays on one line.
        (Some(_), Some(_)) => {
            return Err(CliError::input("give --region or --disk, not both"));
        }
        (Some(file), None) => Region::Vertices(read_region(file, n)?),
        (None, Some(disk)) => parse_disk(disk, n)?,
        (None, None) => Region::Whole,
    };
    let map = coordinate_map(&mesh, north, south, &region).map_err(|e| match e {
        GeodesicError::Path(_) => CliError::runtime(format!("{}: {e}", args.mesh.display())),
        e => CliError::input(format!("{}: {e}", args.mesh.display())),
    })?;
    write_json(&args.output, &map)?;
    if let Some(ply) = &args.ply {
        let mut colored = mesh.clone();
        colored.normals = None;
        colored.colors = Some(
            map.latitude
                .iter()
                .zip(&map.longitude)
                .map(|(mu, nu)| match (mu, nu) {
                    (Some(mu), Some(nu)) => [to_u8(*mu), to_u8(*nu), 0],
                    _ => [128, 128, 128],
                })
                .collect(),
        );
        incusreg_mesh::write_mesh(ply, &colored).map_err(|e| CliError::runtime(e.to_string()))?;
    }
    let how =
        |source: PoleSource, option: &str, other: &str| match source.default_description(other) {
            Some(d) => format!("default: {d}"),
            None => format!("given by {option}"),
        };
    println!(
        "north pole: vertex {} ({})",
        map.north,
        how(map.north_source, "--north", "south")
    );
    println!(
        "south pole: vertex {} ({})",
        map.south,
        how(map.south_source, "--south", "north")
    );
    match &map.sides {
        LongitudeSides::Meridian => println!(
            "longitude: sides of the prime meridian ({} points)",
            map.meridian.len()
        ),
        LongitudeSides::BoundaryArcs {
            north_end,
            south_end,
            left,
            right,
        } => println!(
            "longitude: region boundary arcs between vertices {south_end} and {north_end} ({} and {} vertices)",
            left.len(),
            right.len()
        ),
    }
    println!("defined on {} of {} vertices", map.num_defined, n);
    println!("wrote {}", args.output.display());
    if let Some(ply) = &args.ply {
        println!("wrote {}", ply.display());
    }
    Ok(())
}

fn to_u8(x: f64) -> u8 {
    (x.clamp(0.0, 1.0) * 255.0).round() as u8
}

fn parse_vertex(flag: &str, s: &str, n: usize) -> Result<u32, CliError> {
    let v: i64 = s
        .trim()
        .parse()
        .map_err(|_| CliError::input(format!("{flag}: '{s}' is not a vertex index")))?;
    if v < 0 || v as u64 >= n as u64 {
        return Err(CliError::input(format!(
            "{flag}: vertex {v} is out of range (the mesh has {n} vertices, 0-based)"
        )));
    }
    Ok(v as u32)
}

fn parse_disk(s: &str, n: usize) -> Result<Region, CliError> {
    let bad = || {
        CliError::input(format!(
            "--disk: '{s}' is not V,R_MM (a vertex index and a radius in mm)"
        ))
    };
    let (v, r) = s.split_once(',').ok_or_else(bad)?;
    let centre = parse_vertex("--disk", v, n)?;
    let radius: f64 = r.trim().parse().map_err(|_| bad())?;
    if !(radius.is_finite() && radius > 0.0) {
        return Err(CliError::input(format!(
            "--disk: the radius {r} must be a positive number of mm"
        )));
    }
    Ok(Region::Disk { centre, radius })
}

fn read_region(path: &Path, n: usize) -> Result<Vec<u32>, CliError> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        CliError::input(format!(
            "{}: cannot read the region file: {e}",
            path.display()
        ))
    })?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let s = line.split('#').next().unwrap_or("").trim();
        if s.is_empty() {
            continue;
        }
        let v: i64 = s.parse().map_err(|_| {
            CliError::input(format!(
                "{}:{}: '{s}' is not a vertex index",
                path.display(),
                i + 1
            ))
        })?;
        if v < 0 || v as u64 >= n as u64 {
            return Err(CliError::input(format!(
                "{}:{}: vertex {v} is out of range (the mesh has {n} vertices, 0-based)",
                path.display(),
                i + 1
            )));
        }
        out.push(v as u32);
    }
    if out.is_empty() {
        return Err(CliError::input(format!(
            "{}: the region file lists no vertices",
            path.display()
        )));
    }
    Ok(out)
}

fn write_json(path: &Path, map: &CoordinateMap) -> Result<(), CliError> {
    let sides = match &map.sides {
        LongitudeSides::Meridian => incusreg_io::json!({"kind": "meridian"}),
        LongitudeSides::BoundaryArcs {
            north_end,
            south_end,
            left,
            right,
        } => incusreg_io::json!({
            "kind": "boundary_arcs", "north_end": north_end, "south_end": south_end,
            "left": left, "right": right,
        }),
    };
    let j = incusreg_io::json!({
        "north": map.north,
        "south": map.south,
        "default_poles": map.default_poles,
        "latitude": map.latitude,
        "longitude": map.longitude,
        "meridian": map.meridian,
        "longitude_sides": sides,
    });
    let text = incusreg_io::to_string(&j).map_err(CliError::runtime)?;
    std::fs::write(path, text)
        .map_err(|e| CliError::runtime(format!("{}: cannot write: {e}", path.display())))
}
