//! Writing a sequence: a folder of PNGs, an H.264 MP4, or both, with `truth.json` and the
//! frames' `camera.json` (BOP layout, as `--camera` reads it) beside them.

use std::path::{Path, PathBuf};

use image::RgbImage;
use incusreg_pnp::Intrinsics;
use incusreg_video::{EncodeOptions, Mp4Writer};

use crate::SequenceError;
use crate::truth::{CameraJson, FrameTruth, SequenceTruth};

/// What to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `frame_000000.png` …: lossless.
    Png,
    /// `video.mp4`: H.264, lossy.
    Mp4,
    /// Both, from the same frames (to check the codec's loss against the PNGs).
    Both,
}

pub const VIDEO_FILE: &str = "video.mp4";
pub const TRUTH_FILE: &str = "truth.json";
pub const CAMERA_FILE: &str = "camera.json";

/// The name of frame `i`'s PNG.
pub fn frame_file(i: usize) -> String {
    format!("frame_{i:06}.png")
}

/// What the truth file says about the whole sequence.
#[derive(Debug, Clone)]
pub struct Header {
    pub kind: String,
    pub source: String,
    pub object: String,
    pub seed: u64,
    pub fps: u32,
    pub camera: Intrinsics,
    pub note: String,
}

/// Write `frames` to `dir` (created if needed) as `format`, then `camera.json` and
/// `truth.json`; `progress` is called after each frame with the number written. Returns the
/// truth written.
pub fn write_sequence(
    frames: impl Iterator<Item = Result<(RgbImage, FrameTruth), SequenceError>>,
    header: Header,
    dir: &Path,
    format: Format,
    encode: EncodeOptions,
    mut progress: impl FnMut(usize),
) -> Result<SequenceTruth, SequenceError> {
    let write_err = |path: &Path, e: &dyn std::fmt::Display| SequenceError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    std::fs::create_dir_all(dir).map_err(|e| write_err(dir, &e))?;
    let png = matches!(format, Format::Png | Format::Both);
    let mut video = match format {
        Format::Mp4 | Format::Both => Some(Mp4Writer::create(
            dir.join(VIDEO_FILE),
            header.camera.width,
            header.camera.height,
            EncodeOptions {
                fps: header.fps,
                ..encode
            },
        )?),
        Format::Png => None,
    };
    let mut truths = Vec::new();
    for item in frames {
        let (image, mut truth) = item?;
        if png {
            let name = frame_file(truth.index);
            let path: PathBuf = dir.join(&name);
            save_png(&image, &path).map_err(|e| write_err(&path, &e))?;
            truth.file = Some(name);
        }
        if let Some(v) = video.as_mut() {
            v.write(&image)?;
        }
        truths.push(truth);
        progress(truths.len());
    }
    let video_name = match video {
        Some(v) => {
            v.finish()?;
            Some(VIDEO_FILE.to_string())
        }
        None => None,
    };
    let truth = SequenceTruth {
        kind: header.kind,
        source: header.source,
        object: header.object,
        seed: header.seed,
        fps: header.fps,
        width: header.camera.width,
        height: header.camera.height,
        camera: CameraJson::from(&header.camera),
        video: video_name,
        note: header.note,
        frames: truths,
    };
    let camera_path = dir.join(CAMERA_FILE);
    let camera = serde_json::to_string_pretty(&header.camera.to_json())
        .map_err(|e| write_err(&camera_path, &e))?;
    std::fs::write(&camera_path, camera + "\n").map_err(|e| write_err(&camera_path, &e))?;
    let path = dir.join(TRUTH_FILE);
    let text = serde_json::to_string_pretty(&truth).map_err(|e| write_err(&path, &e))?;
    std::fs::write(&path, text + "\n").map_err(|e| write_err(&path, &e))?;
    Ok(truth)
}

/// PNG with fast compression: sequences are large and written often.
fn save_png(image: &RgbImage, path: &Path) -> Result<(), image::ImageError> {
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let file = std::fs::File::create(path)?;
    let encoder = PngEncoder::new_with_quality(
        std::io::BufWriter::new(file),
        CompressionType::Fast,
        FilterType::Adaptive,
    );
    image.write_with_encoder(encoder)
}
