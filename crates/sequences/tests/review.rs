//! Re-view sequences of the shared cases: the truth follows the frames (the rendered ossicles
//! at each frame's truth contain the warped incus mask), the motion is smooth except at the
//! cut, the instrument passes over the incus for its 15 frames, and the same seed gives the
//! same frames.

use std::path::{Path, PathBuf};

use incusreg_eval::Case;
use incusreg_render::{RenderOptions, SceneMesh, render};
use incusreg_sequences::{ReviewOptions, review_sequence};

fn shared_case(id: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/ossicles/cases")
        .join(id);
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!(
            "skipped: the shared ossicles data is not present at {}",
            p.display()
        );
        None
    }
}

fn angle_deg(a: &[f64; 9], b: &[f64; 9]) -> f64 {
    let ra = nalgebra::Matrix3::from_row_slice(a);
    let rb = nalgebra::Matrix3::from_row_slice(b);
    let c = ((ra * rb.transpose()).trace() - 1.0) / 2.0;
    c.clamp(-1.0, 1.0).acos().to_degrees()
}

#[test]
fn the_truth_follows_the_frames_and_the_events_happen_where_flagged() {
    for id in ["5997", "6088", "6742"] {
        let Some(dir) = shared_case(id) else { return };
        let case = Case::load(&dir).unwrap();
        let options = ReviewOptions {
            frames: 120,
            downscale: 4,
            seed: 3,
            ..ReviewOptions::default()
        };
        let seq = review_sequence(&case, options).unwrap();
        let timeline = *seq.timeline();
        let k = *seq.camera();
        let frames: Vec<_> = seq.collect();
        let t0 = &frames[0].1;
        // Still start: the case's own view and truth.
        let gt = case.gt.rotation.matrix();
        let gt_r: [f64; 9] = std::array::from_fn(|i| gt[(i / 3, i % 3)]);
        assert!(angle_deg(&t0.cam_r_m2c, &gt_r) < 1e-9, "{id}");
        for w in frames.windows(2) {
            let (a, b) = (&w[0].1, &w[1].1);
            let step = angle_deg(&a.cam_r_m2c, &b.cam_r_m2c);
            if b.flags.cut {
                assert!((step - 60.0).abs() < 2.0, "{id}: cut of {step:.2}°");
            } else {
                assert!(step < 1.5, "{id}: frame {} moves {step:.2}°", b.index);
            }
        }
        assert_eq!(frames.iter().filter(|f| f.1.flags.cut).count(), 1);
        assert_eq!(frames.iter().position(|f| f.1.flags.cut), timeline.cut);
        // The instrument covers the incus only inside its window, and most of it at the middle.
        let occluded: Vec<usize> = frames
            .iter()
            .filter(|f| f.1.flags.occluded)
            .map(|f| f.1.index)
            .collect();
        let (s, e) = timeline.instrument;
        assert!(
            occluded.iter().all(|&i| s <= i && i < e),
            "{id}: {occluded:?}"
        );
        assert!(
            occluded.len() >= 5,
            "{id}: only {} occluded frames",
            occluded.len()
        );
        let mid = &frames[(s + e) / 2].1;
        assert!(
            mid.occluded_fraction > 0.3,
            "{id}: {:.2}",
            mid.occluded_fraction
        );
        // The rendered ossicles at the truth contain the warped incus mask's box (a wrong pose,
        // scale of K or warp would put them apart).
        for f in frames.iter().step_by(10) {
            let t = &f.1;
            let pose = t.pose();
            let r = render(
                &[SceneMesh::new(&case.ossicles, pose)],
                &k,
                None,
                RenderOptions::visibility(),
            )
            .unwrap();
            let Some([bx, by, bw, bh]) = t.mask_bbox else {
                continue;
            };
            let inside = (by..by + bh)
                .flat_map(|y| (bx..bx + bw).map(move |x| (x, y)))
                .filter(|&(x, y)| r.hit_at(x, y).is_some())
                .count();
            // The hand mask is the visible incus, the render the whole ossicles: its box is
            // mostly covered (the box's corners may be off a curved incus).
            let share = inside as f64 / (bw * bh) as f64;
            assert!(
                share > 0.5,
                "{id} frame {}: {share:.2} of the mask box is on the ossicles",
                t.index
            );
            let c = t.centroid_px.unwrap();
            assert!(c[0] > 0.0 && c[0] < k.width as f64 && c[1] > 0.0 && c[1] < k.height as f64);
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_sequence() {
    let Some(dir) = shared_case("6742") else {
        return;
    };
    let case = Case::load(&dir).unwrap();
    let options = ReviewOptions {
        frames: 40,
        downscale: 8,
        seed: 11,
        ..ReviewOptions::default()
    };
    let a: Vec<_> = review_sequence(&case, options)
        .unwrap()
        .skip(15)
        .take(3)
        .collect();
    let b: Vec<_> = review_sequence(&case, options)
        .unwrap()
        .skip(15)
        .take(3)
        .collect();
    let c: Vec<_> = review_sequence(
        &case,
        ReviewOptions {
            seed: 12,
            ..options
        },
    )
    .unwrap()
    .skip(15)
    .take(3)
    .collect();
    for ((x, y), z) in a.iter().zip(&b).zip(&c) {
        assert_eq!(x.0, y.0);
        assert_eq!(x.1, y.1);
        assert_ne!(x.0, z.0);
    }
}
