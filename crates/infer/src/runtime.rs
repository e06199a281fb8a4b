//! Locating and loading the ONNX Runtime shared library, and the one process-wide environment.
//!
//! `ort` is built with `load-dynamic`: the library is opened at run time, so the binary carries
//! no ONNX Runtime and works offline with the one from the project's `.venv` (the `onnxruntime`
//! wheel) or any other copy. `ort::init()` would panic when the library is missing, so every
//! `ort` call in this crate goes through [`environment`], which loads it with `ort::init_from`
//! and turns a failure into an error.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use crate::InferError;

/// The shared library's file name on this platform (`libonnxruntime.so` on Linux).
fn library_name() -> String {
    format!(
        "{}onnxruntime{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    )
}

/// The library in `dir` itself: the plain name, else the highest versioned name
/// (`libonnxruntime.so.1.32.0`, as the Python wheel ships it).
fn library_in(dir: &Path) -> Option<PathBuf> {
    let plain = dir.join(library_name());
    if plain.is_file() {
        return Some(plain);
    }
    let prefix = format!("{}.", library_name());
    let mut versioned: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| {
            p.is_file()
                && p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with(&prefix))
        })
        .collect();
    versioned.sort();
    versioned.pop()
}

/// The `onnxruntime/capi` library inside a Python environment rooted at `prefix`
/// (`prefix/lib/python3.*/site-packages/onnxruntime/capi/`).
fn library_in_python_env(prefix: &Path) -> Option<PathBuf> {
    let lib = prefix.join("lib");
    let mut pythons: Vec<PathBuf> = std::fs::read_dir(&lib)
        .ok()?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("python3"))
        })
        .collect();
    pythons.sort();
    pythons
        .iter()
        .rev()
        .find_map(|p| library_in(&p.join("site-packages/onnxruntime/capi")))
}

/// Where the library is looked for, in order: `ORT_DYLIB_PATH`; next to the executable; a
/// Python environment in `extra_prefixes` (e.g. the running interpreter's `sys.prefix`); the
/// project's `.venv` found from the executable's folder upwards (`target/release/../../.venv`)
/// and from the current directory upwards.
pub fn find_library(extra_prefixes: &[PathBuf]) -> Result<PathBuf, InferError> {
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(InferError::Runtime(format!(
                "ORT_DYLIB_PATH={} is not a file (set it to the path of {})",
                p.display(),
                library_name()
            )))
        };
    }
    let exe_dir = std::env::current_exe()
        .ok()
        .and_then(|e| e.canonicalize().ok())
        .and_then(|e| e.parent().map(Path::to_path_buf));
    if let Some(found) = exe_dir.as_deref().and_then(library_in) {
        return Ok(found);
    }
    if let Some(found) = extra_prefixes.iter().find_map(|p| library_in_python_env(p)) {
        return Ok(found);
    }
    let cwd = std::env::current_dir().ok();
    for start in exe_dir.iter().chain(cwd.iter()) {
        for dir in start.ancestors() {
            if let Some(found) = library_in_python_env(&dir.join(".venv")) {
                return Ok(found);
            }
        }
    }
    Err(InferError::Runtime(format!(
        "ONNX Runtime not found: set ORT_DYLIB_PATH to {}, put it next to the executable, or run \
         `make setup` to install the onnxruntime wheel into the project's .venv",
        library_name()
    )))
}

static ENVIRONMENT: OnceLock<ort::environment::Environment> = OnceLock::new();
static INIT: Mutex<()> = Mutex::new(());

/// The process-wide ONNX Runtime environment, created on first use.
///
/// A failed attempt is not cached (a later call may find the library, e.g. after
/// `ORT_DYLIB_PATH` is set); a successful one is shared by every session of the process.
pub fn environment(
    extra_prefixes: &[PathBuf],
) -> Result<&'static ort::environment::Environment, InferError> {
    if let Some(env) = ENVIRONMENT.get() {
        return Ok(env);
    }
    let _guard = INIT.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(env) = ENVIRONMENT.get() {
        return Ok(env);
    }
    let path = find_library(extra_prefixes)?;
    let builder = ort::init_from(&path).map_err(|e| {
        InferError::Runtime(format!(
            "cannot load ONNX Runtime from {}: {e}",
            path.display()
        ))
    })?;
    let env = builder
        .with_name("incusreg")
        .with_telemetry(false)
        .build()
        .map_err(|e| {
            InferError::Runtime(format!("cannot create the ONNX Runtime environment: {e}"))
        })?;
    Ok(ENVIRONMENT.get_or_init(|| env))
}

/// Whether an ONNX Runtime library can be found (tests use this to skip, saying why).
pub fn library_available() -> bool {
    find_library(&[]).is_ok()
}
