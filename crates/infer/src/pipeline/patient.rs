//! A patient's mesh, checked against the model and the atlas map and indexed once for every
//! frame.

use incusreg_mesh::Mesh;

use super::Estimator;
use crate::prior::Side;
use crate::recess::{RecessAnatomy, Structure};
use crate::score::MappedScene;
use crate::{InferError, UvInverter, coordmap_id};

/// A patient's mesh prepared for the (μ, ν) → 3D inversion.
#[derive(Debug, Clone)]
pub struct Patient {
    pub vertices: Vec<[f64; 3]>,
    pub triangles: Vec<[u32; 3]>,
    pub inverter: UvInverter,
    /// The mapped mesh for render-and-compare and the trust decision's silhouette agreement.
    pub scene: Option<MappedScene>,
    /// The patient's facial nerve and chorda, for the facial-recess cue of the refinement.
    pub recess: Option<RecessAnatomy>,
}

impl Patient {
    /// Add the facial nerve and chorda tympani (same CT frame) for the facial-recess cue
    /// (`crate::recess`), used with refinement.
    pub fn with_recess(mut self, nerve: &Mesh, chorda: &Mesh) -> Patient {
        let s = |m: &Mesh| Structure {
            vertices: m.vertices.clone(),
            triangles: m.triangles.clone(),
        };
        self.recess = Some(RecessAnatomy {
            nerve: s(nerve),
            chorda: s(chorda),
        });
        self
    }
}

/// How a mesh falls outside an estimator's atlas correspondence, as a sentence naming the mesh.
#[derive(Debug)]
pub(crate) enum CorrespondenceMismatch {
    VertexCount(String),
    Identity(String),
}

impl CorrespondenceMismatch {
    pub(crate) fn into_text(self) -> String {
        match self {
            CorrespondenceMismatch::VertexCount(t) | CorrespondenceMismatch::Identity(t) => t,
        }
    }
}

impl Estimator {
    /// The coordinate-map identity of a mesh with these triangles under this estimator's atlas
    /// map (what the model's `coordmap_id` must equal).
    pub(crate) fn coordmap_id_of(&self, triangles: &[[u32; 3]]) -> String {
        coordmap_id(
            triangles,
            self.map.north,
            self.map.south,
            &self.map.region(),
        )
    }

    /// Why a mesh of this topology is not in this map's and model's atlas correspondence (its
    /// vertex count is not the atlas map's, or its coordinate-map identity not the model's), or
    /// `None` when it is. The text names the mesh by `origin`; callers add their advice.
    pub(crate) fn correspondence_mismatch(
        &self,
        mesh: &Mesh,
        origin: &str,
    ) -> Option<CorrespondenceMismatch> {
        let n = self.map.num_vertices();
        if mesh.vertices.len() != n {
            return Some(CorrespondenceMismatch::VertexCount(format!(
                "{origin}: the mesh has {} vertices, but the atlas map ({}) has {n}",
                mesh.vertices.len(),
                self.map_origin
            )));
        }
        let id = self.coordmap_id_of(&mesh.triangles);
        let model_id = self.coordmap.meta.coordmap_id.as_deref().unwrap_or("");
        (id != model_id).then(|| {
            CorrespondenceMismatch::Identity(format!(
                "{origin}: coordinate-map id {id} (mesh triangles + {}) does not match the model's {model_id} ({})",
                self.map_origin,
                self.coordmap.origin()
            ))
        })
    }

    /// Check a patient's mesh against the map and the model (same vertex count as the atlas, same
    /// coordinate-map identity) and index it for the inversion.
    pub fn prepare(&self, mesh: &Mesh, origin: &str) -> Result<Patient, InferError> {
        match self.correspondence_mismatch(mesh, origin) {
            Some(CorrespondenceMismatch::VertexCount(why)) => {
                return Err(InferError::InvalidInput(format!(
                    "{why}: it is not in atlas correspondence (fit the atlas to it first: incusreg fit-atlas {origin} -o fitted.obj)"
                )));
            }
            Some(CorrespondenceMismatch::Identity(why)) => {
                return Err(InferError::InvalidInput(format!(
                    "{why}; a mesh not in the atlas's vertex order needs incusreg fit-atlas {origin} -o fitted.obj first"
                )));
            }
            None => {}
        }
        let inverter = UvInverter::new(&self.map, &mesh.triangles, self.options.uv_tolerance)
            .map_err(|e| InferError::InvalidInput(format!("{origin}: {e}")))?;
        let scene = Some(
            MappedScene::new(&mesh.vertices, &mesh.triangles, &self.map)
                .map_err(|e| InferError::InvalidInput(format!("{origin}: {e}")))?
                .with_side(Side::of_atlas_mesh(&mesh.vertices, &mesh.triangles)),
        );
        Ok(Patient {
            vertices: mesh.vertices.clone(),
            triangles: mesh.triangles.clone(),
            inverter,
            scene,
            recess: None,
        })
    }
}
