//! Frames from a list of image files: each header is read and its size checked before the
//! pixels are decoded and allocated, and every frame must have the first one's size.

use std::path::{Path, PathBuf};

use image::{ImageDecoder, ImageReader, RgbImage};

use crate::{Frame, MAX_SIDE, VideoError};

/// The size of the image at `path`, read from its header only.
pub fn image_dimensions(path: &Path) -> Result<(u32, u32), VideoError> {
    let decoder = open_decoder(path)?;
    Ok(decoder.dimensions())
}

fn open_decoder(path: &Path) -> Result<Box<dyn ImageDecoder>, VideoError> {
    let bad = |e: &dyn std::fmt::Display| VideoError::Image {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let reader = ImageReader::open(path)
        .map_err(|e| VideoError::read_io(path, e))?
        .with_guessed_format()
        .map_err(|e| VideoError::read_io(path, e))?;
    let decoder = reader.into_decoder().map_err(|e| bad(&e))?;
    Ok(Box::new(decoder))
}

/// Decode the image at `path` to RGB, refusing sides above [`MAX_SIDE`] before allocating.
pub fn read_rgb(path: &Path) -> Result<RgbImage, VideoError> {
    let decoder = open_decoder(path)?;
    let (w, h) = decoder.dimensions();
    check_size(path, w as u64, h as u64)?;
    let image = image::DynamicImage::from_decoder(decoder).map_err(|e| VideoError::Image {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    Ok(image.into_rgb8())
}

pub(crate) fn check_size(path: &Path, width: u64, height: u64) -> Result<(), VideoError> {
    if width == 0 || height == 0 {
        return Err(VideoError::Image {
            path: path.to_path_buf(),
            message: format!("the image is empty ({width}×{height})"),
        });
    }
    if width > MAX_SIDE as u64 || height > MAX_SIDE as u64 {
        return Err(VideoError::TooLarge {
            path: path.to_path_buf(),
            width,
            height,
        });
    }
    Ok(())
}

/// The frames of an image sequence, one file each, timed at a nominal frame rate.
pub(crate) struct ImageFrames {
    files: std::vec::IntoIter<PathBuf>,
    index: usize,
    fps: f64,
    size: (u32, u32),
}

impl ImageFrames {
    /// `size` is the first file's (already checked against the limits).
    pub(crate) fn new(files: Vec<PathBuf>, fps: f64, size: (u32, u32)) -> ImageFrames {
        ImageFrames {
            files: files.into_iter(),
            index: 0,
            fps,
            size,
        }
    }

    pub(crate) fn remaining(&self) -> usize {
        self.files.len()
    }

    pub(crate) fn next_frame(&mut self) -> Option<Result<Frame, VideoError>> {
        let path = self.files.next()?;
        let index = self.index;
        self.index += 1;
        Some(self.read(&path, index))
    }

    fn read(&self, path: &Path, index: usize) -> Result<Frame, VideoError> {
        let decoder = open_decoder(path)?;
        let (w, h) = decoder.dimensions();
        check_size(path, w as u64, h as u64)?;
        if (w, h) != self.size {
            return Err(VideoError::SizeChanged {
                path: path.to_path_buf(),
                expected: self.size,
                found: (w, h),
            });
        }
        let image = image::DynamicImage::from_decoder(decoder)
            .map_err(|e| VideoError::Image {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?
            .into_rgb8();
        Ok(Frame {
            index,
            timestamp_s: index as f64 / self.fps,
            image,
            name: path.display().to_string(),
        })
    }
}
