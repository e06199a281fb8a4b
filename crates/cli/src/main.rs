//! `incusreg`: register a surgical-microscope frame to the patient's CT via the incus pose.
//!
//! This binary only parses arguments, calls the library crates and prints results; each
//! subcommand lives in its own module under `commands/`.

mod commands;
mod error;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub use error::CliError;

#[derive(Parser)]
#[command(
    name = "incusreg",
    version,
    about = "Monocular microscope-to-CT registration by 6D pose estimation of the incus",
    long_about = "Monocular microscope-to-CT registration by 6D pose estimation of the incus.\n\n\
Conventions: OpenCV camera axes (x right, y down, z forward), millimetres, poses as \
X_cam = R X_obj + t (4×4 text matrices or BOP JSON with cam_R_m2c row-major and cam_t_m2c).\n\n\
Exit codes: 0 success, 1 failure at run time, 2 bad input."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print statistics and topology of a mesh (OBJ, PLY, STL, VTK or .mesh).
    MeshInfo(commands::mesh_info::Args),
    /// Convert a mesh between formats (to OBJ, PLY, STL or VTK).
    Convert(commands::convert::Args),
    /// Write the built-in ossicles phantom mesh (OBJ or PLY), an example to try the tool on.
    Phantom(commands::phantom::Args),
    /// Estimate the incus pose (and AR overlay) in microscope frames.
    Pose(commands::pose::Args),
    /// Compute the geodesic (μ, ν) coordinate map of a mesh (JSON, optional coloured PLY).
    MapMesh(commands::map_mesh::Args),
    /// Render meshes at a pose: an AR overlay over a frame, or (--map) coordinate-map images.
    Render(commands::render::Args),
    /// Evaluate on cases with ground truth: pose, coordinate-map and target errors, box plot.
    Eval(commands::eval::Args),
    /// Run the whole pipeline on the built-in phantom example (no outside data needed).
    Demo(commands::demo::Args),
    /// Make or correct ground-truth cases (pose + visible-incus mask) in the browser.
    Annotate(commands::annotate::Args),
    /// Fit the atlas to a patient's own ossicles segmentation (any topology, CT frame or ear).
    FitAtlas(commands::fit_atlas::Args),
    /// Follow the incus through a video or image sequence: acquire once, then track frame to frame.
    Track(commands::track::Args),
    // [subcommands: add new variants above this line]
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return argument_error(e),
    };
    let result = match cli.command {
        Command::MeshInfo(args) => commands::mesh_info::run(args),
        Command::Convert(args) => commands::convert::run(args),
        Command::Phantom(args) => commands::phantom::run(args),
        Command::Pose(args) => commands::pose::run(args),
        Command::MapMesh(args) => commands::map_mesh::run(args),
        Command::Render(args) => commands::render::run(args),
        Command::Eval(args) => commands::eval::run(args),
        Command::Demo(args) => commands::demo::run(args),
        Command::Annotate(args) => commands::annotate::run(args),
        Command::FitAtlas(args) => commands::fit_atlas::run(args),
        Command::Track(args) => commands::track::run(args),
        // [dispatch: add new arms above this line]
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("incusreg: error: {}", e.message);
            ExitCode::from(e.code)
        }
    }
}

/// Help and version go out as clap writes them; an argument error becomes one line (exit 2), like
/// every other bad input.
fn argument_error(e: clap::Error) -> ExitCode {
    use clap::error::ErrorKind;
    if matches!(
        e.kind(),
        ErrorKind::DisplayHelp
            | ErrorKind::DisplayVersion
            | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
    ) {
        e.exit();
    }
    // clap's first paragraph is the problem (a list of missing arguments included); the rest is
    // usage and tips.
    let text = e.render().to_string();
    let problem: Vec<&str> = text
        .lines()
        .skip_while(|l| l.trim().is_empty())
        .take_while(|l| !l.trim().is_empty())
        .map(str::trim)
        .collect();
    let line = problem.join(" ");
    let line = line.trim_start_matches("error: ");
    // clap quotes the value it could not parse whole; a 300-digit number is named by its start.
    let line: Vec<String> = line
        .split(' ')
        .map(
            |word| match word.char_indices().nth(incusreg_infer::QUOTED_MAX_CHARS) {
                Some((cut, _)) => format!("{}…", &word[..cut]),
                None => word.to_string(),
            },
        )
        .collect();
    let line = line.join(" ");
    eprintln!("incusreg: error: {line} (see --help)");
    ExitCode::from(2)
}
