//! Frame input for incusreg: RGB frames streamed one at a time, each with its index and
//! timestamp, from
//!
//! - a list of image files (PNG, JPEG, TIFF, BMP), in the order given;
//! - a folder of them, or a glob such as `frames/*.png`, in natural order (`2` before `10`);
//! - an MP4 (or MOV) file with an H.264 video track (8-bit 4:2:0, progressive), demuxed by the
//!   `mp4` crate and decoded in-process by Cisco's OpenH264, built from source.
//!
//! Any other container or codec is refused with a one-line error that gives the ffmpeg command
//! converting it ([`CONVERT_HINT`]). Frame sizes are checked against [`MAX_SIDE`] from the image
//! header or the H.264 sequence parameter set, before any pixel buffer is allocated.
//!
//! [`Mp4Writer`] writes RGB frames as an H.264 MP4 (for test sequences: no outside tool needed).
//!
//! ```no_run
//! use incusreg_video::{FrameSource, SourceOptions};
//! let source = FrameSource::open(&["recording.mp4"], SourceOptions::default())?;
//! for frame in source {
//!     let frame = frame?;
//!     println!("frame {} at {:.3} s: {}×{}", frame.index, frame.timestamp_s, frame.image.width(), frame.image.height());
//! }
//! # Ok::<(), incusreg_video::VideoError>(())
//! ```

mod error;
pub mod h264;
mod images;
pub mod input;
mod mp4;
pub mod natural;
pub mod probe;
mod source;

pub use error::{CONVERT_HINT, VideoError};
pub use images::read_rgb;
pub use mp4::Mp4Info;
pub use mp4::write::{EncodeOptions, Mp4Writer, WriteSummary};
pub use source::{FrameSource, SourceInfo, SourceOptions};

/// Largest frame side read or written, in pixels.
pub const MAX_SIDE: u32 = 16_384;

/// The most decoded pictures a [`FrameSource`] holds at once besides the frame it returns:
/// H.264's largest decoded picture buffer (16 frames, ITU-T H.264 Annex A.3.1 `max_dec_frame_buffering`).
/// Whatever the length of the input, this bounds the reader's memory (with one sample buffer).
pub const MAX_HELD_FRAMES: usize = 16;

/// One frame of a sequence.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Position in the input, from 0.
    pub index: usize,
    /// Seconds since the first frame: the video's presentation time, or `index / fps` for
    /// images.
    pub timestamp_s: f64,
    pub image: image::RgbImage,
    /// What names the frame in a message: its file, or `VIDEO: frame N`.
    pub name: String,
}
