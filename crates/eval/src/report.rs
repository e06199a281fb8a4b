//! The evaluation report: per-frame rows, summaries of the real frames and of the re-views, a
//! Markdown table and the box-plot groups.

use incusreg_io::json;
use serde_json::Value;

use crate::evaluate::{FrameReport, column, frame_json, summarise};
use crate::{ErrorGroup, Summary};

/// The whole report as JSON: `{"frames": [...], "summary": {"real": {...}, "views": {...}}}`.
pub fn report_json(frames: &[FrameReport], meta: Value) -> Value {
    let real: Vec<&FrameReport> = frames.iter().filter(|f| f.is_real()).collect();
    let views: Vec<&FrameReport> = frames.iter().filter(|f| !f.is_real()).collect();
    json!({
        "meta": meta,
        "frames": frames.iter().map(frame_json).collect::<Vec<_>>(),
        "summary": {
            "real": summarise(&real),
            "views": if views.is_empty() { Value::Null } else { summarise(&views) },
        },
        "trust": crate::trust::trust_report(frames).map(|t| t.to_json()),
    })
}

fn fmt(x: Option<f64>, digits: usize) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{v:.digits$}"),
        _ => "–".into(),
    }
}

fn median(frames: &[&FrameReport], name: &str) -> Option<f64> {
    let v: Vec<f64> = frames.iter().filter_map(|f| column(f, name)).collect();
    Summary::of(&v).map(|s| s.median)
}

/// Per case in report order, its real frame's group then its re-views' (each non-empty): the
/// rows of the summaries.
fn case_groups(frames: &[FrameReport]) -> Vec<(&str, bool, Vec<&FrameReport>)> {
    let mut cases: Vec<&str> = frames.iter().map(|f| f.case.as_str()).collect();
    cases.dedup();
    let mut groups = Vec::new();
    for case in cases {
        for real in [true, false] {
            let group: Vec<&FrameReport> = frames
                .iter()
                .filter(|f| f.case == case && f.is_real() == real)
                .collect();
            if !group.is_empty() {
                groups.push((case, real, group));
            }
        }
    }
    groups
}

const TABLE_HEADER: [&str; 12] = [
    "case",
    "frames",
    "found",
    "rotation (°)",
    "x (mm)",
    "y (mm)",
    "depth (%)",
    "ADD (mm)",
    "facial nerve (mm)",
    "mask IoU",
    "|Δμ|",
    "|Δν|",
];

/// The summary table's rows (header first): one per case's real frame, one per case's re-views
/// (medians, `found` counting that group's frames), and the paper's levels for comparison.
fn table_rows(frames: &[FrameReport]) -> Vec<Vec<String>> {
    let mut rows = vec![TABLE_HEADER.iter().map(|h| h.to_string()).collect()];
    for (case, real, group) in case_groups(frames) {
        let label = if real {
            "real frame".to_string()
        } else {
            format!("{} views (median)", group.len())
        };
        let found = group.iter().filter(|f| f.estimate.is_some()).count();
        let m = |name: &str, d: usize| fmt(median(&group, name), d);
        rows.push(vec![
            case.to_string(),
            label,
            format!("{found}/{}", group.len()),
            m("rotation_deg", 1),
            m("abs_dx_mm", 2),
            m("abs_dy_mm", 2),
            m("abs_dz_percent", 2),
            m("add_mm", 2),
            m("facial_nerve_mean_mm", 2),
            m("mask_iou", 2),
            m("mean_abs_dmu", 3),
            m("mean_abs_dnu", 3),
        ]);
    }
    let mut paper: Vec<String> = [
        "Zhang et al. (paper)",
        "30 predicted masks",
        "",
        "< 25",
        "< 2",
        "< 3",
        "mean 0.55",
    ]
    .iter()
    .map(|c| c.to_string())
    .collect();
    paper.resize(TABLE_HEADER.len(), String::new());
    rows.push(paper);
    rows
}

/// The summary table in Markdown (for a report file): the cells' `|` escaped.
pub fn markdown_table(frames: &[FrameReport]) -> String {
    let mut out = String::new();
    for (i, row) in table_rows(frames).iter().enumerate() {
        let cells: Vec<String> = row.iter().map(|c| c.replace('|', "\\|")).collect();
        out.push_str(&format!("| {} |\n", cells.join(" | ")));
        if i == 0 {
            out.push_str(&format!("|{}\n", "---|".repeat(row.len())));
        }
    }
    out
}

/// The summary table for a terminal: columns aligned with spaces, nothing escaped, then how many
/// frames had a pose in all.
pub fn text_table(frames: &[FrameReport]) -> String {
    let rows = table_rows(frames);
    let widths: Vec<usize> = (0..TABLE_HEADER.len())
        .map(|c| rows.iter().map(|r| r[c].chars().count()).max().unwrap_or(0))
        .collect();
    let mut out = String::new();
    for row in &rows {
        let cells: Vec<String> = row
            .iter()
            .zip(&widths)
            .map(|(cell, &w)| format!("{cell}{}", " ".repeat(w - cell.chars().count())))
            .collect();
        out.push_str(cells.join("  ").trim_end());
        out.push('\n');
    }
    out.push_str(&found_line(frames));
    out
}

/// "poses found in K of M frames (r of R real frames, v of V re-views)".
pub fn found_line(frames: &[FrameReport]) -> String {
    let count = |real: bool| {
        let group: Vec<&FrameReport> = frames.iter().filter(|f| f.is_real() == real).collect();
        (
            group.iter().filter(|f| f.estimate.is_some()).count(),
            group.len(),
        )
    };
    let ((rf, rn), (vf, vn)) = (count(true), count(false));
    let views = if vn > 0 {
        format!(", {vf} of {vn} re-views")
    } else {
        String::new()
    };
    format!(
        "poses found in {} of {} frames ({rf} of {rn} real frames{views})\n",
        rf + vf,
        rn + vn
    )
}

/// The box plot's title: the cases, the model and the mode (how the incus was found, the
/// refinement).
pub fn plot_title(frames: &[FrameReport], model: &str, mode: &str) -> String {
    let mut cases: Vec<&str> = frames.iter().map(|f| f.case.as_str()).collect();
    cases.dedup();
    // The file and its folder (a fold's model is told by its folder, `fold_6088/coordmap.onnx`).
    let path = std::path::Path::new(model);
    let parts: Vec<String> = path
        .components()
        .rev()
        .take(2)
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    let model = match parts.as_slice() {
        [file, folder] if path.components().count() > 1 => format!("{folder}/{file}"),
        _ => model.to_string(),
    };
    format!(
        "{} {} · model {model} · {mode}",
        if cases.len() == 1 { "case" } else { "cases" },
        cases.join(", ")
    )
}

/// With `--oracle truth-start`: per case and frame group, where refinements started at the truth
/// ended (median rotation error) and in how many frames the selected pose scored at least as
/// well; empty without it.
pub fn truth_start_lines(frames: &[FrameReport]) -> String {
    let mut out = String::new();
    for (case, real, group) in case_groups(frames) {
        let starts: Vec<_> = group.iter().filter_map(|f| f.truth_start).collect();
        let deg: Vec<f64> = starts.iter().map(|t| t.rotation_deg).collect();
        let Some(s) = Summary::of(&deg) else { continue };
        let selected_better = starts.iter().filter(|t| t.winner_cost <= t.cost).count();
        out.push_str(&format!(
            "{case} {}: refined from the truth, {:.1}° off (median); the selected pose scores at least as well in {selected_better}/{}\n",
            if real { "real frame" } else { "re-views" },
            s.median,
            starts.len(),
        ));
    }
    out
}

/// Where the located box put the crop, per case and frame group (frames with a hand mask): the
/// median IoU with the hand mask's box and centre distance, in how many frames the crop holds at
/// least half the incus, and in how many the locator was unsure of its blob. Empty when every box
/// is the hand mask's (`--hint hand-mask`), whose figures are exact by construction.
pub fn locator_lines(frames: &[FrameReport]) -> String {
    let mut out = String::new();
    for (case, real, group) in case_groups(frames) {
        let boxes: Vec<_> = group.iter().filter_map(|f| f.incus_box).collect();
        if boxes.iter().all(|b| b.iou > 1.0 - 1e-9) {
            continue;
        }
        let held = boxes.iter().filter(|b| b.incus_in_crop >= 0.5).count();
        let located: Vec<_> = group.iter().filter_map(|f| f.located).collect();
        let unsure = located.iter().filter(|l| l.unsure()).count();
        out.push_str(&format!(
            "{case} {}: located box IoU {} with the hand mask's, centre {} px off (medians); the crop holds at least half the incus in {held}/{}; the locator unsure in {unsure}/{}\n",
            if real { "real frame" } else { "re-views" },
            fmt(median(&group, "box_iou"), 2),
            fmt(median(&group, "box_centre_px"), 0),
            boxes.len(),
            located.len(),
        ));
    }
    out
}

/// Box-plot groups: each case's real frame, then all re-views together.
pub fn error_groups(frames: &[FrameReport]) -> Vec<ErrorGroup> {
    let to_group = |label: String, group: Vec<&FrameReport>| ErrorGroup {
        label,
        frames: group.len(),
        rotation_deg: group
            .iter()
            .filter_map(|f| column(f, "rotation_deg"))
            .collect(),
        x_mm: group
            .iter()
            .filter_map(|f| column(f, "abs_dx_mm"))
            .collect(),
        y_mm: group
            .iter()
            .filter_map(|f| column(f, "abs_dy_mm"))
            .collect(),
        z_percent: group
            .iter()
            .filter_map(|f| column(f, "abs_dz_percent"))
            .collect(),
    };
    let mut groups = vec![to_group(
        "real frames".into(),
        frames.iter().filter(|f| f.is_real()).collect(),
    )];
    let views: Vec<&FrameReport> = frames.iter().filter(|f| !f.is_real()).collect();
    if !views.is_empty() {
        groups.push(to_group("re-views".into(), views));
    }
    groups
}
