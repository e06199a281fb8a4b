//! Reading and writing files a user hands the tool, within bounds (issue 32,
//! docs/reliability.md): images are decoded under [`image_limits::limits`], checked before any
//! buffer of the image's size is made, and JSON is written only when every number in it is one —
//! never `null` standing for a NaN or an infinity.
//!
//! The lowest crate of the stack (it depends on no other incusreg crate), so every command and
//! the Python binding write JSON and decode images through the same code.

pub mod image_limits;
pub mod json;
pub mod text;

pub use image_limits::{ImageReadError, MAX_ALLOC_BYTES, MAX_SIDE, decode_bytes, limits, open};
pub use json::{NonFinite, ensure_finite, leaf, to_string, to_string_pretty};
pub use text::{QUOTED_MAX_CHARS, quoted, shown};

/// What the [`json!`] macro expands to; not part of the API.
#[doc(hidden)]
pub mod __private {
    pub use serde_json::{Map, Value};
    pub use std::vec;
}

mod macros;
