//! `incusreg pose FRAME [FRAME...] --mesh PATIENT_OSSICLES ...`: the incus pose in microscope
//! frames, with quality figures, per-stage timings and optional AR overlays.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use image::RgbImage;
use incusreg_infer::score::DepthPrior;
use incusreg_infer::{BBox, Hint, Mask, Patient, PoseSmoother};
use incusreg_pnp::Intrinsics;
use incusreg_render::ar::{ArScene, ArStyle, draw_ar};
use serde_json::{Value, json};

use super::common::{NetworkArgs, RefineArg, infer_err, load_estimator, parse_numbers};
use crate::CliError;

#[derive(clap::Args)]
pub struct Args {
    /// Microscope frames (PNG, JPEG, TIFF, BMP); several = a video as an image sequence.
    #[arg(required = true)]
    pub frames: Vec<PathBuf>,
    /// The patient's ossicles mesh (CT frame, mm), in correspondence with the atlas (same vertices
    /// and triangles).
    #[arg(long)]
    pub mesh: PathBuf,
    /// Camera intrinsics JSON (BOP camera.json or the shared cases' camera.json); default: the
    /// microscope's f = 50,000 px with the principal point at the frame's centre.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// A mask of the visible incus (grey PNG, > 127 = inside, frame size) instead of the locator;
    /// only pixels inside it are used.
    #[arg(long, conflicts_with = "bbox")]
    pub mask: Option<PathBuf>,
    /// The incus bbox `x,y,w,h` in frame pixels instead of the locator.
    #[arg(long, allow_hyphen_values = true)]
    pub bbox: Option<String>,
    #[command(flatten)]
    pub network: NetworkArgs,
    /// Write the registered ossicles, the --anatomy meshes and the --trajectory over the frame
    /// (PNG). With several frames, `NAME_0000.png`, `NAME_0001.png`, ... beside it.
    #[arg(long)]
    pub overlay: Option<PathBuf>,
    /// Further meshes in the same CT frame to draw in the overlay (facial nerve, chorda, ...).
    #[arg(long, num_args = 1..)]
    pub anatomy: Vec<PathBuf>,
    /// The planned trajectory `x,y,z,x,y,z` (CT frame, mm) to draw in the overlay.
    #[arg(long, allow_hyphen_values = true)]
    pub trajectory: Option<String>,
    /// Smooth the pose over the sequence (exponential smoothing on SE(3)); raw poses are kept as
    /// `raw_cam_R_m2c` / `raw_cam_t_m2c`.
    #[arg(long)]
    pub smooth: bool,
    /// The smoothing factor: the fraction of each new pose taken (1 = none).
    #[arg(long, default_value_t = 0.5, requires = "smooth")]
    pub smooth_alpha: f64,
    /// In a sequence, run the locator on every frame instead of tracking the incus from the
    /// previous frame (the locator then runs only after a miss and every 10th frame).
    #[arg(long)]
    pub no_track: bool,
    /// With --refine: the measured distance (mm) of the ossicles from the camera, MM[,SIGMA] —
    /// e.g. the microscope's focus distance — known to ±SIGMA (a fraction, default 0.1). On a
    /// nearly orthographic view the image alone fixes depth poorly.
    #[arg(long, value_name = "MM[,SIGMA]")]
    pub depth: Option<String>,
    /// Write the JSON here instead of standard output.
    #[arg(short = 'o', long)]
    pub output: Option<PathBuf>,
}

fn parse_depth(s: &str) -> Result<DepthPrior, CliError> {
    let bad = |why: &str| CliError::input(format!("--depth {s:?}: {why}"));
    let v =
        parse_numbers(s).ok_or_else(|| bad("expected MM or MM,SIGMA (e.g. 450 or 450,0.05)"))?;
    let (mm, sigma) = match v[..] {
        [mm] => (mm, 0.1),
        [mm, sigma] => (mm, sigma),
        _ => return Err(bad("expected MM or MM,SIGMA (e.g. 450 or 450,0.05)")),
    };
    DepthPrior::new(mm, sigma, 1.0).map_err(|e| bad(&e.to_string()))
}

/// Frames tracked from the previous one before the locator runs again regardless.
const TRACK_REFRESH: usize = 9;

fn read_frame(path: &Path) -> Result<RgbImage, String> {
    let img = image::ImageReader::open(path)
        .map_err(|e| format!("{}: {e}", path.display()))?
        .with_guessed_format()
        .map_err(|e| format!("{}: {e}", path.display()))?
        .decode()
        .map_err(|e| format!("{}: not a readable image ({e})", path.display()))?;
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

fn parse_trajectory(s: &str) -> Result<[[f64; 3]; 2], CliError> {
    let v = parse_numbers(s).ok_or_else(|| {
        CliError::input(format!(
            "--trajectory {s:?}: expected six numbers x,y,z,x,y,z"
        ))
    })?;
    if v.len() != 6 || !v.iter().all(|x| x.is_finite()) {
        return Err(CliError::input(format!(
            "--trajectory {s:?}: expected six finite numbers x,y,z,x,y,z"
        )));
    }
    Ok([[v[0], v[1], v[2]], [v[3], v[4], v[5]]])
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

/// Why a frame gave no estimate: its own bad input (a "not found" entry in a sequence) or a
/// failure at run time (which stops the run).
enum FrameFailure {
    Input(String),
    Runtime(String),
}

pub fn run(args: Args) -> Result<(), CliError> {
    // Everything that can be checked before the first frame is, so a long sequence does not fail
    // late on a typo.
    let ossicles = incusreg_mesh::read_mesh(&args.mesh).map_err(CliError::input)?;
    let anatomy = args
        .anatomy
        .iter()
        .map(|p| incusreg_mesh::read_mesh(p).map_err(CliError::input))
        .collect::<Result<Vec<_>, _>>()?;
    let trajectory = args
        .trajectory
        .as_deref()
        .map(parse_trajectory)
        .transpose()?;
    let bbox = args
        .bbox
        .as_deref()
        .map(BBox::parse)
        .transpose()
        .map_err(CliError::input)?;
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
    let depth = args.depth.as_deref().map(parse_depth).transpose()?;
    if depth.is_some() && args.network.refine == RefineArg::Off {
        return Err(CliError::input(
            "--depth needs --refine (the depth is a term of the refinement's score)",
        ));
    }
    if !(args.smooth_alpha > 0.0 && args.smooth_alpha <= 1.0) {
        return Err(CliError::input(format!(
            "--smooth-alpha {} must lie in (0, 1]",
            args.smooth_alpha
        )));
    }
    let mask = match &args.mask {
        Some(p) => {
            let img = image::open(p).map_err(|e| {
                CliError::input(format!("{}: not a readable mask image ({e})", p.display()))
            })?;
            let m = Mask::from_luma(&img.to_luma8());
            if m.count() == 0 {
                return Err(CliError::input(format!(
                    "{}: the mask is empty (no pixel > 127)",
                    p.display()
                )));
            }
            Some(m)
        }
        None => None,
    };
    let (mut estimator, coordmap) = load_estimator(&args.network)?;
    if let Some(r) = estimator.refine_options_mut() {
        r.score.depth = depth;
    }
    let patient: Patient = estimator
        .prepare(&ossicles, &args.mesh.display().to_string())
        .map_err(infer_err)?;
    let hint_kind = if mask.is_some() {
        "mask"
    } else if bbox.is_some() {
        "bbox"
    } else {
        estimator.load_locator().map_err(infer_err)?;
        "locator"
    };
    let scene = ArScene {
        ossicles: &ossicles,
        anatomy: &anatomy,
        trajectory: trajectory.as_ref().map(|t| &t[..]),
    };

    // One mask for the whole sequence: its bbox once.
    let mask_bbox = mask.as_ref().and_then(|m| {
        m.bbox_in_frame(m.width as u32, m.height as u32)
            .map(|(b, _)| b)
    });
    let count = args.frames.len();
    let progress = (count > 1 && std::io::stderr().is_terminal()).then(|| {
        let bar = indicatif::ProgressBar::new(count as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} frames, {per_sec}, eta {eta}",
            )
            .expect("a valid template"),
        );
        bar
    });
    let mut smoother = args.smooth.then(|| PoseSmoother::new(args.smooth_alpha));
    let mut entries = Vec::with_capacity(count);
    let mut single_failure: Option<CliError> = None;
    // Video tracking: the previous frame's visible-incus box places the next crop, and the locator
    // runs again only after a miss or every TRACK_REFRESH frames.
    let tracking = hint_kind == "locator" && count > 1 && !args.no_track;
    let mut track: Option<BBox> = None;
    let mut tracked_frames = 0usize;
    for (index, path) in args.frames.iter().enumerate() {
        let t = Instant::now();
        let decoded = read_frame(path);
        let decode_ms = t.elapsed().as_secs_f64() * 1e3;
        let name = path.display().to_string();
        let tracked = match track {
            Some(b) if tracking && tracked_frames < TRACK_REFRESH => {
                tracked_frames += 1;
                Some(b)
            }
            _ => {
                tracked_frames = 0;
                None
            }
        };
        let outcome = decoded.map_err(FrameFailure::Input).and_then(|frame| {
            let k = camera.unwrap_or_else(|| Intrinsics::microscope(frame.width(), frame.height()));
            let hint = match (&mask, bbox) {
                (Some(m), _) => match mask_bbox {
                    Some(b) => Hint::MaskWithBBox(m, b),
                    None => Hint::Mask(m),
                },
                (None, Some(b)) => Hint::BBox(b),
                (None, None) => tracked.map_or(Hint::Locate, Hint::BBox),
            };
            match estimator.estimate(&frame, &patient, &k, hint) {
                Ok(est) => Ok((frame, k, est)),
                Err(e) if e.is_input() => Err(FrameFailure::Input(format!("{name}: {e}"))),
                Err(e) => Err(FrameFailure::Runtime(e.to_string())),
            }
        });
        let entry = match outcome {
            Err(FrameFailure::Runtime(msg)) => return Err(CliError::runtime(msg)),
            Err(FrameFailure::Input(msg)) => {
                track = None;
                if count == 1 {
                    return Err(CliError::input(msg));
                }
                json!({"frame": name, "found": false, "reason": msg, "timings_ms": timings_json(decode_ms)})
            }
            Ok((mut frame, k, est)) => {
                let mut e = est.to_json();
                e["frame"] = json!(name);
                e["bbox_from"] = json!(if tracked.is_some() {
                    "track"
                } else {
                    hint_kind
                });
                track = est.outcome.is_ok().then_some(est.visible_bbox).flatten();
                e["timings_ms"]["decode"] = json!(decode_ms);
                match &est.outcome {
                    Err(nf) => {
                        if count == 1 {
                            single_failure = Some(CliError::input(format!(
                                "{name}: incus not found: {}",
                                nf.reason
                            )));
                        }
                        if let Some(out) = &args.overlay {
                            // The frame as it is: nothing registered to draw.
                            save_overlay(&frame, &overlay_path(out, index, count))?;
                        }
                    }
                    Ok(r) => {
                        let pose = match smoother.as_mut() {
                            Some(s) => {
                                let smoothed = s.update(&r.pose);
                                for (pose, prefix) in [(&r.pose, "raw_"), (&smoothed, "")] {
                                    if let Value::Object(fields) = pose.to_bop_json() {
                                        for (key, v) in fields {
                                            e[format!("{prefix}{key}")] = v;
                                        }
                                    }
                                }
                                smoothed
                            }
                            None => r.pose,
                        };
                        if let Some(out) = &args.overlay {
                            draw_ar(&mut frame, &scene, &ArStyle::REGISTRATION, &pose, &k)
                                .map_err(CliError::runtime)?;
                            save_overlay(&frame, &overlay_path(out, index, count))?;
                        }
                    }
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
        "pipeline": super::common::pipeline_json(&estimator, false),
    });
    let text = serde_json::to_string_pretty(&doc).expect("JSON values serialise");
    match &args.output {
        Some(p) => std::fs::write(p, text + "\n")
            .map_err(|e| CliError::runtime(format!("{}: cannot write ({e})", p.display())))?,
        None => println!("{text}"),
    }
    match single_failure {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

pub(crate) fn save_overlay(frame: &RgbImage, path: &Path) -> Result<(), CliError> {
    frame.save(path).map_err(|e| {
        CliError::runtime(format!(
            "{}: cannot write the overlay ({e})",
            path.display()
        ))
    })
}
