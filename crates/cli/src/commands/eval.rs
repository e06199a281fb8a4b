//! `incusreg eval CASE_DIR [CASE_DIR...]`: errors against the ground truth, the way the field
//! reports them (the paper's box plot, BOP metrics, coordinate-map and target errors).

use std::io::IsTerminal;
use std::path::PathBuf;

use incusreg_eval::evaluate::{
    EvalOptions, HintKind, MAX_VIEWS_PER_CASE, MeasuredDepth, check_views, evaluate_case,
};
use incusreg_eval::oracle::{Oracle, OraclePart};
use incusreg_eval::report::{
    error_groups, locator_lines, plot_title, report_json, text_table, truth_start_lines,
};
use incusreg_eval::trust::trust_report;
use incusreg_eval::{Case, box_plot};
use incusreg_infer::RefineMode;
use incusreg_infer::select::SelectOptions;
use incusreg_io::json;

use super::common::{
    DIAGNOSTICS, FitArgs, ModeArgs, NetworkArgs, OutputKind, TUNING, check_output, choices,
    infer_err, load_estimator,
};
use crate::CliError;

#[derive(clap::Args)]
pub struct Args {
    /// Case folders: frame.png, ossicles.obj, gt_cam_T_obj.txt; optional camera.json (here or
    /// up to two folders above), hand_mask.png, facial_nerve.obj, chorda.obj.
    #[arg(required = true, help_heading = "Input")]
    pub cases: Vec<PathBuf>,
    /// The mesh the pipeline sees in each case, relative to the case folder (e.g. the patient's own
    /// segmentation, seg.stl), instead of ossicles.obj, which stays the truth the errors are
    /// measured against; fitted to the atlas on the fly when it is not in correspondence.
    #[arg(long, value_name = "FILE", help_heading = "Input")]
    pub patient_mesh: Option<PathBuf>,
    #[command(flatten)]
    pub fit: FitArgs,
    #[command(flatten)]
    pub network: NetworkArgs,
    #[command(flatten)]
    pub mode: ModeArgs,
    /// Also evaluate N exact synthetic re-views per case (camera roll and pans: the frame warped by
    /// K R K⁻¹, the truth R·R_gt, R·t_gt), reported separately from the real frame.
    #[arg(long, default_value_t = 0, value_parser = parse_views, help_heading = "Input")]
    pub views: usize,
    /// Seed of the re-views.
    #[arg(long, default_value_t = 0, help_heading = "Input")]
    pub seed: u64,
    /// How the incus is found in each frame.
    #[arg(long, default_value = "locate", value_parser = choices::<HintKind>(&HintKind::CHOICES), help_heading = "Input")]
    pub hint: HintKind,
    /// Write the JSON report here.
    #[arg(short = 'o', long, help_heading = "Output")]
    pub output: Option<PathBuf>,
    /// Write the box plot (rotation, x, y, depth) here (PNG).
    #[arg(long, help_heading = "Output")]
    pub plot: Option<PathBuf>,
    /// With --refine: also score hypotheses by the facial recess between each case's facial nerve
    /// and chorda (facial_nerve.obj, chorda.obj in the case folder).
    #[arg(long, help_heading = "Refinement")]
    pub recess: bool,
    /// Weight of the recess cue against the image score (with --recess; tuning).
    #[arg(long, allow_negative_numbers = true, default_value_t = SelectOptions::default().recess_weight, help_heading = TUNING)]
    pub recess_weight: f64,
    /// With --refine: simulate a measured depth of the ossicles (a microscope's focus distance) in
    /// every frame, SIGMA[,BIAS]: the truth's depth times 1 + BIAS (default 0), known to ±SIGMA
    /// (a fraction, e.g. 0.1). A diagnostic: the depth comes from the truth.
    #[arg(long, value_name = "SIGMA[,BIAS]", value_parser = parse_measured_depth, help_heading = DIAGNOSTICS)]
    pub measured_depth: Option<(f64, f64)>,
    /// Diagnostics, comma-separated: hand the pose step parts of the truth in place of what the
    /// networks saw, to measure which input limits the pose (docs/experiments/2026-12-13-oracle-diagnostics.md; "What limits the
    /// pose"). These numbers bound what better networks would give; they are not results.
    #[arg(long, value_delimiter = ',', value_parser = choices::<OraclePart>(&OraclePart::CHOICES), help_heading = DIAGNOSTICS)]
    pub oracle: Vec<OraclePart>,
}

fn parse_views(s: &str) -> Result<usize, String> {
    let n = s.trim().parse::<usize>().map_err(|_| {
        format!(
            "{} is not a whole number of re-views in [0, {MAX_VIEWS_PER_CASE}]",
            incusreg_io::quoted(s)
        )
    })?;
    check_views(n).map_err(|e| e.to_string())
}

fn parse_measured_depth(s: &str) -> Result<(f64, f64), String> {
    let bad = || format!("{s:?} is not SIGMA[,BIAS] (e.g. 0.1 or 0.1,0.05)");
    let v = super::common::parse_numbers(s).ok_or_else(bad)?;
    let (sigma, bias) = match v[..] {
        [sigma] => (sigma, 0.0),
        [sigma, bias] => (sigma, bias),
        _ => return Err(bad()),
    };
    if !(sigma.is_finite() && sigma > 0.0 && bias.is_finite() && bias > -1.0) {
        return Err(bad());
    }
    Ok((sigma, bias))
}

pub fn run(args: Args) -> Result<(), CliError> {
    if let Some(p) = &args.output {
        check_output(p, OutputKind::Text)?;
    }
    if let Some(p) = &args.plot {
        // The risk–coverage plot goes beside it, a PNG: the same folder.
        check_output(p, OutputKind::Image)?;
    }
    check_distinct_cases(&args.cases)?;
    if args.measured_depth.is_some() && args.mode.refine == RefineMode::Off {
        return Err(CliError::input(
            "--measured-depth needs --refine (the depth is a term of the refinement's score)",
        ));
    }
    if args.network.mask_is_silhouette && args.hint != HintKind::HandMask {
        return Err(CliError::input(
            "--mask-is-silhouette needs --hint hand-mask (the mask it declares the silhouette)",
        ));
    }
    let has = |o: OraclePart| args.oracle.contains(&o);
    if has(OraclePart::TruthStart) && args.mode.refine == RefineMode::Off {
        return Err(CliError::input(
            "--oracle truth-start needs --refine (it refines a start at the truth)",
        ));
    }
    if has(OraclePart::Amodal)
        && (args.mode.refine == RefineMode::Off
            || args.network.visible_silhouette
            || args.measured_depth.is_some())
    {
        return Err(CliError::input(
            "--oracle amodal needs a score that uses the amodal silhouette (--refine, without --visible-silhouette or --measured-depth)",
        ));
    }
    let cases = args
        .cases
        .iter()
        .map(|d| Case::load(d).map_err(CliError::input))
        .collect::<Result<Vec<_>, _>>()?;
    let (mut estimator, coordmap) =
        load_estimator(&args.network, args.mode.options(&args.network)?)?;
    if has(OraclePart::Amodal) && !estimator.coordmap_meta().amodal {
        return Err(CliError::input(format!(
            "--oracle amodal needs a model with the amodal silhouette (layout mask,mu,nu,amodal); {} has none",
            coordmap.origin()
        )));
    }
    if let Some(r) = estimator.refine_options_mut() {
        r.recess_weight = args.recess_weight;
    }
    estimator.options().validate().map_err(infer_err)?;
    let hint = args.hint;
    if hint == HintKind::Locate {
        estimator.load_locator().map_err(infer_err)?;
    }
    let eval_options = EvalOptions {
        views: args.views,
        seed: args.seed,
        hint,
        recess: args.recess,
        measured_depth: args.measured_depth.map(|(sigma, bias)| MeasuredDepth {
            sigma,
            bias,
            weight: 1.0,
        }),
        oracle: Oracle::of(&args.oracle),
        patient_mesh: args.patient_mesh.clone(),
        fit: !args.fit.no_fit,
        fit_template: args
            .fit
            .fit_template
            .as_ref()
            .map(|p| incusreg_mesh::read_mesh(p).map_err(CliError::input))
            .transpose()?,
        ..EvalOptions::default()
    };
    let progress = (std::io::stderr().is_terminal()).then(|| {
        let bar = indicatif::ProgressBar::new(cases.len() as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} cases, eta {eta} {msg}")
                .expect("a valid template"),
        );
        bar
    });
    let mut frames = Vec::new();
    for case in &cases {
        if let Some(bar) = &progress {
            bar.set_message(case.name.clone());
        }
        let reports =
            evaluate_case(case, &mut estimator, &eval_options).map_err(CliError::input)?;
        if let Some(note) = reports.first().and_then(|r| r.fitted_mesh.as_ref()) {
            match &progress {
                Some(bar) => bar.println(note),
                None => eprintln!("{note}"),
            }
        }
        frames.extend(reports);
        if let Some(bar) = &progress {
            bar.inc(1);
        }
    }
    if let Some(bar) = progress {
        bar.finish_and_clear();
    }
    // The simulated measurement changed per frame; the report states it as `measured_depth`.
    let pipeline = estimator.settings_json(args.measured_depth.is_some());
    let meta = estimator.coordmap_meta();
    let report = report_json(
        &frames,
        json!({
            "coordmap": coordmap.origin(),
            "coordmap_id": meta.coordmap_id,
            "training_cases": meta.training_cases,
            "locator": estimator.locator_origin(),
            "hint": hint.name(),
            "views_per_case": args.views,
            "pipeline": pipeline,
            "recess": args.recess.then_some(args.recess_weight),
            "oracle": eval_options.oracle.names(),
            "measured_depth": args.measured_depth.map(|(sigma, bias)| json!({"sigma": sigma, "bias": bias})),
            "seed": args.seed,
            "version": env!("CARGO_PKG_VERSION"),
        }),
    );
    if let Some(p) = &args.output {
        let text = incusreg_io::to_string_pretty(&report).map_err(CliError::runtime)?;
        std::fs::write(p, text + "\n")
            .map_err(|e| CliError::runtime(format!("{}: cannot write ({e})", p.display())))?;
    }
    let trust = trust_report(&frames);
    if let Some(p) = &args.plot {
        let mode = format!("hint {}, refine {}", hint.name(), args.mode.refine.name());
        let title = plot_title(&frames, &coordmap.origin(), &mode);
        box_plot(&error_groups(&frames), &title, p).map_err(CliError::runtime)?;
        if let Some(t) = &trust {
            t.plot(&risk_coverage_path(p)).map_err(CliError::runtime)?;
        }
    }
    print!("{}", text_table(&frames));
    match (&trust, &meta.trust) {
        (Some(t), _) => print!("{}", t.text_line()),
        (None, Some(_)) => println!(
            "trust: no frame has a pose, so the model's calibration gave no probability (no pose is trusted)"
        ),
        (None, None) => {
            println!("trust: the model carries no trust calibration (no pose is trusted)")
        }
    }
    print!("{}", truth_start_lines(&frames));
    print!("{}", locator_lines(&frames));
    Ok(())
}

/// Refuse a case folder given twice (under any spelling): it would count its frames twice.
fn check_distinct_cases(cases: &[PathBuf]) -> Result<(), CliError> {
    let mut seen: Vec<(PathBuf, &PathBuf)> = Vec::with_capacity(cases.len());
    for dir in cases {
        // A folder that cannot be resolved is left to Case::load to name.
        let Ok(real) = std::fs::canonicalize(dir) else {
            continue;
        };
        if let Some((_, first)) = seen.iter().find(|(r, _)| *r == real) {
            let also = if *first == dir {
                String::new()
            } else {
                format!(" (also as {})", first.display())
            };
            return Err(CliError::input(format!(
                "{}: the case folder is given twice{also}; each case counts once",
                dir.display()
            )));
        }
        seen.push((real, dir));
    }
    Ok(())
}

/// The risk–coverage plot beside the box plot: `NAME_risk_coverage.png`.
fn risk_coverage_path(plot: &std::path::Path) -> PathBuf {
    let stem = plot.file_stem().and_then(|s| s.to_str()).unwrap_or("plot");
    plot.with_file_name(format!("{stem}_risk_coverage.png"))
}
