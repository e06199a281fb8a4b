//! Argument conversions shared by the subcommands that run the networks (`pose`, `eval`, `demo`).

use std::path::PathBuf;

use incusreg_infer::select::{Mode, SelectOptions};
use incusreg_infer::{
    AtlasMap, Estimator, EstimatorOptions, InferError, ModelSource, PriorSource, SessionOptions,
};
use serde_json::json;

use crate::CliError;

/// `--refine`: render-and-compare selection among pose hypotheses and refinement of the winner.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RefineArg {
    /// Keep the robust PnP pose.
    Off,
    /// Score every hypothesis, refine the best (a few tens of ms).
    Fast,
    /// Also perturbations; refine every hypothesis (slower).
    Thorough,
}

impl RefineArg {
    /// The selection settings, with the prior's weight and the number of hypotheses refined in
    /// the fast mode when given (else the defaults).
    pub fn select_options(
        self,
        prior_weight: Option<f64>,
        refine_top: Option<usize>,
        silhouette_weight: Option<f64>,
        rendered_beyond_weight: Option<f64>,
        visible_silhouette: bool,
    ) -> Option<SelectOptions> {
        let mode = match self {
            RefineArg::Off => return None,
            RefineArg::Fast => Mode::Fast,
            RefineArg::Thorough => Mode::Thorough,
        };
        let mut o = SelectOptions {
            mode,
            ..SelectOptions::default()
        };
        if let Some(w) = prior_weight {
            o.score.prior_weight = w;
        }
        if let Some(n) = refine_top {
            o.refine_top = n;
        }
        if let Some(w) = silhouette_weight {
            o.refine.silhouette_weight = w;
        }
        if let Some(w) = rendered_beyond_weight {
            o.score.rendered_beyond_weight = w;
        }
        o.score.amodal = !visible_silhouette;
        Some(o)
    }
}

/// `--prior`: the viewing prior that ranks pose hypotheses (with `--refine`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PriorArg {
    /// The prior of the model's training cases, stored in its metadata (none if it has none).
    Model,
    /// No prior: hypotheses are ranked by the images alone.
    Off,
}

/// Write a mesh: a failure to write is a run-time error (exit 1), an unwritable mesh or format
/// bad input (exit 2).
pub fn write_mesh(path: &std::path::Path, mesh: &incusreg_mesh::Mesh) -> Result<(), CliError> {
    incusreg_mesh::write_mesh(path, mesh).map_err(|e| {
        if e.is_io() {
            CliError::runtime(e)
        } else {
            CliError::input(e)
        }
    })
}

/// Bad input (exit 2) or a failure at run time (exit 1), as the inference crate classifies it.
pub fn infer_err(e: InferError) -> CliError {
    if e.is_input() {
        CliError::input(e)
    } else {
        CliError::runtime(e)
    }
}

/// The networks, map, threads and pose refinement of the subcommands that run the pipeline.
#[derive(clap::Args, Debug, Clone)]
pub struct NetworkArgs {
    /// Coordinate-map network (ONNX) instead of the built-in one.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Locator network (ONNX) instead of the built-in one.
    #[arg(long)]
    pub locator: Option<PathBuf>,
    /// The atlas map (`map-mesh` JSON) the coordinate-map network was trained on, instead of the
    /// built-in one.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// ONNX Runtime threads per operator (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Render-and-compare selection among pose hypotheses and refinement of the winner (the
    /// output then names the winning hypothesis, its score and the runner-up's margin).
    #[arg(long, value_enum, default_value_t = RefineArg::Off)]
    pub refine: RefineArg,
    /// The viewing prior (used with --refine).
    #[arg(long, value_enum, default_value_t = PriorArg::Model)]
    pub prior: PriorArg,
    /// Weight of the prior's MAP term against the images' (default 0.05: a hypothesis one σ
    /// from the mean axis pays as much as a 2.5 % worse silhouette IoU).
    #[arg(long, value_parser = parse_weight)]
    pub prior_weight: Option<f64>,
    /// With --refine fast: refine the best N hypotheses instead of the best one (each ≈ one LM
    /// refinement more; thorough refines all).
    #[arg(long, value_parser = parse_count)]
    pub refine_top: Option<usize>,
    /// Weight of the refinement's contour term (rendered outline onto the predicted silhouette)
    /// against its (μ, ν) term (default 1; 0 refines on (μ, ν) alone).
    #[arg(long, value_parser = parse_weight)]
    pub silhouette_weight: Option<f64>,
    /// Weight, in the silhouette score, of rendered incus pixels the network did not see (1: the
    /// IoU; below 1 the render may extend beyond the silhouette, where tissue can hide the incus).
    #[arg(long, value_parser = parse_weight)]
    pub rendered_beyond_weight: Option<f64>,
    /// With a model that predicts the amodal silhouette (the incus hidden by tissue or not):
    /// compare the render with its visibility instead.
    #[arg(long)]
    pub visible_silhouette: bool,
    /// Test-time augmentation: average the coordinate-map network over the 8 rotations and
    /// flips of the crop (8 network runs per frame).
    #[arg(long)]
    pub tta: bool,
    /// Without --mask / --bbox: try up to N of the locator's blobs, most confident (highest mean
    /// probability) first, until the coordinate-map network sees an incus in the crop (1: the
    /// most confident blob only).
    #[arg(long, value_parser = parse_count, default_value_t = 3)]
    pub locate_candidates: usize,
    /// With --mask: the mask is the visible incus itself (it replaces the network's visibility
    /// instead of only restricting it).
    #[arg(long)]
    pub mask_is_silhouette: bool,
}

fn parse_count(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(format!("{s:?} is not a count ≥ 1")),
    }
}

/// The comma-separated numbers of an option's value (`None` when one is not a number).
pub fn parse_numbers(s: &str) -> Option<Vec<f64>> {
    s.split(',').map(|p| p.trim().parse::<f64>().ok()).collect()
}

pub fn parse_weight(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(w) if w.is_finite() && w >= 0.0 => Ok(w),
        _ => Err(format!("{s:?} is not a finite weight ≥ 0")),
    }
}

/// The pose step's settings as the reports state them. `per_frame_depth`: every frame had its own
/// measured depth (`eval --measured-depth`), which the report states apart.
pub fn pipeline_json(estimator: &Estimator, per_frame_depth: bool) -> serde_json::Value {
    let o = estimator.options();
    let measured = |r: &SelectOptions| per_frame_depth || r.score.depth.is_some();
    json!({
        "refine": o.refine.as_ref().map(|r| format!("{:?}", r.mode).to_lowercase()).unwrap_or_else(|| "off".into()),
        "tta": o.tta,
        "locate_candidates": o.locate_candidates,
        "mask_is_silhouette": o.mask_is_silhouette,
        "prior_weight": o.refine.as_ref().map(|r| r.score.prior_weight),
        "refine_top": o.refine.as_ref().map(|r| r.refine_top),
        "silhouette_weight": o.refine.as_ref().map(|r| r.refine.silhouette_weight),
        "rendered_beyond_weight": o.refine.as_ref().map(|r| r.score.rendered_beyond_weight),
        "silhouette": o.refine.as_ref().map(|r| if r.score.uses_amodal_with(measured(r)) && estimator.coordmap_meta().amodal { "amodal" } else { "visible" }),
        "depth": o.refine.as_ref().and_then(|r| r.score.depth).filter(|_| !per_frame_depth).map(|d| json!({"mm": d.depth_mm, "sigma": d.sigma})),
        "prior": estimator.prior().filter(|_| o.refine.is_some()).map(|p| {
            let mut j = p.to_json();
            j["source"] = json!(match o.prior {
                PriorSource::Model => "model",
                PriorSource::Given(_) => "given",
                PriorSource::Off => "off",
            });
            j
        }),
    })
}

/// Load the estimator; returns it with the coordinate-map model's source (for reports).
pub fn load_estimator(args: &NetworkArgs) -> Result<(Estimator, ModelSource), CliError> {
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
    let options = EstimatorOptions {
        session: SessionOptions {
            intra_threads: args.threads,
            python_prefixes: Vec::new(),
        },
        refine: args.refine.select_options(
            args.prior_weight,
            args.refine_top,
            args.silhouette_weight,
            args.rendered_beyond_weight,
            args.visible_silhouette,
        ),
        prior: match args.prior {
            PriorArg::Model => PriorSource::Model,
            PriorArg::Off => PriorSource::Off,
        },
        tta: args.tta,
        locate_candidates: args.locate_candidates,
        mask_is_silhouette: args.mask_is_silhouette,
        ..EstimatorOptions::default()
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
