//! The paper's figure: box plots of rotation error (°), |x| and |y| translation error (mm) and
//! depth error (% of the true depth), one box per group of frames, with every sample drawn on top
//! (the real-frame groups hold one sample per case) and the paper's reported levels as dashed lines.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::EvalError;
use crate::stats::quantile;

/// The errors of one group of frames (e.g. "6108, real frame" or "synthetic views").
#[derive(Debug, Clone, Default)]
pub struct ErrorGroup {
    pub label: String,
    /// Frames in the group; those with a pose have a sample in each error list, so
    /// `frames - rotation_deg.len()` had none.
    pub frames: usize,
    pub rotation_deg: Vec<f64>,
    pub x_mm: Vec<f64>,
    pub y_mm: Vec<f64>,
    pub z_percent: Vec<f64>,
}

/// The levels Zhang et al. report (rotation < 25°, x < 2 mm, y < 3 mm, mean depth error 0.55 %).
pub const PAPER_LEVELS: [f64; 4] = [25.0, 2.0, 3.0, 0.55];

/// Per panel: its caption, its y axis (with the unit) and the paper's line in the legend (the
/// level and the unit of that axis; the depth level is a mean, the others upper bounds).
const PANELS: [(&str, &str, &str); 4] = [
    ("rotation", "rotation error (°)", "paper: < 25°"),
    ("x translation", "|x| error (mm)", "paper: < 2 mm"),
    ("y translation", "|y| error (mm)", "paper: < 3 mm"),
    (
        "depth",
        "|depth| error (% of the true depth)",
        "paper: mean 0.55 %",
    ),
];

/// Height of the band above the panels that holds the title and the count of frames without a pose.
const TITLE_HEIGHT: u32 = 70;

/// The line under the title: how many frames of each group had no pose (and so no sample).
pub fn without_pose_line(groups: &[ErrorGroup]) -> String {
    let parts: Vec<String> = groups
        .iter()
        .map(|g| {
            format!(
                "{} of {} {} without a pose",
                g.frames.saturating_sub(g.rotation_deg.len()),
                g.frames,
                g.label
            )
        })
        .collect();
    parts.join("; ")
}

static FONT: Once = Once::new();

pub(crate) fn register_font() {
    FONT.call_once(|| {
        // DejaVu Sans is bundled (assets/LICENSE-DejaVu.txt) so that plots need no system fonts.
        let bytes: &'static [u8] = include_bytes!("../assets/DejaVuSans.ttf");
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .unwrap_or_else(|_| unreachable!("the bundled font is a valid TrueType file"));
    });
}

/// Draw the four-panel box plot to a PNG file, under `title` (the cases, the model, the mode) and
/// the count of frames without a pose per group.
pub fn box_plot(groups: &[ErrorGroup], title: &str, path: &Path) -> Result<(), EvalError> {
    if groups.is_empty() {
        return Err(EvalError::Invalid(
            "nothing to plot: no error samples".into(),
        ));
    }
    register_font();
    let width = (420 * 4).max(160 * groups.len() as u32 * 4);
    let height = 520 + TITLE_HEIGHT;
    // Drawn into an RGB buffer and encoded with the workspace's `image` crate (plotters' own
    // encoder would pull in a second version of it).
    let mut buffer = vec![0u8; (width * height * 3) as usize];
    let mut draw = || -> Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::with_buffer(&mut buffer, (width, height)).into_drawing_area();
        root.fill(&WHITE)?;
        let (top, body) = root.split_vertically(TITLE_HEIGHT);
        let centred = |size: u32| {
            ("sans-serif", size).into_font().color(&BLACK).pos(
                plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Center,
                    plotters::style::text_anchor::VPos::Top,
                ),
            )
        };
        let middle = (width / 2) as i32;
        top.draw(&Text::new(title.to_string(), (middle, 10), centred(22)))?;
        top.draw(&Text::new(
            without_pose_line(groups),
            (middle, 42),
            centred(16),
        ))?;
        let panels = body.split_evenly((1, 4));
        for (k, area) in panels.iter().enumerate() {
            let samples: Vec<&[f64]> = groups
                .iter()
                .map(|g| match k {
                    0 => g.rotation_deg.as_slice(),
                    1 => g.x_mm.as_slice(),
                    2 => g.y_mm.as_slice(),
                    _ => g.z_percent.as_slice(),
                })
                .collect();
            draw_panel(area, k, groups, &samples)?;
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| EvalError::Io(format!("{}: cannot draw the plot: {e}", path.display())))?;
    image::save_buffer(path, &buffer, width, height, image::ExtendedColorType::Rgb8)
        .map_err(|e| EvalError::Io(format!("{}: cannot write the plot: {e}", path.display())))
}

fn draw_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    k: usize,
    groups: &[ErrorGroup],
    samples: &[&[f64]],
) -> Result<(), Box<dyn std::error::Error>> {
    let (title, axis, paper_label) = PANELS[k];
    let finite = |s: &&[f64]| {
        let mut v: Vec<f64> = s.iter().copied().filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        v
    };
    let y_max = samples
        .iter()
        .flat_map(&finite)
        .fold(PAPER_LEVELS[k], f64::max)
        * 1.1;
    let n = groups.len();
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(60)
        .y_label_area_size(64)
        .build_cartesian_2d(-0.5f64..n as f64 - 0.5, 0f64..y_max)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .light_line_style(TRANSPARENT)
        .y_labels(8)
        .x_labels(n)
        .y_desc(axis)
        .x_label_formatter(&|v| {
            let i = v.round();
            if (v - i).abs() < 1e-6 && i >= 0.0 {
                groups
                    .get(i as usize)
                    .map(|g| g.label.clone())
                    .unwrap_or_default()
            } else {
                String::new()
            }
        })
        .label_style(("sans-serif", 13))
        .draw()?;
    let paper = PAPER_LEVELS[k];
    chart
        .draw_series(DashedLineSeries::new(
            [(-0.5, paper), (n as f64 - 0.5, paper)],
            6,
            4,
            RED.stroke_width(2),
        ))?
        .label(paper_label)
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], RED.stroke_width(2)));
    for (i, s) in samples.iter().enumerate() {
        let v = finite(s);
        let x = i as f64;
        if v.len() >= 2 {
            // Tukey's box: quartiles, whiskers to the furthest samples within 1.5 IQR.
            let (q1, med, q3) = (quantile(&v, 0.25), quantile(&v, 0.5), quantile(&v, 0.75));
            let iqr = q3 - q1;
            let lo = v
                .iter()
                .copied()
                .find(|&y| y >= q1 - 1.5 * iqr)
                .unwrap_or(q1);
            let hi = v
                .iter()
                .rev()
                .copied()
                .find(|&y| y <= q3 + 1.5 * iqr)
                .unwrap_or(q3);
            let half = 0.18;
            let style = BLUE.stroke_width(2);
            chart.draw_series([
                PathElement::new(
                    [
                        (x - half, q1),
                        (x + half, q1),
                        (x + half, q3),
                        (x - half, q3),
                        (x - half, q1),
                    ],
                    style,
                ),
                PathElement::new([(x - half, med), (x + half, med)], BLUE.stroke_width(3)),
                PathElement::new([(x, q3), (x, hi)], style),
                PathElement::new([(x, q1), (x, lo)], style),
                PathElement::new([(x - half / 2.0, hi), (x + half / 2.0, hi)], style),
                PathElement::new([(x - half / 2.0, lo), (x + half / 2.0, lo)], style),
            ])?;
        }
        chart.draw_series(
            v.iter()
                .map(|&y| Circle::new((x, y), 4, BLACK.mix(0.6).filled())),
        )?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_plot_writes_a_png_of_four_panels() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("errors.png");
        let groups = vec![
            ErrorGroup {
                label: "real frames".into(),
                frames: 4,
                rotation_deg: vec![3.0, 7.0, 30.0],
                x_mm: vec![0.1, 0.3, 0.2],
                y_mm: vec![0.2, 0.1, 0.5],
                z_percent: vec![1.0, 2.0, f64::NAN],
            },
            ErrorGroup {
                label: "re-views".into(),
                frames: 30,
                rotation_deg: vec![1.0; 30],
                x_mm: vec![0.1; 30],
                y_mm: vec![0.1; 30],
                z_percent: vec![0.5; 30],
            },
        ];
        assert_eq!(
            without_pose_line(&groups),
            "1 of 4 real frames without a pose; 0 of 30 re-views without a pose"
        );
        box_plot(
            &groups,
            "cases 6088 · model m.onnx · locate, refine off",
            &path,
        )
        .unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (1680, 520 + TITLE_HEIGHT));
        // The title band holds text.
        let title_ink = (0..1680)
            .flat_map(|x| (0..TITLE_HEIGHT).map(move |y| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0 != [255, 255, 255])
            .count();
        assert!(title_ink > 500, "{title_ink}");
        // Something other than the white background was drawn in every panel.
        for k in 0..4 {
            let inked = (k * 420..(k + 1) * 420)
                .flat_map(|x| (TITLE_HEIGHT..520 + TITLE_HEIGHT).map(move |y| (x, y)))
                .filter(|&(x, y)| img.get_pixel(x, y).0 != [255, 255, 255])
                .count();
            assert!(inked > 1000, "panel {k} is blank");
        }
    }

    #[test]
    fn an_empty_plot_is_an_error() {
        assert!(box_plot(&[], "", Path::new("unused.png")).is_err());
    }
}
