//! `incusreg demo [--out demo/]`: the whole pipeline (locator → crop → UNet → PnP → overlay) on
//! the built-in phantom example, needing no outside data; and, when the shared data is beside the
//! repository, the shipped real models on case 5997.

use std::path::{Path, PathBuf};

use image::RgbImage;
use incusreg_infer::{
    AtlasMap, BBox, Estimator, EstimatorOptions, EstimatorSettings, FrameEstimate, Hint,
    ModelSource, RefineMode, SessionOptions, builtin,
};
use incusreg_io::json;
use incusreg_mesh::Mesh;
use incusreg_pnp::{Intrinsics, Pose, PoseErrors, pose_errors};
use incusreg_render::ar::{ArScene, ArStyle, draw_ar, draw_untrusted};
use nalgebra::Point3;
use serde_json::Value;

use super::common::{choices, infer_err};
use super::overlay::save_overlay;
use crate::CliError;

#[derive(clap::Args)]
pub struct Args {
    /// Folder for overlay.png, pose.json (and overlay_5997.png when the shared data is found).
    #[arg(long, default_value = "demo")]
    pub out: PathBuf,
    /// ONNX Runtime threads per operator (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Render-and-compare selection among pose hypotheses and refinement of the winner.
    #[arg(long, default_value = "off", value_parser = choices::<RefineMode>(&RefineMode::CHOICES))]
    pub refine: RefineMode,
}

/// The shared case the shipped real models were trained on.
const REAL_CASE: &str = "5997";

fn missing(what: &str) -> CliError {
    CliError::runtime(format!(
        "this build has no built-in {what}: the binary was compiled without models/{what}; \
         run `python -m incusreg.phantom --out models/` and `python -m incusreg.demo_frame --out models/`, then rebuild"
    ))
}

/// The embedded demo truth (`models/phantom_demo.json`, written by `incusreg.demo_frame`).
struct DemoTruth {
    pose: Pose,
    k: Intrinsics,
    region_bbox: Option<BBox>,
    seed: i64,
}

fn parse_truth(bytes: &[u8]) -> Result<DemoTruth, CliError> {
    let name = Path::new("built-in phantom_demo.json");
    let bad = |m: &str| CliError::runtime(format!("{}: {m}", name.display()));
    let v: Value = serde_json::from_slice(bytes).map_err(|e| bad(&format!("not JSON ({e})")))?;
    let pose = Pose::from_bop_value(&v, None, name).map_err(CliError::runtime)?;
    let k = Intrinsics::from_json_value(&v["camera"], name).map_err(CliError::runtime)?;
    let region_bbox = v["region_bbox"].as_array().and_then(|a| {
        let b: Vec<f64> = a.iter().filter_map(Value::as_f64).collect();
        (b.len() == 4)
            .then(|| BBox::new(b[0], b[1], b[2], b[3]).ok())
            .flatten()
    });
    Ok(DemoTruth {
        pose,
        k,
        region_bbox,
        seed: v["seed"].as_i64().unwrap_or(-1),
    })
}

fn print_estimate(est: &FrameEstimate) {
    let t = &est.timings;
    if let Some(l) = &est.located {
        let runner_up = l
            .runner_up_mean_probability
            .map_or("none".to_string(), |p| format!("{p:.2}"));
        println!(
            "  locator: blob {} of {} by confidence, mean probability {:.2}, runner-up {runner_up}{}",
            l.chosen + 1,
            l.blobs,
            l.mean_probability,
            if l.unsure() { " (unsure)" } else { "" }
        );
    }
    match &est.outcome {
        Ok(r) => {
            let p = &r.pose;
            let m = p.rotation.matrix();
            println!("  pose (X_cam = R X_obj + t, mm):");
            for i in 0..3 {
                println!(
                    "    [{:>8.4} {:>8.4} {:>8.4}]   t = {:>9.3}",
                    m[(i, 0)],
                    m[(i, 1)],
                    m[(i, 2)],
                    p.translation[i]
                );
            }
            println!(
                "  quality: {} correspondences, {} inliers, reprojection RMSE {:.2} px, σ(rotation) {:.2}°, σ(centroid) x/y/z {:.3}/{:.3}/{:.2} mm",
                est.correspondences.image.len(),
                r.inlier_count,
                r.rmse_px,
                r.std_rot_deg,
                r.std_centroid_mm[0],
                r.std_centroid_mm[1],
                r.std_centroid_mm[2]
            );
        }
        Err(nf) => println!("  no pose: {}", nf.reason),
    }
    println!(
        "  timings: locate {:.1} ms, crop + UNet {:.1} ms, correspondences {:.1} ms, PnP {:.1} ms, refine {:.1} ms, total {:.1} ms",
        t.locate, t.unet, t.correspond, t.pnp, t.refine, t.total
    );
}

fn print_errors(e: &PoseErrors) {
    println!(
        "  error vs truth: rotation {:.2}°, centroid x {:+.3} mm, y {:+.3} mm, depth {:+.2} mm ({:+.2} %)",
        e.rotation_deg,
        e.translation_mm[0],
        e.translation_mm[1],
        e.translation_mm[2],
        e.depth_error_pct
    );
}

fn vertices(mesh: &Mesh) -> Vec<Point3<f64>> {
    mesh.vertices
        .iter()
        .map(|v| Point3::new(v[0], v[1], v[2]))
        .collect()
}

fn options(args: &Args, refine: RefineMode) -> Result<EstimatorOptions, CliError> {
    EstimatorSettings {
        threads: args.threads,
        refine,
        ..EstimatorSettings::default()
    }
    .options(SessionOptions::default())
    .map_err(infer_err)
}

/// Overlay + JSON entry of one estimate against its truth.
fn finish(
    mut frame: RgbImage,
    est: &FrameEstimate,
    truth: &Pose,
    scene: &ArScene<'_>,
    k: &Intrinsics,
    overlay: &Path,
) -> Result<Value, CliError> {
    let mut e = est.to_json();
    print_estimate(est);
    if let Ok(r) = &est.outcome {
        let errs = pose_errors(&r.pose, truth, Some(&vertices(scene.ossicles)), Some(k))
            .map_err(CliError::runtime)?;
        print_errors(&errs);
        e["errors"] = errs.to_json();
    }
    let t = &est.trust;
    match (t.trusted, &est.outcome) {
        (true, Ok(r)) => {
            println!(
                "  trusted: yes (P(right) {:.2} ≥ {:.2})",
                t.p_right.unwrap_or(f64::NAN),
                t.threshold.unwrap_or(f64::NAN)
            );
            draw_ar(&mut frame, scene, &ArStyle::REGISTRATION, &r.pose, k)
                .map_err(CliError::runtime)?;
        }
        _ => {
            println!(
                "  trusted: no — {} (the overlay draws no anatomy)",
                t.reasons.join("; ")
            );
            draw_untrusted(
                &mut frame,
                est.bbox.map(|b| [b.x, b.y, b.w, b.h]),
                t.first_reason().unwrap_or(""),
            );
        }
    }
    save_overlay(&frame, overlay)?;
    println!("  overlay: {}", overlay.display());
    Ok(e)
}

fn run_phantom(args: &Args) -> Result<Value, CliError> {
    let coordmap =
        builtin::PHANTOM_COORDMAP_ONNX.ok_or_else(|| missing("phantom_coordmap.onnx"))?;
    let locator = builtin::PHANTOM_LOCATOR_ONNX.ok_or_else(|| missing("phantom_locator.onnx"))?;
    let map_bytes = builtin::PHANTOM_MAP_JSON.ok_or_else(|| missing("phantom_map.json"))?;
    let truth_bytes = builtin::PHANTOM_DEMO_JSON.ok_or_else(|| missing("phantom_demo.json"))?;
    let frame_bytes =
        builtin::PHANTOM_DEMO_FRAME.ok_or_else(|| missing("phantom_demo_frame.png (or .jpg)"))?;
    let truth = parse_truth(truth_bytes)?;
    let frame = image::load_from_memory(frame_bytes)
        .map_err(|e| CliError::runtime(format!("built-in demo frame: not decodable ({e})")))?
        .to_rgb8();
    println!("== Phantom demo (built in, synthetic) ==");
    println!(
        "  frame: {}×{} synthetic microscope frame of the procedural ossicles phantom (seed {}), f = {} px",
        frame.width(),
        frame.height(),
        truth.seed,
        truth.k.fx
    );
    let mesh = incusreg_mesh::shapes::ossicles_phantom();
    let map_origin = "built-in phantom map".to_string();
    let map = AtlasMap::from_json(&map_origin, map_bytes).map_err(CliError::runtime)?;
    let mut estimator = Estimator::new(
        &ModelSource::Bytes {
            name: "built-in phantom coordmap model".into(),
            bytes: coordmap,
        },
        Some(ModelSource::Bytes {
            name: "built-in phantom locator model".into(),
            bytes: locator,
        }),
        (map, map_origin),
        options(args, args.refine)?,
    )
    .map_err(infer_err)?;
    // The map check: same vertex count as the phantom mesh built here, and the model's
    // coordmap_id equal to that of (mesh triangles, map poles, map region).
    let patient = estimator
        .prepare(&mesh, "phantom mesh")
        .map_err(infer_err)?;
    println!(
        "  mesh: {} vertices, {} triangles; map check: ok (coordmap_id {})",
        mesh.vertices.len(),
        mesh.triangles.len(),
        estimator
            .coordmap_meta()
            .coordmap_id
            .as_deref()
            .unwrap_or("?")
    );
    estimator.load_locator().map_err(infer_err)?;
    let scene = ArScene {
        ossicles: &mesh,
        anatomy: &[],
        trajectory: None,
    };
    println!("  -- --refine {} --", args.refine);
    let mut e = phantom_estimate(
        &mut estimator,
        &frame,
        &patient,
        &truth,
        &scene,
        &args.out.join("overlay.png"),
    )?;
    if args.refine != RefineMode::Region {
        // What the network's pose becomes when the frame's own colours along the mesh's contour
        // refine it: the default path above is the real-time one.
        println!("  -- --refine region (the frame's colours along the mesh's contour) --");
        estimator
            .swap_options(options(args, RefineMode::Region)?)
            .map_err(infer_err)?;
        e["refine_region"] = phantom_estimate(
            &mut estimator,
            &frame,
            &patient,
            &truth,
            &scene,
            &args.out.join("overlay_region.png"),
        )?;
    }
    e["seed"] = json!(truth.seed);
    e["truth"] = truth.pose.to_bop_json();
    Ok(e)
}

/// One estimate of the phantom frame, end to end (the locator's box; the true box, said loudly,
/// when the locator's gives no pose), printed and drawn into `overlay`; its JSON entry.
fn phantom_estimate(
    estimator: &mut Estimator,
    frame: &RgbImage,
    patient: &incusreg_infer::Patient,
    truth: &DemoTruth,
    scene: &ArScene<'_>,
    overlay: &Path,
) -> Result<Value, CliError> {
    let mut est = estimator
        .estimate(frame, patient, &truth.k, Hint::Locate)
        .map_err(infer_err)?;
    let mut bbox_from = "locator";
    let mut locator_attempt = Value::Null;
    if let (Err(nf), Some(b)) = (&est.outcome, truth.region_bbox) {
        // Said loudly: the rest of the pipeline is still shown, but this is not end-to-end.
        let what = match est.bbox {
            None => "the built-in phantom locator did not find the incus".to_string(),
            Some(lb) => format!(
                "no pose from the built-in phantom locator's box ({:.0},{:.0},{:.0},{:.0})",
                lb.x, lb.y, lb.w, lb.h
            ),
        };
        println!(
            "  WARNING: {what} ({}); falling back to the TRUE bbox of the visible region from the \
             demo truth, so the result below tests crop → UNet → PnP only",
            nf.reason
        );
        locator_attempt = est.to_json();
        est = estimator
            .estimate(frame, patient, &truth.k, Hint::BBox(b))
            .map_err(infer_err)?;
        bbox_from = "truth (no pose with the locator)";
    }
    let mut e = finish(frame.clone(), &est, &truth.pose, scene, &truth.k, overlay)?;
    e["bbox_from"] = json!(bbox_from);
    if !locator_attempt.is_null() {
        e["locator_attempt"] = locator_attempt;
    }
    Ok(e)
}

/// `../shared/data/ossicles/cases/5997` from the current folder, or from the repository the
/// executable was built in (`target/release/incusreg` → `../../../shared`).
fn find_real_case() -> Option<PathBuf> {
    let rel = Path::new("../shared/data/ossicles/cases").join(REAL_CASE);
    let mut candidates = vec![rel.clone()];
    if let Ok(exe) = std::env::current_exe()
        && let Some(dir) = exe.parent()
    {
        candidates.push(dir.join("../../..").join(&rel));
    }
    candidates
        .into_iter()
        .find(|p| p.join("frame.png").is_file())
}

fn run_real(args: &Args, dir: &Path) -> Result<Value, CliError> {
    println!();
    println!(
        "== Real case {REAL_CASE} (shared data at {}) ==",
        dir.display()
    );
    println!(
        "  NOTE: the shipped real model was trained on this case, so this is a TRAINING-SET number, not an accuracy claim"
    );
    let read = |name: &str| incusreg_mesh::read_mesh(dir.join(name)).map_err(CliError::input);
    let ossicles = read("ossicles.obj")?;
    let anatomy = ["facial_nerve.obj", "chorda.obj"]
        .iter()
        .map(|n| read(n))
        .collect::<Result<Vec<_>, _>>()?;
    let gt = incusreg_pnp::read_pose(dir.join("gt_cam_T_obj.txt")).map_err(CliError::input)?;
    let frame_path = dir.join("frame.png");
    let frame = image::open(&frame_path)
        .map_err(|e| CliError::input(format!("{}: not readable ({e})", frame_path.display())))?
        .to_rgb8();
    let k = Intrinsics::microscope(frame.width(), frame.height());
    let mut estimator = Estimator::new(
        &Estimator::builtin_coordmap().map_err(infer_err)?,
        None,
        Estimator::builtin_map().map_err(infer_err)?,
        options(args, args.refine)?,
    )
    .map_err(infer_err)?;
    let patient = estimator
        .prepare(&ossicles, &dir.join("ossicles.obj").display().to_string())
        .map_err(infer_err)?;
    estimator.load_locator().map_err(infer_err)?;
    let est = estimator
        .estimate(&frame, &patient, &k, Hint::Locate)
        .map_err(infer_err)?;
    let scene = ArScene {
        ossicles: &ossicles,
        anatomy: &anatomy,
        trajectory: None,
    };
    let mut e = finish(
        frame,
        &est,
        &gt,
        &scene,
        &k,
        &args.out.join(format!("overlay_{REAL_CASE}.png")),
    )?;
    e["case"] = json!(REAL_CASE);
    e["training_set"] = json!(true);
    Ok(e)
}

pub fn run(args: Args) -> Result<(), CliError> {
    std::fs::create_dir_all(&args.out).map_err(|e| {
        CliError::input(format!(
            "{}: cannot create the folder ({e})",
            args.out.display()
        ))
    })?;
    let phantom = run_phantom(&args)?;
    let real = match find_real_case() {
        None => {
            println!();
            println!(
                "(case {REAL_CASE} of the shared data not found at ../shared/data/ossicles/cases/{REAL_CASE}: skipping the real-data part)"
            );
            Value::Null
        }
        Some(dir) => match run_real(&args, &dir) {
            Ok(v) => v,
            // The phantom part stands on its own: report the real part's failure, keep going.
            Err(e) => {
                println!("  real case skipped: {}", e.message);
                json!({"case": REAL_CASE, "error": e.message})
            }
        },
    };
    let doc = json!({"phantom": phantom, "real_case": real});
    let path = args.out.join("pose.json");
    std::fs::write(
        &path,
        incusreg_io::to_string_pretty(&doc).map_err(CliError::runtime)? + "\n",
    )
    .map_err(|e| CliError::runtime(format!("{}: cannot write ({e})", path.display())))?;
    println!();
    println!("wrote {}", path.display());
    if doc["phantom"]["found"] != json!(true) {
        return Err(CliError::runtime(
            "the phantom demo gave no pose: the built-in phantom models do not work in this build",
        ));
    }
    Ok(())
}
