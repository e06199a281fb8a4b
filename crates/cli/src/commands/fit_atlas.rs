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
    #[arg(long, allow_negative_numbers = true, default_value_t = 1.0)]
    pub scale: f64,
    /// Write the fit's report (surface distances, per-triangle stretch, folds, verdict) as JSON;
    /// written for a fit refused by its checks too (not for a segmentation refused before any
    /// fit: open, non-manifold, of the wrong scale or volume, which the error names).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Write a PLY of the fitted mesh coloured by its distance to the segmentation (green on it,
    /// red from 0.3 mm).
    #[arg(long)]
    pub overlay_ply: Option<PathBuf>,
    /// Write the mesh even when the fit fails its own checks (folded triangles, mean surface
    /// distance over 0.3 mm), with a warning, and exit 0. The report says why it failed.
    #[arg(long)]
    pub keep_failed_fit: bool,
}

pub fn run(args: Args) -> Result<(), CliError> {
    // Output formats are checked before the fit, which takes seconds.
    incusreg_mesh::MeshFormat::from_path(&args.output).map_err(CliError::input)?;
    if let Some(p) = &args.overlay_ply
        && p.extension().and_then(|e| e.to_str()) != Some("ply")
    {
        return Err(CliError::input(format!(
            "{}: --overlay-ply writes a .ply file (it carries vertex colours)",
            p.display()
        )));
    }
    let patient = incusreg_mesh::read_mesh(&args.patient_mesh).map_err(CliError::input)?;
    let template = match &args.template {
        Some(p) => {
            let m = incusreg_mesh::read_mesh(p).map_err(CliError::input)?;
            Template::from_atlas_mesh(m, p.display().to_string()).map_err(CliError::input)?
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
    let (fit, refusal) = match result {
        Ok(fit) => (fit, None),
        Err(FitError::Rejected { message, fit }) => (*fit, Some(message)),
        Err(e) if e.is_input() => return Err(CliError::input(format!("{name}: {e}"))),
        Err(e) => return Err(CliError::runtime(format!("{name}: {e}"))),
    };
    for line in fit.report.summary().lines() {
        eprintln!("fit-atlas: {line}");
    }
    if let Some(path) = &args.report {
        write_json(path, &fit.report)?;
    }
    if let Some(message) = &refusal {
        if !args.keep_failed_fit {
            return Err(CliError::runtime(format!(
                "{name}: {message}; nothing written to {} (--keep-failed-fit writes it anyway)",
                args.output.display()
            )));
        }
        eprintln!(
            "fit-atlas: warning: {message}; writing it anyway (--keep-failed-fit): do not use it \
             for a pose"
        );
    }
    write_mesh(&args.output, &fit.mesh)?;
    if let Some(path) = &args.overlay_ply {
        write_mesh(path, &fit.overlay(&patient, args.scale))?;
    }
    eprintln!("fit-atlas: wrote {}", args.output.display());
    Ok(())
}

fn write_json(path: &std::path::Path, report: &incusreg_fit::FitReport) -> Result<(), CliError> {
    let text = serde_json::to_vec_pretty(report).map_err(CliError::runtime)?;
    std::fs::write(path, text).map_err(|e| CliError::runtime(format!("{}: {e}", path.display())))
}
