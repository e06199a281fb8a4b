//! A generated 300-frame sequence written as PNGs and as H.264 MP4 from the same frames: the
//! MP4 decodes to every frame, in order, with the truth's timestamps, each within the codec's
//! loss of its PNG.
//!
//! The threshold: at the writer's default quantiser (QP 20, step ≈ 6.3 levels) the transform
//! quantisation alone leaves ≈ 43 dB; 4:2:0 drops chroma detail; and the sequence's noise
//! window adds σ = 6 levels of independent noise per channel, which a QP-20 encoder mostly
//! removes — removing all of it costs 20·log10(255/6) = 32.6 dB. So every frame must be above
//! 30 dB (the noisiest frames' bound with a margin), and the sequence's median above 36 dB.
//! Order is checked too: where consecutive PNGs differ (the moving part), each decoded frame
//! must match its own PNG better than its neighbours'. That comparison is made on 4 × 4 block
//! means, where the sensor noise is averaged down (σ/4) and the motion stays: at full size two
//! PNGs of a nearly still view differ by their noise alone (41.6 dB at σ = 1.5), and a P frame
//! whose skipped macroblocks copy the previous picture can then sit closer to the previous PNG
//! with no frame out of order. (At 40 dB on block means, 130 comparisons of 598 qualified on
//! case 6088, and every one ranked the frame's own PNG first.)

use std::path::Path;

use incusreg_sequences::{
    Format, Header, RenderedOptions, ReviewOptions, Scene, SequenceTruth, rendered_sequence,
    review_sequence, write_sequence,
};
use incusreg_video::{EncodeOptions, FrameSource, SourceOptions};

fn psnr(a: &image::RgbImage, b: &image::RgbImage) -> f64 {
    let mse = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(&p, &q)| (p as f64 - q as f64).powi(2))
        .sum::<f64>()
        / a.as_raw().len() as f64;
    if mse == 0.0 {
        99.0
    } else {
        10.0 * (65025.0 / mse).log10()
    }
}

/// 4 × 4 block means of all channels.
fn block_means(a: &image::RgbImage) -> Vec<f64> {
    let (w, h) = (a.width() / 4, a.height() / 4);
    let mut out = vec![0.0; (3 * w * h) as usize];
    for y in 0..4 * h {
        for x in 0..4 * w {
            let p = a.get_pixel(x, y).0;
            let o = (3 * ((y / 4) * w + x / 4)) as usize;
            for c in 0..3 {
                out[o + c] += p[c] as f64 / 16.0;
            }
        }
    }
    out
}

fn psnr_means(a: &[f64], b: &[f64]) -> f64 {
    let mse = a.iter().zip(b).map(|(p, q)| (p - q).powi(2)).sum::<f64>() / a.len() as f64;
    if mse == 0.0 {
        99.0
    } else {
        10.0 * (65025.0 / mse).log10()
    }
}

fn generate(dir: &Path) -> SequenceTruth {
    let case_dir =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/ossicles/cases/6088");
    // A quarter of 1920×1080 keeps the test quick; the codec path is the same at every size.
    let encode = EncodeOptions::default();
    if case_dir.is_dir() {
        let case = incusreg_eval::Case::load(&case_dir).unwrap();
        let seq = review_sequence(
            &case,
            ReviewOptions {
                downscale: 4,
                ..ReviewOptions::default()
            },
        )
        .unwrap();
        let header = Header {
            kind: "review".into(),
            source: case.dir.display().to_string(),
            object: "ossicles".into(),
            seed: 0,
            fps: 30,
            camera: *seq.camera(),
            note: String::new(),
        };
        write_sequence(seq.map(Ok), header, dir, Format::Both, encode, |_| {}).unwrap()
    } else {
        eprintln!(
            "shared data not found at {}: the rendered phantom stands in for the re-views",
            case_dir.display()
        );
        let seq = rendered_sequence(
            Scene::phantom(),
            RenderedOptions {
                downscale: 4,
                ..RenderedOptions::default()
            },
        )
        .unwrap();
        let header = Header {
            kind: "render".into(),
            source: "phantom".into(),
            object: "ossicles phantom".into(),
            seed: 0,
            fps: 30,
            camera: *seq.camera(),
            note: String::new(),
        };
        write_sequence(seq, header, dir, Format::Both, encode, |_| {}).unwrap()
    }
}

#[test]
fn a_300_frame_mp4_decodes_to_its_png_sequence_within_the_codec_loss() {
    let dir = tempfile::tempdir().unwrap();
    let truth = generate(dir.path());
    assert_eq!(truth.frames.len(), 300);
    let video = dir.path().join(truth.video.as_deref().unwrap());
    let source = FrameSource::open(&[&video], SourceOptions::default()).unwrap();
    assert_eq!(source.info().frame_count, 300);
    let png = |i: usize| {
        let name = truth.frames[i].file.as_deref().unwrap();
        let image = image::open(dir.path().join(name)).unwrap().to_rgb8();
        let means = block_means(&image);
        (image, means)
    };
    let mut scores = Vec::new();
    let mut previous_png = None;
    let mut current_png = png(0);
    let mut order_checked = 0;
    let mut decoded = Vec::new();
    for f in source {
        let f = f.unwrap();
        let i = f.index;
        assert!(
            (f.timestamp_s - truth.frames[i].timestamp_s).abs() < 1e-9,
            "frame {i}"
        );
        let next_png = (i + 1 < 300).then(|| png(i + 1));
        scores.push(psnr(&f.image, &current_png.0));
        // Order: better than either neighbour wherever the neighbours differ visibly.
        let decoded_means = block_means(&f.image);
        let own = psnr_means(&decoded_means, &current_png.1);
        for n in [previous_png.as_ref(), next_png.as_ref()]
            .into_iter()
            .flatten()
        {
            let (_, n_means): &(image::RgbImage, Vec<f64>) = n;
            // Noise alone leaves block means of two PNGs 53.6 dB apart (σ = 1.5 / 4 a channel).
            if psnr_means(n_means, &current_png.1) < 45.0 {
                let other = psnr_means(&decoded_means, n_means);
                assert!(
                    own > other,
                    "frame {i} matches a neighbour better ({own:.1} dB vs {other:.1} dB)"
                );
                order_checked += 1;
            }
        }
        decoded.push(i);
        previous_png = Some(std::mem::replace(
            &mut current_png,
            next_png.unwrap_or_else(|| png(i)),
        ));
    }
    assert_eq!(decoded, (0..300).collect::<Vec<_>>());
    // At least 50 frames' worth of moving neighbours (2 comparisons a frame).
    assert!(
        order_checked > 100,
        "only {order_checked} neighbour comparisons"
    );
    let mut sorted = scores.clone();
    sorted.sort_by(f64::total_cmp);
    let (worst, median) = (sorted[0], sorted[150]);
    eprintln!(
        "PSNR MP4 vs PNG over 300 frames: worst {worst:.1} dB, median {median:.1} dB; order checked {order_checked} times"
    );
    assert!(worst > 30.0, "worst frame {worst:.1} dB");
    assert!(median > 36.0, "median {median:.1} dB");
}
