//! What the server serves: one case, or the frames of a review, and the operations the page asks
//! for on them (render, pick, solve, auto, save, decide), each taking and giving JSON.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use image::GrayImage;
use incusreg_io::json;
use serde_json::Value;

use crate::AnnotateError;
use crate::auto::Auto;
use crate::case::{
    Annotation, Camera, CaseInputs, Frame, MeshRole, Scene, annotation_from_json, annotation_json,
    case_camera, json_text, load_annotation, load_frame, load_scene, mask_from_rle, mask_to_rle,
    pairs_from_json, pose_from_json, pose_to_json,
};
use crate::folder::{CaseFile, CaseFolder};
use crate::overlay::{Layer, render_layer};
use crate::pick::pick;
use crate::register::solve;
use crate::review::{ReviewFrame, Status, decisions_json, read_pose_output, restore_decisions};

enum Mode {
    Single {
        frame: Option<PathBuf>,
    },
    Review {
        source: PathBuf,
        frames: Vec<ReviewFrame>,
    },
}

/// A case as the page works on it.
struct Loaded {
    folder: CaseFolder,
    frame: Frame,
    camera: Camera,
    annotation: Annotation,
}

pub struct Workspace {
    /// The case (single mode) or the folder of the review's cases.
    root: CaseFolder,
    scene: Arc<Scene>,
    mode: Mode,
    current: Option<(usize, Loaded)>,
    auto: Auto,
}

fn input(m: impl Into<String>) -> AnnotateError {
    AnnotateError::Input(m.into())
}

/// The `slot` of a request: which frame of a review (always 0 for one case).
fn slot_of(v: &Value) -> Result<usize, AnnotateError> {
    match &v["slot"] {
        Value::Null => Ok(0),
        s => s
            .as_u64()
            .map(|s| s as usize)
            .ok_or_else(|| input("slot must be a frame index")),
    }
}

fn show_of(v: &Value) -> Result<[bool; 3], AnnotateError> {
    let mut show = [true; 3];
    if v["show"].is_null() {
        return Ok(show);
    }
    for role in MeshRole::ALL {
        match &v["show"][role.key()] {
            Value::Null => {}
            Value::Bool(b) => show[role.index()] = *b,
            _ => return Err(input(format!("show.{} must be true or false", role.key()))),
        }
    }
    Ok(show)
}

impl Workspace {
    /// One case: `dir` with what the command line names. The case is loaded now, so a bad input
    /// stops the command before the server starts.
    pub fn open_case(dir: &Path, inputs: &CaseInputs) -> Result<Workspace, AnnotateError> {
        let root = CaseFolder::create(dir, &inputs.named_files())?;
        let scene = Arc::new(load_scene(Some(&root), inputs)?);
        let mut w = Workspace {
            root,
            scene,
            mode: Mode::Single {
                frame: inputs.frame.clone(),
            },
            current: None,
            auto: Auto::default(),
        };
        w.loaded(0)?;
        Ok(w)
    }

    /// A review of the `pose` output `source`; accepted frames become cases in `dir`.
    pub fn open_review(
        dir: &Path,
        source: &Path,
        inputs: &CaseInputs,
    ) -> Result<Workspace, AnnotateError> {
        let mut frames = read_pose_output(source)?;
        let mut named = inputs.named_files();
        named.extend(frames.iter().filter_map(|f| f.path.canonicalize().ok()));
        let root = CaseFolder::create(dir, &named)?;
        restore_decisions(&root, &mut frames)?;
        let scene = Arc::new(load_scene(None, inputs)?);
        let mut w = Workspace {
            root,
            scene,
            mode: Mode::Review {
                source: source.to_path_buf(),
                frames,
            },
            current: None,
            auto: Auto::default(),
        };
        w.loaded(0)?;
        Ok(w)
    }

    pub fn root(&self) -> &Path {
        self.root.root()
    }

    fn slots(&self) -> usize {
        match &self.mode {
            Mode::Single { .. } => 1,
            Mode::Review { frames, .. } => frames.len(),
        }
    }

    fn loaded(&mut self, slot: usize) -> Result<&mut Loaded, AnnotateError> {
        if slot >= self.slots() {
            return Err(input(format!(
                "no frame {slot} (there are {})",
                self.slots()
            )));
        }
        if self.current.as_ref().is_none_or(|(s, _)| *s != slot) {
            let (folder, given, start, review) = match &self.mode {
                Mode::Single { frame } => (self.root.clone(), frame.clone(), None, None),
                Mode::Review { source, frames } => {
                    let f = &frames[slot];
                    (
                        self.root.planned(&f.case),
                        Some(f.path.clone()),
                        f.pose,
                        Some(json!({
                            "source": source.display().to_string(),
                            "frame": f.listed,
                        })),
                    )
                }
            };
            let frame = load_frame(&folder, given.as_deref())?;
            let camera = case_camera(
                &folder,
                &self.scene,
                frame.image.width(),
                frame.image.height(),
            )?;
            let mut annotation = load_annotation(&folder, &self.scene, &camera.intrinsics, start)?;
            if annotation.review.is_none() {
                annotation.review = review;
            }
            self.current = Some((
                slot,
                Loaded {
                    folder,
                    frame,
                    camera,
                    annotation,
                },
            ));
        }
        Ok(&mut self.current.as_mut().expect("loaded above").1)
    }

    /// The session: its mode and frames.
    pub fn session(&self) -> Value {
        match &self.mode {
            Mode::Single { .. } => json!({
                "mode": "case",
                "folder": self.root.root().display().to_string(),
                "frames": [{"name": self.root.name(), "status": null}],
            }),
            Mode::Review { source, frames } => json!({
                "mode": "review",
                "folder": self.root.root().display().to_string(),
                "source": source.display().to_string(),
                "frames": frames.iter().map(|f| json!({
                    "name": f.case, "frame": f.listed, "status": f.status.key(), "found": f.pose.is_some(),
                    // The pipeline's decision on the frame's pose (null: the output has none).
                    "trusted": f.estimate.get("trusted").and_then(Value::as_bool),
                })).collect::<Vec<_>>(),
            }),
        }
    }

    /// Everything the page needs to show and edit one frame.
    pub fn case(&mut self, slot: usize) -> Result<Value, AnnotateError> {
        let (review_pose, estimate, status) = match &self.mode {
            Mode::Single { .. } => (None, Value::Null, Value::Null),
            Mode::Review { frames, .. } => {
                let f = frames
                    .get(slot)
                    .ok_or_else(|| input(format!("no frame {slot}")))?;
                (f.pose, f.estimate.clone(), json!(f.status.key()))
            }
        };
        let scene_meshes: Vec<Value> = self
            .scene
            .meshes
            .iter()
            .map(|m| {
                json!({
                    "role": m.role.key(), "vertices": m.mesh.num_vertices(),
                    "triangles": m.mesh.num_triangles(), "origin": m.origin,
                })
            })
            .collect();
        let scene = self.scene_ref();
        let ossicles = scene.ossicles();
        let centroid = ossicles.vertex_centroid().unwrap_or([0.0; 3]);
        let extent = ossicles
            .bounding_box()
            .map(|(lo, hi)| (0..3).map(|i| hi[i] - lo[i]).fold(0.0, f64::max))
            .unwrap_or(1.0);
        let l = self.loaded(slot)?;
        let k = l.camera.intrinsics;
        let mut a = annotation_json(&l.annotation, &scene);
        a["mask"] = json!(mask_to_rle(&l.annotation.mask));
        Ok(json!({
            "slot": slot,
            "name": l.folder.name(),
            "folder": l.folder.root().display().to_string(),
            "width": k.width, "height": k.height,
            "camera": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "source": l.camera.source},
            "meshes": scene_meshes,
            "centroid": centroid,
            "extent_mm": extent,
            "saved": l.folder.resolve(CaseFile::Annotation)?.is_some(),
            "annotation": a,
            "review": {
                "status": status,
                "pipeline_pose": review_pose.as_ref().map(pose_to_json),
                "estimate": estimate,
            },
        }))
    }

    // The scene is borrowed next to a mutable `Loaded`; it is never mutated after opening.
    fn scene_ref(&self) -> Arc<Scene> {
        Arc::clone(&self.scene)
    }

    pub fn frame_png(&mut self, slot: usize) -> Result<Vec<u8>, AnnotateError> {
        Ok(self.loaded(slot)?.frame.png.clone())
    }

    pub fn render(&mut self, v: &Value) -> Result<Option<Layer>, AnnotateError> {
        let slot = slot_of(v)?;
        let pose = pose_from_json(&v["pose"])?;
        let show = show_of(v)?;
        let opacity = v["opacity"]
            .as_f64()
            .ok_or_else(|| input("opacity must be a number in [0, 1]"))?;
        let k = self.loaded(slot)?.camera.intrinsics;
        render_layer(&self.scene, show, &pose, &k, opacity)
    }

    pub fn pick(&mut self, v: &Value) -> Result<Value, AnnotateError> {
        let slot = slot_of(v)?;
        let pose = pose_from_json(&v["pose"])?;
        let show = show_of(v)?;
        let uv = v["uv"]
            .as_array()
            .filter(|a| a.len() == 2)
            .and_then(|a| Some([a[0].as_f64()?, a[1].as_f64()?]))
            .ok_or_else(|| input("uv must be two numbers"))?;
        let k = self.loaded(slot)?.camera.intrinsics;
        Ok(match pick(&self.scene, show, &pose, &k, uv[0], uv[1])? {
            None => json!({"hit": null}),
            Some((role, face, b)) => {
                let pair = crate::pick::pair(uv, (role, face, b));
                json!({"hit": {
                    "mesh": role.key(), "face": face, "barycentric": b, "point": pair.point(&self.scene),
                }})
            }
        })
    }

    pub fn pnp(&mut self, v: &Value) -> Result<Value, AnnotateError> {
        let slot = slot_of(v)?;
        let pairs = pairs_from_json(&v["pairs"], &self.scene)?;
        let k = self.loaded(slot)?.camera.intrinsics;
        let (pose, figures) = solve(&pairs, &self.scene, &k)?;
        Ok(json!({"pose": pose_to_json(&pose), "figures": figures}))
    }

    pub fn auto(&mut self, v: &Value) -> Result<Value, AnnotateError> {
        let slot = slot_of(v)?;
        let l = self.loaded(slot)?;
        let (w, h) = l.frame.image.dimensions();
        let mask: Option<GrayImage> = match &v["mask"] {
            Value::Null => None,
            m => Some(mask_from_rle(m, w, h)?),
        };
        let frame = l.frame.image.clone();
        let k = l.camera.intrinsics;
        let cache_dir = self.root.root().to_path_buf();
        let (pose, estimate) =
            self.auto
                .estimate(&self.scene, &frame, &k, mask.as_ref(), &cache_dir)?;
        Ok(json!({"pose": pose.as_ref().map(pose_to_json), "estimate": estimate}))
    }

    /// Write the case; in review mode also the frame's decision (`status`: accepted or corrected).
    pub fn save(&mut self, v: &Value) -> Result<Value, AnnotateError> {
        let slot = slot_of(v)?;
        let status = match (&self.mode, v["status"].as_str()) {
            (Mode::Single { .. }, _) => None,
            (Mode::Review { .. }, Some(s)) => match Status::from_key(s) {
                Some(s @ (Status::Accepted | Status::Corrected)) => Some(s),
                _ => {
                    return Err(input(
                        "a saved review frame's status is accepted or corrected",
                    ));
                }
            },
            (Mode::Review { .. }, None) => Some(Status::Corrected),
        };
        let scene = self.scene_ref();
        let l = self.loaded(slot)?;
        let (w, h) = l.frame.image.dimensions();
        let mut review = l.annotation.review.clone();
        if let (Some(r), Some(s)) = (review.as_mut(), status) {
            r["status"] = json!(s.key());
        }
        let a = annotation_from_json(v, &scene, w, h, review)?;
        let written = crate::case::save_case(&l.folder, &mut l.frame, &scene, &mut l.camera, &a)?;
        l.annotation = a;
        let folder = l.folder.root().display().to_string();
        if let Some(s) = status {
            self.decide_status(slot, s)?;
        }
        Ok(json!({"written": written, "folder": folder}))
    }

    /// Review mode: record a decision without writing the case (reject, or back to pending).
    pub fn decide(&mut self, v: &Value) -> Result<Value, AnnotateError> {
        let slot = slot_of(v)?;
        let status = v["status"]
            .as_str()
            .and_then(Status::from_key)
            .filter(|s| matches!(s, Status::Rejected | Status::Pending))
            .ok_or_else(|| {
                input("status must be rejected or pending (accepting saves the case)")
            })?;
        self.decide_status(slot, status)?;
        Ok(self.session())
    }

    fn decide_status(&mut self, slot: usize, status: Status) -> Result<(), AnnotateError> {
        let Mode::Review { source, frames } = &mut self.mode else {
            return Err(input("decisions are for review mode (--review)"));
        };
        let f = frames
            .get_mut(slot)
            .ok_or_else(|| input(format!("no frame {slot}")))?;
        f.status = status;
        let text = json_text(
            &decisions_json(source, frames),
            &self.root.path(CaseFile::Review),
        )?;
        self.root.write(CaseFile::Review, text.as_bytes())
    }
}
