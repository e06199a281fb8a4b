//! Fitting on the fly with a cache: the entry point `pose`, `track`, `eval` and `annotate` call
//! with a patient mesh that may not be in atlas correspondence. A mesh already in the atlas's
//! topology passes through; otherwise the fit is read from the cache, or made and stored there,
//! keyed by the content of the mesh, the template and the options (so an edited segmentation or
//! another template is fitted anew, and a cache file never outlives what it was made from).

use std::path::{Path, PathBuf};

use incusreg_mesh::Mesh;

use crate::{FitError, FitOptions, Template, fit_atlas};

/// Bumped whenever the fit's algorithm or defaults change, so old cache entries are not reused.
pub const FIT_VERSION: &str = "incusreg-fit 2";

/// Where the mesh in atlas correspondence came from.
#[derive(Debug, Clone, PartialEq)]
pub enum Correspondence {
    /// The input already has the template's vertex count and triangles.
    Already,
    /// Read from this cache file.
    Cached(PathBuf),
    /// Fitted now and stored in this cache file.
    Fitted(PathBuf),
    /// Fitted now; the cache could not be written (why), so the next run fits again.
    FittedUncached(String),
}

/// A mesh in atlas correspondence, with the report of its fit (none for [`Correspondence::Already`]).
#[derive(Debug, Clone)]
pub struct AtlasMesh {
    pub mesh: Mesh,
    pub report: Option<serde_json::Value>,
    pub source: Correspondence,
}

impl AtlasMesh {
    /// One line for stderr saying what happened, or `None` when nothing did.
    pub fn note(&self) -> Option<String> {
        let summary = self.report.as_ref().map(|r| {
            let d = &r["surface_distance_mm"];
            format!(
                "side {}, surface distance {:.3} / {:.3} mm",
                r["alignment"]["side"].as_str().unwrap_or("?"),
                d["fit_to_patient"]["mean"].as_f64().unwrap_or(f64::NAN),
                d["patient_to_fit"]["mean"].as_f64().unwrap_or(f64::NAN),
            )
        });
        match &self.source {
            Correspondence::Already => None,
            Correspondence::Cached(p) => Some(format!(
                "the mesh is not in atlas correspondence: using its fit cached in {} ({})",
                p.display(),
                summary.unwrap_or_default()
            )),
            Correspondence::Fitted(p) => Some(format!(
                "the mesh is not in atlas correspondence: fitted the atlas to it ({}), cached in {}",
                summary.unwrap_or_default(),
                p.display()
            )),
            Correspondence::FittedUncached(why) => Some(format!(
                "the mesh is not in atlas correspondence: fitted the atlas to it ({}); not cached: {why}",
                summary.unwrap_or_default()
            )),
        }
    }
}

/// FNV-1a, 64-bit (Fowler, Noll, Vo), continued from `h`.
fn fnv1a64(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

/// FNV-1a over a mesh's vertex coordinates and triangle indices (little-endian).
pub fn mesh_hash(mesh: &Mesh) -> u64 {
    let mut h = fnv1a64(FNV_OFFSET, &(mesh.vertices.len() as u64).to_le_bytes());
    for v in &mesh.vertices {
        for c in v {
            h = fnv1a64(h, &c.to_le_bytes());
        }
    }
    h = fnv1a64(h, &(mesh.triangles.len() as u64).to_le_bytes());
    for t in &mesh.triangles {
        for i in t {
            h = fnv1a64(h, &i.to_le_bytes());
        }
    }
    h
}

/// The cache key of fitting `mesh` to `template` with `options`.
pub fn cache_key(mesh: &Mesh, template: &Template, options: &FitOptions) -> String {
    let mut h = fnv1a64(FNV_OFFSET, FIT_VERSION.as_bytes());
    h = fnv1a64(h, &mesh_hash(mesh).to_le_bytes());
    h = fnv1a64(h, &template.content_hash().to_le_bytes());
    let opts = serde_json::to_string(options).expect("options serialise");
    h = fnv1a64(h, opts.as_bytes());
    format!("{h:016x}")
}

/// `mesh` in the template's (atlas) correspondence: itself when it already is, else its fit,
/// from `cache_dir` when a fit of the same mesh, template and options is stored there, made and
/// stored otherwise (a cache that cannot be written is said in the result, not an error). Errors
/// as [`fit_atlas`].
pub fn ensure_atlas_correspondence(
    mesh: &Mesh,
    template: &Template,
    cache_dir: &Path,
    options: &FitOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<AtlasMesh, FitError> {
    if mesh.num_vertices() == template.mesh.num_vertices()
        && mesh.triangles == template.mesh.triangles
    {
        return Ok(AtlasMesh {
            mesh: mesh.clone(),
            report: None,
            source: Correspondence::Already,
        });
    }
    let key = cache_key(mesh, template, options);
    let obj = cache_dir.join(format!("atlas-fit-{key}.obj"));
    let json = cache_dir.join(format!("atlas-fit-{key}.json"));
    if let Some(hit) = read_cached(&obj, &json, template) {
        return Ok(hit);
    }
    let fit = fit_atlas(mesh, template, options, progress)?;
    let report = serde_json::to_value(&fit.report).expect("the report serialises");
    // A cache that cannot be written (a read-only folder) costs the next run a fit, not this one.
    let source = match store(&obj, &json, &fit.mesh, &report, cache_dir) {
        Ok(()) => Correspondence::Fitted(obj),
        Err(why) => Correspondence::FittedUncached(why),
    };
    Ok(AtlasMesh {
        mesh: fit.mesh,
        report: Some(report),
        source,
    })
}

/// Write a cache entry: each file beside its place and renamed into it, so a reader never sees
/// half a file.
fn store(
    obj: &Path,
    json: &Path,
    mesh: &Mesh,
    report: &serde_json::Value,
    cache_dir: &Path,
) -> Result<(), String> {
    let io = |path: &Path, e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    std::fs::create_dir_all(cache_dir).map_err(|e| io(cache_dir, &e))?;
    // The writer picks the format by extension: the temporary name keeps `.obj` last.
    let tmp_obj = obj.with_extension(format!("tmp{}.obj", std::process::id()));
    if let Err(e) = incusreg_mesh::write_mesh(&tmp_obj, mesh) {
        let _ = std::fs::remove_file(&tmp_obj);
        return Err(io(obj, &e));
    }
    let tmp_json = json.with_extension(format!("tmp{}.json", std::process::id()));
    let written = std::fs::write(
        &tmp_json,
        serde_json::to_vec_pretty(report).expect("the report serialises"),
    )
    .and_then(|()| std::fs::rename(&tmp_json, json))
    .and_then(|()| std::fs::rename(&tmp_obj, obj));
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp_obj);
        let _ = std::fs::remove_file(&tmp_json);
        return Err(io(json, &e));
    }
    Ok(())
}

/// A cache entry, when both files are there and the mesh is in the template's topology.
fn read_cached(obj: &Path, json: &Path, template: &Template) -> Option<AtlasMesh> {
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(json).ok()?).ok()?;
    let mesh = incusreg_mesh::read_mesh(obj).ok()?;
    (mesh.triangles == template.mesh.triangles).then(|| AtlasMesh {
        mesh,
        report: Some(report),
        source: Correspondence::Cached(obj.to_path_buf()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The built-in template with its vertices permuted and triangles re-indexed: the same
    /// surface in another topology.
    fn permuted(template: &Template) -> Mesh {
        let n = template.mesh.num_vertices();
        let perm: Vec<usize> = (0..n).map(|i| (i * 7919) % n).collect();
        let mut new_index = vec![0u32; n];
        for (new, &old) in perm.iter().enumerate() {
            new_index[old] = new as u32;
        }
        let vertices = perm
            .iter()
            .map(|&old| template.mesh.vertices[old])
            .collect();
        let triangles = template
            .mesh
            .triangles
            .iter()
            .map(|t| t.map(|i| new_index[i as usize]))
            .collect();
        Mesh::new(vertices, triangles).unwrap()
    }

    #[test]
    fn a_fit_is_cached_reused_and_still_returned_when_the_cache_cannot_be_written() {
        let template = Template::builtin();
        let options = FitOptions::default();
        let mesh = permuted(&template);
        let dir = tempfile::tempdir().unwrap();

        let same = ensure_atlas_correspondence(
            &template.mesh,
            &template,
            dir.path(),
            &options,
            &mut |_| {},
        )
        .unwrap();
        assert_eq!(same.source, Correspondence::Already);
        assert!(same.note().is_none());

        let first =
            ensure_atlas_correspondence(&mesh, &template, dir.path(), &options, &mut |_| {})
                .unwrap();
        let Correspondence::Fitted(path) = &first.source else {
            panic!("expected a fresh fit, got {:?}", first.source)
        };
        assert!(path.exists() && path.with_extension("json").exists());
        assert_eq!(first.mesh.triangles, template.mesh.triangles);
        let leftovers: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains("tmp"))
            .collect();
        assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
        assert!(first.note().unwrap().contains("cached in"));

        let second =
            ensure_atlas_correspondence(&mesh, &template, dir.path(), &options, &mut |_| {})
                .unwrap();
        assert_eq!(second.source, Correspondence::Cached(path.clone()));
        assert_eq!(second.mesh.vertices.len(), first.mesh.vertices.len());
        for (a, b) in second.mesh.vertices.iter().zip(&first.mesh.vertices) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 1e-5, "{a:?} vs {b:?}");
            }
        }

        // A cache folder that cannot be made (a file is in the way) costs the cache, not the fit.
        let blocked = dir.path().join("blocked");
        std::fs::write(&blocked, b"a file").unwrap();
        let uncached =
            ensure_atlas_correspondence(&mesh, &template, &blocked, &options, &mut |_| {}).unwrap();
        assert!(
            matches!(uncached.source, Correspondence::FittedUncached(_)),
            "{:?}",
            uncached.source
        );
        assert!(uncached.note().unwrap().contains("not cached"));
    }
}
