//! Frames stream: decoding a long video keeps one frame in memory, not the video. The resident
//! set is sampled while 1,500 frames of 640×360 decode (each frame is 691 KB as RGB, so keeping
//! them would add ~1 GB); after the first 100 frames it must stay within 16 MiB.
//!
//! Alone in its test binary, so that no other test allocates meanwhile.

mod common;

use common::pattern;
use incusreg_video::{EncodeOptions, FrameSource, Mp4Writer, SourceOptions};

fn resident_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

#[test]
fn memory_does_not_grow_with_the_length_of_the_video() {
    let Some(_) = resident_kib() else {
        eprintln!("skipped: /proc/self/status is not readable here (not Linux)");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("long.mp4");
    let (w, h, n) = (640, 360, 1500);
    let mut writer = Mp4Writer::create(
        &path,
        w,
        h,
        EncodeOptions {
            qp: 30,
            ..EncodeOptions::default()
        },
    )
    .unwrap();
    // 50 distinct frames repeated keep the encoding quick; the decoder still decodes them all.
    let frames: Vec<_> = (0..50).map(|i| pattern(i, w, h)).collect();
    for i in 0..n {
        writer.write(&frames[i % 50]).unwrap();
    }
    writer.finish().unwrap();
    drop(frames);

    let source = FrameSource::open(&[&path], SourceOptions::default()).unwrap();
    let (mut after_warmup, mut peak, mut count) = (0u64, 0u64, 0usize);
    for frame in source {
        let frame = frame.unwrap();
        assert_eq!(frame.index, count);
        count += 1;
        if count == 100 {
            after_warmup = resident_kib().unwrap();
        }
        if count > 100 && count % 25 == 0 {
            peak = peak.max(resident_kib().unwrap());
        }
    }
    assert_eq!(count, n);
    let growth_mib = peak.saturating_sub(after_warmup) as f64 / 1024.0;
    eprintln!(
        "resident after 100 frames {:.1} MiB, peak over the rest {:.1} MiB (+{growth_mib:.1} MiB)",
        after_warmup as f64 / 1024.0,
        peak as f64 / 1024.0
    );
    assert!(growth_mib < 16.0, "resident set grew by {growth_mib:.1} MiB");
}
