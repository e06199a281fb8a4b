//! Write a test sequence with exact truth:
//!
//! ```sh
//! cargo run --release -p incusreg-sequences --example make_sequence -- \
//!     review ../shared/data/ossicles/cases/5997 --out /work/runs/video/review_5997 [--format both]
//! cargo run --release -p incusreg-sequences --example make_sequence -- \
//!     render phantom --out /work/runs/video/phantom
//! cargo run --release -p incusreg-sequences --example make_sequence -- \
//!     render ../shared/data/ossicles/cases/6088 --out /work/runs/video/render_6088
//! ```
//!
//! Exit codes as the CLI's: 2 for bad input, 1 for a failure writing.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use incusreg_sequences::{
    Format, Header, RenderedOptions, ReviewOptions, Scene, SequenceError, rendered_sequence,
    review_sequence, write_sequence,
};
use incusreg_video::EncodeOptions;

#[derive(Parser)]
#[command(
    about = "Write a test video sequence with exact truth (PNG folder and/or H.264 MP4 + truth.json)"
)]
struct Args {
    #[command(subcommand)]
    kind: Kind,
    /// Output folder (created).
    #[arg(long, global = true, default_value = "sequence")]
    out: PathBuf,
    #[arg(long, global = true, value_enum, default_value = "png")]
    format: FormatArg,
    #[arg(long, global = true, default_value_t = 300)]
    frames: usize,
    #[arg(long, global = true, default_value_t = 30)]
    fps: u32,
    #[arg(long, global = true, default_value_t = 0)]
    seed: u64,
    /// Write frames at 1/N of the source size (K scaled to match).
    #[arg(long, global = true, default_value_t = 1)]
    downscale: u32,
    /// H.264 quantiser (0–51, lower is better) for the MP4.
    #[arg(long, global = true, default_value_t = 20)]
    qp: u8,
}

#[derive(Subcommand)]
enum Kind {
    /// Exact re-views of a case's real frame: camera roll and pan, exposure, defocus, noise,
    /// an instrument pass and one cut.
    Review {
        /// A case folder (frame.png, ossicles.obj, gt_cam_T_obj.txt, hand_mask.png).
        case: PathBuf,
        #[arg(long, default_value_t = 15.0)]
        max_roll_deg: f64,
        #[arg(long, default_value_t = 0.12)]
        pan_fraction: f64,
        /// Frames of the instrument's sweep (0: none).
        #[arg(long, default_value_t = 15)]
        instrument_frames: usize,
        /// The cut's jump in degrees (0: no cut).
        #[arg(long, default_value_t = 60.0)]
        cut_deg: f64,
    },
    /// Rendered meshes under object motion, an instrument pass over the incus and one cut:
    /// `phantom` or a case folder.
    Render {
        source: String,
        #[arg(long, default_value_t = 20.0)]
        max_tilt_deg: f64,
        #[arg(long, default_value_t = 10.0)]
        max_roll_deg: f64,
        #[arg(long, default_value_t = 0.1)]
        depth_fraction: f64,
        #[arg(long, default_value_t = 30)]
        still_frames: usize,
        /// Frames of the instrument's pass (0: none).
        #[arg(long, default_value_t = 15)]
        instrument_frames: usize,
        /// The cut's jump in degrees (0: no cut).
        #[arg(long, default_value_t = 60.0)]
        cut_deg: f64,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum FormatArg {
    Png,
    Mp4,
    Both,
}

fn progress(total: usize) -> impl FnMut(usize) {
    move |n| {
        if n % 10 == 0 || n == total {
            eprint!("\r{n}/{total} frames");
            let _ = std::io::stderr().flush();
            if n == total {
                eprintln!();
            }
        }
    }
}

fn run(a: Args) -> Result<(), SequenceError> {
    let format = match a.format {
        FormatArg::Png => Format::Png,
        FormatArg::Mp4 => Format::Mp4,
        FormatArg::Both => Format::Both,
    };
    let encode = EncodeOptions {
        fps: a.fps,
        qp: a.qp,
        ..EncodeOptions::default()
    };
    let truth = match a.kind {
        Kind::Review {
            case,
            max_roll_deg,
            pan_fraction,
            instrument_frames,
            cut_deg,
        } => {
            let case = incusreg_eval::Case::load(&case)?;
            let seq = review_sequence(
                &case,
                ReviewOptions {
                    frames: a.frames,
                    fps: a.fps,
                    seed: a.seed,
                    max_roll_deg,
                    pan_fraction,
                    instrument_frames,
                    cut_deg: (cut_deg != 0.0).then_some(cut_deg),
                    downscale: a.downscale,
                },
            )?;
            let header = Header {
                kind: "review".into(),
                source: case.dir.display().to_string(),
                object: "ossicles (ossicles.obj)".into(),
                seed: a.seed,
                fps: a.fps,
                camera: *seq.camera(),
                note: format!(
                    "exact re-views of {} (camera rotation only: frame warped by K R K^-1); mask: {}",
                    case.frame_path.display(),
                    seq.mask_source
                ),
            };
            write_sequence(
                seq.map(Ok),
                header,
                &a.out,
                format,
                encode,
                progress(a.frames),
            )?
        }
        Kind::Render {
            source,
            max_tilt_deg,
            max_roll_deg,
            depth_fraction,
            still_frames,
            instrument_frames,
            cut_deg,
        } => {
            let scene = if source == "phantom" {
                Scene::phantom()
            } else {
                Scene::case(std::path::Path::new(&source))?
            };
            let object = scene.parts[0].name.clone();
            let meshes: Vec<String> = scene.parts.iter().map(|p| p.name.clone()).collect();
            let seq = rendered_sequence(
                scene,
                RenderedOptions {
                    frames: a.frames,
                    fps: a.fps,
                    seed: a.seed,
                    max_tilt_deg,
                    max_roll_deg,
                    depth_fraction,
                    still_frames,
                    instrument_frames,
                    cut_deg: (cut_deg != 0.0).then_some(cut_deg),
                    downscale: a.downscale,
                    ..RenderedOptions::default()
                },
            )?;
            let header = Header {
                kind: "render".into(),
                source: seq.scene().source.clone(),
                object,
                seed: a.seed,
                fps: a.fps,
                camera: *seq.camera(),
                note: format!("rendered by incusreg_render: {}", meshes.join(", ")),
            };
            write_sequence(seq, header, &a.out, format, encode, progress(a.frames))?
        }
    };
    eprintln!(
        "wrote {} frames ({}×{}) and {} to {}",
        truth.frames.len(),
        truth.width,
        truth.height,
        incusreg_sequences::output::TRUTH_FILE,
        a.out.display()
    );
    Ok(())
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("make_sequence: error: {e}");
            ExitCode::from(if e.is_bad_input() { 2 } else { 1 })
        }
    }
}
