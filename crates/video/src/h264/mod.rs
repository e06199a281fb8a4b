//! What this crate needs of H.264 itself (ITU-T H.264, 2021): the NAL unit framings (length
//! prefixed in MP4, start codes for the decoder), the sequence parameter set (frame size and
//! colour signalling, read before any frame is decoded) and the YCbCr ↔ RGB conversions.

pub mod colour;
pub mod nal;
pub mod sps;

/// The largest frame OpenH264 decodes: Level 5.2's 36,864 macroblocks (e.g. 4096×2304).
pub const MAX_MACROBLOCKS: u64 = 36_864;
