//! H.264 MP4 written by `Mp4Writer` and read back by `FrameSource`: every frame, in order, on
//! time, within the codec's loss; and bad files refused with a one-line error, never a panic.

mod common;

use common::{pattern, psnr};
use incusreg_video::{EncodeOptions, FrameSource, Mp4Writer, SourceOptions, VideoError};

fn write_video(path: &std::path::Path, n: usize, w: u32, h: u32, options: EncodeOptions) {
    let mut v = Mp4Writer::create(path, w, h, options).unwrap();
    for i in 0..n {
        v.write(&pattern(i, w, h)).unwrap();
    }
    let s = v.finish().unwrap();
    assert_eq!(s.frames as usize, n);
}

#[test]
fn every_frame_comes_back_in_order_on_time_and_close_to_what_was_written() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("v.mp4");
    // 330×186: neither side a multiple of 16, so the SPS crops the coded 336×192 picture.
    let (w, h, n) = (330, 186, 45);
    let options = EncodeOptions {
        fps: 25,
        keyframe_interval: 20,
        ..EncodeOptions::default()
    };
    write_video(&path, n, w, h, options);
    let source = FrameSource::open(&[&path], SourceOptions::default()).unwrap();
    let info = source.info().clone();
    assert_eq!(
        (info.kind, info.width, info.height, info.frame_count),
        ("mp4", w, h, n)
    );
    assert!((info.fps.unwrap() - 25.0).abs() < 1e-9, "{:?}", info.fps);
    let mut count = 0;
    let mut worst = f64::INFINITY;
    for (i, frame) in source.enumerate() {
        let frame = frame.unwrap();
        assert_eq!(frame.index, i);
        assert!((frame.timestamp_s - i as f64 / 25.0).abs() < 1e-12);
        assert_eq!(frame.image.dimensions(), (w, h));
        worst = worst.min(psnr(&frame.image, &pattern(i, w, h)));
        count += 1;
    }
    assert_eq!(count, n);
    // QP 20 on smooth content: ~40 dB; a frame shifted or out of order would score < 20 dB.
    assert!(worst > 34.0, "worst PSNR {worst:.1} dB");
}

#[test]
fn a_coarser_quantiser_loses_more() {
    let dir = tempfile::tempdir().unwrap();
    let mut scores = Vec::new();
    for qp in [16, 36] {
        let path = dir.path().join(format!("q{qp}.mp4"));
        let options = EncodeOptions {
            qp,
            ..EncodeOptions::default()
        };
        write_video(&path, 10, 160, 96, options);
        let source = FrameSource::open(&[&path], SourceOptions::default()).unwrap();
        let mean: f64 = source
            .map(|f| {
                let f = f.unwrap();
                psnr(&f.image, &pattern(f.index, 160, 96))
            })
            .sum::<f64>()
            / 10.0;
        scores.push((qp, mean, std::fs::metadata(&path).unwrap().len()));
    }
    let ((_, p16, b16), (_, p36, b36)) = (scores[0], scores[1]);
    assert!(p16 > p36 + 3.0 && b16 > b36, "{scores:?}");
}

fn open_err(path: &std::path::Path) -> VideoError {
    match FrameSource::open(&[path], SourceOptions::default()) {
        Err(e) => e,
        Ok(mut s) => match s.find_map(|f| f.err()) {
            Some(e) => e,
            None => panic!("{} was read without an error", path.display()),
        },
    }
}

#[test]
fn truncated_and_corrupt_files_are_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("v.mp4");
    write_video(&path, 12, 128, 96, EncodeOptions::default());
    let bytes = std::fs::read(&path).unwrap();
    // The moov box is at the end: half a file has none.
    let half = dir.path().join("half.mp4");
    std::fs::write(&half, &bytes[..bytes.len() / 2]).unwrap();
    let e = open_err(&half);
    assert!(e.is_bad_input());
    let msg = e.to_string();
    assert!(msg.contains("half.mp4") && !msg.contains('\n'), "{msg}");
    // The media data overwritten with noise: decoding errors (or garbage pictures), no panic,
    // and every error names the file.
    let mut noisy = bytes.clone();
    let mut x = 12345u32;
    for b in noisy.iter_mut().skip(64).take(bytes.len() / 2) {
        x = x.wrapping_mul(1_103_515_245).wrapping_add(12_345);
        *b = (x >> 16) as u8;
    }
    let noisy_path = dir.path().join("noisy.mp4");
    std::fs::write(&noisy_path, &noisy).unwrap();
    if let Ok(source) = FrameSource::open(&[&noisy_path], SourceOptions::default()) {
        for f in source {
            if let Err(e) = f {
                assert!(e.to_string().contains("noisy.mp4"), "{e}");
            }
        }
    }
}

#[test]
fn other_containers_get_the_conversion_command() {
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes) in [
        (
            "a.mkv",
            b"\x1A\x45\xDF\xA3\x01\0\0\0\0\0\0\x1fB\x82\x88matroska".to_vec(),
        ),
        ("a.avi", b"RIFF\x10\0\0\0AVI LIST\0\0\0\0".to_vec()),
        ("a.mp4", b"this is not a video at all".to_vec()),
    ] {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        let e = open_err(&p);
        let msg = e.to_string();
        assert!(e.is_bad_input());
        assert!(
            msg.contains(name) && msg.contains("ffmpeg -i INPUT"),
            "{msg}"
        );
        assert!(!msg.contains('\n'));
    }
}

#[test]
fn a_video_track_that_is_not_h264_is_named() {
    // An MP4 with an H.265 track (the mp4 crate writes hev1 sample entries).
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("hevc.mp4");
    let file = std::io::BufWriter::new(std::fs::File::create(&p).unwrap());
    let config = mp4::Mp4Config {
        major_brand: "isom".parse().unwrap(),
        minor_version: 0,
        compatible_brands: vec!["isom".parse().unwrap()],
        timescale: 30,
    };
    let mut w = mp4::Mp4Writer::write_start(file, &config).unwrap();
    w.add_track(&mp4::TrackConfig {
        track_type: mp4::TrackType::Video,
        timescale: 30,
        language: "und".into(),
        media_conf: mp4::MediaConfig::HevcConfig(mp4::HevcConfig {
            width: 64,
            height: 64,
        }),
    })
    .unwrap();
    w.write_sample(
        1,
        &mp4::Mp4Sample {
            start_time: 0,
            duration: 1,
            rendering_offset: 0,
            is_sync: true,
            bytes: mp4::Bytes::from_static(&[0, 0, 0, 2, 0x40, 0x01]),
        },
    )
    .unwrap();
    w.write_end().unwrap();
    drop(w);
    let e = open_err(&p);
    let msg = e.to_string();
    assert!(matches!(e, VideoError::UnsupportedCodec { .. }), "{msg}");
    assert!(msg.contains("H.265") && msg.contains("libx264"), "{msg}");
}

#[test]
fn the_writer_refuses_odd_sizes_and_mismatched_frames() {
    let dir = tempfile::tempdir().unwrap();
    let e = Mp4Writer::create(
        dir.path().join("odd.mp4"),
        101,
        60,
        EncodeOptions::default(),
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("even"), "{e}");
    let e = Mp4Writer::create(
        dir.path().join("big.mp4"),
        4096,
        2160,
        EncodeOptions::default(),
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("3840×2160"), "{e}");
    let mut v =
        Mp4Writer::create(dir.path().join("v.mp4"), 64, 48, EncodeOptions::default()).unwrap();
    let e = v.write(&pattern(0, 32, 48)).unwrap_err();
    assert!(e.to_string().contains("32×48"), "{e}");
}
