//! H.264 video in MP4 (ISO/IEC 14496-14 with the AVC file format of 14496-15): read frame by
//! frame, and written from RGB frames (for test sequences).

pub(crate) mod read;
mod samples;
pub mod write;

pub use read::Mp4Info;
