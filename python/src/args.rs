//! Array arguments from Python: any numeric numpy dtype (bool, signed or unsigned integer,
//! float) or nested sequence is converted to the type the core takes, and every error — a
//! dtype that is not numeric, a wrong shape, a value the target type cannot hold — names the
//! argument (`K must have shape (3, 3), got (9,)`).

use incusreg_infer::MASK_INSIDE_ABOVE;
use nalgebra::{Matrix3, Matrix4, Vector3};
use ndarray::{ArrayD, ArrayViewD, Dimension};
use numpy::{
    PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

/// One axis of an expected shape: a fixed length or any.
#[derive(Clone, Copy)]
pub enum Axis {
    Len(usize),
    Any(&'static str),
}

use Axis::{Any, Len};

/// `(n, 3)`-style text of an expected shape.
fn shape_text(spec: &[Axis]) -> String {
    let parts: Vec<String> = spec
        .iter()
        .map(|a| match a {
            Len(n) => n.to_string(),
            Any(name) => (*name).to_string(),
        })
        .collect();
    match parts.len() {
        1 => format!("({},)", parts[0]),
        _ => format!("({})", parts.join(", ")),
    }
}

/// A numpy shape as Python writes it: `(9,)`, `(2, 3)`.
fn shape_of(shape: &[usize]) -> String {
    let spec: Vec<Axis> = shape.iter().map(|&n| Len(n)).collect();
    if spec.is_empty() {
        "()".to_string()
    } else {
        shape_text(&spec)
    }
}

/// `obj` as a numpy array of a numeric dtype (kinds b, i, u, f), its dtype unchanged.
fn numeric<'py>(name: &str, obj: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyUntypedArray>> {
    let np = obj.py().import("numpy")?;
    let arr = np
        .call_method1("asarray", (obj,))
        .map_err(|e| PyValueError::new_err(format!("{name} is not an array: {e}")))?;
    let arr = arr.cast_into::<PyUntypedArray>()?;
    let kind = arr.dtype().kind();
    if !matches!(kind, b'b' | b'i' | b'u' | b'f') {
        return Err(PyTypeError::new_err(format!(
            "{name} must hold numbers (bool, integer or float), got dtype {}",
            arr.dtype()
        )));
    }
    Ok(arr)
}

/// Checks `shape` against `spec`, naming the argument.
fn check_shape(name: &str, shape: &[usize], spec: &[Axis]) -> PyResult<()> {
    let ok = shape.len() == spec.len()
        && shape.iter().zip(spec).all(|(&n, a)| match a {
            Len(m) => n == *m,
            Any(_) => true,
        });
    if ok {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{name} must have shape {}, got {}",
            shape_text(spec),
            shape_of(shape)
        )))
    }
}

/// `arr` converted to float64 (exact for bool, integers up to 2^53 and every float dtype).
fn as_f64<'py>(arr: &Bound<'py, PyUntypedArray>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    Ok(arr
        .call_method1("astype", ("float64",))?
        .cast_into::<PyArrayDyn<f64>>()?)
}

/// A numeric array of the shape `spec` as float64 values.
pub fn f64_array(name: &str, obj: &Bound<'_, PyAny>, spec: &[Axis]) -> PyResult<ArrayD<f64>> {
    let arr = numeric(name, obj)?;
    check_shape(name, arr.shape(), spec)?;
    Ok(as_f64(&arr)?.readonly().as_array().to_owned())
}

/// A numeric array of any shape with `ndims` (one of them) axes as float64 values.
pub fn f64_array_ndim(
    name: &str,
    obj: &Bound<'_, PyAny>,
    ndims: &[usize],
    expected: &str,
) -> PyResult<ArrayD<f64>> {
    let arr = numeric(name, obj)?;
    if !ndims.contains(&arr.ndim()) {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape {expected}, got {}",
            shape_of(arr.shape())
        )));
    }
    Ok(as_f64(&arr)?.readonly().as_array().to_owned())
}

/// (n, D) numeric rows as f64 rows (points, pixel coordinates).
pub fn rows<const D: usize>(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<[f64; D]>> {
    let a = f64_array(name, obj, &[Any("n"), Len(D)])?;
    Ok(a.rows()
        .into_iter()
        .map(|r| std::array::from_fn(|k| r[k]))
        .collect())
}

/// (n, 3) vertex positions.
pub fn points3(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<[f64; 3]>> {
    rows::<3>(name, obj)
}

/// A (3, 3) numeric matrix.
pub fn matrix3(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Matrix3<f64>> {
    let a = f64_array(name, obj, &[Len(3), Len(3)])?;
    Ok(Matrix3::from_fn(|i, j| a[[i, j]]))
}

/// A (4, 4) numeric matrix.
pub fn matrix4(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Matrix4<f64>> {
    let a = f64_array(name, obj, &[Len(4), Len(4)])?;
    Ok(Matrix4::from_fn(|i, j| a[[i, j]]))
}

/// A (3,) numeric vector.
pub fn vector3(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vector3<f64>> {
    let a = f64_array(name, obj, &[Len(3)])?;
    Ok(Vector3::new(a[0], a[1], a[2]))
}

/// Whole numbers of an integer array, or of a float array whose values are whole, as u32 —
/// `what` names one value in an error (`"vertex index"`: `F[4, 1] = -1 is an invalid vertex index`).
fn whole_u32(name: &str, a: ArrayViewD<'_, f64>, what: &str) -> PyResult<Vec<u32>> {
    a.indexed_iter()
        .map(|(at, &x)| {
            if x.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&x) {
                Ok(x as u32)
            } else {
                let at: Vec<String> = at.slice().iter().map(|k| k.to_string()).collect();
                Err(PyValueError::new_err(format!(
                    "{name}[{}] = {x} is an invalid {what}",
                    at.join(", ")
                )))
            }
        })
        .collect()
}

/// (m, 3) triangle vertex indices (any integer dtype, or floats holding whole numbers).
pub fn triangles(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<[u32; 3]>> {
    refuse_bool(name, obj, "vertex indices")?;
    let a = f64_array(name, obj, &[Any("m"), Len(3)])?;
    let flat = whole_u32(name, a.view(), "vertex index")?;
    Ok(flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

/// (n,) indices (any integer dtype, or floats holding whole numbers); `what` names one value.
pub fn indices(name: &str, obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<u32>> {
    refuse_bool(name, obj, what)?;
    let a = f64_array(name, obj, &[Any("n")])?;
    whole_u32(name, a.view(), what)
}

/// An (H, W, 3) RGB frame: uint8 as it is; any other integer or float dtype holding values in
/// 0..=255 rounded to uint8. A bool frame, values outside 0..=255 or not finite, and a float
/// frame whose values all lie in [0, 1] (a frame scaled to 0–1, which as 0–255 would be black)
/// are refused. Returns (width, height, the pixels row-major).
pub fn rgb_frame(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<(usize, usize, Vec<u8>)> {
    let arr = numeric(name, obj)?;
    check_shape(name, arr.shape(), &[Any("H"), Any("W"), Len(3)])?;
    let (h, w) = (arr.shape()[0], arr.shape()[1]);
    // The camera's limit, checked here before the frame is copied (a 40,000² frame's copy aborted
    // the interpreter before the camera could refuse it).
    let most = incusreg_pnp::Intrinsics::MAX_IMAGE_SIDE as usize;
    if h > most || w > most {
        return Err(PyValueError::new_err(format!(
            "{name} is {w}×{h}; frames of at most {most} pixels a side are taken"
        )));
    }
    let kind = arr.dtype().kind();
    if let Ok(u8s) = arr.cast::<PyArrayDyn<u8>>() {
        return Ok((w, h, u8s.readonly().as_array().iter().copied().collect()));
    }
    if kind == b'b' {
        return Err(PyTypeError::new_err(format!(
            "{name} is a bool array; expected RGB values 0..=255"
        )));
    }
    let a = as_f64(&arr)?;
    let a = a.readonly();
    let a = a.as_array();
    if let Some(bad) = a
        .iter()
        .find(|x| !(x.is_finite() && (0.0..=255.0).contains(*x)))
    {
        return Err(PyValueError::new_err(format!(
            "{name} holds {bad}; expected RGB values 0..=255"
        )));
    }
    if kind == b'f' && a.iter().all(|&x| x <= 1.0) && a.iter().any(|&x| x > 0.0) {
        return Err(PyValueError::new_err(format!(
            "{name} holds floats in [0, 1]; expected RGB values 0..=255 (multiply by 255)"
        )));
    }
    Ok((w, h, a.iter().map(|&x| x.round() as u8).collect()))
}

/// An (H, W) mask of the frame's shape: bool, or any numeric dtype read as the CLI reads a mask
/// image (`mask_values`); NaN and an empty mask are refused. Row-major.
pub fn mask(name: &str, obj: &Bound<'_, PyAny>, h: usize, w: usize) -> PyResult<Vec<bool>> {
    let arr = numeric(name, obj)?;
    if arr.shape() != [h, w] {
        return Err(PyValueError::new_err(format!(
            "{name} must have the frame's shape ({h}, {w}), got {}",
            shape_of(arr.shape())
        )));
    }
    mask_values(name, &arr)
}

/// An (H, W) mask of any size (the frame it belongs to comes later), as [`mask`]; returns
/// (width, height, the values row-major).
pub fn mask_any_size(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<(usize, usize, Vec<bool>)> {
    let arr = numeric(name, obj)?;
    check_shape(name, arr.shape(), &[Any("H"), Any("W")])?;
    let (h, w) = (arr.shape()[0], arr.shape()[1]);
    Ok((w, h, mask_values(name, &arr)?))
}

/// A bool mask as it is; a numeric one inside where the value is > `MASK_INSIDE_ABOVE` (127), the
/// rule `incusreg pose --mask` reads a PNG by, so `np.array(Image.open("hand_mask.png"))` selects
/// the pixels the CLI does (non-zero took the grey ramp at a drawn edge too: another pose). A
/// numeric mask of only 0s and 1s (`(m > 0).astype(np.uint8)`) can only mean binary and is read so;
/// other values all at most 1 (a probability map) would be empty by the rule and are refused
/// saying what to pass, as is an empty mask (the CLI's exit 2).
fn mask_values(name: &str, arr: &Bound<'_, PyUntypedArray>) -> PyResult<Vec<bool>> {
    let inside: Vec<bool> = if let Ok(b) = arr.cast::<PyArrayDyn<bool>>() {
        b.readonly().as_array().iter().copied().collect()
    } else {
        let a = as_f64(arr)?;
        let a = a.readonly();
        let a = a.as_array();
        if a.iter().any(|x| x.is_nan()) {
            return Err(PyValueError::new_err(format!("{name} holds NaN")));
        }
        let binary = a.iter().all(|&x| x == 0.0 || x == 1.0);
        let inside: Vec<bool> = match binary {
            true => a.iter().map(|&x| x == 1.0).collect(),
            false => a
                .iter()
                .map(|&x| x > f64::from(MASK_INSIDE_ABOVE))
                .collect(),
        };
        if !inside.contains(&true) && a.iter().any(|&x| x > 0.0) {
            return Err(PyValueError::new_err(format!(
                "{name}: no value is above {MASK_INSIDE_ABOVE} (a numeric mask is read as a grey \
                 image, > {MASK_INSIDE_ABOVE} inside, as `incusreg pose --mask` reads a PNG, or as 0/1); \
                 for a probability mask pass a bool array, e.g. mask > 0.5"
            )));
        }
        inside
    };
    if !inside.contains(&true) {
        return Err(PyValueError::new_err(format!(
            "{name} is empty: no pixel is inside"
        )));
    }
    Ok(inside)
}

/// A numeric array of the shape `spec` as float32 values (the networks' input).
pub fn f32_array(name: &str, obj: &Bound<'_, PyAny>, spec: &[Axis]) -> PyResult<ArrayD<f32>> {
    let arr = numeric(name, obj)?;
    check_shape(name, arr.shape(), spec)?;
    let a = arr
        .call_method1("astype", ("float32",))?
        .cast_into::<PyArrayDyn<f32>>()?;
    Ok(a.readonly().as_array().to_owned())
}

/// `N` numbers (a box `(x, y, w, h)`, say) from a tuple, list or array of any numeric dtype.
pub fn numbers<const N: usize>(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<[f64; N]> {
    let a = f64_array(name, obj, &[Len(N)])?;
    Ok(std::array::from_fn(|k| a[[k]]))
}

/// A pixel window `(x, y, w, h)` of non-negative integers (an integral float is one), named by
/// argument: a negative or fractional value is a ValueError, not an overflow of the core's type.
pub fn pixel_window(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<(u32, u32, u32, u32)> {
    let v = numbers::<4>(name, obj)?;
    let ok = v
        .iter()
        .all(|&x| x.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&x));
    if !ok {
        return Err(PyValueError::new_err(format!(
            "{name} must be (x, y, w, h) in pixels, non-negative integers; got ({})",
            v.map(|x| x.to_string()).join(", ")
        )));
    }
    Ok((v[0] as u32, v[1] as u32, v[2] as u32, v[3] as u32))
}

/// The shape of a numeric array argument, read before anything is converted or copied (to refuse
/// an input whose copy would not fit in memory).
pub fn shape(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<usize>> {
    Ok(numeric(name, obj)?.shape().to_vec())
}

/// Indices are numbers of things: a bool array read as 0 / 1 would silently make every triangle
/// degenerate (`F.astype(bool)`), so it is a TypeError.
fn refuse_bool(name: &str, obj: &Bound<'_, PyAny>, what: &str) -> PyResult<()> {
    if numeric(name, obj)?.dtype().kind() == b'b' {
        return Err(PyTypeError::new_err(format!(
            "{name} is a bool array; expected integers ({what})"
        )));
    }
    Ok(())
}
