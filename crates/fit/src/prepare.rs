//! The checks and clean-up a patient's segmentation gets before it is fitted: units, closed
//! manifold surface, the ossicles kept and stray voxels dropped.

use incusreg_mesh::{Mesh, Topology, orient};
use serde::Serialize;

use crate::FitError;
use crate::moments::SolidMoments;

/// Components of at least this fraction of the largest one's volume are kept, smaller ones
/// dropped as stray voxels. Not only the largest: at CT spacings of 0.3–0.4 mm the stapes comes
/// apart from the incus (its crura are thinner than a voxel) and is 0.7–2.5 % of the chain's
/// volume in the generated test set, a stray voxel 0.03–0.1 %.
pub const KEEP_FRACTION: f64 = 0.005;

/// The patient's enclosed volume over the template's outside this range is not an ossicular
/// chain: the three shared chains are within ±10 % of their mean, and the ossicles reach adult
/// size before birth. Below: part of the chain (a single bone); above: more than the ossicles.
pub const VOLUME_RATIO_RANGE: (f64, f64) = (0.55, 1.8);

/// One connected component of the input.
#[derive(Debug, Clone, Serialize)]
pub struct ComponentInfo {
    pub triangles: usize,
    pub volume_mm3: f64,
    pub kept: bool,
}

/// The patient's surface ready to fit.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// Scaled, outward-wound, only the kept components (vertices renumbered).
    pub mesh: Mesh,
    /// Every component of the input, largest first.
    pub components: Vec<ComponentInfo>,
    pub scale_applied: f64,
    pub moments: SolidMoments,
}

/// Check and clean `mesh` (in the file's units, multiplied by `scale` to reach mm) against a
/// template enclosing `template_volume` mm³.
pub fn prepare_patient(
    mesh: &Mesh,
    scale: f64,
    template_volume: f64,
) -> Result<Prepared, FitError> {
    if !(scale.is_finite() && scale > 0.0) {
        return Err(FitError::Input(format!(
            "--scale must be a positive number, got {scale}"
        )));
    }
    if mesh.triangles.is_empty() {
        return Err(FitError::Input("the mesh has no triangles".into()));
    }
    let mut m = Mesh::new(
        mesh.vertices
            .iter()
            .map(|v| [v[0] * scale, v[1] * scale, v[2] * scale])
            .collect(),
        mesh.triangles.clone(),
    )
    .map_err(|e| FitError::Input(e.to_string()))?;
    let topo = Topology::new(&m);
    let non_manifold = topo.non_manifold_edges().len();
    if non_manifold > 0 {
        return Err(FitError::Input(format!(
            "the surface is not a manifold: {non_manifold} edges are shared by more than two \
             triangles (re-export the segmentation as a closed surface)"
        )));
    }
    let boundary = topo.boundary_edges().len();
    if boundary > 0 {
        let loops = topo.boundary_loops().len();
        return Err(FitError::Input(format!(
            "the surface is open: {boundary} boundary edges in {loops} holes (the segmentation \
             must be a closed surface; fill its holes or re-export it from the label map)"
        )));
    }
    if !orient::orient_outward(&mut m) {
        return Err(FitError::Input(
            "the surface is not orientable (re-export the segmentation as a closed surface)".into(),
        ));
    }
    let topo = Topology::new(&m);
    let mut comps: Vec<(Vec<u32>, f64)> = topo
        .components()
        .into_iter()
        .map(|c| {
            let v = orient::signed_volume(&m, c.faces.iter().map(|&f| f as usize));
            (c.faces, v.abs())
        })
        .collect();
    comps.sort_by(|a, b| b.1.total_cmp(&a.1));
    let largest = comps[0].1;
    let keep = |v: f64| v >= KEEP_FRACTION * largest;
    let components: Vec<ComponentInfo> = comps
        .iter()
        .map(|(f, v)| ComponentInfo {
            triangles: f.len(),
            volume_mm3: *v,
            kept: keep(*v),
        })
        .collect();
    let kept_faces: Vec<u32> = comps
        .iter()
        .filter(|(_, v)| keep(*v))
        .flat_map(|(f, _)| f.iter().copied())
        .collect();
    let m = submesh(&m, &kept_faces);
    let moments = SolidMoments::of(&m);
    check_size(moments.volume, template_volume, scale)?;
    Ok(Prepared {
        mesh: m,
        components,
        scale_applied: scale,
        moments,
    })
}

/// The units and extent check: one line that says what is wrong and what to do.
fn check_size(volume: f64, template_volume: f64, scale: f64) -> Result<(), FitError> {
    let ratio = volume / template_volume;
    if !(ratio.is_finite() && ratio > 0.0) {
        return Err(FitError::Input(
            "the surface encloses no volume (a flat or degenerate mesh)".into(),
        ));
    }
    // A linear unit error changes the volume by a power of 10³.
    let linear = ratio.cbrt();
    let decades = linear.log10();
    let nearest = decades.round();
    if nearest != 0.0 && (decades - nearest).abs() < 0.35 {
        let factor = 10f64.powf(-nearest);
        let unit = match nearest as i64 {
            -3 => " (it looks like metres instead of millimetres)",
            -1 => " (it looks like centimetres instead of millimetres)",
            3 => " (it looks like micrometres instead of millimetres)",
            _ => "",
        };
        return Err(FitError::Input(format!(
            "the surface encloses {} mm³ against the ossicles template's {template_volume:.1} \
             mm³{unit}: pass --scale {}",
            significant(volume),
            format_scale(factor * scale)
        )));
    }
    if ratio < VOLUME_RATIO_RANGE.0 {
        return Err(FitError::Input(format!(
            "the surface encloses {volume:.1} mm³, {:.0} % of an ossicular chain's {template_volume:.1} \
             mm³: a single bone or part of the chain? fit-atlas needs malleus, incus and stapes \
             together",
            100.0 * ratio
        )));
    }
    if ratio > VOLUME_RATIO_RANGE.1 {
        return Err(FitError::Input(format!(
            "the surface encloses {volume:.1} mm³, {ratio:.1}× an ossicular chain's \
             {template_volume:.1} mm³: segment the ossicles alone (or pass --scale if the units \
             are not millimetres)"
        )));
    }
    Ok(())
}

/// Three significant digits, in scientific notation when far from 1.
fn significant(x: f64) -> String {
    if (1e-2..1e5).contains(&x.abs()) {
        format!("{x:.3}")
    } else {
        format!("{x:.2e}")
    }
}

fn format_scale(s: f64) -> String {
    let r = s.round();
    if (s - r).abs() < 1e-9 * s.abs().max(1.0) {
        format!("{r}")
    } else {
        format!("{s}")
    }
}

/// The triangles `faces` of `m` with only the vertices they use, renumbered in order.
pub fn submesh(m: &Mesh, faces: &[u32]) -> Mesh {
    let mut faces = faces.to_vec();
    faces.sort_unstable();
    let mut used = vec![false; m.num_vertices()];
    for &f in &faces {
        for &v in &m.triangles[f as usize] {
            used[v as usize] = true;
        }
    }
    let mut index = vec![u32::MAX; m.num_vertices()];
    let mut vertices = Vec::new();
    for (v, _) in used.iter().enumerate().filter(|(_, u)| **u) {
        index[v] = vertices.len() as u32;
        vertices.push(m.vertices[v]);
    }
    let triangles = faces
        .iter()
        .map(|&f| m.triangles[f as usize].map(|v| index[v as usize]))
        .collect();
    Mesh {
        vertices,
        triangles,
        normals: None,
        colors: None,
    }
}
