//! Physical plausibility: checks that need no data. Any failed one makes the pose untrusted
//! whatever the calibration says; each gives its reason in words a user understands.

use super::signals::Signals;

/// The depth range (mm, camera frame, the ossicles' centroid) a camera works in.
///
/// The default, 200–1,200 mm, for the surgical microscopes of the shared cases: the shortest
/// working distance of the common microscope objectives is 200 mm (f = 200 mm), and the shared
/// cases' true depths are 396, 476 and 959 mm (their pinhole cameras are the microscopes' optics at
/// their zoom, so the depth is the effective one), so the farthest case plus 25 % sets the far end.
/// A camera file that knows better states `"working_range_mm": [lo, hi]`.
pub const DEFAULT_WORKING_RANGE_MM: [f64; 2] = [200.0, 1200.0];

/// The rendered incus's linear size may differ from the network's silhouette by this fraction.
pub const SIZE_TOLERANCE: f64 = 0.3;

/// The optical axis may lie this many σ of the viewing prior from its mean direction.
pub const PRIOR_SIGMAS: f64 = 3.0;

/// Group digits by thousands ("1,190").
fn mm(x: f64) -> String {
    let r = x.round() as i64;
    let (sign, a) = if r < 0 { ("-", -r) } else { ("", r) };
    let s = a.to_string();
    let mut out = String::new();
    for (k, ch) in s.chars().enumerate() {
        if k > 0 && (s.len() - k) % 3 == 0 {
            out.push(',');
        }
        out.push(ch);
    }
    format!("{sign}{out}")
}

/// The reasons the pose is physically implausible (empty: every check passed).
pub fn physical_reasons(s: &Signals, working_range_mm: [f64; 2]) -> Vec<String> {
    let mut reasons = Vec::new();
    let [lo, hi] = working_range_mm;
    if s.depth_mm.is_nan() || s.depth_mm <= 0.0 {
        reasons.push(format!(
            "the ossicles are behind the camera (depth {} mm)",
            mm(s.depth_mm)
        ));
    } else if !(lo..=hi).contains(&s.depth_mm) {
        reasons.push(format!(
            "depth {} mm is outside the camera's working range {}–{} mm",
            mm(s.depth_mm),
            mm(lo),
            mm(hi)
        ));
    }
    // Against the amodal silhouette (the whole incus) the size must match both ways; against the
    // visible part only from below: tissue hides part of the incus in the image, not in the render.
    match s.size_ratio {
        Some(r) if s.amodal_silhouette && (r - 1.0).abs() > SIZE_TOLERANCE => {
            reasons.push(format!(
                "the incus drawn at the pose is {:.0} % of the size the network sees (allowed {:.0}–{:.0} %)",
                100.0 * r,
                100.0 * (1.0 - SIZE_TOLERANCE),
                100.0 * (1.0 + SIZE_TOLERANCE)
            ))
        }
        Some(r) if !s.amodal_silhouette && r < 1.0 - SIZE_TOLERANCE => reasons.push(format!(
            "the incus drawn at the pose is {:.0} % of the size of its part the network sees (at least {:.0} %)",
            100.0 * r,
            100.0 * (1.0 - SIZE_TOLERANCE)
        )),
        Some(_) => {}
        None if s.mask_iou.is_some() => {
            reasons.push("the network's silhouette of the incus is empty".into())
        }
        None => {}
    }
    if let (Some(d), Some(sd)) = (s.prior_deg, s.prior_spread_deg)
        && d > PRIOR_SIGMAS * sd
    {
        reasons.push(format!(
            "the view direction is {d:.0}° from the model's usual view (more than {PRIOR_SIGMAS:.0} σ = {:.0}°)",
            PRIOR_SIGMAS * sd
        ));
    }
    reasons
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Signals of a right-looking pose, the fixture the trust tests vary one field of.
    pub(crate) fn plausible() -> Signals {
        Signals {
            depth_mm: 476.0,
            mask_iou: Some(0.8),
            size_ratio: Some(1.05),
            visible_size_ratio: Some(1.2),
            amodal_silhouette: true,
            inlier_ratio: 0.9,
            rmse_px: 2.0,
            std_rot_deg: 3.0,
            std_centroid_mm: 0.5,
            margin: Some(0.1),
            locator_mean_probability: Some(0.9),
            locator_unsure: Some(false),
            prior_deg: Some(10.0),
            prior_spread_deg: Some(20.0),
            visible_pixels: 3000,
        }
    }

    #[test]
    fn a_plausible_pose_passes_every_check() {
        assert!(physical_reasons(&plausible(), DEFAULT_WORKING_RANGE_MM).is_empty());
    }

    #[test]
    fn a_depth_outside_the_working_range_is_named() {
        let s = Signals {
            depth_mm: 1190.0,
            ..plausible()
        };
        let r = physical_reasons(&s, [300.0, 1000.0]);
        assert_eq!(
            r,
            ["depth 1,190 mm is outside the camera's working range 300–1,000 mm"]
        );
        let s = Signals {
            depth_mm: -20.0,
            ..plausible()
        };
        assert!(physical_reasons(&s, DEFAULT_WORKING_RANGE_MM)[0].contains("behind the camera"));
    }

    #[test]
    fn a_wrong_apparent_size_is_named() {
        for ratio in [0.6, 1.35, 2.0] {
            let s = Signals {
                size_ratio: Some(ratio),
                ..plausible()
            };
            let r = physical_reasons(&s, DEFAULT_WORKING_RANGE_MM);
            assert_eq!(r.len(), 1, "{ratio}: {r:?}");
            assert!(r[0].contains("of the size the network sees"), "{r:?}");
        }
        // Against the visible part only, a render larger than it is what tissue in front does; a
        // render smaller than what is seen is impossible.
        let visible = |ratio| Signals {
            size_ratio: Some(ratio),
            amodal_silhouette: false,
            ..plausible()
        };
        assert!(physical_reasons(&visible(2.0), DEFAULT_WORKING_RANGE_MM).is_empty());
        let r = physical_reasons(&visible(0.6), DEFAULT_WORKING_RANGE_MM);
        assert!(
            r.len() == 1 && r[0].contains("60 % of the size of its part"),
            "{r:?}"
        );
    }

    #[test]
    fn an_unusual_view_direction_is_named() {
        let s = Signals {
            prior_deg: Some(70.0),
            ..plausible()
        };
        let r = physical_reasons(&s, DEFAULT_WORKING_RANGE_MM);
        assert!(r.len() == 1 && r[0].contains("70°"), "{r:?}");
    }
}
