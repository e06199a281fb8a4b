//! Tiny ONNX models for the tests, written as protobuf by hand (onnx.proto field numbers), so
//! that the Rust tests need neither Python nor committed binaries: a one-node graph from input
//! `image` to output `output` with the `incusreg.*` metadata the test wants.

fn varint(out: &mut Vec<u8>, mut v: u64) {
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return;
        }
        out.push(b | 0x80);
    }
}

fn field_bytes(out: &mut Vec<u8>, field: u32, bytes: &[u8]) {
    varint(out, ((field as u64) << 3) | 2);
    varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

fn field_int(out: &mut Vec<u8>, field: u32, v: i64) {
    varint(out, (field as u64) << 3);
    varint(out, v as u64);
}

/// A float32 tensor ValueInfoProto; a negative dimension is the symbolic batch `N`.
fn value_info(name: &str, dims: &[i64]) -> Vec<u8> {
    let mut shape = Vec::new();
    for &d in dims {
        let mut dim = Vec::new();
        if d < 0 {
            field_bytes(&mut dim, 2, b"N");
        } else {
            field_int(&mut dim, 1, d);
        }
        field_bytes(&mut shape, 1, &dim);
    }
    let mut tensor = Vec::new();
    field_int(&mut tensor, 1, 1); // elem_type FLOAT
    field_bytes(&mut tensor, 2, &shape);
    let mut ty = Vec::new();
    field_bytes(&mut ty, 1, &tensor);
    let mut vi = Vec::new();
    field_bytes(&mut vi, 1, name.as_bytes());
    field_bytes(&mut vi, 2, &ty);
    vi
}

/// An operator applied to `image`; `axes` (if any) becomes an INTS attribute and keepdims = 1.
pub(crate) fn model(
    op: &str,
    axes: Option<&[i64]>,
    input: &[i64],
    output: &[i64],
    metadata: &[(&str, String)],
) -> Vec<u8> {
    let mut node = Vec::new();
    field_bytes(&mut node, 1, b"image");
    field_bytes(&mut node, 2, b"output");
    field_bytes(&mut node, 3, b"node0");
    field_bytes(&mut node, 4, op.as_bytes());
    if let Some(axes) = axes {
        let mut attr = Vec::new();
        field_bytes(&mut attr, 1, b"axes");
        for &a in axes {
            field_int(&mut attr, 8, a);
        }
        field_int(&mut attr, 20, 7); // INTS
        field_bytes(&mut node, 5, &attr);
        let mut keep = Vec::new();
        field_bytes(&mut keep, 1, b"keepdims");
        field_int(&mut keep, 3, 1);
        field_int(&mut keep, 20, 2); // INT
        field_bytes(&mut node, 5, &keep);
    }
    let mut graph = Vec::new();
    field_bytes(&mut graph, 1, &node);
    field_bytes(&mut graph, 2, b"fixture");
    field_bytes(&mut graph, 11, &value_info("image", input));
    field_bytes(&mut graph, 12, &value_info("output", output));
    let mut m = Vec::new();
    field_int(&mut m, 1, 8); // ir_version
    field_bytes(&mut m, 2, b"incusreg-test");
    field_bytes(&mut m, 7, &graph);
    let mut opset = Vec::new();
    field_bytes(&mut opset, 1, b"");
    field_int(&mut opset, 2, 13);
    field_bytes(&mut m, 8, &opset);
    for (k, v) in metadata {
        let mut e = Vec::new();
        field_bytes(&mut e, 1, k.as_bytes());
        field_bytes(&mut e, 2, v.as_bytes());
        field_bytes(&mut m, 14, &e);
    }
    m
}

/// The metadata of a coordmap model with identity normalisation (mean 0, std 1).
pub(crate) fn coordmap_metadata(
    size: usize,
    crop_scale: f64,
    id: &str,
) -> Vec<(&'static str, String)> {
    vec![
        ("incusreg.kind", "coordmap".into()),
        ("incusreg.input_size", format!("{size},{size}")),
        ("incusreg.normalize_mean", "0,0,0".into()),
        ("incusreg.normalize_std", "1,1,1".into()),
        ("incusreg.crop_scale", format!("{crop_scale}")),
        ("incusreg.coordmap_id", id.into()),
        ("incusreg.output_layout", "mask,mu,nu".into()),
        ("incusreg.training_cases", "fixture".into()),
        ("incusreg.version", "0.1.0".into()),
    ]
}

/// An "oracle" coordmap network: Identity, so on a frame whose colours encode (mask, μ, ν) it
/// returns exactly what a perfect network would.
pub(crate) fn identity_coordmap(size: usize, crop_scale: f64, id: &str) -> Vec<u8> {
    let s = size as i64;
    model(
        "Identity",
        None,
        &[-1, 3, s, s],
        &[-1, 3, s, s],
        &coordmap_metadata(size, crop_scale, id),
    )
}

/// A locator that takes the brightest channel: on a colour-coded frame, 1 on the object.
pub(crate) fn max_locator(width: usize, height: usize) -> Vec<u8> {
    let (w, h) = (width as i64, height as i64);
    let meta = vec![
        ("incusreg.kind", "locator".to_string()),
        ("incusreg.input_size", format!("{width},{height}")),
        ("incusreg.normalize_mean", "0,0,0".into()),
        ("incusreg.normalize_std", "1,1,1".into()),
        ("incusreg.output_layout", "mask".into()),
    ];
    model(
        "ReduceMax",
        Some(&[1]),
        &[-1, 3, h, w],
        &[-1, 1, h, w],
        &meta,
    )
}
