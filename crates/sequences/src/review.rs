//! Exact re-view sequences of a real frame: a camera that only rotates about its centre (a
//! smooth roll and pan, one cut) sees the frame warped by K R K⁻¹, so each frame's truth is the
//! case's ground truth moved by R exactly (`incusreg_eval::reviews`, which does the warp). On
//! top: exposure changes, defocus, sensor noise and a synthetic instrument sweeping over the
//! incus.

use image::{GrayImage, Luma};
use incusreg_eval::Case;
use incusreg_eval::reviews::re_view;
use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::{RenderOptions, SceneMesh, render};
use nalgebra::{Point2, Rotation3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::appearance::{Canvas, bump};
use crate::instrument::sweep;
use crate::timeline::{Timeline, smoothstep};
use crate::truth::{Appearance, Flags, FrameTruth, bop_arrays, project};
use crate::{SequenceError, downscale, frame_rng, mask_stats};

/// How a re-view sequence moves and looks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReviewOptions {
    pub frames: usize,
    pub fps: u32,
    pub seed: u64,
    /// Amplitude of the roll about the optical axis.
    pub max_roll_deg: f64,
    /// Amplitude of the pan of the incus across the image, as a share of its width and height.
    pub pan_fraction: f64,
    /// Frames of the instrument's sweep (0: no instrument).
    pub instrument_frames: usize,
    /// The cut: a jump of the view by this angle about the ray through the incus (`None`: no cut).
    pub cut_deg: Option<f64>,
    /// Output at 1/`downscale` of the frame's size (box filter; K scaled with it, so the truth
    /// stays exact).
    pub downscale: u32,
}

impl Default for ReviewOptions {
    fn default() -> Self {
        ReviewOptions {
            frames: 300,
            fps: 30,
            seed: 0,
            max_roll_deg: 15.0,
            pan_fraction: 0.12,
            instrument_frames: 15,
            cut_deg: Some(60.0),
            downscale: 1,
        }
    }
}

/// The frames of a re-view sequence, generated one at a time.
pub struct ReviewSequence<'a> {
    case: &'a Case,
    mask: GrayImage,
    /// Where the visible incus is in the source frame (its mask's centroid).
    anchor: Point2<f64>,
    /// Its size: the radius of a disc of the mask's area.
    radius_px: f64,
    options: ReviewOptions,
    timeline: Timeline,
    out_camera: Intrinsics,
    centroid: [f64; 3],
    phases: [f64; 5],
    pan_amplitude: [f64; 2],
    instrument_axis_rad: f64,
    instrument_width_px: f64,
    next: usize,
    pub mask_source: &'static str,
}

/// Start a re-view sequence of `case` (its frame, ground truth and, when present, hand mask;
/// without one, the ossicles rendered at the ground truth stand in for it).
pub fn review_sequence(
    case: &Case,
    options: ReviewOptions,
) -> Result<ReviewSequence<'_>, SequenceError> {
    crate::check_common(options.frames, options.fps, options.downscale, &case.camera)?;
    if !(options.max_roll_deg.is_finite() && options.pan_fraction.is_finite())
        || options.pan_fraction < 0.0
    {
        return Err(SequenceError::Invalid(
            "the roll and pan amplitudes must be finite and the pan not negative".into(),
        ));
    }
    let k = &case.camera;
    let (mask, mask_source) = match &case.hand_mask {
        Some(m) => (
            m.clone(),
            "hand-drawn incus mask (hand_mask.png), warped with the frame",
        ),
        None => (
            rendered_mask(case)?,
            "ossicles rendered at the ground truth (the case has no hand_mask.png)",
        ),
    };
    let (mut n, mut sx, mut sy) = (0usize, 0.0, 0.0);
    for (x, y, p) in mask.enumerate_pixels() {
        if p.0[0] > 127 {
            n += 1;
            sx += x as f64 + 0.5;
            sy += y as f64 + 0.5;
        }
    }
    if n == 0 {
        return Err(SequenceError::Input {
            path: case.dir.clone(),
            message: "the incus is not visible (empty mask): nothing to follow".into(),
        });
    }
    let anchor = Point2::new(sx / n as f64, sy / n as f64);
    let mut rng = Pcg64::seed_from_u64(options.seed ^ 0x5EED_4E71_E005);
    let phases = std::array::from_fn(|_| rng.random_range(0.0..std::f64::consts::TAU));
    // The pan keeps the incus inside the central 70 % of the image.
    let (w, h) = (k.width as f64, k.height as f64);
    let room_x = (0.35 * w - (anchor.x - w / 2.0).abs()).max(0.0);
    let room_y = (0.35 * h - (anchor.y - h / 2.0).abs()).max(0.0);
    let pan_amplitude = [
        (options.pan_fraction * w).min(room_x),
        (options.pan_fraction * h).min(room_y),
    ];
    let instrument_axis_rad = rng.random_range(20f64..70.0).to_radians()
        + if rng.random_bool(0.5) {
            std::f64::consts::PI
        } else {
            0.0
        };
    let mask_points: Vec<[f64; 2]> = mask
        .enumerate_pixels()
        .filter(|(_, _, p)| p.0[0] > 127)
        .map(|(x, y, _)| [x as f64 + 0.5, y as f64 + 0.5])
        .collect();
    let instrument_width_px =
        hiding_width(&mask_points, [anchor.x, anchor.y], instrument_axis_rad).max(24.0);
    let centroid = case
        .ossicles
        .vertex_centroid()
        .ok_or_else(|| SequenceError::Input {
            path: case.dir.clone(),
            message: "the ossicles mesh has no vertices".into(),
        })?;
    let out_camera = k.downscaled(
        options.downscale,
        k.width / options.downscale,
        k.height / options.downscale,
    );
    Ok(ReviewSequence {
        case,
        mask,
        anchor,
        radius_px: (n as f64 / std::f64::consts::PI).sqrt(),
        options,
        timeline: Timeline::new(
            options.frames,
            options.instrument_frames,
            options.cut_deg.is_some(),
        ),
        out_camera,
        centroid,
        phases,
        pan_amplitude,
        instrument_axis_rad,
        instrument_width_px,
        next: 0,
        mask_source,
    })
}

fn rendered_mask(case: &Case) -> Result<GrayImage, SequenceError> {
    let r = render(
        &[SceneMesh::new(&case.ossicles, case.gt)],
        &case.camera,
        None,
        RenderOptions::visibility(),
    )
    .map_err(|e| SequenceError::Input {
        path: case.dir.clone(),
        message: format!("cannot render the ossicles at the ground truth ({e})"),
    })?;
    let mut m = GrayImage::new(case.camera.width, case.camera.height);
    for (i, covered) in r.mask().into_iter().enumerate() {
        if covered {
            let (x, y) = (i as u32 % m.width(), i as u32 / m.width());
            m.put_pixel(x, y, Luma([255]));
        }
    }
    Ok(m)
}

impl ReviewSequence<'_> {
    pub fn timeline(&self) -> &Timeline {
        &self.timeline
    }

    /// The camera of the output frames (the case's, scaled by the downscale).
    pub fn camera(&self) -> &Intrinsics {
        &self.out_camera
    }

    /// The rotation of the camera at frame `i` relative to the case's: the smooth roll and pan,
    /// then, after the cut, the jump about the ray through the incus.
    pub fn camera_rotation(&self, i: usize) -> Rotation3<f64> {
        let k = &self.case.camera;
        let o = &self.options;
        let tau = i.saturating_sub(self.timeline.still) as f64 / o.fps as f64;
        let e = if i < self.timeline.still {
            0.0
        } else {
            smoothstep(tau)
        };
        let p = &self.phases;
        let wave =
            |period_s: f64, phase: f64| (std::f64::consts::TAU * tau / period_s + phase).sin();
        // Starting each wave at its phase would jump: subtract the value at τ = 0, so that every
        // angle and offset is 0 on the still frames and grows from there.
        let from_rest = |period_s: f64, phase: f64| wave(period_s, phase) - phase.sin();
        let roll = e * o.max_roll_deg.to_radians() * from_rest(8.1, p[0]) / 2.0;
        let target = Point2::new(
            self.anchor.x + e * self.pan_amplitude[0] * from_rest(5.3, p[1]) / 2.0,
            self.anchor.y + e * self.pan_amplitude[1] * from_rest(6.7, p[2]) / 2.0,
        );
        let optical_axis = Unit::new_unchecked(Vector3::z());
        let roll = Rotation3::from_axis_angle(&optical_axis, roll);
        let rolled = roll * k.unproject(&self.anchor);
        let pan = Rotation3::rotation_between(&rolled, &k.unproject(&target))
            .unwrap_or_else(Rotation3::identity);
        let mut c = pan * roll;
        if let (true, Some(jump)) = (self.timeline.after_cut(i), o.cut_deg) {
            let ray = Unit::new_normalize(k.unproject(&self.anchor));
            c *= Rotation3::from_axis_angle(&ray, jump.to_radians());
        }
        c
    }

    fn appearance(&self, i: usize) -> Appearance {
        let tau = i.saturating_sub(self.timeline.still) as f64 / self.options.fps as f64;
        let e = if i < self.timeline.still {
            0.0
        } else {
            smoothstep(tau)
        };
        let g = (std::f64::consts::TAU * tau / 4.3 + self.phases[3]).sin() - self.phases[3].sin();
        Appearance {
            gain: 1.0 + 0.1 * e * g,
            blur_sigma_px: 2.5 * bump(i, self.timeline.blur.0, self.timeline.blur.1),
            noise_sigma: 1.5 + 4.5 * bump(i, self.timeline.noise.0, self.timeline.noise.1),
        }
    }

    fn frame(&self, i: usize) -> (image::RgbImage, FrameTruth) {
        let case = self.case;
        let c = self.camera_rotation(i);
        let view = re_view(&case.frame, &self.mask, &case.camera, &case.gt, &c);
        let mut canvas = Canvas::from_rgb(&view.frame);
        let mut occluded_fraction = 0.0;
        let visible: Vec<bool> = view.mask.pixels().map(|p| p.0[0] > 127).collect();
        if let Some((k, len)) = self.timeline.in_instrument(i) {
            // The sweep follows the incus where the warp put it.
            let centre = warp_point(&case.camera, &c, &self.anchor);
            let width = self.instrument_width_px;
            let covered = sweep(
                centre,
                self.radius_px,
                self.instrument_axis_rad,
                width,
                k,
                len,
            )
            .draw(&mut canvas);
            let total = visible.iter().filter(|&&v| v).count();
            let hidden = visible
                .iter()
                .zip(&covered)
                .filter(|(v, c)| **v && **c)
                .count();
            if total > 0 {
                occluded_fraction = hidden as f64 / total as f64;
            }
        }
        let d = self.options.downscale;
        let mut canvas = downscale(&canvas, d);
        let a = self.appearance(i);
        canvas.blur(a.blur_sigma_px);
        canvas.gain(a.gain);
        canvas.noise(a.noise_sigma, &mut frame_rng(self.options.seed, i));
        let image = canvas.to_rgb();
        let (bbox, pixels) = mask_stats(&visible, case.camera.width, case.camera.height, d);
        let pose: Pose = view.pose;
        let (r, t, kk) = bop_arrays(&pose, &self.out_camera);
        let truth = FrameTruth {
            index: i,
            file: None,
            timestamp_s: i as f64 / self.options.fps as f64,
            cam_r_m2c: r,
            cam_t_m2c: t,
            cam_k: kk,
            flags: Flags {
                occluded: occluded_fraction > 0.0,
                cut: self.timeline.cut == Some(i),
            },
            occluded_fraction,
            centroid_px: project(&pose, &self.out_camera, &self.centroid),
            mask_bbox: bbox,
            mask_pixels: pixels,
            appearance: a,
        };
        (image, truth)
    }
}

/// Share of the incus the instrument hides in the middle of its pass.
pub const INSTRUMENT_HIDES: f64 = 0.5;

/// The width of a shaft along `axis_rad` through `centre` that covers [`INSTRUMENT_HIDES`] of
/// `points` (the incus's pixels or projected vertices): twice that quantile of their distances
/// to the shaft's axis. A fixed share, whatever the incus's shape and the shaft's direction.
pub(crate) fn hiding_width(points: &[[f64; 2]], centre: [f64; 2], axis_rad: f64) -> f64 {
    let normal = [-axis_rad.sin(), axis_rad.cos()];
    let mut d: Vec<f64> = points
        .iter()
        .map(|p| ((p[0] - centre[0]) * normal[0] + (p[1] - centre[1]) * normal[1]).abs())
        .collect();
    if d.is_empty() {
        return 0.0;
    }
    d.sort_by(f64::total_cmp);
    let k = ((d.len() as f64 * INSTRUMENT_HIDES) as usize).min(d.len() - 1);
    2.0 * d[k]
}

/// Where the camera rotation `c` sends a pixel of the source frame.
fn warp_point(k: &Intrinsics, c: &Rotation3<f64>, p: &Point2<f64>) -> Point2<f64> {
    let ray = c * k.unproject(p);
    Point2::new(k.fx * ray.x / ray.z + k.cx, k.fy * ray.y / ray.z + k.cy)
}

impl Iterator for ReviewSequence<'_> {
    type Item = (image::RgbImage, FrameTruth);

    fn next(&mut self) -> Option<Self::Item> {
        if self.next >= self.options.frames {
            return None;
        }
        let i = self.next;
        self.next += 1;
        Some(self.frame(i))
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.options.frames - self.next;
        (left, Some(left))
    }
}
