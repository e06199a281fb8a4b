//! Image decoding under limits: the `image` crate's [`Limits`] checked against the header
//! before the pixels are allocated.

use std::io::{BufRead, Cursor, Seek};
use std::path::{Path, PathBuf};

use image::{DynamicImage, ImageReader, Limits};

/// The largest image side (px) any image file may have: 16,384, the largest side of a camera
/// file (`incusreg_pnp::Intrinsics::MAX_IMAGE_SIDE`): an image no camera can describe is refused
/// before it is decoded. A 389 KB PNG of 20,000 × 20,000 black pixels used to take 12 s and
/// 1.66 GB in `pose`.
pub const MAX_SIDE: u32 = 16_384;

/// The most memory one decode may allocate: 1 GiB, enough for a 16,384² frame as 8-bit RGB
/// (768 MiB) and not for a 16-bit RGBA one (2 GiB), which no microscope writes.
pub const MAX_ALLOC_BYTES: u64 = 1 << 30;

/// The limits every image is decoded under: [`MAX_SIDE`] a side, [`MAX_ALLOC_BYTES`].
pub fn limits() -> Limits {
    let mut limits = Limits::default();
    limits.max_image_width = Some(MAX_SIDE);
    limits.max_image_height = Some(MAX_SIDE);
    limits.max_alloc = Some(MAX_ALLOC_BYTES);
    limits
}

/// An image that could not be decoded within the limits: `path` (or the name given for bytes)
/// and why, in one line.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct ImageReadError {
    pub path: PathBuf,
    pub message: String,
    /// A failure to read the file rather than bad content.
    pub io: bool,
}

fn decode<R: BufRead + Seek>(
    path: &Path,
    reader: ImageReader<R>,
) -> Result<DynamicImage, ImageReadError> {
    let mut reader = reader.with_guessed_format().map_err(|e| ImageReadError {
        path: path.to_path_buf(),
        message: e.to_string(),
        io: true,
    })?;
    reader.limits(limits());
    reader.decode().map_err(|e| {
        let message = match &e {
            image::ImageError::Limits(_) => format!(
                "the image is larger than this tool decodes ({MAX_SIDE} pixels a side, {} MiB): {e}",
                MAX_ALLOC_BYTES >> 20
            ),
            _ => format!("not a readable image ({e})"),
        };
        ImageReadError {
            path: path.to_path_buf(),
            message,
            io: matches!(e, image::ImageError::IoError(_)),
        }
    })
}

/// Decode the image file at `path` under [`limits`].
pub fn open(path: impl AsRef<Path>) -> Result<DynamicImage, ImageReadError> {
    let path = path.as_ref();
    let reader = ImageReader::open(path).map_err(|e| ImageReadError {
        path: path.to_path_buf(),
        message: e.to_string(),
        io: true,
    })?;
    decode(path, reader)
}

/// Decode an image held in memory under [`limits`]; `name` is how errors name it.
pub fn decode_bytes(name: &str, bytes: &[u8]) -> Result<DynamicImage, ImageReadError> {
    decode(Path::new(name), ImageReader::new(Cursor::new(bytes)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A PNG whose header says `width × height`: its pixels are one deflated run of black.
    fn png(width: u32, height: u32) -> Vec<u8> {
        let mut bytes = Vec::new();
        image::codecs::png::PngEncoder::new(&mut bytes)
            .write_image_rows(width, height)
            .unwrap();
        bytes
    }

    trait Rows {
        fn write_image_rows(self, width: u32, height: u32) -> image::ImageResult<()>;
    }

    impl<W: std::io::Write> Rows for image::codecs::png::PngEncoder<W> {
        fn write_image_rows(self, width: u32, height: u32) -> image::ImageResult<()> {
            use image::ImageEncoder;
            let pixels = vec![0u8; (width * height) as usize];
            self.write_image(&pixels, width, height, image::ExtendedColorType::L8)
        }
    }

    #[test]
    fn an_image_within_the_limits_decodes() {
        let img = decode_bytes("small.png", &png(64, 48)).unwrap();
        assert_eq!((img.width(), img.height()), (64, 48));
    }

    #[test]
    fn an_image_beyond_the_limits_is_refused_before_its_pixels_are_allocated() {
        // 20,000 × 1 px: a header beyond 16,384 a side is refused whatever the pixels.
        let e = decode_bytes("wide.png", &png(20_000, 1)).unwrap_err();
        let message = e.to_string();
        assert!(
            message.starts_with(
                "wide.png: the image is larger than this tool decodes (16384 pixels a side"
            ),
            "{message}"
        );
        assert!(!message.contains('\n'));
        assert!(!e.io);
    }
}
