//! `incusreg pose FRAME [FRAME...] --mesh PATIENT_OSSICLES ...`: the incus pose in microscope
//! frames, with quality figures, per-stage timings and optional AR overlays.

use std::path::{Path, PathBuf};
use std::time::Instant;

use image::RgbImage;
use incusreg_infer::score::DepthPrior;
use incusreg_infer::trust::Trust;
use incusreg_infer::{BBox, MASK_INSIDE_ABOVE, Mask, Sequence};
use incusreg_io::json;
use incusreg_pnp::Intrinsics;
use incusreg_render::ar::{ArScene, ArStyle, draw_decided};
use serde_json::Value;

use super::common::{
    FitArgs, ModeArgs, NetworkArgs, OutputKind, camera_record, check_output, frames_progress,
    infer_err, load_estimator, prepare_patient,
};
use super::overlay::{read_extras, save_overlay, verdict_of};
use crate::CliError;

#[derive(clap::Args)]
pub struct Args {
    /// Microscope frames (PNG, JPEG, TIFF, BMP); several = a video as an image sequence.
    #[arg(required = true, help_heading = "Input")]
    pub frames: Vec<PathBuf>,
    /// The patient's ossicles mesh (CT frame, mm: OBJ, PLY, STL, VTK, .mesh); one not in atlas
    /// correspondence (a segmentation's own topology) is fitted to the atlas first, unless --no-fit.
    #[arg(long, help_heading = "Input")]
    pub mesh: PathBuf,
    #[command(flatten)]
    pub fit: FitArgs,
    /// Camera intrinsics JSON (BOP camera.json or the shared cases' camera.json); default: the
    /// microscope's f = 50,000 px with the principal point at the frame's centre.
    #[arg(long, help_heading = "Input")]
    pub camera: Option<PathBuf>,
    /// A mask of the visible incus (grey PNG, > 127 = inside, frame size) instead of the locator;
    /// only pixels inside it are used.
    #[arg(long, conflicts_with = "bbox", help_heading = "Input")]
    pub mask: Option<PathBuf>,
    /// The incus bbox `x,y,w,h` in frame pixels instead of the locator.
    #[arg(long, allow_hyphen_values = true, help_heading = "Input")]
    pub bbox: Option<String>,
    /// In a sequence, run the locator on every frame instead of tracking the incus from the
    /// previous frame (the locator then runs only after a miss and every 10th frame).
    #[arg(long, help_heading = "Input")]
    pub no_track: bool,
    #[command(flatten)]
    pub network: NetworkArgs,
    #[command(flatten)]
    pub mode: ModeArgs,
    /// With --refine: the measured distance (mm) of the ossicles from the camera, MM[,SIGMA] —
    /// e.g. the microscope's focus distance — known to ±SIGMA (a fraction, default 0.1). On a
    /// nearly orthographic view the image alone fixes depth poorly.
    #[arg(long, value_name = "MM[,SIGMA]", help_heading = "Refinement")]
    pub depth: Option<String>,
    /// Write the JSON here instead of standard output.
    #[arg(short = 'o', long, help_heading = "Output")]
    pub output: Option<PathBuf>,
    /// Write the registered ossicles, the --anatomy meshes and the --trajectory over the frame
    /// (PNG). With several frames, `NAME_0000.png`, `NAME_0001.png`, ... beside it.
    #[arg(long, help_heading = "Output")]
    pub overlay: Option<PathBuf>,
    /// Further meshes in the same CT frame to draw in the overlay (facial nerve, chorda, ...).
    #[arg(long, num_args = 1.., help_heading = "Output")]
    pub anatomy: Vec<PathBuf>,
    /// The planned trajectory `x,y,z,x,y,z` (CT frame, mm) to draw in the overlay.
    #[arg(long, allow_hyphen_values = true, help_heading = "Output")]
    pub trajectory: Option<String>,
    /// Smooth the pose over the sequence (exponential smoothing on SE(3)); raw poses are kept as
    /// `raw_cam_R_m2c` / `raw_cam_t_m2c`.
    #[arg(long, help_heading = "Output")]
    pub smooth: bool,
    /// The smoothing factor: the fraction of each new pose taken (1 = none).
    #[arg(
        long,
        default_value_t = 0.5,
        allow_negative_numbers = true,
        requires = "smooth",
        help_heading = "Output"
    )]
    pub smooth_alpha: f64,
    /// Draw the overlay of an untrusted pose anyway, marked as untrusted (by default an untrusted
    /// pose draws no anatomy: only a banner with the reason and the incus box).
    #[arg(long, requires = "overlay", help_heading = "Output")]
    pub overlay_untrusted: bool,
    /// Exit 1 when a frame's pose is not trusted (an untrusted pose is otherwise an answer: exit 0).
    #[arg(long, help_heading = "Output")]
    pub require_trusted: bool,
}

fn read_frame(path: &Path) -> Result<RgbImage, String> {
    let img = incusreg_io::open(path).map_err(|e| e.to_string())?;
    if img.width() < 2 || img.height() < 2 {
        return Err(format!(
            "{}: the frame is {}×{} pixels, too small",
            path.display(),
            img.width(),
            img.height()
        ));
    }
    Ok(img.to_rgb8())
}

pub(crate) fn read_mask(path: &Path) -> Result<Mask, CliError> {
    let img = incusreg_io::open(path).map_err(CliError::input)?;
    let m = Mask::from_luma(&img.to_luma8());
    if m.count() == 0 {
        return Err(CliError::input(format!(
            "{}: the mask is empty (no pixel > {MASK_INSIDE_ABOVE})",
            path.display()
        )));
    }
    Ok(m)
}

/// The error of a `--mask` of another size than the frame, naming both files.
pub(crate) fn mask_mismatch(
    mask: Option<&Mask>,
    path: Option<&Path>,
    frame: &RgbImage,
    name: &str,
) -> Option<String> {
    let (m, p) = (mask?, path?);
    let (w, h) = frame.dimensions();
    ((m.width, m.height) != (w as usize, h as usize)).then(|| {
        format!(
            "{}: the mask is {}×{} but the frame {name} is {w}×{h}",
            p.display(),
            m.width,
            m.height
        )
    })
}

fn overlay_path(base: &Path, index: usize, count: usize) -> PathBuf {
    if count == 1 {
        return base.to_path_buf();
    }
    let stem = base
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("overlay");
    base.with_file_name(format!("{stem}_{index:04}.png"))
}

fn timings_json(decode: f64) -> Value {
    json!({"decode": decode, "locate": 0.0, "unet": 0.0, "correspond": 0.0, "pnp": 0.0, "total": 0.0})
}

pub fn run(args: Args) -> Result<(), CliError> {
    // Everything that can be checked before the first frame is, so a long sequence does not fail
    // late on a typo.
    let count = args.frames.len();
    if let Some(p) = &args.output {
        check_output(p, OutputKind::Text)?;
    }
    if let Some(p) = &args.overlay {
        // With several frames the files written are NAME_0000.png, ...: those are what is checked.
        check_output(&overlay_path(p, 0, count), OutputKind::Image)?;
    }
    for frame in &args.frames {
        incusreg_video::input::utf8_name(frame).map_err(CliError::input)?;
    }
    let ossicles = incusreg_mesh::read_mesh(&args.mesh).map_err(CliError::input)?;
    let (anatomy, trajectory) = read_extras(&args.anatomy, args.trajectory.as_deref())?;
    let bbox = args
        .bbox
        .as_deref()
        .map(|s| s.parse::<BBox>().map_err(infer_err))
        .transpose()?;
    let camera = args
        .camera
        .as_ref()
        .map(|p| Intrinsics::read_json(p).map_err(CliError::input))
        .transpose()?;
    if args.network.mask_is_silhouette && args.mask.is_none() {
        return Err(CliError::input(
            "--mask-is-silhouette needs --mask (the mask it declares the silhouette)",
        ));
    }
    let depth = args
        .depth
        .as_deref()
        .map(str::parse::<DepthPrior>)
        .transpose()
        .map_err(infer_err)?;
    let mask = args.mask.as_deref().map(read_mask).transpose()?;
    let mut sequence = Sequence::new(
        mask.as_ref(),
        bbox,
        !args.no_track,
        args.smooth.then_some(args.smooth_alpha),
    )
    .map_err(infer_err)?;
    let (mut estimator, coordmap) =
        load_estimator(&args.network, args.mode.options(&args.network)?)?;
    estimator.set_depth(depth).map_err(infer_err)?;
    let prepared = prepare_patient(&estimator, &ossicles, &args.mesh, &args.fit)?;
    let (patient, ossicles) = (prepared.patient, prepared.mesh);
    if sequence.uses_locator() {
        estimator.load_locator().map_err(infer_err)?;
    }
    let scene = ArScene {
        ossicles: &ossicles,
        anatomy: &anatomy,
        trajectory: trajectory.as_ref().map(|t| &t[..]),
    };

    let progress = (count > 1)
        .then(|| frames_progress(count, "eta {eta}"))
        .flatten();
    let mut entries = Vec::with_capacity(count);
    let mut single_failure: Option<CliError> = None;
    // Frames without a pose count too, an unreadable one included: a sequence whose frames all
    // failed must not pass for an answer.
    let mut untrusted: Vec<String> = Vec::new();
    let mut bad_frames = 0usize;
    let mut first_k: Option<Intrinsics> = None;
    let mut first_bad: Option<String> = None;
    for (index, path) in args.frames.iter().enumerate() {
        let name = path.display().to_string();
        let t = Instant::now();
        let decoded = read_frame(path);
        let decode_ms = t.elapsed().as_secs_f64() * 1e3;
        // A frame that is bad input is an entry with its reason in a sequence, the error of a
        // single frame; a failure at run time stops the run.
        let outcome = match decoded {
            Err(msg) => {
                sequence.skip();
                Err(msg)
            }
            Ok(frame) => match mask_mismatch(mask.as_ref(), args.mask.as_deref(), &frame, &name) {
                // The library would name only the frame; the mask is the other half of the problem.
                Some(msg) => {
                    sequence.skip();
                    Err(msg)
                }
                None => {
                    let k = camera
                        .unwrap_or_else(|| Intrinsics::microscope(frame.width(), frame.height()));
                    first_k.get_or_insert(k);
                    match sequence.estimate(&mut estimator, &frame, &patient, &k) {
                        Ok(f) => Ok((frame, k, f)),
                        Err(e) if e.is_input() => Err(format!("{name}: {e}")),
                        Err(e) => return Err(CliError::runtime(e)),
                    }
                }
            },
        };
        let entry = match outcome {
            Err(msg) if count == 1 => return Err(CliError::input(msg)),
            Err(msg) => {
                // Decided as a frame the pipeline found no pose in is: untrusted, `no pose: REASON`.
                let trust =
                    Trust::not_found(msg.strip_prefix(&format!("{name}: ")).unwrap_or(&msg));
                untrusted.push(format!(
                    "{name}: pose not trusted: {}",
                    trust.first_reason().unwrap_or("no pose")
                ));
                bad_frames += 1;
                let entry = json!({"frame": name, "found": false, "reason": msg,
                    "trusted": false, "trust": trust.to_json(), "timings_ms": timings_json(decode_ms)});
                first_bad.get_or_insert(msg);
                entry
            }
            Ok((mut frame, k, f)) => {
                let mut e = f.to_json();
                e["frame"] = json!(name);
                e["timings_ms"]["decode"] = json!(decode_ms);
                if let (Err(nf), 1) = (&f.estimate.outcome, count) {
                    // A valid frame where the incus is not seen is a result, not bad input.
                    single_failure = Some(CliError::runtime(format!(
                        "{name}: incus not found: {}",
                        nf.reason
                    )));
                }
                let trust = &f.estimate.trust;
                if !trust.trusted {
                    untrusted.push(format!(
                        "{name}: pose not trusted: {}",
                        trust.first_reason().unwrap_or("no reason")
                    ));
                }
                if let Some(out) = &args.overlay {
                    draw_decided(
                        &mut frame,
                        &scene,
                        &ArStyle::REGISTRATION,
                        f.pose().as_ref(),
                        &k,
                        &verdict_of(&f.estimate),
                        args.overlay_untrusted,
                    )
                    .map_err(CliError::runtime)?;
                    save_overlay(&frame, &overlay_path(out, index, count))?;
                }
                e
            }
        };
        entries.push(entry);
        if let Some(bar) = &progress {
            bar.inc(1);
        }
    }
    if let Some(bar) = progress {
        bar.finish_and_clear();
    }
    // No frame could be read or used: bad input, as a single such frame is, and no document of
    // empty entries.
    if let (Some(first), true) = (first_bad, bad_frames == count) {
        return Err(CliError::input(format!(
            "{first}; all {count} frames are bad input"
        )));
    }
    let meta = estimator.coordmap_meta();
    let doc = json!({
        "frames": entries,
        "model": {
            "coordmap": coordmap.origin(),
            "coordmap_id": meta.coordmap_id,
            "training_cases": meta.training_cases,
            "version": meta.version,
            "locator": estimator.locator_origin(),
        },
        "pipeline": estimator.settings_json(false),
        "camera": camera_record(
            camera.as_ref().zip(args.camera.as_deref()),
            first_k.as_ref()
        ),
    });
    let text = incusreg_io::to_string_pretty(&doc).map_err(CliError::runtime)?;
    match &args.output {
        Some(p) => std::fs::write(p, text + "\n")
            .map_err(|e| CliError::runtime(format!("{}: cannot write ({e})", p.display())))?,
        None => println!("{text}"),
    }
    match single_failure {
        Some(e) => Err(e),
        None if args.require_trusted && !untrusted.is_empty() => Err(CliError::runtime(format!(
            "--require-trusted: {} of {count} frames not trusted ({})",
            untrusted.len(),
            untrusted[0]
        ))),
        None => {
            // An untrusted pose is an answer (exit 0), but not one to read as right: stderr says
            // so beside the JSON's `trusted: false`.
            match untrusted.as_slice() {
                [] => {}
                [one] if count == 1 => eprintln!("incusreg pose: {one}"),
                [first, ..] => eprintln!(
                    "incusreg pose: {} of {count} frames not trusted (first: {first})",
                    untrusted.len()
                ),
            }
            Ok(())
        }
    }
}
