//! ONNX models of the model contract (docs/model_contract.md): where they come from, their
//! metadata (`meta`: parsing and checking the `incusreg.*` keys) and running them through ONNX
//! Runtime (`network`: the session, its input and output checked against the metadata).

mod meta;
mod network;

use std::path::PathBuf;

pub use meta::{ModelKind, ModelMeta};
pub use network::Network;

/// Where a model comes from: a file, or bytes built into the binary.
#[derive(Debug, Clone)]
pub enum ModelSource {
    File(PathBuf),
    Bytes { name: String, bytes: &'static [u8] },
}

impl ModelSource {
    /// How error messages name this model: the path, or e.g. "built-in coordmap model".
    pub fn origin(&self) -> String {
        match self {
            ModelSource::File(p) => p.display().to_string(),
            ModelSource::Bytes { name, .. } => name.clone(),
        }
    }
}

/// Options of ONNX Runtime sessions.
#[derive(Debug, Clone, Default)]
pub struct SessionOptions {
    /// Threads inside one operator; `None` lets ONNX Runtime pick (one per core).
    pub intra_threads: Option<usize>,
    /// Extra Python environments to look for the `onnxruntime` wheel in (e.g. `sys.prefix`).
    pub python_prefixes: Vec<PathBuf>,
}

/// The models built into the binary at compile time (absent when `models/` had none).
pub mod builtin {
    include!(concat!(env!("OUT_DIR"), "/builtin_models.rs"));
}
