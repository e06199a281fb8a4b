//! `incusreg render MESH [MESH...] --pose POSE --camera camera.json`: draw the meshes at a pose,
//! either as an AR overlay over a frame (or black) with an optional planned trajectory, or, with
//! `--map`, as the (μ, ν) coordinate-map images of the first mesh.

use std::path::{Path, PathBuf};

use incusreg_pnp::{Intrinsics, PoseEntry, read_pose_entry};
use incusreg_render::ar::{ArScene, ArStyle, draw_ar, mark_untrusted};
use incusreg_render::coordmap::render_coordinate_map;
use incusreg_render::overlay::save_png;
use incusreg_render::{RenderError, Roi, SceneMesh};

use super::common::{OutputKind, check_output};
use crate::CliError;

#[derive(clap::Args)]
pub struct Args {
    /// Meshes (.obj, .ply, .stl, .vtk or .mesh) in the CT frame; with --map the first is the mapped one and
    /// the others only occlude it.
    #[arg(required = true, help_heading = "Input")]
    pub meshes: Vec<PathBuf>,
    /// Camera-from-object pose: a 4×4 text matrix or BOP JSON (cam_R_m2c, cam_t_m2c); FILE:KEY
    /// picks one pose of a file holding several (`out.json:frames/2` of `incusreg pose -o out.json`;
    /// a file of one frame needs no key). A frame whose output says it is not trusted is drawn
    /// under an UNTRUSTED banner, and stderr says why.
    #[arg(long, help_heading = "Input")]
    pub pose: String,
    /// Camera intrinsics and image size (BOP camera.json or the shared cases' camera.json).
    #[arg(long, help_heading = "Input")]
    pub camera: PathBuf,
    /// Per-vertex coordinate map of the first mesh (`incusreg map-mesh` JSON: "latitude" and
    /// "longitude" lists, null where undefined). Writes OUT (8-bit preview, μ red, ν green),
    /// OUT_STEM.coords16.png (16-bit: R = round(μ·65535), G = round(ν·65535), B = 65535 inside the
    /// mask, all 0 outside) and OUT_STEM.coords.npy (float32 H×W×3: μ, ν, mask; μ and ν are NaN
    /// where no mapped surface is seen, and the mask channel, 1 or 0, says where one is).
    #[arg(long, help_heading = "Coordinate maps")]
    pub map: Option<PathBuf>,
    /// Frame to draw the overlay on (default: black), of the camera's image size.
    #[arg(long, help_heading = "Overlay")]
    pub frame: Option<PathBuf>,
    /// Polyline to draw, in the CT frame (mm): x,y,z,x,y,z,... (at least two points).
    #[arg(long, allow_hyphen_values = true, help_heading = "Overlay")]
    pub trajectory: Option<String>,
    /// Crop window x,y,width,height in pixels of the full image (coordinate maps only).
    #[arg(long, allow_hyphen_values = true, help_heading = "Coordinate maps")]
    pub roi: Option<String>,
    /// Opacity of the shaded meshes over the frame, 0..1.
    #[arg(
        long,
        allow_negative_numbers = true,
        default_value_t = 0.55,
        help_heading = "Overlay"
    )]
    pub opacity: f32,
    /// Draw a white outline around each mesh's visible region.
    #[arg(long, help_heading = "Overlay")]
    pub outline: bool,
    /// Output image (.png, .jpg, .bmp or .tiff).
    #[arg(short, long, default_value = "render.png", help_heading = "Output")]
    pub output: PathBuf,
}

pub fn run(args: Args) -> Result<(), CliError> {
    // With --map, OUT_STEM.coords16.png and OUT_STEM.coords.npy go beside OUT: its folder is theirs.
    check_output(&args.output, OutputKind::Image)?;
    let camera = Intrinsics::read_json(&args.camera).map_err(CliError::input)?;
    let PoseEntry { pose, untrusted } = read_pose_entry(&args.pose).map_err(CliError::input)?;
    if let Some(reason) = &untrusted {
        eprintln!(
            "incusreg render: {}: the pose is not trusted ({reason}); an overlay of it is drawn \
             under an UNTRUSTED banner",
            args.pose
        );
    }
    let meshes: Vec<incusreg_mesh::Mesh> = args
        .meshes
        .iter()
        .map(|p| incusreg_mesh::read_mesh(p).map_err(CliError::input))
        .collect::<Result<_, _>>()?;
    let scene: Vec<SceneMesh<'_>> = meshes.iter().map(|m| SceneMesh::new(m, pose)).collect();
    let roi = args.roi.as_deref().map(parse_roi).transpose()?;
    let in_scene = |e: RenderError| scene_error(e, &args.meshes);

    if let Some(map_path) = &args.map {
        for (flag, given) in [
            ("--frame", args.frame.is_some()),
            ("--trajectory", args.trajectory.is_some()),
        ] {
            if given {
                return Err(CliError::input(format!(
                    "{flag} draws an overlay and cannot be combined with --map"
                )));
            }
        }
        // A map is per vertex, and an STL keeps triangles alone: read back, its vertices come in
        // the order they first appear, so a map of the right length lands on the wrong vertices
        // (μ off by up to 0.07 on an STL round trip of a shared case) without a count to catch it.
        let first = &args.meshes[0];
        if first
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("stl"))
        {
            return Err(CliError::input(format!(
                "{}: an STL stores triangles alone, so its vertex order cannot be the one --map is \
                 written for; give the mesh as .obj, .ply or .vtk (or fit it: incusreg fit-atlas)",
                first.display()
            )));
        }
        let (lat, lon) = read_map(map_path, meshes[0].num_vertices())?;
        let img = render_coordinate_map(&scene, 0, &lat, &lon, &camera, roi).map_err(in_scene)?;
        let stem = args.output.with_extension("");
        let png16 = PathBuf::from(format!("{}.coords16.png", stem.display()));
        let npy = PathBuf::from(format!("{}.coords.npy", stem.display()));
        img.save_preview(&args.output).map_err(write_error)?;
        img.save_png16(&png16).map_err(write_error)?;
        img.save_npy(&npy).map_err(write_error)?;
        let inside = img.mask.iter().filter(|&&m| m).count();
        println!(
            "{}: {inside} mapped pixels visible in {}×{}; wrote {}, {}, {}",
            args.meshes[0].display(),
            img.width(),
            img.height(),
            args.output.display(),
            png16.display(),
            npy.display()
        );
        return Ok(());
    }
    if roi.is_some() {
        return Err(CliError::input(
            "--roi applies to coordinate maps (--map) only",
        ));
    }

    let mut frame = match &args.frame {
        Some(p) => incusreg_io::open(p).map_err(CliError::input)?.to_rgb8(),
        None => {
            incusreg_render::check_pixels(camera.width, camera.height).map_err(CliError::input)?;
            image::RgbImage::new(camera.width, camera.height)
        }
    };
    if (frame.width(), frame.height()) != (camera.width, camera.height) {
        return Err(CliError::input(format!(
            "{}: the frame is {}×{} but {} describes a {}×{} image",
            args.frame
                .as_deref()
                .unwrap_or(Path::new("frame"))
                .display(),
            frame.width(),
            frame.height(),
            args.camera.display(),
            camera.width,
            camera.height
        )));
    }
    if !(0.0..=1.0).contains(&args.opacity) {
        return Err(CliError::input(format!(
            "--opacity {} is outside [0, 1]",
            args.opacity
        )));
    }
    let trajectory = args
        .trajectory
        .as_deref()
        .map(parse_trajectory)
        .transpose()?;
    let ar = ArScene {
        ossicles: &meshes[0],
        anatomy: &meshes[1..],
        trajectory: trajectory.as_deref(),
    };
    let style = ArStyle::uniform(args.opacity, args.outline);
    let r = draw_ar(&mut frame, &ar, &style, &pose, &camera).map_err(in_scene)?;
    // A pose its output says is not trusted is drawn as asked, never as right.
    if let Some(reason) = &untrusted {
        mark_untrusted(&mut frame, reason);
    }
    save_png(&frame, &args.output).map_err(write_error)?;
    let counts = r.pixels_per_mesh();
    let parts: Vec<String> = args
        .meshes
        .iter()
        .zip(&counts)
        .map(|(p, c)| format!("{} {c} px", p.display()))
        .collect();
    println!(
        "wrote {} (visible: {})",
        args.output.display(),
        parts.join(", ")
    );
    Ok(())
}

/// Map a renderer error to the CLI's: mesh-numbered errors name the mesh file.
fn scene_error(e: RenderError, paths: &[PathBuf]) -> CliError {
    let mesh = match &e {
        RenderError::NonFinitePose { mesh }
        | RenderError::NonFiniteVertex { mesh, .. }
        | RenderError::IndexOutOfRange { mesh, .. }
        | RenderError::AttributeLength { mesh, .. }
        | RenderError::AttributeChannels { mesh, .. } => Some(*mesh),
        _ => None,
    };
    match mesh.and_then(|m| paths.get(m)) {
        Some(p) => CliError::input(format!("{}: {e}", p.display())),
        None => CliError::input(e),
    }
}

fn write_error(e: RenderError) -> CliError {
    if e.is_io() {
        CliError::runtime(format!("cannot write: {e}"))
    } else {
        CliError::runtime(e)
    }
}

fn parse_numbers(flag: &str, text: &str) -> Result<Vec<f64>, CliError> {
    text.split(',')
        .map(|s| {
            let s = s.trim();
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| CliError::input(format!("{flag}: {s:?} is not a finite number")))
        })
        .collect()
}

fn parse_trajectory(text: &str) -> Result<Vec<[f64; 3]>, CliError> {
    let v = parse_numbers("--trajectory", text)?;
    if v.len() % 3 != 0 || v.len() < 6 {
        return Err(CliError::input(format!(
            "--trajectory needs x,y,z triples for at least two points, got {} numbers",
            v.len()
        )));
    }
    Ok(v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

fn parse_roi(text: &str) -> Result<Roi, CliError> {
    let v = parse_numbers("--roi", text)?;
    let ok = v.len() == 4
        && v.iter()
            .all(|&x| x >= 0.0 && x.fract() == 0.0 && x <= u32::MAX as f64);
    if !ok {
        return Err(CliError::input(format!(
            "--roi needs x,y,width,height as four non-negative integers, got {text:?}"
        )));
    }
    Ok(Roi::new(v[0] as u32, v[1] as u32, v[2] as u32, v[3] as u32))
}

/// Read per-vertex latitude / longitude (null, or the authors' −1, where undefined → NaN).
fn read_map(path: &Path, num_vertices: usize) -> Result<(Vec<f64>, Vec<f64>), CliError> {
    let bad = |m: String| CliError::input(format!("{}: {m}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("not valid JSON: {e}")))?;
    let list = |key: &str| -> Result<Vec<f64>, CliError> {
        let a = v
            .get(key)
            .and_then(|a| a.as_array())
            .ok_or_else(|| bad(format!("expected a \"{key}\" list")))?;
        if a.len() != num_vertices {
            return Err(bad(format!(
                "\"{key}\" has {} values but the mesh has {num_vertices} vertices",
                a.len()
            )));
        }
        a.iter()
            .enumerate()
            .map(|(i, x)| match x {
                serde_json::Value::Null => Ok(f64::NAN),
                serde_json::Value::Number(n) => {
                    let x = n.as_f64().unwrap_or(f64::NAN);
                    if x < 0.0 {
                        Ok(f64::NAN)
                    } else if x <= 1.0 {
                        Ok(x)
                    } else {
                        Err(bad(format!("\"{key}\"[{i}] = {x} is outside [0, 1]")))
                    }
                }
                other => Err(bad(format!(
                    "\"{key}\"[{i}] is {other}, not a number or null"
                ))),
            })
            .collect()
    };
    Ok((list("latitude")?, list("longitude")?))
}
