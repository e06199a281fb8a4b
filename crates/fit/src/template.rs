//! The atlas-topology template the fit deforms: built into the binary (`models/
//! ossicles_template.ply`, the mean shape of the three shared cases after similarity alignment,
//! made by `cargo run --release -p incusreg-fit --example make_template`), or any mesh of the
//! atlas topology (`--template`).

use incusreg_mesh::{Mesh, MeshFormat, Topology, parse_mesh};

use crate::FitError;
use crate::geometry::{Similarity, umeyama};
use crate::moments::SolidMoments;
use crate::surface::Surface;

const BUILTIN: &[u8] = include_bytes!("../../../models/ossicles_template.ply");

/// A template mesh with what the fit needs of it precomputed.
pub struct Template {
    /// Vertex positions (mm) and the atlas's triangles, exactly as given (the coordinate-map
    /// identity hashes the triangle list, winding included).
    pub mesh: Mesh,
    pub name: String,
    pub(crate) surface: Surface,
    pub(crate) moments: SolidMoments,
}

impl Template {
    /// The built-in template: a right ear, atlas vertex order and triangles.
    pub fn builtin() -> Template {
        let mesh = parse_mesh(BUILTIN, MeshFormat::Ply).expect("the built-in template parses");
        Template::from_mesh(mesh, "built-in (mean of the three shared cases)")
            .expect("the built-in template is a closed manifold")
    }

    /// A user's template (`--template`): it must have the built-in atlas's triangles, vertex
    /// for vertex, or the fitted mesh would not carry the atlas's (μ, ν) map.
    pub fn from_atlas_mesh(mesh: Mesh, name: impl Into<String>) -> Result<Template, FitError> {
        let name = name.into();
        let atlas = parse_mesh(BUILTIN, MeshFormat::Ply).expect("the built-in template parses");
        if mesh.vertices.len() != atlas.vertices.len() || mesh.triangles != atlas.triangles {
            return Err(FitError::Input(format!(
                "template {name}: not in atlas topology ({} vertices, {} triangles; the atlas \
                 has {} and {}, in its own order): a template must be an atlas-topology mesh \
                 such as a shared case's ossicles.obj",
                mesh.vertices.len(),
                mesh.triangles.len(),
                atlas.vertices.len(),
                atlas.triangles.len()
            )));
        }
        Template::from_mesh(mesh, name)
    }

    /// A template from a mesh, which must be one closed manifold surface.
    pub fn from_mesh(mesh: Mesh, name: impl Into<String>) -> Result<Template, FitError> {
        let name = name.into();
        if mesh.triangles.is_empty() {
            return Err(FitError::Input(format!("template {name}: no triangles")));
        }
        let topo = Topology::new(&mesh);
        if !(topo.is_closed() && topo.is_manifold()) {
            return Err(FitError::Input(format!(
                "template {name}: not a closed manifold surface"
            )));
        }
        if topo.components().len() != 1 {
            return Err(FitError::Input(format!(
                "template {name}: {} components (the atlas is one surface)",
                topo.components().len()
            )));
        }
        let surface = Surface::new(&mesh);
        let moments = SolidMoments::of(&mesh);
        Ok(Template {
            mesh,
            name,
            surface,
            moments,
        })
    }

    /// The template indexed for closest-point queries.
    pub fn surface(&self) -> &Surface {
        &self.surface
    }

    /// The template's solid moments.
    pub fn moments(&self) -> &SolidMoments {
        &self.moments
    }

    /// FNV-1a over the template's vertices and triangles (part of the fit cache's key).
    pub fn content_hash(&self) -> u64 {
        crate::cache::mesh_hash(&self.mesh)
    }
}

/// The mean shape of meshes that share one vertex order and triangle list (generalised
/// Procrustes analysis, Gower 1975): each aligned to the running mean by a similarity — a
/// mirror image (a left ear among right ones) by a reflection — and averaged, until the mean
/// settles. The mean keeps the first mesh's side and frame orientation, centred on the origin,
/// with the inputs' mean size (root-mean-square radius).
pub fn mean_shape(meshes: &[Mesh]) -> Result<Mesh, FitError> {
    let first = meshes
        .first()
        .ok_or_else(|| FitError::Input("no meshes to average".into()))?;
    for (i, m) in meshes.iter().enumerate() {
        if m.triangles != first.triangles || m.num_vertices() != first.num_vertices() {
            return Err(FitError::Input(format!(
                "mesh {i} does not share the first mesh's vertex order and triangles"
            )));
        }
    }
    let centred = |v: &[[f64; 3]]| -> Vec<[f64; 3]> {
        let n = v.len() as f64;
        let c = v.iter().fold([0.0; 3], |a, p| {
            [a[0] + p[0] / n, a[1] + p[1] / n, a[2] + p[2] / n]
        });
        v.iter()
            .map(|p| [p[0] - c[0], p[1] - c[1], p[2] - c[2]])
            .collect()
    };
    let rms = |v: &[[f64; 3]]| -> f64 {
        (v.iter()
            .map(|p| p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
            .sum::<f64>()
            / v.len() as f64)
            .sqrt()
    };
    let size: f64 = meshes
        .iter()
        .map(|m| rms(&centred(&m.vertices)))
        .sum::<f64>()
        / meshes.len() as f64;
    let mut mean = centred(&first.vertices);
    for _ in 0..20 {
        let aligned: Vec<Vec<[f64; 3]>> = meshes
            .iter()
            .map(|m| best_alignment(&m.vertices, &mean).apply_all(&m.vertices))
            .collect();
        let n = aligned.len() as f64;
        let mut next: Vec<[f64; 3]> = (0..mean.len())
            .map(|i| {
                let mut s = [0.0; 3];
                for a in &aligned {
                    for d in 0..3 {
                        s[d] += a[i][d] / n;
                    }
                }
                s
            })
            .collect();
        next = centred(&next);
        let k = size / rms(&next);
        for p in &mut next {
            *p = [p[0] * k, p[1] * k, p[2] * k];
        }
        let change = next
            .iter()
            .zip(&mean)
            .map(|(a, b)| crate::geometry::dist(*a, *b))
            .fold(0.0, f64::max);
        mean = next;
        if change < 1e-9 {
            break;
        }
    }
    Mesh::new(mean, first.triangles.clone()).map_err(|e| FitError::Input(e.to_string()))
}

/// The similarity (proper or reflecting, whichever fits better) taking `src` onto `dst`
/// vertex by vertex.
fn best_alignment(src: &[[f64; 3]], dst: &[[f64; 3]]) -> Similarity {
    let residual = |s: &Similarity| -> f64 {
        src.iter()
            .zip(dst)
            .map(|(a, b)| {
                let d = crate::geometry::sub(s.apply(*a), *b);
                d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
            })
            .sum()
    };
    [false, true]
        .iter()
        .filter_map(|&m| umeyama(src, dst, None, m))
        .min_by(|a, b| residual(a).total_cmp(&residual(b)))
        .unwrap_or_else(Similarity::identity)
}
