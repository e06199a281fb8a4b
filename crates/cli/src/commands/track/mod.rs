//! `incusreg track INPUT... --mesh M [--bbox | --mask | --init-pose] ...`: follow the incus
//! through a video or an image sequence (`incusreg_track::Tracker`), one JSON entry per frame
//! written as it comes (memory does not grow with the video).

use std::path::{Path, PathBuf};
use std::time::Instant;

use incusreg_infer::{BBox, InferError, SessionOptions};
use incusreg_pnp::{Intrinsics, read_pose_arg};
use incusreg_render::ar::{ArScene, ArStyle, draw_decided};
use incusreg_track::{Start, Tracker, TrackerOptions};
use incusreg_video::{FrameSource, SourceOptions, VideoError};
use serde_json::json;

use super::common::{
    FitArgs, NetworkArgs, frames_progress, infer_err, load_estimator, prepare_patient,
};
use super::overlay::{read_extras, save_overlay, verdict_of};
use super::pose::{mask_mismatch, read_mask};
use crate::CliError;

mod output;
use output::FramesWriter;

#[derive(clap::Args)]
pub struct Args {
    /// The frames: image files, a folder or glob of them, or an H.264 MP4 video.
    #[arg(required = true, help_heading = "Input")]
    pub inputs: Vec<PathBuf>,
    /// The patient's ossicles mesh (CT frame, mm: OBJ, PLY, STL, VTK, .mesh); one not in atlas
    /// correspondence (a segmentation's own topology) is fitted to the atlas first, unless --no-fit.
    #[arg(long, help_heading = "Input")]
    pub mesh: PathBuf,
    #[command(flatten)]
    pub fit: FitArgs,
    /// Camera intrinsics JSON; default: the microscope's f = 50,000 px, principal point centred.
    #[arg(long, help_heading = "Input")]
    pub camera: Option<PathBuf>,
    /// The incus bbox `x,y,w,h` in the first frame (instead of the locator).
    #[arg(long, allow_hyphen_values = true, conflicts_with_all = ["mask", "init_pose"], help_heading = "Input")]
    pub bbox: Option<String>,
    /// A mask of the visible incus in the first frame (grey PNG, > 127 = inside).
    #[arg(long, conflicts_with = "init_pose", help_heading = "Input")]
    pub mask: Option<PathBuf>,
    /// The pose in the first frame (camera-from-CT, mm), followed from there: a 4×4 text matrix,
    /// BOP JSON, or one frame of `pose`/`track` output as FILE:frames/N.
    #[arg(long, help_heading = "Input")]
    pub init_pose: Option<String>,
    #[command(flatten)]
    pub network: NetworkArgs,
    /// Tracked frames get the fast render-and-compare refinement after the seeded PnP (the
    /// default only with --no-region-term: with the region term it costs ~50 ms a frame and did
    /// not help, docs/video.md).
    #[arg(long, conflicts_with = "no_track_refine", help_heading = "Refinement")]
    pub track_refine: bool,
    /// Tracked frames keep the seeded PnP pose (no fast render-and-compare refinement; the
    /// default with the region term).
    #[arg(long, help_heading = "Refinement")]
    pub no_track_refine: bool,
    /// Tracked frames leave out the region term: SRT3D's colour statistics along lines normal to
    /// the mesh's projected contour, solved jointly with the network's pose (docs/video.md).
    #[arg(long, help_heading = "Refinement")]
    pub no_region_term: bool,
    /// Write the JSON here instead of standard output.
    #[arg(short = 'o', long, help_heading = "Output")]
    pub output: Option<PathBuf>,
    /// Write every frame with the registered ossicles drawn over it, `frame_000000.png`, ...: a
    /// frame whose pose is not trusted (or lost) draws no anatomy, only a banner with the reason
    /// and the box the incus was sought in.
    #[arg(long, help_heading = "Output")]
    pub overlay_dir: Option<PathBuf>,
    /// Draw the ossicles at an untrusted pose anyway, marked as untrusted.
    #[arg(long, requires = "overlay_dir", help_heading = "Output")]
    pub overlay_untrusted: bool,
    /// Further meshes in the same CT frame to draw in the overlays (facial nerve, chorda, ...).
    #[arg(long, num_args = 1.., requires = "overlay_dir", help_heading = "Output")]
    pub anatomy: Vec<PathBuf>,
    /// The planned trajectory `x,y,z,x,y,z` (CT frame, mm) to draw in the overlays.
    #[arg(
        long,
        allow_hyphen_values = true,
        requires = "overlay_dir",
        help_heading = "Output"
    )]
    pub trajectory: Option<String>,
}

fn video_err(e: VideoError) -> CliError {
    if e.is_bad_input() {
        CliError::input(e)
    } else {
        CliError::runtime(e)
    }
}

pub fn run(args: Args) -> Result<(), CliError> {
    // Before the acquisition's seconds, and named as given: the `.partial` written first is ours.
    if let Some(p) = &args.output {
        super::common::check_output(p, super::common::OutputKind::Text)?;
    }
    let ossicles = incusreg_mesh::read_mesh(&args.mesh).map_err(CliError::input)?;
    let (anatomy, trajectory) = read_extras(&args.anatomy, args.trajectory.as_deref())?;
    let bbox = args
        .bbox
        .as_deref()
        .map(|s| s.parse::<BBox>().map_err(super::common::infer_err))
        .transpose()?;
    let camera = args
        .camera
        .as_ref()
        .map(|p| Intrinsics::read_json(p).map_err(CliError::input))
        .transpose()?;
    let init_pose = args
        .init_pose
        .as_ref()
        .map(|p| read_pose_arg(p).map_err(CliError::input))
        .transpose()?;
    let mask = args.mask.as_deref().map(read_mask).transpose()?;
    let source = FrameSource::open(&args.inputs, SourceOptions::default()).map_err(video_err)?;
    if let Some(d) = &args.overlay_dir {
        std::fs::create_dir_all(d)
            .map_err(|e| CliError::runtime(format!("{}: cannot create ({e})", d.display())))?;
    }
    let mut network = args.network.clone();
    network.threads = incusreg_track::network_threads(network.threads, !args.no_region_term);
    let options = TrackerOptions::from_settings(
        &network.settings(),
        SessionOptions::default(),
        match (args.track_refine, args.no_track_refine) {
            (true, _) => Some(true),
            (_, true) => Some(false),
            _ => None,
        },
        !args.no_region_term,
    )
    .map_err(infer_err)?;
    let start = Start::from_choices(bbox, mask.clone(), init_pose).map_err(infer_err)?;
    let (mut estimator, coordmap) = load_estimator(&network, options.acquire.clone())?;
    let prepared = prepare_patient(&estimator, &ossicles, &args.mesh, &args.fit)?;
    let (patient, ossicles) = (prepared.patient, prepared.mesh);
    if let (Err(e), Some(path)) = (start.check(&patient.vertices), &args.init_pose) {
        return Err(CliError::input(format!("{path}: {e}")));
    }
    let mut tracker = Tracker::with_estimator(start, options, &mut estimator).map_err(infer_err)?;
    let scene = ArScene {
        ossicles: &ossicles,
        anatomy: &anatomy,
        trajectory: trajectory.as_ref().map(|t| &t[..]),
    };

    let mut out = FramesWriter::create(args.output.as_deref())?;

    let count = source.info().frame_count;
    let progress = frames_progress(count, "{msg}");
    let mut source = source;
    let mut index = 0usize;
    let mut first_k: Option<Intrinsics> = None;
    let mut counts = [0usize; 4];
    let mut skipped = 0usize;
    let mut trusted = 0usize;
    loop {
        let t = Instant::now();
        let Some(next) = source.next() else { break };
        let decode_ms = t.elapsed().as_secs_f64() * 1e3;
        let entry = match next {
            Err(e) if !e.is_bad_input() => return Err(CliError::runtime(e)),
            Err(e) => {
                // A frame unreadable or unlike the first (size): no pose for it, so "lost" in the
                // document, but the summary counts it apart, since the tracker did not lose the incus.
                tracker.skip();
                skipped += 1;
                json!({"frame": index, "found": false, "trusted": false, "tracking": "lost", "reason": e.to_string(), "timings_ms": {"decode": decode_ms}})
            }
            Ok(frame) => {
                let k = camera.unwrap_or_else(|| {
                    Intrinsics::microscope(frame.image.width(), frame.image.height())
                });
                first_k.get_or_insert(k);
                // The library would name only the frame; the mask is the other half of the problem.
                let name = frame.name.to_string();
                if let Some(m) =
                    mask_mismatch(mask.as_ref(), args.mask.as_deref(), &frame.image, &name)
                {
                    return Err(CliError::input(m));
                }
                // Bad input here is the first frame against the camera or the start (later
                // frames of another size are the source's): named by the frame.
                let f = tracker
                    .update(&mut estimator, &frame.image, &patient, &k)
                    .map_err(|e| match e {
                        InferError::InvalidInput(m) => {
                            CliError::input(format!("{}: {m}", frame.name))
                        }
                        e => infer_err(e),
                    })?;
                counts[f.state as usize] += 1;
                let trust = &f.estimate.trust;
                trusted += usize::from(trust.trusted);
                if let Some(dir) = &args.overlay_dir {
                    let mut img = frame.image;
                    draw_decided(
                        &mut img,
                        &scene,
                        &ArStyle::REGISTRATION,
                        f.pose.as_ref(),
                        &k,
                        &verdict_of(&f.estimate),
                        args.overlay_untrusted,
                    )
                    .map_err(CliError::runtime)?;
                    save_overlay(&img, &overlay_file(dir, frame.index))?;
                }
                let mut e = f.entry(frame.index, Some(frame.timestamp_s));
                e["timings_ms"]["decode"] = json!(decode_ms);
                e
            }
        };
        out.entry(&entry)?;
        index += 1;
        if let Some(bar) = &progress {
            bar.inc(1);
            bar.set_message(format!(
                "{} tracked, {} re-acquired, {} lost, {trusted} trusted",
                counts[1], counts[2], counts[3]
            ));
        }
    }
    if let Some(bar) = progress {
        bar.finish_and_clear();
    }
    let skipped_note = match skipped {
        0 => String::new(),
        n => format!(", {n} skipped (bad frame)"),
    };
    eprintln!(
        "incusreg track: {index} frames: {} acquired, {} tracked, {} re-acquired, {} lost\
         {skipped_note}; {trusted} with a trusted pose",
        counts[0], counts[1], counts[2], counts[3]
    );
    let meta = estimator.coordmap_meta();
    let tail = json!({
        "model": {
            "coordmap": coordmap.origin(),
            "coordmap_id": meta.coordmap_id,
            "training_cases": meta.training_cases,
            "version": meta.version,
            "locator": estimator.locator_origin(),
        },
        "pipeline": estimator.settings_json(false),
        "camera": super::common::camera_record(
            camera.as_ref().zip(args.camera.as_deref()),
            first_k.as_ref()
        ),
    });
    out.finish(tail.as_object().expect("an object"))
}

fn overlay_file(dir: &Path, index: usize) -> PathBuf {
    dir.join(format!("frame_{index:06}.png"))
}
