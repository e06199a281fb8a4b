//! A model loaded into an ONNX Runtime session, its input and output checked against its
//! metadata, and run on batches.

use std::path::Path;

use ort::session::Session;
use ort::value::{TensorRef, ValueType};

use super::{ModelKind, ModelMeta, ModelSource, SessionOptions};
use crate::{InferError, runtime};

/// A loaded network with its validated metadata.
pub struct Network {
    session: Session,
    pub meta: ModelMeta,
    origin: String,
}

/// Check one input/output against `[N, channels, H, W]` float32 (dynamic dimensions allowed).
fn check_outlet(
    origin: &str,
    what: &str,
    name: &str,
    dtype: &ValueType,
    channels: usize,
    meta: &ModelMeta,
) -> Result<(), InferError> {
    let ValueType::Tensor { ty, shape, .. } = dtype else {
        return Err(InferError::model(
            origin,
            format!("{what} {name:?} is not a tensor"),
        ));
    };
    if *ty != ort::value::TensorElementType::Float32 {
        return Err(InferError::model(
            origin,
            format!("{what} {name:?} is {ty:?}, expected float32"),
        ));
    }
    let expected = [
        -1,
        channels as i64,
        meta.input_height as i64,
        meta.input_width as i64,
    ];
    let ok = shape.len() == 4
        && shape
            .iter()
            .zip(expected)
            .enumerate()
            .all(|(i, (&d, e))| d < 0 || i == 0 || d == e);
    if !ok {
        return Err(InferError::model(
            origin,
            format!(
                "{what} {name:?} has shape {shape:?}, expected [N, {channels}, {}, {}]",
                meta.input_height, meta.input_width
            ),
        ));
    }
    Ok(())
}

impl Network {
    /// Load a model, read its metadata and check its input and output against the contract.
    pub fn load(
        source: &ModelSource,
        expected: ModelKind,
        options: &SessionOptions,
    ) -> Result<Network, InferError> {
        let origin = source.origin();
        let env = runtime::environment(&options.python_prefixes)?;
        let owned;
        let bytes: &[u8] = match source {
            ModelSource::File(path) => {
                owned = read_file(path)?;
                &owned
            }
            ModelSource::Bytes { bytes, .. } => bytes,
        };
        let mut builder =
            Session::builder(env).map_err(|e| InferError::Inference(e.to_string()))?;
        if let Some(n) = options.intra_threads {
            builder = builder
                .with_intra_threads(n.max(1))
                .map_err(|e| InferError::Inference(e.to_string()))?;
        }
        let session = builder.commit_from_memory(bytes).map_err(|e| {
            InferError::model(
                &origin,
                format!("not a loadable ONNX model ({})", e.message()),
            )
        })?;
        let meta = {
            let md = session.metadata().map_err(|e| {
                InferError::model(&origin, format!("cannot read metadata ({})", e.message()))
            })?;
            ModelMeta::parse(&origin, expected, |k| md.custom(k))?
        };
        let (inputs, outputs) = (session.inputs(), session.outputs());
        if inputs.len() != 1 || inputs[0].name() != "image" {
            return Err(InferError::model(
                &origin,
                "expected one input named \"image\"",
            ));
        }
        if outputs.is_empty() || !outputs.iter().any(|o| o.name() == "output") {
            return Err(InferError::model(
                &origin,
                "expected an output named \"output\"",
            ));
        }
        check_outlet(&origin, "input", "image", inputs[0].dtype(), 3, &meta)?;
        let out = outputs
            .iter()
            .find(|o| o.name() == "output")
            .expect("checked above");
        check_outlet(
            &origin,
            "output",
            "output",
            out.dtype(),
            meta.output_channels(),
            &meta,
        )?;
        Ok(Network {
            session,
            meta,
            origin,
        })
    }

    /// Run on `n` images already laid out as `[n, 3, H, W]` (normalised); returns
    /// `[n, C, H, W]` row-major.
    pub fn run(&mut self, input: &[f32], n: usize) -> Result<Vec<f32>, InferError> {
        self.run_planes(input, n, true)
    }

    /// [`Network::run`], with the amodal plane only when `amodal`: without it a coordmap model
    /// with the plane returns `[n, 3, H, W]`, and one with the switch input
    /// ([`ModelMeta::amodal_input`]) skips the decoders that make it.
    pub fn run_planes(
        &mut self,
        input: &[f32],
        n: usize,
        amodal: bool,
    ) -> Result<Vec<f32>, InferError> {
        let (h, w) = (self.meta.input_height, self.meta.input_width);
        let c = self.meta.output_channels();
        if input.len() != n * 3 * h * w {
            return Err(InferError::InvalidInput(format!(
                "network input has {} values, expected {n}×3×{h}×{w}",
                input.len()
            )));
        }
        let tensor = TensorRef::from_array_view(([n, 3, h, w], input))
            .map_err(|e| InferError::Inference(e.to_string()))?;
        let outputs = match (&self.meta.amodal_input, amodal) {
            (Some(name), false) => {
                let off = ort::value::Tensor::from_array(((), vec![false]))
                    .map_err(|e| InferError::Inference(e.to_string()))?;
                self.session
                    .run(ort::inputs!["image" => tensor, name.as_str() => off])
            }
            _ => self.session.run(ort::inputs!["image" => tensor]),
        }
        .map_err(|e| InferError::Inference(e.to_string()))?;
        let value = &outputs["output"];
        let (shape, data) = value
            .try_extract_tensor::<f32>()
            .map_err(|e| InferError::Inference(e.to_string()))?;
        let expected = [n as i64, c as i64, h as i64, w as i64];
        if shape.len() != 4 || shape.iter().zip(expected).any(|(&a, b)| a != b) {
            return Err(InferError::model(
                &self.origin,
                format!("produced an output of shape {shape:?}, expected {expected:?}"),
            ));
        }
        if let Some(i) = data.iter().position(|x| !x.is_finite()) {
            return Err(InferError::model(
                &self.origin,
                format!("produced a non-finite output at index {i}"),
            ));
        }
        if c == 4 && !amodal {
            let plane = h * w;
            return Ok(data
                .chunks_exact(4 * plane)
                .flat_map(|item| &item[..3 * plane])
                .copied()
                .collect());
        }
        Ok(data.to_vec())
    }

    /// How error messages name this model.
    pub fn origin(&self) -> &str {
        &self.origin
    }
}

fn read_file(path: &Path) -> Result<Vec<u8>, InferError> {
    std::fs::read(path).map_err(|source| InferError::Io {
        path: path.to_path_buf(),
        source,
    })
}
