//! ms per tracked frame against per-frame estimation (`incusreg pose`'s pipeline) on the same
//! frames: a re-view sequence of the shared case 5997 (roll 0.3°/frame, pan 0.002°/frame), the
//! built-in model; tracked with the region term (the default: beside the network), with the
//! region term after the network (the default until later on 2026-12-21), as the default was
//! before 2026-12-21 (the fast refinement, then the region term on the rendered contour), and
//! without the term. Per frame: the default `pose` path with the frame's box (the locator is not
//! shipped: it would add its own time), and the accuracy mode the tracker acquires with
//! (`--tta --refine thorough`). After criterion's runs, the medians over the sequence and the
//! ratios are printed. Decoding and warping are outside every timing. Skipped without ../shared.

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use common::{Motion, case, estimator, frame, median, serial_before, skip_reason};
use criterion::{Criterion, criterion_group};
use incusreg_infer::region::ContourSource;
use incusreg_infer::{EstimatorSettings, Hint, RefineMode, SessionOptions};
use incusreg_track::{Start, Tracker, TrackerOptions};

const FRAMES: usize = 20;

fn bench(c: &mut Criterion) {
    if let Some(why) = skip_reason() {
        eprintln!("skipping: {why}");
        return;
    }
    let case = case("5997");
    let (mut est, patient, options) = estimator(&case);
    let motion = Motion::FOLLOW;
    let frames: Vec<_> = (0..FRAMES).map(|i| frame(&case, &motion, i)).collect();
    // There and back again: the tracker never meets a jump.
    let order: Vec<usize> = (0..FRAMES).chain((1..FRAMES - 1).rev()).collect();
    // Without the region term: the fast refinement and the filter's floors for the network's
    // pose, as `--no-region-term` sets them.
    let settings = EstimatorSettings::default();
    let without_region =
        TrackerOptions::from_settings(&settings, SessionOptions::default(), None, false).unwrap();
    // The default before 2026-12-21: the region term on the rendered silhouette's contour pixels,
    // after the fast refinement.
    let before = {
        let mut o =
            TrackerOptions::from_settings(&settings, SessionOptions::default(), Some(true), true)
                .unwrap();
        if let Some(r) = o.region.as_mut() {
            r.joint.term.contour = ContourSource::Rendered;
        }
        serial_before(&o)
    };
    // The default until the region term ran beside the network (later on 2026-12-21).
    let serial = serial_before(&options);
    let mut group = c.benchmark_group("track");
    group.sample_size(20);
    for (name, o) in [
        ("tracked_frame", &options),
        ("tracked_frame_serial", &serial),
        ("tracked_frame_before_2026_12_21", &before),
        ("tracked_frame_without_region_term", &without_region),
    ] {
        let mut tracker = Tracker::new(Start::Mask(frames[0].mask.clone()), o.clone());
        let mut next = 0usize;
        group.bench_function(name, |b| {
            b.iter(|| {
                let f = &frames[order[next % order.len()]];
                next += 1;
                tracker
                    .update(&mut est, &f.image, &patient, &case.k)
                    .unwrap()
            })
        });
    }
    // `incusreg pose` runs the network on one thread per core (the tracker on one, beside the
    // region term): the per-frame rows get their own estimator with the pose command's threads.
    let mut pose_est = per_frame_estimator();
    let default_options = pose_est.options().clone();
    let mut i = 0usize;
    group.bench_function("pose_per_frame_default", |b| {
        b.iter(|| {
            let f = &frames[i % FRAMES];
            i += 1;
            pose_est
                .estimate(
                    &f.image,
                    &patient,
                    &case.k,
                    Hint::BBox(f.mask_bbox.unwrap()),
                )
                .unwrap()
        })
    });
    let accurate = EstimatorSettings {
        tta: true,
        refine: RefineMode::Thorough,
        ..EstimatorSettings::default()
    }
    .options(SessionOptions::default())
    .unwrap();
    pose_est.swap_options(accurate.clone()).unwrap();
    group.sample_size(10);
    group.bench_function("pose_per_frame_accurate", |b| {
        b.iter(|| {
            let f = &frames[i % FRAMES];
            i += 1;
            pose_est
                .estimate(
                    &f.image,
                    &patient,
                    &case.k,
                    Hint::BBox(f.mask_bbox.unwrap()),
                )
                .unwrap()
        })
    });
    group.finish();

    // The same frames once more, each timed, for the medians and the ratios.
    let mut tracked_with = |o: TrackerOptions| {
        let mut tracker = Tracker::new(Start::Mask(frames[0].mask.clone()), o);
        let mut tracked = Vec::new();
        for (n, &j) in order.iter().enumerate() {
            let f = tracker
                .update(&mut est, &frames[j].image, &patient, &case.k)
                .unwrap();
            if n > 0 {
                tracked.push(f.estimate.timings.total);
            }
        }
        median(tracked)
    };
    let t = tracked_with(options);
    let t_serial = tracked_with(serial);
    let t_before = tracked_with(before);
    let t_without = tracked_with(without_region);
    let mut per_frame = |options: &incusreg_infer::EstimatorOptions| {
        pose_est.swap_options(options.clone()).unwrap();
        frames
            .iter()
            .map(|f| {
                let t = Instant::now();
                pose_est
                    .estimate(
                        &f.image,
                        &patient,
                        &case.k,
                        Hint::BBox(f.mask_bbox.unwrap()),
                    )
                    .unwrap();
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect::<Vec<f64>>()
    };
    let default = per_frame(&default_options);
    let accurate = per_frame(&accurate);
    let (d, a) = (median(default), median(accurate));
    println!(
        "median ms per frame: tracked {t:.1} (the region term after the network {t_serial:.1}, the \
         default before 2026-12-21 {t_before:.1}, without the region term {t_without:.1}), pose \
         default {d:.1}, pose --tta --refine thorough {a:.1}; ratio tracked/serial {:.2}, \
         tracked/default {:.2} (before {:.2}, without the term {:.2}), tracked/accurate {:.3}",
        t / t_serial,
        t / d,
        t_before / d,
        t_without / d,
        t / a
    );
}

// No plots: criterion's plotting panics here (`FontUnavailable`: its plotters build finds no font
// to draw text with), so a plain `cargo bench` would end in a panic; the figures are the medians.
/// The estimator `incusreg pose` loads: the default settings, one ONNX Runtime thread per core.
fn per_frame_estimator() -> incusreg_infer::Estimator {
    use incusreg_infer::Estimator;
    let options = EstimatorSettings::default()
        .options(SessionOptions::default())
        .unwrap();
    Estimator::new(
        &Estimator::builtin_coordmap().unwrap(),
        None,
        Estimator::builtin_map().unwrap(),
        options,
    )
    .unwrap()
}

criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench
}

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
