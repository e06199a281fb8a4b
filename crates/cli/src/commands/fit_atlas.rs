//! `incusreg fit-atlas PATIENT_MESH -o OUT.obj`: the atlas-topology template fitted to a
//! patient's own segmentation (any topology, CT frame, ear), written in the atlas's vertex order
//! and triangles in the patient's frame. The fit is the incusreg-fit crate's; this converts the
//! arguments and writes the outputs.

use std::path::PathBuf;

use incusreg_fit::{FitError, FitOptions, Side, Template, fit_atlas};

use super::common::write_mesh;
use crate::CliError;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SideArg {
    /// The same side as the template (the built-in one is a right ear).
    Right,
    /// The mirror image of the template's side.
    Left,
    /// Try both, keep the better fit.
    Auto,
}

#[derive(clap::Args)]
pub struct Args {
    /// The patient's ossicles segmentation (.stl, .vtk, .obj, .ply or .mesh), any topology.
    pub patient_mesh: PathBuf,
    /// Output mesh in the atlas's vertex order and triangles (.obj, .ply, .stl or .vtk).
    #[arg(short, long)]
    pub output: PathBuf,
    /// An atlas-topology template instead of the built-in one.
    #[arg(long)]
    pub template: Option<PathBuf>,
    /// Which ear, relative to the template.
    #[arg(long, value_enum, default_value_t = SideArg::Auto)]
    pub side: SideArg,
    /// Multiply the patient's coordinates by S to reach millimetres (1000 for metres).
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
    /// Write the fit's report (surface distances, per-triangle stretch, folds, verdict) as JSON;
    /// written for a refused fit too.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Write a PLY of the fitted mesh coloured by its distance to the segmentation.
    #[arg(long)]
    pub overlay_ply: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<(), CliError> {
    let patient = incusreg_mesh::read_mesh(&args.patient_mesh).map_err(CliError::input)?;
    let template = match &args.template {
        Some(p) => {
            let m = incusreg_mesh::read_mesh(p).map_err(CliError::input)?;
            Template::from_mesh(m, p.display().to_string()).map_err(CliError::input)?
        }
        None => Template::builtin(),
    };
    let options = FitOptions {
        side: match args.side {
            SideArg::Right => Side::Right,
            SideArg::Left => Side::Left,
            SideArg::Auto => Side::Auto,
        },
        scale: args.scale,
        ..FitOptions::default()
    };
    let name = args.patient_mesh.display().to_string();
    let result = fit_atlas(&patient, &template, &options, &mut |m| {
        eprintln!("fit-atlas: {m}")
    });
    let fit = match result {
        Ok(fit) => fit,
        Err(FitError::Rejected { message, fit }) => {
            if let Some(path) = &args.report {
                write_json(path, &fit.report)?;
            }
            return Err(CliError::runtime(format!("{name}: {message}")));
        }
        Err(e) if e.is_input() => return Err(CliError::input(format!("{name}: {e}"))),
        Err(e) => return Err(CliError::runtime(format!("{name}: {e}"))),
    };
    write_mesh(&args.output, &fit.mesh)?;
    if let Some(path) = &args.report {
        write_json(path, &fit.report)?;
    }
    if let Some(path) = &args.overlay_ply {
        let mut coloured = fit.mesh.clone();
        coloured.colors = Some(incusreg_fit::report::distance_colours(
            &fit.mesh,
            &patient_surface_for_colours(&patient, args.scale),
        ));
        write_mesh(path, &coloured)?;
    }
    let r = &fit.report;
    let d = &r.surface_distance_mm;
    eprintln!(
        "fit-atlas: {} side, surface distance fit→segmentation {:.3} mm mean ({:.3} p95), \
         segmentation→fit {:.3} mm mean, {} folds, {:.1} s; wrote {}",
        r.alignment.side.name(),
        d.fit_to_patient.mean,
        d.fit_to_patient.p95,
        d.patient_to_fit.mean,
        r.folds,
        r.timings_ms.total / 1e3,
        args.output.display()
    );
    Ok(())
}

fn patient_surface_for_colours(
    patient: &incusreg_mesh::Mesh,
    scale: f64,
) -> incusreg_fit::surface::Surface {
    let v = patient
        .vertices
        .iter()
        .map(|p| p.map(|x| x * scale))
        .collect();
    incusreg_fit::surface::Surface::from_parts(v, patient.triangles.clone())
}

fn write_json(path: &std::path::Path, report: &incusreg_fit::FitReport) -> Result<(), CliError> {
    let text = serde_json::to_vec_pretty(report).map_err(CliError::runtime)?;
    std::fs::write(path, text).map_err(|e| CliError::runtime(format!("{}: {e}", path.display())))
}
