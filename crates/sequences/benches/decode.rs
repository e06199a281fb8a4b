//! Decoding speed of a 1920×1080 sequence, H.264 MP4 against a folder of PNGs, one thread:
//! `cargo bench -p incusreg-sequences --bench decode`. The frames are a generated re-view
//! sequence of shared case 5997 (real texture, camera motion, noise) when `../shared` is there,
//! else the rendered phantom; both files are written from the same 30 frames. Criterion reports
//! the time for all 30 frames (and frames per second): ms per frame is that time / 30.

use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use incusreg_sequences::{
    Format, Header, RenderedOptions, ReviewOptions, Scene, rendered_sequence, review_sequence,
    write_sequence,
};
use incusreg_video::{EncodeOptions, FrameSource, SourceOptions};

const FRAMES: usize = 30;

fn write_frames(dir: &Path) -> String {
    let case_dir =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/ossicles/cases/5997");
    let encode = EncodeOptions::default();
    if case_dir.is_dir() {
        let case = incusreg_eval::Case::load(&case_dir).expect("case 5997");
        let options = ReviewOptions {
            frames: FRAMES,
            // The middle of a default 300-frame sequence's motion, without the still start.
            ..ReviewOptions::default()
        };
        let seq = review_sequence(&case, options).expect("sequence");
        let header = Header {
            kind: "review".into(),
            source: "5997".into(),
            object: "ossicles".into(),
            seed: 0,
            fps: 30,
            camera: *seq.camera(),
            note: String::new(),
        };
        write_sequence(seq.map(Ok), header, dir, Format::Both, encode, |_| {}).expect("write");
        "review of case 5997".into()
    } else {
        eprintln!(
            "(shared data not found at {}: benchmarking the rendered phantom)",
            case_dir.display()
        );
        let seq = rendered_sequence(
            Scene::phantom(),
            RenderedOptions {
                frames: FRAMES,
                still_frames: 0,
                ..RenderedOptions::default()
            },
        )
        .expect("sequence");
        let header = Header {
            kind: "render".into(),
            source: "phantom".into(),
            object: "ossicles phantom".into(),
            seed: 0,
            fps: 30,
            camera: *seq.camera(),
            note: String::new(),
        };
        write_sequence(seq, header, dir, Format::Both, encode, |_| {}).expect("write");
        "rendered phantom".into()
    }
}

fn decode_all(input: &Path) -> usize {
    let source = FrameSource::open(&[input], SourceOptions::default()).expect("open");
    let mut n = 0;
    for f in source {
        std::hint::black_box(f.expect("frame").image.as_raw()[0]);
        n += 1;
    }
    assert_eq!(n, FRAMES);
    n
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("temp dir");
    let what = write_frames(dir.path());
    let mp4 = dir.path().join("video.mp4");
    let pngs = dir.path().join("frame_*.png");
    let mp4_mb = std::fs::metadata(&mp4).unwrap().len() as f64 / 1e6;
    let png_mb: f64 = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "png"))
        .map(|e| e.metadata().unwrap().len() as f64 / 1e6)
        .sum();
    eprintln!("{what}: {FRAMES} frames of 1920×1080, MP4 {mp4_mb:.1} MB, PNGs {png_mb:.1} MB");
    let mut g = c.benchmark_group("decode_1920x1080");
    g.throughput(Throughput::Elements(FRAMES as u64));
    g.sample_size(10);
    g.bench_function("mp4_h264_30_frames", |b| b.iter(|| decode_all(&mp4)));
    g.bench_function("png_folder_30_frames", |b| b.iter(|| decode_all(&pngs)));
    g.finish();
}

// No plots: criterion's plotting panics here (`FontUnavailable`: its plotters build finds no font
// to draw text with), so a plain `cargo bench` would end in a panic; the figures are the medians.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);
