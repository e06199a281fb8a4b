//! Image sequences: folders and globs in natural order, lists in the order given, every frame
//! the first one's size, and limits checked from the header before decoding.

mod common;

use std::path::{Path, PathBuf};

use common::pattern;
use incusreg_video::{FrameSource, SourceOptions, VideoError};

fn write_frames(dir: &Path, names: &[&str], w: u32, h: u32) -> Vec<PathBuf> {
    names
        .iter()
        .enumerate()
        .map(|(i, n)| {
            let p = dir.join(n);
            pattern(i, w, h).save(&p).unwrap();
            p
        })
        .collect()
}

fn first_pixels(source: FrameSource) -> Vec<[u8; 3]> {
    source.map(|f| f.unwrap().image.get_pixel(0, 0).0).collect()
}

#[test]
fn a_folder_is_read_in_natural_order_with_nominal_timestamps() {
    let dir = tempfile::tempdir().unwrap();
    // Written in the order they should be read; the names sort differently as plain strings.
    let names = ["f_1.png", "f_2.png", "f_10.png", "f_11.jpg", "f_100.png"];
    write_frames(dir.path(), &names, 40, 30);
    std::fs::write(dir.path().join("notes.txt"), "not a frame").unwrap();
    let source = FrameSource::open(&[dir.path()], SourceOptions { image_fps: 50.0 }).unwrap();
    assert_eq!(source.info().frame_count, 5);
    assert_eq!((source.info().width, source.info().height), (40, 30));
    let frames: Vec<_> = source.map(|f| f.unwrap()).collect();
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f.index, i);
        assert!((f.timestamp_s - i as f64 / 50.0).abs() < 1e-12);
        if i != 3 {
            // PNG is lossless: the frame is the one written i-th.
            assert_eq!(f.image, pattern(i, 40, 30), "frame {i}");
        }
    }
}

#[test]
fn a_glob_picks_its_matches_and_a_list_keeps_its_order() {
    let dir = tempfile::tempdir().unwrap();
    let paths = write_frames(dir.path(), &["a_9.png", "a_10.png", "b_1.png"], 16, 16);
    let glob = dir.path().join("a_*.png");
    let got = first_pixels(FrameSource::open(&[&glob], SourceOptions::default()).unwrap());
    let want: Vec<_> = [0, 1]
        .iter()
        .map(|&i| pattern(i, 16, 16).get_pixel(0, 0).0)
        .collect();
    assert_eq!(got, want);
    let list = [paths[2].clone(), paths[0].clone()];
    let got = first_pixels(FrameSource::open(&list, SourceOptions::default()).unwrap());
    let want: Vec<_> = [2, 0]
        .iter()
        .map(|&i| pattern(i, 16, 16).get_pixel(0, 0).0)
        .collect();
    assert_eq!(got, want);
    let none = dir.path().join("z_*.png");
    let e = FrameSource::open(&[&none], SourceOptions::default())
        .err()
        .unwrap();
    assert!(e.to_string().contains("match the pattern"), "{e}");
}

#[test]
fn a_frame_of_another_size_or_unreadable_is_an_error_and_the_stream_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("f_1.png");
    let b = dir.path().join("f_2.png");
    let c = dir.path().join("f_3.png");
    let d = dir.path().join("f_4.png");
    pattern(0, 20, 10).save(&a).unwrap();
    pattern(1, 22, 10).save(&b).unwrap();
    std::fs::write(&c, b"\x89PNG\r\n\x1a\ntruncated").unwrap();
    pattern(3, 20, 10).save(&d).unwrap();
    let results: Vec<_> = FrameSource::open(&[dir.path()], SourceOptions::default())
        .unwrap()
        .collect();
    assert_eq!(results.len(), 4);
    assert!(results[0].is_ok() && results[3].is_ok());
    let e1 = results[1].as_ref().err().unwrap().to_string();
    assert!(
        e1.contains("f_2.png") && e1.contains("22×10") && e1.contains("20×10"),
        "{e1}"
    );
    let e2 = results[2].as_ref().err().unwrap().to_string();
    assert!(e2.contains("f_3.png"), "{e2}");
    assert_eq!(results[3].as_ref().unwrap().index, 3);
}

/// A PNG whose header claims `w × h` but holds no pixel data: the size check must refuse it
/// from the header, before a buffer of w·h·3 bytes is allocated.
fn png_header_only(path: &Path, w: u32, h: u32) {
    fn crc(data: &[u8]) -> u32 {
        let mut c = 0xFFFF_FFFFu32;
        for &b in data {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 == 1 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend(w.to_be_bytes());
    ihdr.extend(h.to_be_bytes());
    ihdr.extend([8, 2, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut chunk = |body: &[u8]| {
        png.extend((body.len() as u32 - 4).to_be_bytes());
        png.extend(body);
        png.extend(crc(body).to_be_bytes());
    };
    chunk(&ihdr);
    // The first bytes of a zlib stream: a reader stops at the image data, which never comes.
    chunk(b"IDAT\x78\x9c");
    std::fs::write(path, png).unwrap();
}

#[test]
fn frames_larger_than_the_limit_are_refused_from_the_header() {
    let dir = tempfile::tempdir().unwrap();
    let big = dir.path().join("big.png");
    png_header_only(&big, 20_000, 100);
    let e = FrameSource::open(&[&big], SourceOptions::default())
        .err()
        .unwrap();
    assert!(
        matches!(
            e,
            VideoError::TooLarge {
                width: 20_000,
                height: 100,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("16384"), "{e}");
    // Within the limit but as a later frame of a sequence.
    let ok = dir.path().join("a_1.png");
    pattern(0, 16, 16).save(&ok).unwrap();
    let huge = dir.path().join("a_2.png");
    png_header_only(&huge, 16_385, 16_385);
    let results: Vec<_> = FrameSource::open(&[&ok, &huge], SourceOptions::default())
        .unwrap()
        .collect();
    assert!(matches!(results[1], Err(VideoError::TooLarge { .. })));
}

#[test]
fn bad_inputs_name_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let e = FrameSource::open::<&Path>(&[], SourceOptions::default())
        .err()
        .unwrap();
    assert!(matches!(e, VideoError::NoInput));
    let e = FrameSource::open(&[dir.path().join("missing.png")], SourceOptions::default())
        .err()
        .unwrap();
    assert!(e.to_string().contains("missing.png: no such file"), "{e}");
    let e = FrameSource::open(&[dir.path()], SourceOptions::default())
        .err()
        .unwrap();
    assert!(e.to_string().contains("no image files"), "{e}");
    let e = FrameSource::open(&[dir.path()], SourceOptions { image_fps: 0.0 })
        .err()
        .unwrap();
    assert!(e.to_string().contains("frame rate"), "{e}");
    assert!(e.is_bad_input());
}
