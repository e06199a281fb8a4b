//! What can go wrong reading or writing frames; every message is one line naming the file.

use std::path::{Path, PathBuf};

/// How to turn a file this crate cannot read into one it can (shown with every unsupported
/// container or codec). Baseline H.264 is what OpenH264 decodes; a folder of PNGs is lossless.
pub const CONVERT_HINT: &str = "convert it with `ffmpeg -i INPUT -c:v libx264 -profile:v baseline -pix_fmt yuv420p -an OUT.mp4` \
     (H.264 MP4) or `ffmpeg -i INPUT FRAMES/%06d.png` (a folder of PNGs)";

#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    #[error("no input: give image files, a folder or glob of frames, or a video file")]
    NoInput,
    #[error("{}: no such file or folder", .path.display())]
    NotFound { path: PathBuf },
    #[error("{}: {message}", .path.display())]
    Io {
        path: PathBuf,
        message: String,
        /// Reading (bad or vanished input: exit 2) or writing (exit 1).
        writing: bool,
    },
    #[error("{}: no image files (png, jpg, jpeg, tif, tiff, bmp) {what}", .path.display())]
    NoFrames { path: PathBuf, what: &'static str },
    #[error("{}: {container} is not a container this reader knows; {CONVERT_HINT}", .path.display())]
    UnsupportedContainer { path: PathBuf, container: String },
    #[error("{}: the video track is {codec}, not H.264; {CONVERT_HINT}", .path.display())]
    UnsupportedCodec { path: PathBuf, codec: String },
    #[error("{}: {message}; {CONVERT_HINT}", .path.display())]
    UnsupportedStream { path: PathBuf, message: String },
    #[error("{}: no video track", .path.display())]
    NoVideoTrack { path: PathBuf },
    #[error("{}: not a valid MP4 file ({message})", .path.display())]
    Malformed { path: PathBuf, message: String },
    #[error("{}: the frame is {width}×{height}, larger than the {limit}×{limit} this reader accepts", .path.display(), limit = crate::MAX_SIDE)]
    TooLarge {
        path: PathBuf,
        width: u64,
        height: u64,
    },
    #[error("{}: the frame is {}×{} but the sequence's frames are {}×{}", .path.display(), .found.0, .found.1, .expected.0, .expected.1)]
    SizeChanged {
        path: PathBuf,
        expected: (u32, u32),
        found: (u32, u32),
    },
    #[error("{}: cannot read the image ({message})", .path.display())]
    Image { path: PathBuf, message: String },
    #[error("{}: frame {frame}: cannot decode the H.264 data ({message})", .path.display())]
    Decode {
        path: PathBuf,
        frame: usize,
        message: String,
    },
    #[error("{}: cannot encode ({message})", .path.display())]
    Encode { path: PathBuf, message: String },
    #[error("{0}")]
    InvalidArgument(String),
}

impl VideoError {
    /// True when the input (a file, a folder, an argument) is at fault: the CLI exits 2 for
    /// these and 1 for the rest (failures writing or encoding).
    pub fn is_bad_input(&self) -> bool {
        match self {
            VideoError::Io { writing, .. } => !writing,
            VideoError::Encode { .. } => false,
            _ => true,
        }
    }

    pub(crate) fn read_io(path: &Path, e: std::io::Error) -> VideoError {
        VideoError::Io {
            path: path.to_path_buf(),
            message: format!("cannot read ({e})"),
            writing: false,
        }
    }

    pub(crate) fn write_io(path: &Path, e: impl std::fmt::Display) -> VideoError {
        VideoError::Io {
            path: path.to_path_buf(),
            message: format!("cannot write ({e})"),
            writing: true,
        }
    }
}
