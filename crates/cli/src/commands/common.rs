//! Argument conversions shared by the subcommands that run the networks (`pose`, `eval`, `demo`),
//! and the check of the files the commands write.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use incusreg_infer::{
    AtlasFit, AtlasMap, Estimator, EstimatorOptions, EstimatorSettings, FitOptions, FitTemplate,
    InferError, ModelSource, PreparedPatient, PriorSource, RefineMode, cache_dir_of,
};
use incusreg_pnp::Intrinsics;

use crate::CliError;

/// Write a mesh: a failure to write is a run-time error (exit 1), an unwritable mesh or format
/// bad input (exit 2).
pub fn write_mesh(path: &Path, mesh: &incusreg_mesh::Mesh) -> Result<(), CliError> {
    incusreg_mesh::write_mesh(path, mesh).map_err(|e| {
        if e.is_io() {
            CliError::runtime(e)
        } else {
            CliError::input(e)
        }
    })
}

/// What an output file holds, for [`check_output`].
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum OutputKind {
    /// Text (JSON): written as such whatever the name.
    Text,
    /// An 8-bit RGB image: the name's extension picks the encoder.
    Image,
}

/// Refuse an output that cannot be written (bad input) before any work, so that a typo costs a
/// second, not the run: its folder missing, the path a folder, an image named with an extension of
/// no type this build encodes, or a file the folder (or the file's own permissions) will not let
/// be written. That last is tried, not inferred from mode bits (root, ACLs, read-only mounts): an
/// existing file is opened to append, which changes nothing; a new one is created and removed.
pub fn check_output(path: &Path, kind: OutputKind) -> Result<(), CliError> {
    if path.as_os_str().is_empty() {
        return Err(CliError::input("an output path is empty"));
    }
    let bad = |problem: String| CliError::input(format!("{}: {problem}", path.display()));
    if path.is_dir() {
        return Err(bad("is a folder, not a file".into()));
    }
    if path.file_name().is_none() {
        return Err(bad("names no file".into()));
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        if !dir.exists() {
            return Err(bad(format!("the folder {} does not exist", dir.display())));
        }
        if !dir.is_dir() {
            return Err(bad(format!("{} is not a folder", dir.display())));
        }
    }
    if kind == OutputKind::Image
        && !image::ImageFormat::from_path(path).is_ok_and(|f| f.writing_enabled())
    {
        let problem = match path.extension() {
            Some(ext) => format!(
                "cannot write an image of type {}",
                incusreg_io::quoted(&ext.to_string_lossy())
            ),
            None => "cannot write an image without an extension naming its type".into(),
        };
        return Err(bad(format!("{problem} ({})", image_types())));
    }
    let probe = match path.exists() {
        true => std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map(drop),
        false => std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .and_then(|f| {
                drop(f);
                std::fs::remove_file(path)
            }),
    };
    probe.map_err(|e| bad(format!("cannot be written ({e})")))
}

/// The image types this build encodes, PNG first: `use .png, .jpg, .bmp or .tiff`.
fn image_types() -> String {
    let mut formats: Vec<image::ImageFormat> = image::ImageFormat::all()
        .filter(|f| f.writing_enabled() && !f.extensions_str().is_empty())
        .collect();
    formats.sort_by_key(|&f| f != image::ImageFormat::Png);
    let names: Vec<String> = formats
        .iter()
        .map(|f| format!(".{}", f.extensions_str()[0]))
        .collect();
    match names.split_last() {
        Some((last, [])) => format!("use {last}"),
        Some((last, rest)) => format!("use {} or {last}", rest.join(", ")),
        None => "this build encodes no image type".into(),
    }
}

/// The flag of a library option: its name with dashes.
fn flag(option: &str) -> String {
    format!("--{}", option.replace('_', "-"))
}

/// Bad input (exit 2) or a failure at run time (exit 1), as the inference crate classifies it;
/// errors about an option name its flag.
pub fn infer_err(e: InferError) -> CliError {
    match &e {
        InferError::InvalidOption {
            option,
            value,
            expected,
        } => CliError::input(format!("{} {value}: expected {expected}", flag(option))),
        InferError::NeedsRefinement { option, why } => {
            CliError::input(format!("{} needs --refine ({why})", flag(option)))
        }
        InferError::MissingBuiltin { option, .. } => {
            CliError::input(format!("{e}; pass {} FILE", flag(option)))
        }
        _ if e.is_input() => CliError::input(e),
        _ => CliError::runtime(e),
    }
}

/// A clap parser of one of the library's named choices (`CHOICES`: name, help), through its
/// `FromStr`.
pub fn choices<T>(
    choices: &'static [(&'static str, &'static str)],
) -> impl TypedValueParser<Value = T>
where
    T: FromStr + Clone + Send + Sync + 'static,
{
    PossibleValuesParser::new(
        choices
            .iter()
            .map(|&(name, help)| PossibleValue::new(name).help(help)),
    )
    .map(|s| {
        s.parse::<T>()
            .unwrap_or_else(|_| unreachable!("{s:?} is one of the choices"))
    })
}

/// The help section of the tuning weights: options a user rarely sets.
pub const TUNING: &str = "Tuning (the defaults are the measured choices)";

/// The help section of options that hand the pipeline parts of the truth.
pub const DIAGNOSTICS: &str = "Diagnostics (from the truth: bounds, not results)";

/// The pipeline's mode of `pose` and `eval`: test-time augmentation and refinement (`track`
/// chooses both itself, per frame).
#[derive(clap::Args, Debug, Clone)]
pub struct ModeArgs {
    /// Test-time augmentation: average the coordinate-map network over the 8 rotations and
    /// flips of the crop (8 network runs per frame).
    #[arg(long, help_heading = "Network")]
    pub tta: bool,
    /// Render-and-compare selection among pose hypotheses and refinement of the winner (the
    /// output then names the winning hypothesis, its score and the runner-up's margin).
    #[arg(long, default_value = "off", value_parser = choices::<RefineMode>(&RefineMode::CHOICES), help_heading = "Refinement")]
    pub refine: RefineMode,
}

impl ModeArgs {
    /// The pipeline's options: `network`'s settings in this mode, validated.
    pub fn options(&self, network: &NetworkArgs) -> Result<EstimatorOptions, CliError> {
        EstimatorSettings {
            tta: self.tta,
            refine: self.refine,
            ..network.settings()
        }
        .options(incusreg_infer::SessionOptions::default())
        .map_err(infer_err)
    }
}

/// The networks, map, threads and refinement weights of the subcommands that run the pipeline:
/// the options of [`EstimatorSettings`] but its mode ([`ModeArgs`]), named alike
/// (`--prior-weight` ↔ `prior_weight`).
#[derive(clap::Args, Debug, Clone)]
pub struct NetworkArgs {
    /// Coordinate-map network (ONNX) instead of the built-in one.
    #[arg(long, help_heading = "Network")]
    pub model: Option<PathBuf>,
    /// Locator network (ONNX) instead of the built-in one.
    #[arg(long, help_heading = "Network")]
    pub locator: Option<PathBuf>,
    /// The atlas map (`map-mesh` JSON) the coordinate-map network was trained on, instead of the
    /// built-in one.
    #[arg(long, help_heading = "Network")]
    pub map: Option<PathBuf>,
    /// ONNX Runtime threads per operator (default: one per core).
    #[arg(long, help_heading = "Network")]
    pub threads: Option<usize>,
    /// Without --mask / --bbox: try up to N of the locator's blobs, most confident (highest mean
    /// probability) first, until the coordinate-map network sees an incus in the crop (1: the
    /// most confident blob only).
    #[arg(long, value_name = "N", default_value_t = EstimatorSettings::default().locate_candidates, help_heading = "Network")]
    pub locate_candidates: usize,
    /// With --mask: the mask is the visible incus itself (it replaces the network's visibility
    /// instead of only restricting it).
    #[arg(long, help_heading = "Network")]
    pub mask_is_silhouette: bool,
    /// The viewing prior that ranks the hypotheses (with --refine).
    #[arg(long, default_value = "model", value_parser = choices::<PriorSource>(&PriorSource::CHOICES), help_heading = "Refinement")]
    pub prior: PriorSource,
    /// With a model that predicts the amodal silhouette (the incus hidden by tissue or not):
    /// compare the render with its visibility instead.
    #[arg(long, help_heading = "Refinement")]
    pub visible_silhouette: bool,
    /// With --refine: weight of the prior's MAP term against the images' (the default:
    /// a hypothesis one σ from the mean axis pays as much as a 2.5 % worse silhouette IoU).
    #[arg(long, value_name = "W", allow_negative_numbers = true, default_value_t = EstimatorSettings::default().prior_weight, help_heading = TUNING)]
    pub prior_weight: f64,
    /// With --refine fast: refine the best N hypotheses instead of the best one (each
    /// ≈ one LM refinement more; thorough refines all).
    #[arg(long, value_name = "N", default_value_t = EstimatorSettings::default().refine_top, help_heading = TUNING)]
    pub refine_top: usize,
    /// With --refine: weight of the refinement's contour term (rendered outline onto
    /// the predicted silhouette) against its (μ, ν) term (0 refines on (μ, ν) alone).
    #[arg(long, value_name = "W", allow_negative_numbers = true, default_value_t = EstimatorSettings::default().silhouette_weight, help_heading = TUNING)]
    pub silhouette_weight: f64,
    /// With --refine: weight, in the silhouette score, of rendered incus pixels the
    /// network did not see (1: the IoU; below 1 the render may extend beyond the silhouette,
    /// where tissue can hide the incus).
    #[arg(long, value_name = "W", allow_negative_numbers = true, default_value_t = EstimatorSettings::default().rendered_beyond_weight, help_heading = TUNING)]
    pub rendered_beyond_weight: f64,
    /// A pixel is the incus where the network's (and the locator's) probability exceeds this.
    #[arg(long, value_name = "P", allow_negative_numbers = true, default_value_t = EstimatorSettings::default().mask_threshold, help_heading = TUNING)]
    pub mask_threshold: f32,
    /// How far ((μ, ν) units) a prediction may lie outside the mapped region and still be
    /// snapped onto it.
    #[arg(long, value_name = "D", allow_negative_numbers = true, default_value_t = EstimatorSettings::default().uv_tolerance, help_heading = TUNING)]
    pub uv_tolerance: f64,
}

impl NetworkArgs {
    /// The settings of these options, without test-time augmentation or refinement.
    pub fn settings(&self) -> EstimatorSettings {
        EstimatorSettings {
            threads: self.threads,
            mask_threshold: self.mask_threshold,
            uv_tolerance: self.uv_tolerance,
            tta: false,
            refine: RefineMode::Off,
            prior: self.prior,
            prior_weight: self.prior_weight,
            refine_top: self.refine_top,
            silhouette_weight: self.silhouette_weight,
            rendered_beyond_weight: self.rendered_beyond_weight,
            visible_silhouette: self.visible_silhouette,
            locate_candidates: self.locate_candidates,
            mask_is_silhouette: self.mask_is_silhouette,
        }
    }
}

/// The comma-separated numbers of an option's value (`None` when one is not a number).
pub fn parse_numbers(s: &str) -> Option<Vec<f64>> {
    s.split(',').map(|p| p.trim().parse::<f64>().ok()).collect()
}

/// Load the estimator of `args`' networks and map with `options`; returns it with the
/// coordinate-map model's source (for reports).
pub fn load_estimator(
    args: &NetworkArgs,
    options: EstimatorOptions,
) -> Result<(Estimator, ModelSource), CliError> {
    let coordmap = match &args.model {
        Some(p) => ModelSource::File(p.clone()),
        None => Estimator::builtin_coordmap().map_err(infer_err)?,
    };
    let map: (AtlasMap, String) = match &args.map {
        Some(p) => (
            AtlasMap::read(p).map_err(infer_err)?,
            p.display().to_string(),
        ),
        None => Estimator::builtin_map().map_err(infer_err)?,
    };
    let estimator = Estimator::new(
        &coordmap,
        args.locator.clone().map(ModelSource::File),
        map,
        options,
    )
    .map_err(infer_err)?;
    Ok((estimator, coordmap))
}

/// How `pose`, `track` and `eval` treat a patient mesh that is not in atlas correspondence.
#[derive(clap::Args, Debug, Clone)]
pub struct FitArgs {
    /// Refuse a mesh that is not in atlas correspondence instead of fitting the atlas to it on
    /// the fly (the fit is cached beside the mesh, `atlas-fit-KEY.obj`; see `incusreg fit-atlas`)
    #[arg(long, help_heading = "Input")]
    pub no_fit: bool,
    /// The template of the on-the-fly fit (an atlas-topology ossicles mesh, as `fit-atlas
    /// --template`) instead of the built-in mean shape
    #[arg(
        long,
        value_name = "MESH",
        conflicts_with = "no_fit",
        help_heading = "Input"
    )]
    pub fit_template: Option<PathBuf>,
}

impl FitArgs {
    pub fn policy(&self) -> Result<AtlasFit, CliError> {
        if self.no_fit {
            return Ok(AtlasFit::Refuse);
        }
        let Some(path) = &self.fit_template else {
            return Ok(AtlasFit::builtin());
        };
        let mesh = incusreg_mesh::read_mesh(path).map_err(CliError::input)?;
        let template = FitTemplate::from_atlas_mesh(mesh, path.display().to_string())
            .map_err(CliError::input)?;
        Ok(AtlasFit::Fit {
            template: Box::new(template),
            options: FitOptions::default(),
        })
    }
}

/// Prepare the patient from `path` (read as `mesh`), fitting it to the atlas first when `fit`
/// says so; the fit's progress and outcome go to stderr.
pub fn prepare_patient(
    estimator: &Estimator,
    mesh: &incusreg_mesh::Mesh,
    path: &Path,
    fit: &FitArgs,
) -> Result<PreparedPatient, CliError> {
    let mut progress = |stage: &str| eprintln!("{}: fitting the atlas: {stage}", path.display());
    let prepared = estimator
        .prepare_fitted(
            mesh,
            &path.display().to_string(),
            &cache_dir_of(path),
            &fit.policy()?,
            &mut progress,
        )
        .map_err(infer_err)?;
    if let Some(note) = &prepared.note {
        eprintln!("{note}");
    }
    Ok(prepared)
}

/// A progress bar on stderr for `count` frames, when stderr is a terminal; `tail` follows the
/// position and rate (an indicatif template: `eta {eta}`, `{msg}`).
pub fn frames_progress(count: usize, tail: &str) -> Option<indicatif::ProgressBar> {
    use std::io::IsTerminal;
    std::io::stderr().is_terminal().then(|| {
        let bar = indicatif::ProgressBar::new(count as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "{{bar:40}} {{pos}}/{{len}} frames, {{per_sec}}, {tail}"
            ))
            .expect("a valid template"),
        );
        bar
    })
}

/// The `camera` record of a pose or track document: the intrinsics the poses were solved with
/// (what a reader needs to reproject them; BOP keeps them beside the poses too) and where they came
/// from. Without `--camera` each frame gets the microscope default for its size; the first frame's
/// is written (`None`: no frame was read).
pub fn camera_record(
    given: Option<(&Intrinsics, &Path)>,
    first_frame: Option<&Intrinsics>,
) -> serde_json::Value {
    let (k, source) = match given {
        Some((k, path)) => (Some(k), path.display().to_string()),
        None => (
            first_frame,
            "default: f = 50,000 px, principal point at the frame's centre (no --camera), \
             for the first frame's size"
                .to_string(),
        ),
    };
    let mut v = k.map_or_else(|| serde_json::json!({}), |k| k.to_json());
    v["source"] = serde_json::Value::String(source);
    v
}
