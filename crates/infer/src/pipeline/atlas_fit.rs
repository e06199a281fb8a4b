//! A patient's mesh in any topology — a user's own CT segmentation — brought into the atlas's
//! correspondence on the fly (incusreg-fit, docs/fit_atlas.md) before it is prepared, the fit
//! cached beside the mesh so a sequence or a second run does not fit again.

use std::path::Path;

use incusreg_fit::{AtlasMesh, FitError, FitOptions, Template, ensure_atlas_correspondence};
use incusreg_mesh::Mesh;

use super::Estimator;
use super::patient::Patient;
use crate::InferError;

/// What to do with a patient's mesh that is not in atlas correspondence.
pub enum AtlasFit {
    /// Refuse it, naming `incusreg fit-atlas` (the CLI's `--no-fit`).
    Refuse,
    /// Fit `template` to it with `options`, caching the fit (`prepare_fitted`'s `cache_dir`).
    Fit {
        template: Box<Template>,
        options: FitOptions,
    },
}

impl AtlasFit {
    /// Fit with the built-in template and the default options.
    pub fn builtin() -> AtlasFit {
        AtlasFit::Fit {
            template: Box::new(Template::builtin()),
            options: FitOptions::default(),
        }
    }
}

/// A patient prepared from a mesh file, with the mesh it was prepared from.
pub struct PreparedPatient {
    pub patient: Patient,
    /// The mesh in atlas correspondence: the input itself, or its fit (same CT frame).
    pub mesh: Mesh,
    /// What happened, for stderr, when a fit was made or read from the cache.
    pub note: Option<String>,
    /// The fit's report (`fit-atlas --report`'s JSON), when there was a fit.
    pub fit_report: Option<serde_json::Value>,
}

impl Estimator {
    /// Whether a mesh of this topology can be prepared: the atlas map's vertex count and the
    /// model's coordinate-map identity.
    pub fn in_atlas_correspondence(&self, mesh: &Mesh) -> bool {
        self.correspondence_mismatch(mesh, "").is_none()
    }

    /// [`Estimator::prepare`] for a mesh in any topology (`origin`: where it came from, for
    /// messages): a mesh in atlas correspondence is prepared as it is; another is fitted by `fit`
    /// (or its fit read from the cache in `cache_dir`) when the template is in this model's atlas
    /// topology, and refused as by `prepare` otherwise. Fit errors: a bad segmentation is bad
    /// input, a fit refused by its checks a run-time failure ([`InferError::Fit`]).
    pub fn prepare_fitted(
        &self,
        mesh: &Mesh,
        origin: &str,
        cache_dir: &Path,
        fit: &AtlasFit,
        progress: &mut dyn FnMut(&str),
    ) -> Result<PreparedPatient, InferError> {
        let as_is = |mesh: Mesh| -> Result<PreparedPatient, InferError> {
            Ok(PreparedPatient {
                patient: self.prepare(&mesh, origin)?,
                mesh,
                note: None,
                fit_report: None,
            })
        };
        let (template, options) = match fit {
            AtlasFit::Fit { template, options } if !self.in_atlas_correspondence(mesh) => {
                (template, options)
            }
            _ => return as_is(mesh.clone()),
        };
        if !self.in_atlas_correspondence(&template.mesh) {
            // A template of another atlas cannot help, and `prepare`'s advice (fit the atlas to
            // the mesh) would not either: the map or the model is not the template's atlas (the
            // demo phantom's map beside the built-in model, say).
            let why = self
                .correspondence_mismatch(mesh, origin)
                .map(|m| m.into_text())
                .unwrap_or_default();
            return Err(InferError::InvalidInput(format!(
                "{why}: it is not in atlas correspondence, and neither is the atlas fit's template \
                 ({}) in that of this map and model ({}, {}), so the mesh cannot be fitted to it: \
                 are the map and the model the ones made for each other (--map, --model), or is \
                 the template of their atlas (--fit-template)?",
                template.name,
                self.map_origin,
                self.coordmap.origin()
            )));
        }
        let fitted = ensure_atlas_correspondence(mesh, template, cache_dir, options, progress)
            .map_err(|e| match e {
                FitError::Input(m) => InferError::InvalidInput(format!("{origin}: {m}")),
                other => InferError::Fit(format!("{origin}: {other}")),
            })?;
        let note = fitted.note().map(|n| format!("{origin}: {n}"));
        let AtlasMesh { mesh, report, .. } = fitted;
        Ok(PreparedPatient {
            patient: self.prepare(&mesh, origin)?,
            mesh,
            note,
            fit_report: report,
        })
    }
}

/// The cache folder of a mesh read from `path`: its own folder (the current one for a bare name).
pub fn cache_dir_of(path: &Path) -> std::path::PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    }
}
