//! The settings of the pose pipeline: [`EstimatorOptions`] (what the pipeline needs, with every
//! range checked in one place, [`EstimatorOptions::validate`]) and [`EstimatorSettings`] (what a
//! user sets: one field per option of `incusreg pose` / `eval` and of the Python `Estimator`,
//! named alike, built into the options by [`EstimatorSettings::options`]).

use std::fmt;
use std::str::FromStr;

use incusreg_pnp::PnpOptions;

use super::RegionStage;
use crate::prior::ViewingPrior;
use crate::select::{Mode, SelectOptions};
use crate::{InferError, SessionOptions, shown};

/// Settings of the [`Estimator`](super::Estimator).
#[derive(Debug, Clone)]
pub struct EstimatorOptions {
    pub session: SessionOptions,
    /// A pixel is the incus when the network's visibility probability exceeds this.
    pub mask_threshold: f32,
    /// How far (μ, ν units) a prediction may lie outside the mapped region and still be snapped
    /// onto its boundary (see [`UvInverter`](crate::UvInverter)).
    pub uv_tolerance: f64,
    /// The RANSAC inlier threshold is at least this many crop pixels (converted to frame pixels):
    /// the network's output is only as sharp as the crop's sampling, so a zoomed-out crop of a large
    /// incus must tolerate proportionally larger reprojection errors than `pnp.threshold_px`.
    pub threshold_crop_px: f64,
    /// The robust PnP (RANSAC + LM + mirror disambiguation) settings.
    pub pnp: PnpOptions,
    /// Render-and-compare selection among pose hypotheses and refinement of the winner
    /// (`crate::select`); `None` keeps the PnP pose.
    pub refine: Option<SelectOptions>,
    /// After it, the region term on the frame's colours (`super::region`); `None`: off.
    pub region: Option<RegionStage>,
    /// The viewing prior used to rank hypotheses (only with `refine`). It must come from the
    /// training cases only: a prior that saw the evaluated case leaks its pose.
    pub prior: PriorSource,
    /// Test-time augmentation: run the coordinate-map network on the 8 rotations and flips of the
    /// crop and average its outputs, each mapped back onto the crop's pixels (8 network runs in
    /// one batch).
    pub tta: bool,
    /// With the locator: how many of its blobs may be tried, most confident first (the highest
    /// mean probability, [`Mask::components_by_confidence`](crate::Mask::components_by_confidence)),
    /// until the coordinate-map network sees an incus in the crop (1: the most confident blob only).
    pub locate_candidates: usize,
    /// With a mask hint: take the mask as the visible incus (the network's visibility is replaced
    /// by it, inside the crop) instead of intersecting it with the network's. For masks that
    /// outline exactly the visible mapped incus (a hand-drawn mask, another segmenter's output).
    pub mask_is_silhouette: bool,
    /// The depth range (mm) of the ossicles' centroid the camera works in: a pose outside it is
    /// never trusted (`crate::trust`; a camera file may state `working_range_mm`).
    pub working_range_mm: [f64; 2],
}

impl Default for EstimatorOptions {
    fn default() -> Self {
        EstimatorOptions {
            session: SessionOptions::default(),
            mask_threshold: 0.5,
            uv_tolerance: 0.01,
            threshold_crop_px: 2.0,
            pnp: PnpOptions::default(),
            refine: None,
            region: None,
            prior: PriorSource::Model,
            tta: false,
            working_range_mm: crate::trust::DEFAULT_WORKING_RANGE_MM,
            locate_candidates: 3,
            mask_is_silhouette: false,
        }
    }
}

/// The ranges of the options, as the errors state them. Every option has an upper bound too: a
/// weight of 1e300 or ten million threads parses, and then overflows a score to inf or exhausts
/// memory; the bounds lie far beyond any measured choice (docs/reliability.md).
const PROBABILITY: &str = "a probability in [0, 1)";
const WEIGHT: &str = "a finite number in [0, 1000]";
const UV_DISTANCE: &str = "a (μ, ν) distance in [0, 1]";
const CROP_PIXELS: &str = "a number of crop pixels in (0, 1000]";
const THREADS: &str = "a count in [1, 1024]";
const COUNT: &str = "a count in [1, 1000]";

/// The largest weight of a score term, threads per operator, and count of candidates or
/// hypotheses an option accepts.
const MAX_WEIGHT: f64 = 1000.0;
const MAX_THREADS: usize = 1024;
const MAX_COUNT: usize = 1000;

fn check(
    ok: bool,
    option: &'static str,
    value: impl fmt::Display,
    expected: &'static str,
) -> Result<(), InferError> {
    if ok {
        Ok(())
    } else {
        Err(InferError::InvalidOption {
            option,
            value: value.to_string(),
            expected,
        })
    }
}

fn weight(option: &'static str, x: f64) -> Result<(), InferError> {
    check((0.0..=MAX_WEIGHT).contains(&x), option, shown(x), WEIGHT)
}

fn count(option: &'static str, n: usize) -> Result<(), InferError> {
    check((1..=MAX_COUNT).contains(&n), option, n, COUNT)
}

impl EstimatorOptions {
    /// Errors unless every option lies in its range; the error names the option as
    /// [`EstimatorSettings`] does (the Python keyword; the CLI's flag is it with dashes).
    pub fn validate(&self) -> Result<(), InferError> {
        if let Some(n) = self.session.intra_threads {
            check((1..=MAX_THREADS).contains(&n), "threads", n, THREADS)?;
        }
        check(
            (0.0..1.0).contains(&self.mask_threshold),
            "mask_threshold",
            shown(self.mask_threshold.into()),
            PROBABILITY,
        )?;
        check(
            (0.0..=1.0).contains(&self.uv_tolerance),
            "uv_tolerance",
            shown(self.uv_tolerance),
            UV_DISTANCE,
        )?;
        check(
            self.threshold_crop_px > 0.0 && self.threshold_crop_px <= 1000.0,
            "threshold_crop_px",
            shown(self.threshold_crop_px),
            CROP_PIXELS,
        )?;
        count("locate_candidates", self.locate_candidates)?;
        if let Some(r) = &self.refine {
            weight("prior_weight", r.score.prior_weight)?;
            count("refine_top", r.refine_top)?;
            weight("silhouette_weight", r.refine.silhouette_weight)?;
            weight("rendered_beyond_weight", r.score.rendered_beyond_weight)?;
            weight("recess_weight", r.recess_weight)?;
            check(
                (0.0..1.0).contains(&r.score.threshold),
                "mask_threshold",
                shown(r.score.threshold.into()),
                PROBABILITY,
            )?;
        }
        Ok(())
    }
}

/// Where the pipeline's viewing prior comes from.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum PriorSource {
    /// The coordinate-map model's metadata (the prior of the cases it was trained on); none when
    /// the model has none.
    #[default]
    Model,
    Given(ViewingPrior),
    Off,
}

impl PriorSource {
    /// The sources a user names (`--prior`, `prior=`), with what each does.
    pub const CHOICES: [(&'static str, &'static str); 2] = [
        (
            "model",
            "The prior of the model's training cases, stored in its metadata (none if it has none).",
        ),
        (
            "off",
            "No prior: hypotheses are ranked by the images alone.",
        ),
    ];

    /// How reports name it.
    pub fn name(&self) -> &'static str {
        match self {
            PriorSource::Model => "model",
            PriorSource::Given(_) => "given",
            PriorSource::Off => "off",
        }
    }
}

impl FromStr for PriorSource {
    type Err = InferError;

    /// "model" or "off" (a given prior has no name).
    fn from_str(s: &str) -> Result<Self, InferError> {
        match s {
            "model" => Ok(PriorSource::Model),
            "off" => Ok(PriorSource::Off),
            _ => Err(InferError::InvalidOption {
                option: "prior",
                value: format!("{s:?}"),
                expected: "\"model\" or \"off\"",
            }),
        }
    }
}

/// How far the render-and-compare step goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RefineMode {
    /// Keep the robust PnP pose.
    #[default]
    Off,
    /// [`Mode::Fast`].
    Fast,
    /// [`Mode::Thorough`].
    Thorough,
    /// [`Mode::Fast`], then the region term on the frame's colours ([`RegionStage`]).
    Region,
}

impl RefineMode {
    /// The modes a user names (`--refine`, `refine=`), with what each does.
    pub const CHOICES: [(&'static str, &'static str); 4] = [
        ("off", "Keep the robust PnP pose."),
        (
            "fast",
            "Score every hypothesis, refine the best (a few tens of ms).",
        ),
        (
            "thorough",
            "Also perturbations; refine every hypothesis (about a second).",
        ),
        (
            "region",
            "Fast, then the frame's colours along the mesh's contour (SRT3D).",
        ),
    ];

    pub fn name(self) -> &'static str {
        match self {
            RefineMode::Off => "off",
            RefineMode::Fast => "fast",
            RefineMode::Thorough => "thorough",
            RefineMode::Region => "region",
        }
    }

    /// The region term's settings in this mode (`None`: not used).
    pub fn region_stage(self) -> Option<RegionStage> {
        (self == RefineMode::Region).then(RegionStage::default)
    }

    /// The selection's default settings in this mode (`None`: off).
    pub fn select_options(self) -> Option<SelectOptions> {
        let mode = match self {
            RefineMode::Off => return None,
            RefineMode::Fast | RefineMode::Region => Mode::Fast,
            RefineMode::Thorough => Mode::Thorough,
        };
        Some(SelectOptions {
            mode,
            ..SelectOptions::default()
        })
    }
}

impl FromStr for RefineMode {
    type Err = InferError;

    fn from_str(s: &str) -> Result<Self, InferError> {
        match s {
            "off" => Ok(RefineMode::Off),
            "fast" => Ok(RefineMode::Fast),
            "thorough" => Ok(RefineMode::Thorough),
            "region" => Ok(RefineMode::Region),
            _ => Err(InferError::InvalidOption {
                option: "refine",
                value: format!("{s:?}"),
                expected: "\"off\", \"fast\", \"thorough\" or \"region\"",
            }),
        }
    }
}

impl fmt::Display for RefineMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The pipeline's options as a user sets them: one field per option of `incusreg pose` /
/// `incusreg eval` (`--mask-threshold` ↔ `mask_threshold`) and keyword of the Python
/// `Estimator`. The tuning weights of the refinement apply with `refine` on only. The defaults
/// are the pipeline's.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorSettings {
    /// ONNX Runtime threads per operator (`None`: one per core).
    pub threads: Option<usize>,
    pub mask_threshold: f32,
    pub uv_tolerance: f64,
    pub tta: bool,
    pub refine: RefineMode,
    pub prior: PriorSource,
    /// The weight of the viewing prior's MAP term ([`ScoreOptions::prior_weight`](crate::score::ScoreOptions)).
    pub prior_weight: f64,
    /// Hypotheses refined in the fast mode ([`SelectOptions::refine_top`]).
    pub refine_top: usize,
    /// The refinement's contour term ([`RefineOptions::silhouette_weight`](crate::refine::RefineOptions)).
    pub silhouette_weight: f64,
    /// β of the silhouette score ([`ScoreOptions::rendered_beyond_weight`](crate::score::ScoreOptions)).
    pub rendered_beyond_weight: f64,
    /// Compare renders with the network's visibility even when it gives the amodal silhouette.
    pub visible_silhouette: bool,
    pub locate_candidates: usize,
    pub mask_is_silhouette: bool,
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        let o = EstimatorOptions::default();
        let s = SelectOptions::default();
        EstimatorSettings {
            threads: o.session.intra_threads,
            mask_threshold: o.mask_threshold,
            uv_tolerance: o.uv_tolerance,
            tta: o.tta,
            refine: RefineMode::Off,
            prior: o.prior,
            prior_weight: s.score.prior_weight,
            refine_top: s.refine_top,
            silhouette_weight: s.refine.silhouette_weight,
            rendered_beyond_weight: s.score.rendered_beyond_weight,
            visible_silhouette: !s.score.amodal,
            locate_candidates: o.locate_candidates,
            mask_is_silhouette: o.mask_is_silhouette,
        }
    }
}

impl EstimatorSettings {
    /// The options these settings give, validated ([`EstimatorOptions::validate`]); `session`
    /// gives what a user does not set (where to find ONNX Runtime), its threads are
    /// `self.threads`.
    pub fn options(&self, session: SessionOptions) -> Result<EstimatorOptions, InferError> {
        let refine = |mode: RefineMode| {
            mode.select_options().map(|mut r| {
                r.score.prior_weight = self.prior_weight;
                r.score.rendered_beyond_weight = self.rendered_beyond_weight;
                r.score.amodal = !self.visible_silhouette;
                r.score.threshold = self.mask_threshold;
                r.refine_top = self.refine_top;
                r.refine.silhouette_weight = self.silhouette_weight;
                r
            })
        };
        let mut options = EstimatorOptions {
            session: SessionOptions {
                intra_threads: self.threads,
                ..session
            },
            mask_threshold: self.mask_threshold,
            uv_tolerance: self.uv_tolerance,
            // The refinement's weights are checked with refinement off too: a bad value is an
            // error whether it is used or not.
            refine: refine(RefineMode::Fast),
            prior: self.prior,
            tta: self.tta,
            locate_candidates: self.locate_candidates,
            mask_is_silhouette: self.mask_is_silhouette,
            ..EstimatorOptions::default()
        };
        options.validate()?;
        if self.refine == RefineMode::Off {
            self.refuse_unused_refinement_options()?;
        }
        options.refine = refine(self.refine);
        options.region = self.refine.region_stage();
        Ok(options)
    }

    /// With refinement off its options would be silently ignored: one set to other than its
    /// default is an error instead (a user who sets `prior_weight` expects it to do something).
    fn refuse_unused_refinement_options(&self) -> Result<(), InferError> {
        let d = EstimatorSettings::default();
        let given = [
            ("prior", self.prior != d.prior),
            ("prior_weight", self.prior_weight != d.prior_weight),
            ("refine_top", self.refine_top != d.refine_top),
            (
                "silhouette_weight",
                self.silhouette_weight != d.silhouette_weight,
            ),
            (
                "rendered_beyond_weight",
                self.rendered_beyond_weight != d.rendered_beyond_weight,
            ),
            (
                "visible_silhouette",
                self.visible_silhouette != d.visible_silhouette,
            ),
        ];
        match given.into_iter().find(|&(_, set)| set) {
            Some((option, _)) => Err(InferError::NeedsRefinement {
                option,
                why: "it sets the render-and-compare refinement, which is off",
            }),
            None => Ok(()),
        }
    }

    /// These settings less the refinement's own options (theirs by default): what a driver that
    /// turns the refinement off for some frames (the tracker) runs them with.
    pub fn without_refinement(&self) -> EstimatorSettings {
        EstimatorSettings {
            threads: self.threads,
            mask_threshold: self.mask_threshold,
            uv_tolerance: self.uv_tolerance,
            tta: self.tta,
            locate_candidates: self.locate_candidates,
            mask_is_silhouette: self.mask_is_silhouette,
            ..EstimatorSettings::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_choice_parses_to_itself_and_nothing_else_parses() {
        for (name, _) in RefineMode::CHOICES {
            assert_eq!(name.parse::<RefineMode>().unwrap().name(), name);
        }
        for (name, _) in PriorSource::CHOICES {
            assert_eq!(name.parse::<PriorSource>().unwrap().name(), name);
        }
        let e = "slow".parse::<RefineMode>().unwrap_err();
        assert!(e.is_input());
        assert_eq!(
            e.to_string(),
            "refine \"slow\": expected \"off\", \"fast\", \"thorough\" or \"region\""
        );
        assert!("given".parse::<PriorSource>().is_err());
    }

    #[test]
    fn the_default_settings_are_the_default_options() {
        let o = EstimatorSettings::default()
            .options(SessionOptions::default())
            .unwrap();
        let d = EstimatorOptions::default();
        assert_eq!(
            (o.mask_threshold, o.uv_tolerance, o.tta, o.locate_candidates),
            (d.mask_threshold, d.uv_tolerance, d.tta, d.locate_candidates)
        );
        assert!(o.refine.is_none());
        let fast = EstimatorSettings {
            refine: RefineMode::Fast,
            ..EstimatorSettings::default()
        }
        .options(SessionOptions::default())
        .unwrap();
        assert_eq!(fast.refine, Some(SelectOptions::default()));
    }

    #[test]
    fn an_option_out_of_its_range_is_named_with_the_range() {
        let bad = |s: EstimatorSettings| {
            s.options(SessionOptions::default())
                .unwrap_err()
                .to_string()
        };
        let fast = EstimatorSettings {
            refine: RefineMode::Fast,
            ..EstimatorSettings::default()
        };
        assert_eq!(
            bad(EstimatorSettings {
                mask_threshold: 1.0,
                ..fast.clone()
            }),
            "mask_threshold 1: expected a probability in [0, 1)"
        );
        assert_eq!(
            bad(EstimatorSettings {
                locate_candidates: 0,
                ..fast.clone()
            }),
            "locate_candidates 0: expected a count in [1, 1000]"
        );
        assert_eq!(
            bad(EstimatorSettings {
                threads: Some(0),
                ..fast.clone()
            }),
            "threads 0: expected a count in [1, 1024]"
        );
        for (s, name) in [
            (
                EstimatorSettings {
                    prior_weight: -1.0,
                    ..fast.clone()
                },
                "prior_weight",
            ),
            (
                EstimatorSettings {
                    silhouette_weight: f64::NAN,
                    ..fast.clone()
                },
                "silhouette_weight",
            ),
            (
                EstimatorSettings {
                    rendered_beyond_weight: f64::INFINITY,
                    ..fast.clone()
                },
                "rendered_beyond_weight",
            ),
            (
                EstimatorSettings {
                    uv_tolerance: -0.1,
                    ..fast.clone()
                },
                "uv_tolerance",
            ),
        ] {
            let e = bad(s);
            let expected = if name == "uv_tolerance" {
                UV_DISTANCE
            } else {
                WEIGHT
            };
            assert!(e.starts_with(name) && e.ends_with(expected), "{e}");
        }
        assert_eq!(
            bad(EstimatorSettings {
                refine_top: 0,
                ..fast
            }),
            "refine_top 0: expected a count in [1, 1000]"
        );
        // The refinement's weights are checked with refinement off too.
        assert!(
            bad(EstimatorSettings {
                prior_weight: -1.0,
                ..EstimatorSettings::default()
            })
            .starts_with("prior_weight -1")
        );
    }

    #[test]
    fn an_option_of_the_refinement_set_with_refinement_off_is_refused() {
        let off = EstimatorSettings::default();
        let cases = [
            (
                EstimatorSettings {
                    prior: PriorSource::Off,
                    ..off.clone()
                },
                "prior",
            ),
            (
                EstimatorSettings {
                    prior_weight: 0.5,
                    ..off.clone()
                },
                "prior_weight",
            ),
            (
                EstimatorSettings {
                    refine_top: 3,
                    ..off.clone()
                },
                "refine_top",
            ),
            (
                EstimatorSettings {
                    silhouette_weight: 0.0,
                    ..off.clone()
                },
                "silhouette_weight",
            ),
            (
                EstimatorSettings {
                    rendered_beyond_weight: 0.5,
                    ..off.clone()
                },
                "rendered_beyond_weight",
            ),
            (
                EstimatorSettings {
                    visible_silhouette: true,
                    ..off.clone()
                },
                "visible_silhouette",
            ),
        ];
        for (s, name) in cases {
            match s.options(SessionOptions::default()) {
                Err(InferError::NeedsRefinement { option, .. }) => assert_eq!(option, name),
                other => panic!("{name}: {other:?}"),
            }
            // With the refinement on, the same setting is taken, and without it the rest is.
            let on = EstimatorSettings {
                refine: RefineMode::Fast,
                ..s.clone()
            };
            assert!(on.options(SessionOptions::default()).is_ok(), "{name}");
            assert!(
                s.without_refinement()
                    .options(SessionOptions::default())
                    .is_ok()
            );
        }
    }

    #[test]
    fn huge_values_are_refused_and_quoted_short() {
        let bad = |s: EstimatorSettings| {
            s.options(SessionOptions::default())
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            bad(EstimatorSettings {
                prior_weight: 1e300,
                ..EstimatorSettings::default()
            }),
            "prior_weight 1e300: expected a finite number in [0, 1000]"
        );
        assert_eq!(
            bad(EstimatorSettings {
                threads: Some(10_000_000),
                ..EstimatorSettings::default()
            }),
            "threads 10000000: expected a count in [1, 1024]"
        );
        assert_eq!(
            bad(EstimatorSettings {
                uv_tolerance: 5e-324 + 2.0,
                ..EstimatorSettings::default()
            }),
            "uv_tolerance 2: expected a (μ, ν) distance in [0, 1]"
        );
        assert!(
            bad(EstimatorSettings {
                locate_candidates: usize::MAX,
                ..EstimatorSettings::default()
            })
            .ends_with("expected a count in [1, 1000]")
        );
    }
}
