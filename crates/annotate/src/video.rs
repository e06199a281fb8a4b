//! `annotate --video V --at SECONDS`: the frame of a recording a case is made from, decoded
//! in-process (incusreg-video: MP4/H.264, or a folder or glob of frames) and written into the
//! case folder as its `frame.png`, so the case is complete without the video.

use std::path::{Path, PathBuf};

use image::RgbImage;
use incusreg_video::{FrameSource, SourceOptions, VideoError};

use crate::AnnotateError;

fn video_err(e: VideoError) -> AnnotateError {
    if e.is_bad_input() {
        AnnotateError::Input(e.to_string())
    } else {
        AnnotateError::Runtime(e.to_string())
    }
}

/// The frame shown at `at_s` seconds: the last frame whose timestamp is not after it (a video
/// shows a frame until the next one starts). Streams the input: memory holds one frame.
pub fn frame_at(video: &Path, at_s: f64) -> Result<(RgbImage, f64), AnnotateError> {
    if !at_s.is_finite() || at_s < 0.0 {
        return Err(AnnotateError::Input(format!(
            "--at {}: expected a time in seconds, 0 or more",
            incusreg_io::shown(at_s)
        )));
    }
    let source = FrameSource::open(&[video], SourceOptions::default()).map_err(video_err)?;
    let fps = source.info().fps;
    let mut shown: Option<(RgbImage, f64)> = None;
    let mut last_s = 0.0;
    for frame in source {
        let frame = frame.map_err(video_err)?;
        last_s = frame.timestamp_s;
        // Timestamps are exact multiples of the track's timescale; half a microsecond of slack
        // keeps `--at 0.1` on the frame stamped 0.1 s.
        if frame.timestamp_s > at_s + 5e-7 {
            break;
        }
        shown = Some((frame.image, frame.timestamp_s));
    }
    let duration = last_s + fps.map_or(0.0, |f| 1.0 / f);
    match shown {
        Some(s) if at_s < duration + 5e-7 => Ok(s),
        _ => Err(AnnotateError::Input(format!(
            "{}: --at {} s is past the end of the video ({duration:.3} s)",
            video.display(),
            incusreg_io::shown(at_s)
        ))),
    }
}

/// Write the frame of `video` at `at_s` into `case_dir` as `frame.png` (making the folder), and
/// return its path and the frame's timestamp. A case that already has a frame is refused: its
/// annotation belongs to that frame.
pub fn extract_frame(
    case_dir: &Path,
    video: &Path,
    at_s: f64,
) -> Result<(PathBuf, f64), AnnotateError> {
    let out = case_dir.join("frame.png");
    if out.exists() {
        return Err(AnnotateError::Input(format!(
            "{}: the case already has a frame; annotate it without --video, or give a new case folder",
            out.display()
        )));
    }
    let (image, timestamp_s) = frame_at(video, at_s)?;
    std::fs::create_dir_all(case_dir).map_err(|e| AnnotateError::io(case_dir, e))?;
    image
        .save(&out)
        .map_err(|e| AnnotateError::Runtime(format!("{}: cannot write ({e})", out.display())))?;
    Ok((out, timestamp_s))
}

#[cfg(test)]
mod tests {
    use super::*;
    use incusreg_video::{EncodeOptions, Mp4Writer};

    /// Ten frames at 10 fps, frame i a uniform grey of level 20 i.
    fn video(dir: &Path) -> PathBuf {
        let path = dir.join("v.mp4");
        let options = EncodeOptions {
            fps: 10,
            qp: 10,
            ..EncodeOptions::default()
        };
        let mut w = Mp4Writer::create(&path, 64, 48, options).unwrap();
        for i in 0..10u8 {
            w.write(&RgbImage::from_pixel(64, 48, image::Rgb([20 * i; 3])))
                .unwrap();
        }
        w.finish().unwrap();
        path
    }

    fn level(image: &RgbImage) -> f64 {
        image.pixels().map(|p| p.0[1] as f64).sum::<f64>() / (image.width() * image.height()) as f64
    }

    #[test]
    fn the_frame_shown_at_a_time_is_written_into_the_case() {
        let dir = tempfile::tempdir().unwrap();
        let v = video(dir.path());
        for (at, index) in [(0.0, 0usize), (0.1, 1), (0.42, 4), (0.99, 9)] {
            let (image, t) = frame_at(&v, at).unwrap();
            assert!(
                (t - index as f64 / 10.0).abs() < 1e-9,
                "at {at}: frame at {t} s"
            );
            let expected = 20.0 * index as f64;
            assert!(
                (level(&image) - expected).abs() < 4.0,
                "at {at}: level {} vs {expected}",
                level(&image)
            );
        }
        let case = dir.path().join("case");
        let (path, t) = extract_frame(&case, &v, 0.42).unwrap();
        assert_eq!(path, case.join("frame.png"));
        assert!((t - 0.4).abs() < 1e-9);
        assert_eq!(image::open(&path).unwrap().to_rgb8().dimensions(), (64, 48));

        let again = extract_frame(&case, &v, 0.1).unwrap_err();
        assert!(
            again.is_input() && again.to_string().contains("already has a frame"),
            "{again}"
        );
        let past = frame_at(&v, 5.0).unwrap_err();
        assert!(
            past.is_input()
                && past
                    .to_string()
                    .contains("past the end of the video (1.000 s)"),
            "{past}"
        );
        let negative = frame_at(&v, -1.0).unwrap_err();
        assert!(
            negative.is_input() && negative.to_string().contains("0 or more"),
            "{negative}"
        );
    }
}
