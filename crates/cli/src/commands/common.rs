//! Argument conversions shared by the subcommands that run the networks (`pose`, `eval`, `demo`).

use std::path::PathBuf;

use incusreg_infer::refine::{Mode, SelectOptions};
use incusreg_infer::{
    AtlasMap, Estimator, EstimatorOptions, InferError, ModelSource, SessionOptions,
};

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
    pub fn select_options(self) -> Option<SelectOptions> {
        let mode = match self {
            RefineArg::Off => return None,
            RefineArg::Fast => Mode::Fast,
            RefineArg::Thorough => Mode::Thorough,
        };
        Some(SelectOptions {
            mode,
            ..SelectOptions::default()
        })
    }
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
        refine: args.refine.select_options(),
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
