//! ONNX Runtime sessions, pre/post-processing, (μ, ν) → 3D decoding and the pose pipeline.
