//! [`FrameSource`]: the one entry point that opens whatever the inputs are and streams their
//! frames.

use std::path::Path;

use crate::images::{ImageFrames, check_size, image_dimensions};
use crate::input::{Input, resolve};
use crate::mp4::read::Mp4Frames;
use crate::{Frame, VideoError};

/// How an image sequence is timed (a video carries its own times).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SourceOptions {
    /// Frames per second given to image files: frame `i` is at `i / fps` seconds.
    pub image_fps: f64,
}

impl Default for SourceOptions {
    fn default() -> Self {
        SourceOptions { image_fps: 30.0 }
    }
}

/// What was opened.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceInfo {
    /// `"images"` or `"mp4"`.
    pub kind: &'static str,
    /// The file or the first image.
    pub origin: String,
    pub width: u32,
    pub height: u32,
    /// Frames the input holds (a video's sample count).
    pub frame_count: usize,
    /// The nominal rate: the video's, or the option given for images.
    pub fps: Option<f64>,
}

/// RGB frames streamed from image files, a folder or glob of them, or an H.264 MP4 video:
/// an iterator of `Result<Frame, VideoError>`, one frame in memory at a time.
///
/// An error is about one frame (its file, or its sample) and the stream goes on with the next
/// frame, except when the file itself can no longer be read. Frame indices count frames of the
/// input, so a frame that failed leaves a gap.
pub struct FrameSource {
    frames: Frames,
    info: SourceInfo,
}

enum Frames {
    Images(ImageFrames),
    Mp4(Box<Mp4Frames>),
}

impl FrameSource {
    /// Open the inputs (see [`crate::input`] for how they are read): the first image's or the
    /// video's header is read and checked here, no frame is decoded yet.
    pub fn open<P: AsRef<Path>>(
        inputs: &[P],
        options: SourceOptions,
    ) -> Result<FrameSource, VideoError> {
        if !(options.image_fps.is_finite() && options.image_fps > 0.0) {
            return Err(VideoError::InvalidArgument(format!(
                "the image frame rate must be a positive number, not {}",
                options.image_fps
            )));
        }
        match resolve(inputs)? {
            Input::Images(files) => {
                let first = &files[0];
                let (w, h) = image_dimensions(first)?;
                check_size(first, w as u64, h as u64)?;
                let info = SourceInfo {
                    kind: "images",
                    origin: first.display().to_string(),
                    width: w,
                    height: h,
                    frame_count: files.len(),
                    fps: Some(options.image_fps),
                };
                Ok(FrameSource {
                    frames: Frames::Images(ImageFrames::new(files, options.image_fps, (w, h))),
                    info,
                })
            }
            Input::Mp4(path) => {
                let m = Mp4Frames::open(&path)?;
                let info = SourceInfo {
                    kind: "mp4",
                    origin: path.display().to_string(),
                    width: m.info.width,
                    height: m.info.height,
                    frame_count: m.info.frame_count as usize,
                    fps: m.info.fps,
                };
                Ok(FrameSource {
                    frames: Frames::Mp4(Box::new(m)),
                    info,
                })
            }
        }
    }

    pub fn info(&self) -> &SourceInfo {
        &self.info
    }

    /// Decoded pictures held inside the reader and not yet returned: none for images (each is
    /// decoded when asked for), the decoder's reorder queue for a video. At most
    /// [`crate::MAX_HELD_FRAMES`] by construction, whatever the length of the input.
    pub fn frames_held(&self) -> usize {
        match &self.frames {
            Frames::Images(_) => 0,
            Frames::Mp4(f) => f.frames_held(),
        }
    }
}

impl Iterator for FrameSource {
    type Item = Result<Frame, VideoError>;

    fn next(&mut self) -> Option<Self::Item> {
        match &mut self.frames {
            Frames::Images(f) => f.next_frame(),
            Frames::Mp4(f) => f.next_frame(),
        }
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = match &self.frames {
            Frames::Images(f) => f.remaining(),
            Frames::Mp4(f) => f.remaining(),
        };
        (0, Some(left))
    }
}
