//! Frames stream: decoding a long video keeps one frame in memory, not the video.
//!
//! By design: after every frame of 1,500 the reader says how many decoded pictures it holds
//! (`FrameSource::frames_held`), and that never exceeds `MAX_HELD_FRAMES` (H.264's largest
//! decoded picture buffer) — for this Constrained Baseline stream, with no reordering, it is 0.
//! As a check of the whole process too: the resident set is sampled while the 640×360 frames
//! decode (each is 691 KB as RGB, so keeping them would add ~1 GB); after the first 100 frames
//! it must stay within 16 MiB.
//!
//! Alone in its test binary, so that no other test allocates meanwhile.

mod common;

use common::pattern;
use incusreg_video::{EncodeOptions, FrameSource, MAX_HELD_FRAMES, Mp4Writer, SourceOptions};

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

    let mut source = FrameSource::open(&[&path], SourceOptions::default()).unwrap();
    assert_eq!(source.frames_held(), 0, "opening decodes nothing");
    let (mut after_warmup, mut peak, mut count, mut most_held) = (0u64, 0u64, 0usize, 0usize);
    while let Some(frame) = source.next() {
        let frame = frame.unwrap();
        assert_eq!(frame.index, count);
        let held = source.frames_held();
        assert!(
            held <= MAX_HELD_FRAMES,
            "frame {count}: the reader holds {held} pictures"
        );
        most_held = most_held.max(held);
        count += 1;
        if count == 100 {
            after_warmup = resident_kib().unwrap();
        }
        if count > 100 && count % 25 == 0 {
            peak = peak.max(resident_kib().unwrap());
        }
    }
    assert_eq!(count, n);
    assert_eq!(source.frames_held(), 0, "every picture was returned");
    // Baseline H.264 has no reordering: each picture comes out of the sample that carries it.
    assert_eq!(most_held, 0);
    let growth_mib = peak.saturating_sub(after_warmup) as f64 / 1024.0;
    eprintln!(
        "most pictures held at once: {most_held}; resident after 100 frames {:.1} MiB, peak over the rest {:.1} MiB (+{growth_mib:.1} MiB)",
        after_warmup as f64 / 1024.0,
        peak as f64 / 1024.0
    );
    assert!(
        growth_mib < 16.0,
        "resident set grew by {growth_mib:.1} MiB"
    );
}
