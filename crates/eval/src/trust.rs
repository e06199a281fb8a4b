//! The trust decision judged against the truth: the risk–coverage curve (for each threshold on the
//! calibrated P(right), the share of poses trusted and the share of those that are wrong), the
//! AUROC of P for "wrong", the model's operating point, and the curve's plot.

use std::path::Path;

use incusreg_io::json;
use plotters::prelude::*;
use serde_json::Value;

use crate::EvalError;
use crate::evaluate::FrameReport;

/// The "right" (docs/results.md, "Trust"): rotation ≤ 25°, |dx|, |dy| ≤ 2 mm at the
/// ossicles' centroid, depth ≤ 10 %.
pub fn is_right(f: &FrameReport) -> bool {
    f.pose.as_ref().is_some_and(|e| {
        e.rotation_deg <= 25.0
            && e.translation_mm[0].abs() <= 2.0
            && e.translation_mm[1].abs() <= 2.0
            && e.depth_error_pct.abs() <= 10.0
    })
}

/// One point of the curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RiskPoint {
    pub threshold: f64,
    /// Share of all frames trusted at this threshold (the physical checks passed and P ≥ it).
    pub coverage: f64,
    /// Share of the trusted frames that are wrong (`None` when none is trusted).
    pub risk: Option<f64>,
}

/// The trust decision over a set of frames.
#[derive(Debug, Clone, PartialEq)]
pub struct TrustReport {
    pub frames: usize,
    pub right: usize,
    /// AUROC of 1 − P for "wrong" (frames without a pose at P = 0); `None` unless both occur.
    pub auroc_wrong: Option<f64>,
    pub curve: Vec<RiskPoint>,
    /// At the model's threshold: what `trusted` said.
    pub threshold: Option<f64>,
    pub trusted: usize,
    pub trusted_wrong: usize,
    pub right_trusted: usize,
}

/// `None` when no frame has a calibrated P (a model without `incusreg.trust`).
pub fn trust_report(frames: &[FrameReport]) -> Option<TrustReport> {
    let p: Vec<f64> = frames
        .iter()
        .map(|f| f.trust.p_right.unwrap_or(0.0))
        .collect();
    if frames.iter().all(|f| f.trust.p_right.is_none()) {
        return None;
    }
    let right: Vec<bool> = frames.iter().map(is_right).collect();
    // The physical checks passed: only the calibration's (and the locator note's) reasons.
    let physical: Vec<bool> = frames
        .iter()
        .map(|f| {
            f.estimate.is_some()
                && f.trust.reasons.iter().all(|r| {
                    r.starts_with("the calibrated probability")
                        || r.starts_with("the locator was unsure")
                })
        })
        .collect();
    let n = frames.len();
    let mut thresholds: Vec<f64> = p.clone();
    thresholds.push(1.0 + 1e-9);
    thresholds.sort_by(f64::total_cmp);
    thresholds.dedup();
    let curve = thresholds
        .iter()
        .map(|&t| {
            let trusted: Vec<usize> = (0..n).filter(|&i| physical[i] && p[i] >= t).collect();
            let wrong = trusted.iter().filter(|&&i| !right[i]).count();
            RiskPoint {
                threshold: t.min(1.0),
                coverage: trusted.len() as f64 / n as f64,
                risk: (!trusted.is_empty()).then(|| wrong as f64 / trusted.len() as f64),
            }
        })
        .collect();
    let n_right = right.iter().filter(|&&r| r).count();
    let auroc_wrong = (n_right > 0 && n_right < n).then(|| {
        // Mann–Whitney: P(a wrong frame's 1 − P > a right frame's), ties count half.
        let (mut wins, mut pairs) = (0.0, 0.0);
        for i in (0..n).filter(|&i| !right[i]) {
            for j in (0..n).filter(|&j| right[j]) {
                pairs += 1.0;
                wins += match p[i].total_cmp(&p[j]) {
                    std::cmp::Ordering::Less => 1.0,
                    std::cmp::Ordering::Equal => 0.5,
                    std::cmp::Ordering::Greater => 0.0,
                };
            }
        }
        wins / pairs
    });
    let trusted: Vec<usize> = (0..n).filter(|&i| frames[i].trust.trusted).collect();
    Some(TrustReport {
        frames: n,
        right: n_right,
        auroc_wrong,
        curve,
        threshold: frames.iter().find_map(|f| f.trust.threshold),
        trusted: trusted.len(),
        trusted_wrong: trusted.iter().filter(|&&i| !right[i]).count(),
        right_trusted: trusted.iter().filter(|&&i| right[i]).count(),
    })
}

impl TrustReport {
    pub fn to_json(&self) -> Value {
        json!({
            "frames": self.frames,
            "right": self.right,
            "auroc_wrong": self.auroc_wrong,
            "threshold": self.threshold,
            "trusted": self.trusted,
            "trusted_wrong": self.trusted_wrong,
            "right_trusted": self.right_trusted,
            "risk_coverage": self.curve.iter().map(|c| json!({
                "threshold": c.threshold, "coverage": c.coverage, "risk": c.risk,
            })).collect::<Vec<_>>(),
        })
    }

    /// The operating point's figures, one cell each.
    fn cells(&self) -> [String; 6] {
        let pct = |a: usize, b: usize| {
            if b == 0 {
                "–".to_string()
            } else {
                format!("{:.0} %", 100.0 * a as f64 / b as f64)
            }
        };
        [
            format!(
                "trust (P ≥ {})",
                self.threshold.map_or("–".into(), |t| format!("{t:.2}"))
            ),
            format!("{} frames, {} right", self.frames, self.right),
            format!("{} trusted", self.trusted),
            format!(
                "wrong among trusted: {}",
                pct(self.trusted_wrong, self.trusted)
            ),
            format!(
                "right poses trusted: {}",
                pct(self.right_trusted, self.right)
            ),
            format!(
                "AUROC (wrong): {}",
                self.auroc_wrong.map_or("–".into(), |a| format!("{a:.2}"))
            ),
        ]
    }

    /// The operating point's row of the Markdown table.
    pub fn markdown_row(&self) -> String {
        format!("| {} |\n", self.cells().join(" | "))
    }

    /// The operating point as a terminal line (no Markdown).
    pub fn text_line(&self) -> String {
        let [head, rest @ ..] = self.cells();
        format!("{head}: {}\n", rest.join("; "))
    }

    /// The risk–coverage curve as a PNG.
    pub fn plot(&self, path: &Path) -> Result<(), EvalError> {
        crate::plot::register_font();
        let (width, height) = (640u32, 480u32);
        let mut buffer = vec![0u8; (width * height * 3) as usize];
        let mut draw = || -> Result<(), Box<dyn std::error::Error>> {
            let root = BitMapBackend::with_buffer(&mut buffer, (width, height)).into_drawing_area();
            root.fill(&WHITE)?;
            let mut chart = ChartBuilder::on(&root)
                .caption("Risk–coverage of the trust decision", ("sans-serif", 22))
                .margin(12)
                .x_label_area_size(44)
                .y_label_area_size(56)
                .build_cartesian_2d(0.0f64..100.0, 0.0f64..100.0)?;
            chart
                .configure_mesh()
                .x_desc("coverage: frames trusted (%)")
                .y_desc("risk: trusted poses that are wrong (%)")
                .draw()?;
            let pts: Vec<(f64, f64)> = self
                .curve
                .iter()
                .filter_map(|c| c.risk.map(|r| (100.0 * c.coverage, 100.0 * r)))
                .collect();
            chart.draw_series(LineSeries::new(pts.clone(), BLUE.stroke_width(2)))?;
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, BLUE.filled())))?;
            chart.draw_series(LineSeries::new(
                [(0.0, 5.0), (100.0, 5.0)],
                RED.stroke_width(1),
            ))?;
            if self.trusted > 0 {
                let op = (
                    100.0 * self.trusted as f64 / self.frames as f64,
                    100.0 * self.trusted_wrong as f64 / self.trusted as f64,
                );
                chart.draw_series([Cross::new(op, 8, BLACK.stroke_width(2))])?;
            }
            root.present()?;
            Ok(())
        };
        draw()
            .map_err(|e| EvalError::Io(format!("{}: cannot draw the plot: {e}", path.display())))?;
        image::save_buffer(path, &buffer, width, height, image::ExtendedColorType::Rgb8)
            .map_err(|e| EvalError::Io(format!("{}: cannot write the plot: {e}", path.display())))
    }
}
