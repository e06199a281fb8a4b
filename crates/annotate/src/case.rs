//! One case being annotated: its inputs (frame, meshes, camera), the annotation (pose, point
//! pairs, view settings, mask) and how both are read from and written to the case layout that
//! `incusreg eval` and `python -m incusreg.train --cases` read.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use image::{GrayImage, ImageFormat, RgbImage};
use incusreg_io::json;
use incusreg_mesh::{Mesh, MeshFormat};
use incusreg_pnp::{Intrinsics, Pose};
use nalgebra::{Matrix3, Vector3};
use serde_json::Value;

use crate::AnnotateError;
use crate::folder::{CaseFile, CaseFolder};

/// The meshes a case may hold, in the order a bare `--mesh` fills them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MeshRole {
    Ossicles,
    FacialNerve,
    Chorda,
}

impl MeshRole {
    pub const ALL: [MeshRole; 3] = [MeshRole::Ossicles, MeshRole::FacialNerve, MeshRole::Chorda];

    pub fn key(self) -> &'static str {
        match self {
            MeshRole::Ossicles => "ossicles",
            MeshRole::FacialNerve => "facial_nerve",
            MeshRole::Chorda => "chorda",
        }
    }

    pub fn from_key(key: &str) -> Option<MeshRole> {
        MeshRole::ALL.into_iter().find(|r| r.key() == key)
    }

    pub fn file(self) -> CaseFile {
        match self {
            MeshRole::Ossicles => CaseFile::Ossicles,
            MeshRole::FacialNerve => CaseFile::FacialNerve,
            MeshRole::Chorda => CaseFile::Chorda,
        }
    }

    pub fn index(self) -> usize {
        self as usize
    }
}

/// A mesh of the scene and where its OBJ text for the case comes from.
#[derive(Debug, Clone)]
pub struct SceneMesh {
    pub role: MeshRole,
    pub mesh: Mesh,
    /// The OBJ to write into the case when the case does not hold it yet: the given file's bytes
    /// when it is an OBJ (as given), else the mesh converted. `None` when the case holds it.
    pub obj_to_write: Option<Vec<u8>>,
    /// Where it was read from, for messages.
    pub origin: String,
}

/// The intrinsics and whether the case folder must be given a `camera.json`.
#[derive(Debug, Clone)]
pub struct Camera {
    pub intrinsics: Intrinsics,
    pub source: String,
    /// Write `camera.json` into the case on saving (given with `--camera`, or the default).
    pub write: bool,
}

/// The patient's meshes and the camera: shared by every frame of a review.
#[derive(Debug, Clone)]
pub struct Scene {
    pub meshes: Vec<SceneMesh>,
    pub camera: Option<Camera>,
}

impl Scene {
    pub fn mesh(&self, role: MeshRole) -> Option<&SceneMesh> {
        self.meshes.iter().find(|m| m.role == role)
    }

    pub fn ossicles(&self) -> &Mesh {
        &self
            .mesh(MeshRole::Ossicles)
            .expect("a scene always has the ossicles")
            .mesh
    }
}

/// What the command line names for a case.
#[derive(Debug, Clone, Default)]
pub struct CaseInputs {
    pub frame: Option<PathBuf>,
    /// `(role, path)`; roles unique.
    pub meshes: Vec<(MeshRole, PathBuf)>,
    pub camera: Option<PathBuf>,
}

impl CaseInputs {
    /// Canonical paths of every file named, the only files outside the case folder that are read.
    pub fn named_files(&self) -> Vec<PathBuf> {
        self.frame
            .iter()
            .chain(self.meshes.iter().map(|(_, p)| p))
            .chain(self.camera.iter())
            .filter_map(|p| p.canonicalize().ok())
            .collect()
    }
}

fn input(msg: String) -> AnnotateError {
    AnnotateError::Input(msg)
}

fn read_named(path: &Path) -> Result<Vec<u8>, AnnotateError> {
    std::fs::read(path).map_err(|e| input(format!("{}: cannot read ({e})", path.display())))
}

fn parse_mesh_bytes(bytes: &[u8], path: &Path) -> Result<Mesh, AnnotateError> {
    let format = MeshFormat::from_path(path).map_err(|e| input(e.to_string()))?;
    incusreg_mesh::parse_mesh(bytes, format).map_err(|e| input(format!("{}: {e}", path.display())))
}

/// Load the meshes: each given one (checked against the case's copy when the case holds one),
/// else the case's own. The ossicles are required.
pub fn load_scene(
    folder: Option<&CaseFolder>,
    inputs: &CaseInputs,
) -> Result<Scene, AnnotateError> {
    let mut meshes = Vec::new();
    for role in MeshRole::ALL {
        let given = inputs
            .meshes
            .iter()
            .find(|(r, _)| *r == role)
            .map(|(_, p)| p);
        let in_case = match folder {
            Some(f) => f.resolve(role.file())?,
            None => None,
        };
        let m = match (given, in_case) {
            (Some(p), in_case) => {
                let bytes = read_named(p)?;
                let mesh = parse_mesh_bytes(&bytes, p)?;
                let is_obj = MeshFormat::from_path(p).ok() == Some(MeshFormat::Obj);
                let obj = if is_obj {
                    bytes
                } else {
                    incusreg_mesh::obj::format_obj(&mesh).into_bytes()
                };
                let same_file = in_case
                    .as_ref()
                    .is_some_and(|c| p.canonicalize().ok().as_ref() == Some(c));
                let obj_to_write = match &in_case {
                    None => Some(obj),
                    Some(_) if same_file => None,
                    Some(c) => {
                        let held = std::fs::read(c).map_err(|e| AnnotateError::io(c, e))?;
                        if held != obj {
                            return Err(input(format!(
                                "{}: the case already holds another {} ({}); use a new case folder",
                                p.display(),
                                role.key().replace('_', " "),
                                c.display()
                            )));
                        }
                        None
                    }
                };
                SceneMesh {
                    role,
                    mesh,
                    obj_to_write,
                    origin: p.display().to_string(),
                }
            }
            (None, Some(c)) => {
                let bytes = std::fs::read(&c).map_err(|e| AnnotateError::io(&c, e))?;
                SceneMesh {
                    role,
                    mesh: parse_mesh_bytes(&bytes, &c)?,
                    obj_to_write: None,
                    origin: c.display().to_string(),
                }
            }
            (None, None) => continue,
        };
        meshes.push(m);
    }
    if !meshes.iter().any(|m| m.role == MeshRole::Ossicles) {
        let where_ = folder
            .map(|f| f.path(CaseFile::Ossicles).display().to_string())
            .unwrap_or_else(|| "the case".into());
        return Err(input(format!(
            "no ossicles mesh: {where_} is missing; pass the patient's mesh with --mesh"
        )));
    }
    let camera = match &inputs.camera {
        Some(p) => Some(Camera {
            intrinsics: Intrinsics::read_json(p).map_err(|e| input(e.to_string()))?,
            source: p.display().to_string(),
            write: true,
        }),
        None => None,
    };
    Ok(Scene { meshes, camera })
}

/// The camera of a case: the scene's (from `--camera`), else a `camera.json` in the case folder
/// or one or two folders up (where the loaders look), else the microscope default.
pub fn case_camera(
    folder: &CaseFolder,
    scene: &Scene,
    width: u32,
    height: u32,
) -> Result<Camera, AnnotateError> {
    let camera = if let Some(c) = &scene.camera {
        c.clone()
    } else if let Some(p) = folder.resolve(CaseFile::Camera)? {
        Camera {
            intrinsics: Intrinsics::read_json(&p).map_err(|e| input(e.to_string()))?,
            source: p.display().to_string(),
            write: false,
        }
    } else if let Some(p) = [1, 2]
        .iter()
        .filter_map(|&up| folder.root().ancestors().nth(up))
        .map(|d| d.join("camera.json"))
        .find(|p| p.is_file())
    {
        Camera {
            intrinsics: Intrinsics::read_json(&p).map_err(|e| input(e.to_string()))?,
            source: p.display().to_string(),
            write: false,
        }
    } else {
        Camera {
            intrinsics: Intrinsics::microscope(width, height),
            source: "microscope default (f = 50,000 px, principal point at the image centre)"
                .into(),
            write: true,
        }
    };
    let k = camera.intrinsics;
    if (k.width, k.height) != (width, height) {
        return Err(input(format!(
            "the frame is {width}×{height} but the camera ({}) is {}×{}",
            camera.source, k.width, k.height
        )));
    }
    Ok(camera)
}

/// `camera.json` as both loaders read it: `K` and `image_size_wh` (the shared cases' keys, which
/// the Python loader needs), with the BOP keys beside them.
pub fn camera_json(k: &Intrinsics) -> Value {
    json!({
        "K": [[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]],
        "image_size_wh": [k.width, k.height],
        "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
        "width": k.width, "height": k.height,
    })
}

/// A JSON file's text, refused (naming the file and the field) when a number in it is NaN or
/// infinite: the project's writer, so a case never holds `null` where a number should be.
pub fn json_text(doc: &Value, file: &Path) -> Result<String, AnnotateError> {
    incusreg_io::to_string_pretty(doc)
        .map(|text| text + "\n")
        .map_err(|e| AnnotateError::Runtime(format!("{}: {e}", file.display())))
}

/// Decode an image from bytes under the project's limits (`incusreg_io`: an over-large image is
/// refused from its header, before its pixels are allocated), naming `origin` in errors.
pub fn decode_image(bytes: &[u8], origin: &str) -> Result<image::DynamicImage, AnnotateError> {
    incusreg_io::decode_bytes(origin, bytes).map_err(|e| input(e.to_string()))
}

/// Decode a frame from bytes, naming `origin` in errors.
pub fn decode_rgb(bytes: &[u8], origin: &str) -> Result<RgbImage, AnnotateError> {
    let img = decode_image(bytes, origin)?;
    if img.width() < 2 || img.height() < 2 {
        return Err(input(format!(
            "{origin}: the frame is {}×{} pixels, too small",
            img.width(),
            img.height()
        )));
    }
    Ok(img.to_rgb8())
}

pub fn encode_png_rgb(img: &RgbImage) -> Vec<u8> {
    let mut out = Vec::new();
    img.write_to(&mut Cursor::new(&mut out), ImageFormat::Png)
        .expect("PNG encoding into memory does not fail");
    out
}

pub fn encode_png_gray(img: &GrayImage) -> Vec<u8> {
    let mut out = Vec::new();
    img.write_to(&mut Cursor::new(&mut out), ImageFormat::Png)
        .expect("PNG encoding into memory does not fail");
    out
}

/// A frame and the PNG the case holds (or will hold) for it.
#[derive(Debug, Clone)]
pub struct Frame {
    pub image: RgbImage,
    pub png: Vec<u8>,
    /// Write `frame.png` on saving (the case does not hold it yet).
    pub write: bool,
}

/// The frame of a case: `given` (a file named on the command line, or a review's frame), else the
/// case's `frame.png`. A case that already holds another frame is refused.
pub fn load_frame(folder: &CaseFolder, given: Option<&Path>) -> Result<Frame, AnnotateError> {
    let held = folder.read(CaseFile::Frame)?;
    let held_origin = folder.path(CaseFile::Frame).display().to_string();
    match (given, held) {
        (Some(p), held) => {
            let bytes = read_named(p)?;
            let image = decode_rgb(&bytes, &p.display().to_string())?;
            let is_png = image::guess_format(&bytes).ok() == Some(ImageFormat::Png);
            let png = if is_png {
                bytes
            } else {
                encode_png_rgb(&image)
            };
            match held {
                None => Ok(Frame {
                    image,
                    png,
                    write: true,
                }),
                Some(h) => {
                    let held_image = decode_rgb(&h, &held_origin)?;
                    if held_image != image {
                        return Err(input(format!(
                            "{}: the case {} already holds another frame; use a new case folder",
                            p.display(),
                            folder.root().display()
                        )));
                    }
                    Ok(Frame {
                        image,
                        png: h,
                        write: false,
                    })
                }
            }
        }
        (None, Some(h)) => Ok(Frame {
            image: decode_rgb(&h, &held_origin)?,
            png: h,
            write: false,
        }),
        (None, None) => Err(input(format!(
            "{held_origin} is missing: pass the frame with --frame F"
        ))),
    }
}

/// A 2D–3D pair of PnP-guided registration: a frame point and the mesh point clicked for it.
#[derive(Debug, Clone, PartialEq)]
pub struct Pair {
    /// Frame point, continuous pixel coordinates.
    pub uv: [f64; 2],
    pub mesh: MeshRole,
    pub face: usize,
    /// Weights of the face's corners (file order), summing to 1.
    pub barycentric: [f64; 3],
}

impl Pair {
    /// The mesh point, object frame (mm).
    pub fn point(&self, scene: &Scene) -> Option<[f64; 3]> {
        let m = &scene.mesh(self.mesh)?.mesh;
        let tri = m.triangles.get(self.face)?;
        let mut p = [0.0; 3];
        for (c, &v) in tri.iter().enumerate() {
            let q = m.vertices[v as usize];
            for k in 0..3 {
                p[k] += self.barycentric[c] * q[k];
            }
        }
        Some(p)
    }
}

/// The view settings the page restores.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    pub opacity: f64,
    pub show: [bool; 3],
}

impl Default for View {
    fn default() -> Self {
        View {
            opacity: 0.45,
            show: [true; 3],
        }
    }
}

/// Everything of an annotation besides the frame and meshes.
#[derive(Debug, Clone)]
pub struct Annotation {
    pub pose: Pose,
    pub pairs: Vec<Pair>,
    pub view: View,
    /// The last automatic estimate (the pipeline's JSON entry), as shown.
    pub auto: Option<Value>,
    /// The last PnP solve's figures, as shown.
    pub pnp: Option<Value>,
    /// Review mode: where the frame came from and the decision.
    pub review: Option<Value>,
    pub mask: GrayImage,
}

/// A start when nothing is known: no rotation, the ossicles' centroid on the optical axis at the
/// depth where the mesh spans a quarter of the frame's width.
pub fn default_pose(mesh: &Mesh, k: &Intrinsics) -> Pose {
    let (lo, hi) = mesh.bounding_box().unwrap_or(([0.0; 3], [1.0; 3]));
    let c = Vector3::new(
        (lo[0] + hi[0]) / 2.0,
        (lo[1] + hi[1]) / 2.0,
        (lo[2] + hi[2]) / 2.0,
    );
    let extent = (0..3).map(|i| hi[i] - lo[i]).fold(1e-3, f64::max);
    let depth = k.fx * extent / (0.25 * k.width as f64);
    Pose::new(
        nalgebra::Rotation3::identity(),
        Vector3::new(0.0, 0.0, depth) - c,
    )
}

pub const MAX_PAIRS: usize = 1000;

fn numbers<const N: usize>(v: &Value, what: &str) -> Result<[f64; N], AnnotateError> {
    let a = v
        .as_array()
        .filter(|a| a.len() == N)
        .ok_or_else(|| input(format!("{what} must be {N} numbers")))?;
    let mut out = [0.0; N];
    for (o, x) in out.iter_mut().zip(a) {
        *o = x
            .as_f64()
            .filter(|x| x.is_finite())
            .ok_or_else(|| input(format!("{what} must be {N} finite numbers")))?;
    }
    Ok(out)
}

/// A pose from `{"cam_R_m2c": [9], "cam_t_m2c": [3]}`, checked to be a rotation.
pub fn pose_from_json(v: &Value) -> Result<Pose, AnnotateError> {
    let r: [f64; 9] = numbers(&v["cam_R_m2c"], "cam_R_m2c")?;
    let t: [f64; 3] = numbers(&v["cam_t_m2c"], "cam_t_m2c")?;
    Pose::from_matrix_parts(&Matrix3::from_row_slice(&r), &Vector3::from(t))
        .map_err(|e| input(format!("the pose: {e}")))
}

pub fn pose_to_json(p: &Pose) -> Value {
    p.to_bop_json()
}

pub fn pair_from_json(v: &Value, scene: &Scene) -> Result<Pair, AnnotateError> {
    let uv: [f64; 2] = numbers(&v["uv"], "a pair's uv")?;
    let mesh = v["mesh"]
        .as_str()
        .and_then(MeshRole::from_key)
        .ok_or_else(|| input("a pair's mesh must be ossicles, facial_nerve or chorda".into()))?;
    let face = v["face"]
        .as_u64()
        .ok_or_else(|| input("a pair's face must be a triangle index".into()))?
        as usize;
    let b: [f64; 3] = numbers(&v["barycentric"], "a pair's barycentric")?;
    let m = scene.mesh(mesh).ok_or_else(|| {
        input(format!(
            "a pair names the {} mesh, which is not loaded",
            mesh.key()
        ))
    })?;
    if face >= m.mesh.num_triangles() {
        return Err(input(format!(
            "a pair's face {face} is not a triangle of the {} mesh ({} triangles)",
            mesh.key(),
            m.mesh.num_triangles()
        )));
    }
    // Sub-pixel picks near an edge may sit slightly outside their triangle; far outside is not a
    // pick of this face.
    if b.iter().any(|&w| !(-0.5..=1.5).contains(&w)) || (b.iter().sum::<f64>() - 1.0).abs() > 1e-6 {
        return Err(input("a pair's barycentric weights must sum to 1".into()));
    }
    Ok(Pair {
        uv,
        mesh,
        face,
        barycentric: b,
    })
}

pub fn pair_to_json(p: &Pair, scene: &Scene) -> Value {
    json!({
        "uv": p.uv, "mesh": p.mesh.key(), "face": p.face, "barycentric": p.barycentric,
        "point": p.point(scene),
    })
}

pub fn pairs_from_json(v: &Value, scene: &Scene) -> Result<Vec<Pair>, AnnotateError> {
    let a = match v {
        Value::Null => return Ok(Vec::new()),
        Value::Array(a) => a,
        _ => return Err(input("pairs must be a list".into())),
    };
    if a.len() > MAX_PAIRS {
        return Err(input(format!("at most {MAX_PAIRS} pairs")));
    }
    a.iter().map(|p| pair_from_json(p, scene)).collect()
}

pub fn view_from_json(v: &Value) -> Result<View, AnnotateError> {
    if v.is_null() {
        return Ok(View::default());
    }
    let opacity = v["opacity"]
        .as_f64()
        .filter(|o| (0.0..=1.0).contains(o))
        .ok_or_else(|| input("view.opacity must be a number in [0, 1]".into()))?;
    let mut show = [true; 3];
    for role in MeshRole::ALL {
        if let Some(b) = v["show"].get(role.key()) {
            show[role.index()] = b
                .as_bool()
                .ok_or_else(|| input(format!("view.show.{} must be true or false", role.key())))?;
        }
    }
    Ok(View { opacity, show })
}

pub fn view_to_json(v: &View) -> Value {
    let show: serde_json::Map<String, Value> = MeshRole::ALL
        .iter()
        .map(|r| (r.key().to_string(), json!(v.show[r.index()])))
        .collect();
    json!({"opacity": v.opacity, "show": show})
}

fn optional_object(v: &Value, what: &str) -> Result<Option<Value>, AnnotateError> {
    match v {
        Value::Null => Ok(None),
        Value::Object(_) => Ok(Some(v.clone())),
        _ => Err(input(format!("{what} must be an object or null"))),
    }
}

/// Run-length code of a binary mask, row-major, starting with a run of zeros (which may be
/// empty): compact for hand-drawn regions, and trivially checked for size.
pub fn mask_to_rle(mask: &GrayImage) -> Vec<u32> {
    let mut runs = Vec::new();
    let mut current = false;
    let mut n = 0u32;
    for p in mask.as_raw() {
        let on = *p > incusreg_infer::MASK_INSIDE_ABOVE;
        if on != current {
            runs.push(n);
            n = 0;
            current = on;
        }
        n += 1;
    }
    runs.push(n);
    runs
}

pub fn mask_from_rle(v: &Value, width: u32, height: u32) -> Result<GrayImage, AnnotateError> {
    let runs = v
        .as_array()
        .ok_or_else(|| input("the mask must be a list of run lengths".into()))?;
    let total = width as u64 * height as u64;
    let mut data = Vec::with_capacity(total as usize);
    let mut on = false;
    for r in runs {
        let n = r
            .as_u64()
            .ok_or_else(|| input("the mask's run lengths must be counts".into()))?;
        if data.len() as u64 + n > total {
            return Err(input(format!(
                "the mask's runs cover more than the frame's {width}×{height} pixels"
            )));
        }
        data.resize(data.len() + n as usize, if on { 255 } else { 0 });
        on = !on;
    }
    if data.len() as u64 != total {
        return Err(input(format!(
            "the mask's runs cover {} pixels, the frame has {width}×{height}",
            data.len()
        )));
    }
    Ok(GrayImage::from_raw(width, height, data).expect("the size was checked"))
}

/// The annotation as the page sends and receives it (without the mask, which travels as RLE).
pub fn annotation_json(a: &Annotation, scene: &Scene) -> Value {
    json!({
        "pose": pose_to_json(&a.pose),
        "pairs": a.pairs.iter().map(|p| pair_to_json(p, scene)).collect::<Vec<_>>(),
        "view": view_to_json(&a.view),
        "auto": a.auto,
        "pnp": a.pnp,
        "review": a.review,
    })
}

/// Parse what the page sends to save: pose, pairs, view, auto, pnp, and the mask's runs.
pub fn annotation_from_json(
    v: &Value,
    scene: &Scene,
    width: u32,
    height: u32,
    review: Option<Value>,
) -> Result<Annotation, AnnotateError> {
    if !v.is_object() {
        return Err(input("expected a JSON object".into()));
    }
    Ok(Annotation {
        pose: pose_from_json(&v["pose"])?,
        pairs: pairs_from_json(&v["pairs"], scene)?,
        view: view_from_json(&v["view"])?,
        auto: optional_object(&v["auto"], "auto")?,
        pnp: optional_object(&v["pnp"], "pnp")?,
        review,
        mask: mask_from_rle(&v["mask"], width, height)?,
    })
}

/// What a case folder holds of an annotation: `annotation.json` (pairs, view, ...) and the pose
/// file, `hand_mask.png`; `start` when the case holds no pose.
pub fn load_annotation(
    folder: &CaseFolder,
    scene: &Scene,
    k: &Intrinsics,
    start: Option<Pose>,
) -> Result<Annotation, AnnotateError> {
    let (w, h) = (k.width, k.height);
    let mask = match folder.read(CaseFile::HandMask)? {
        Some(bytes) => {
            let p = folder.path(CaseFile::HandMask);
            let m = decode_image(&bytes, &p.display().to_string())?.to_luma8();
            if m.dimensions() != (w, h) {
                return Err(input(format!(
                    "{} is {}×{}, the frame is {w}×{h}",
                    p.display(),
                    m.width(),
                    m.height()
                )));
            }
            // Binary, as the loaders threshold it.
            GrayImage::from_fn(w, h, |x, y| {
                image::Luma([
                    if m.get_pixel(x, y).0[0] > incusreg_infer::MASK_INSIDE_ABOVE {
                        255
                    } else {
                        0
                    },
                ])
            })
        }
        None => GrayImage::new(w, h),
    };
    let pose_file = match folder.read(CaseFile::PoseText)? {
        Some(bytes) => {
            let p = folder.path(CaseFile::PoseText);
            let text = String::from_utf8(bytes)
                .map_err(|_| input(format!("{}: not text", p.display())))?;
            Some(Pose::from_text(&text, &p).map_err(|e| input(e.to_string()))?)
        }
        None => None,
    };
    let mut a = Annotation {
        pose: pose_file
            .or(start)
            .unwrap_or_else(|| default_pose(scene.ossicles(), k)),
        pairs: Vec::new(),
        view: View::default(),
        auto: None,
        pnp: None,
        review: None,
        mask,
    };
    if let Some(bytes) = folder.read(CaseFile::Annotation)? {
        let p = folder.path(CaseFile::Annotation);
        let bad = |e: String| input(format!("{}: {e}", p.display()));
        let v: Value =
            serde_json::from_slice(&bytes).map_err(|e| bad(format!("not valid JSON ({e})")))?;
        a.pairs = pairs_from_json(&v["pairs"], scene).map_err(|e| bad(e.to_string()))?;
        a.view = view_from_json(&v["view"]).map_err(|e| bad(e.to_string()))?;
        a.auto = optional_object(&v["auto"], "auto").map_err(|e| bad(e.to_string()))?;
        a.pnp = optional_object(&v["pnp"], "pnp").map_err(|e| bad(e.to_string()))?;
        a.review = optional_object(&v["review"], "review").map_err(|e| bad(e.to_string()))?;
    }
    Ok(a)
}

/// Write the case: the frame, meshes and camera where the case does not hold them yet, then the
/// pose (4×4 text and BOP JSON), the mask and `annotation.json`. Returns the files written.
pub fn save_case(
    folder: &CaseFolder,
    frame: &mut Frame,
    scene: &Scene,
    camera: &mut Camera,
    a: &Annotation,
) -> Result<Vec<&'static str>, AnnotateError> {
    let mut written = Vec::new();
    if frame.write {
        folder.write(CaseFile::Frame, &frame.png)?;
        frame.write = false;
        written.push(CaseFile::Frame.name());
    }
    for m in &scene.meshes {
        if let Some(obj) = &m.obj_to_write
            && folder.resolve(m.role.file())?.is_none()
        {
            folder.write(m.role.file(), obj)?;
            written.push(m.role.file().name());
        }
    }
    if camera.write {
        let text = json_text(
            &camera_json(&camera.intrinsics),
            &folder.path(CaseFile::Camera),
        )?;
        folder.write(CaseFile::Camera, text.as_bytes())?;
        camera.write = false;
        written.push(CaseFile::Camera.name());
    }
    let k = camera.intrinsics;
    folder.write(CaseFile::PoseText, a.pose.to_text().as_bytes())?;
    let mut bop = a.pose.to_bop_json();
    bop["cam_K"] = json!([k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0]);
    bop["width"] = json!(k.width);
    bop["height"] = json!(k.height);
    bop["rgb"] = json!(CaseFile::Frame.name());
    bop["model"] = json!(CaseFile::Ossicles.name());
    let text = json_text(&bop, &folder.path(CaseFile::PoseBop))?;
    folder.write(CaseFile::PoseBop, text.as_bytes())?;
    folder.write(CaseFile::HandMask, &encode_png_gray(&a.mask))?;
    let mut doc = annotation_json(a, scene);
    doc["version"] = json!(1);
    doc["tool"] = json!("incusreg annotate");
    doc["mask_pixels"] = json!(
        a.mask
            .as_raw()
            .iter()
            .filter(|&&p| p > incusreg_infer::MASK_INSIDE_ABOVE)
            .count()
    );
    let text = json_text(&doc, &folder.path(CaseFile::Annotation))?;
    folder.write(CaseFile::Annotation, text.as_bytes())?;
    written.extend([
        CaseFile::PoseText.name(),
        CaseFile::PoseBop.name(),
        CaseFile::HandMask.name(),
        CaseFile::Annotation.name(),
    ]);
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mask_runs_round_trip_and_are_checked() {
        let mut m = GrayImage::new(7, 3);
        for (x, y) in [(0, 0), (1, 0), (6, 1), (0, 2), (3, 2)] {
            m.put_pixel(x, y, image::Luma([255]));
        }
        let rle = mask_to_rle(&m);
        assert_eq!(rle[0], 0);
        assert_eq!(mask_from_rle(&json!(rle), 7, 3).unwrap(), m);
        assert!(mask_from_rle(&json!([22]), 7, 3).is_err());
        assert!(mask_from_rle(&json!([20]), 7, 3).is_err());
        assert!(mask_from_rle(&json!([-1]), 7, 3).is_err());
        assert!(mask_from_rle(&json!("x"), 7, 3).is_err());
    }

    #[test]
    fn an_over_large_frame_is_refused_from_its_header() {
        // 20,000 × 1 black pixels: a small file whose side is beyond the decoder's limit.
        let mut png = Vec::new();
        image::ImageEncoder::write_image(
            image::codecs::png::PngEncoder::new(&mut png),
            &vec![0u8; 20_000],
            20_000,
            1,
            image::ExtendedColorType::L8,
        )
        .unwrap();
        let e = decode_rgb(&png, "wide.png").unwrap_err();
        assert!(e.is_input(), "{e}");
        assert!(
            e.to_string()
                .starts_with("wide.png: the image is larger than this tool decodes"),
            "{e}"
        );
    }

    #[test]
    fn a_non_finite_number_is_never_written_as_null() {
        let t = [0.0, f64::NAN, 400.0];
        let e = json_text(&json!({"cam_t_m2c": t}), Path::new("case/gt_bop.json")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "case/gt_bop.json: the output's cam_t_m2c is not a finite number"
        );
        assert_eq!(
            json_text(&json!({"x": 1.5}), Path::new("a.json")).unwrap(),
            "{\n  \"x\": 1.5\n}\n"
        );
    }
}
