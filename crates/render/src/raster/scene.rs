//! The scene posed and projected once: the mesh checks, the vertices in the camera frame and
//! projected, the per-triangle screen bounds and back-face signs (`crate::facing`), and a posed
//! mesh seen through one window.

use incusreg_pnp::{Intrinsics, Pose};
use rayon::prelude::*;

use super::dispatch::avx2_dispatch;
use super::float::{hi, lo};
use super::setup::Corner;
use super::{Roi, SceneMesh, Z_NEAR, check_camera};
use crate::RenderError;

/// Meshes posed and projected once for a camera, to render many windows (crops) of the same view
/// with [`render_posed`] / [`render_posed_into`]: the vertex transform, the input checks and the
/// per-triangle screen bounds are paid once per pose instead of once per window, and each window
/// sets up only the triangles whose bounds reach it. The result of each window is bit-identical
/// to [`render`] with the same meshes, camera and window (both cull the back faces of closed
/// meshes once this thread has seen the mesh before; a render that did not cull can differ only
/// at depth ties of the near and far side of a closed surface, see `crate::facing`).
///
/// [`render`]: crate::render
/// [`render_posed`]: crate::render_posed
/// [`render_posed_into`]: crate::render_posed_into
#[derive(Debug, Clone)]
pub struct PosedScene<'a> {
    pub(super) camera: Intrinsics,
    pub(super) meshes: Vec<Posed<'a>>,
    /// First global triangle index of each mesh, plus the total.
    pub(super) offsets: Vec<u32>,
    /// Attribute channels (0 when no mesh has attributes or they were not kept).
    pub(super) channels: usize,
}

impl<'a> PosedScene<'a> {
    /// Pose and project `meshes` for `camera` (whose `width × height` is the full image). Errors as
    /// [`render`] does on the camera and the meshes.
    ///
    /// [`render`]: crate::render
    pub fn new(meshes: &[SceneMesh<'a>], camera: &Intrinsics) -> Result<Self, RenderError> {
        check_camera(camera)?;
        let parallel = rayon::current_num_threads() > 1
            && meshes.iter().map(|m| m.vertices.len()).sum::<usize>() >= PARALLEL_MIN_VERTICES;
        PosedScene::build(meshes, camera, true, parallel, true)
    }

    /// The camera the scene was projected with.
    pub fn camera(&self) -> &Intrinsics {
        &self.camera
    }

    pub(super) fn build(
        meshes: &[SceneMesh<'a>],
        camera: &Intrinsics,
        attributes: bool,
        parallel: bool,
        bounds: bool,
    ) -> Result<Self, RenderError> {
        let channels = check_meshes(meshes)?;
        let total: u64 = meshes.iter().map(|m| m.triangles.len() as u64).sum();
        if total >= u32::MAX as u64 {
            return Err(RenderError::InvalidInput(format!(
                "the scene has {total} triangles; at most {} are supported",
                u32::MAX - 1
            )));
        }
        let mut offsets = Vec::with_capacity(meshes.len() + 1);
        let mut acc = 0u32;
        for m in meshes {
            offsets.push(acc);
            acc += m.triangles.len() as u32;
        }
        offsets.push(acc);
        let channels = if attributes { channels } else { 0 };
        Ok(PosedScene {
            camera: *camera,
            meshes: meshes
                .iter()
                .map(|m| Posed::new(m, camera, channels, parallel, bounds))
                .collect(),
            offsets,
            channels,
        })
    }
}

/// Scenes with at least this many vertices are posed in parallel by [`PosedScene::new`].
const PARALLEL_MIN_VERTICES: usize = 32 * 1024;

/// Validate every mesh; returns the common attribute channel count (0 when none has attributes).
fn check_meshes(meshes: &[SceneMesh<'_>]) -> Result<usize, RenderError> {
    let mut channels: Option<(usize, usize)> = None;
    for (mi, m) in meshes.iter().enumerate() {
        let p = &m.pose;
        if !p
            .rotation
            .matrix()
            .iter()
            .chain(p.translation.iter())
            .all(|x| x.is_finite())
        {
            return Err(RenderError::NonFinitePose { mesh: mi });
        }
        if let Some(vertex) = m
            .vertices
            .iter()
            .position(|v| !v.iter().all(|c| c.is_finite()))
        {
            return Err(RenderError::NonFiniteVertex { mesh: mi, vertex });
        }
        let nv = m.vertices.len();
        for (t, tri) in m.triangles.iter().enumerate() {
            if let Some(&v) = tri.iter().find(|&&v| v as usize >= nv) {
                return Err(RenderError::IndexOutOfRange {
                    mesh: mi,
                    triangle: t,
                    vertex: v,
                    num_vertices: nv,
                });
            }
        }
        if let Some(a) = &m.attributes {
            if a.channels == 0 || a.len() != nv * a.channels {
                return Err(RenderError::AttributeLength {
                    mesh: mi,
                    got: a.len(),
                    num_vertices: nv,
                    channels: a.channels,
                });
            }
            match channels {
                None => channels = Some((mi, a.channels)),
                Some((first, expected)) if expected != a.channels => {
                    return Err(RenderError::AttributeChannels {
                        mesh: mi,
                        got: a.channels,
                        first,
                        expected,
                    });
                }
                Some(_) => {}
            }
        }
    }
    Ok(channels.map_or(0, |(_, c)| c))
}

/// A mesh's vertices in the camera frame and projected (before the window offset).
#[derive(Debug, Clone)]
pub(super) struct Posed<'a> {
    pub(super) triangles: &'a [[u32; 3]],
    /// Camera-frame positions (mm).
    pub(super) cam: Vec<[f64; 3]>,
    /// `fx·x/z`, `fy·y/z` and `1/z`: a window's continuous pixel coordinates are the first two plus
    /// `(cx − roi.x, cy − roi.y)`, added per window in the same order of operations as
    /// `fx·x/z + (cx − roi.x)`, so every window sees bit-identical corners. Zeros (`1/z = 0`)
    /// when `cam[i][2] < Z_NEAR`.
    pub(super) proj: Vec<[f64; 3]>,
    /// Attribute values, vertex-major, when the mesh has them and they were requested.
    pub(super) attributes: Option<Vec<f64>>,
    /// Per triangle `[min u, min v, max u, max v]` of `proj` (unbounded for triangles crossing
    /// the near plane, empty for triangles entirely behind it), for culling windows; empty when
    /// not built.
    pub(super) bounds: Vec<[f64; 4]>,
    /// The focal lengths, for near-plane clip points (`u = fx·x/z + (cx − roi.x)`).
    pub(super) fx: f64,
    pub(super) fy: f64,
    /// Per triangle, the sign of its projected area that marks it as facing away from the
    /// camera, or 0 (see [`crate::facing`]); `None` when nothing of this mesh may be culled in
    /// this pose.
    pub(super) cull: Option<(crate::facing::Windings, f64)>,
}

impl<'a> Posed<'a> {
    fn new(
        m: &SceneMesh<'a>,
        k: &Intrinsics,
        channels: usize,
        parallel: bool,
        bounds: bool,
    ) -> Self {
        let (cam, proj) = if parallel {
            m.vertices
                .par_iter()
                .map(|v| project_vertex(v, &m.pose, k))
                .unzip()
        } else {
            project_vertices(m.vertices, &m.pose, k)
        };
        // Outward windings are back-facing where the projected area has the sign of
        // fx·fy·det R (see `crate::facing`); a vertex behind the near plane disables culling.
        let det = m.pose.rotation.matrix().determinant();
        let sign = (k.fx * k.fy).signum() * det.signum();
        let cull = (proj.iter().all(|s| s[2] > 0.0) && det != 0.0)
            .then(|| crate::facing::windings(m.vertices, m.triangles))
            .flatten()
            .map(|w| (w, sign));
        const EMPTY: [f64; 4] = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        // Any window's offset is at most this large (|cx − roi.x| ≤ |cx| + width).
        let offset = k.cx.abs() + k.cy.abs() + k.width as f64 + k.height as f64;
        let bounds = if bounds {
            m.triangles
                .iter()
                .enumerate()
                .map(|(t, tri)| {
                    let s = tri.map(|v| proj[v as usize]);
                    match s.iter().filter(|s| s[2] > 0.0).count() {
                        3 => {
                            let b = [
                                lo(lo(s[0][0], s[1][0]), s[2][0]),
                                lo(lo(s[0][1], s[1][1]), s[2][1]),
                                hi(hi(s[0][0], s[1][0]), s[2][0]),
                                hi(hi(s[0][1], s[1][1]), s[2][1]),
                            ];
                            // Back-facing triangles get an empty box. `setup_piece` decides on
                            // the area in window coordinates (`proj` + the window offset),
                            // whose rounding differs: both are within 20·2⁻⁵³·M·S of the exact
                            // area (M bounds the window coordinates, S the extent), so a
                            // margin of 2⁻⁴⁶·M·S (> 40·2⁻⁵³·M·S) leaves only the triangles
                            // that `setup_piece` culls too; the few near edge-on ones it
                            // decides itself.
                            let c = cull.as_ref().map_or(0.0, |(w, sign)| w[t] as f64 * sign);
                            let area = (s[1][0] - s[0][0]) * (s[2][1] - s[0][1])
                                - (s[1][1] - s[0][1]) * (s[2][0] - s[0][0]);
                            let big = b.iter().fold(0.0f64, |a, x| a.max(x.abs())) + offset;
                            let extent = (b[2] - b[0]) + (b[3] - b[1]);
                            // 2⁻⁴⁶ = 64 · 2⁻⁵².
                            let margin = big * extent * (64.0 * f64::EPSILON);
                            if area * c > margin { EMPTY } else { b }
                        }
                        0 => EMPTY,
                        _ => [
                            f64::NEG_INFINITY,
                            f64::NEG_INFINITY,
                            f64::INFINITY,
                            f64::INFINITY,
                        ],
                    }
                })
                .collect()
        } else {
            Vec::new()
        };
        Posed {
            triangles: m.triangles,
            cull,
            cam,
            proj,
            attributes: if channels > 0 {
                m.attributes.map(|a| a.to_f64())
            } else {
                None
            },
            bounds,
            fx: k.fx,
            fy: k.fy,
        }
    }
}

/// Camera-frame position and projection (before the window offset, see [`Posed::proj`]) of
/// object-frame vertex `v`.
#[inline(always)]
fn project_vertex(v: &[f64; 3], pose: &Pose, k: &Intrinsics) -> ([f64; 3], [f64; 3]) {
    let r = pose.rotation.matrix();
    let t = pose.translation;
    let c = [
        r[(0, 0)] * v[0] + r[(0, 1)] * v[1] + r[(0, 2)] * v[2] + t[0],
        r[(1, 0)] * v[0] + r[(1, 1)] * v[1] + r[(1, 2)] * v[2] + t[1],
        r[(2, 0)] * v[0] + r[(2, 1)] * v[1] + r[(2, 2)] * v[2] + t[2],
    ];
    let s = if c[2] >= Z_NEAR {
        let q = 1.0 / c[2];
        [k.fx * c[0] * q, k.fy * c[1] * q, q]
    } else {
        [0.0; 3]
    };
    (c, s)
}

type Projected = (Vec<[f64; 3]>, Vec<[f64; 3]>);

avx2_dispatch!(
    /// [`project_vertex`] of every vertex, on this thread.
    fn project_vertices(vertices: &[[f64; 3]], pose: &Pose, k: &Intrinsics) -> Projected =>
        project_vertices_body
);

#[inline(always)]
fn project_vertices_body(vertices: &[[f64; 3]], pose: &Pose, k: &Intrinsics) -> Projected {
    vertices.iter().map(|v| project_vertex(v, pose, k)).unzip()
}

/// A posed mesh seen through one window: window coordinates are `proj + (ox, oy)`.
pub(super) struct View<'a, 'b> {
    pub(super) p: &'b Posed<'a>,
    pub(super) ox: f64,
    pub(super) oy: f64,
    pub(super) roi: Roi,
    /// Global index of the mesh's first triangle.
    pub(super) base: u32,
}

impl View<'_, '_> {
    /// The projected-area sign at which global triangle `id` is culled, 0 for never.
    #[inline(always)]
    pub(super) fn cull(&self, id: u32) -> f64 {
        self.cull_local((id - self.base) as usize)
    }

    /// [`View::cull`] of the mesh's triangle `t`.
    #[inline(always)]
    pub(super) fn cull_local(&self, t: usize) -> f64 {
        match &self.p.cull {
            Some((w, sign)) => w[t] as f64 * sign,
            None => 0.0,
        }
    }

    /// Window-relative continuous pixel coordinates and `1/z` of vertex `v`.
    #[inline(always)]
    pub(super) fn screen(&self, v: u32) -> [f64; 3] {
        let s = self.p.proj[v as usize];
        [s[0] + self.ox, s[1] + self.oy, s[2]]
    }

    #[inline(always)]
    pub(super) fn corner(&self, v: u32) -> Corner {
        let s = self.screen(v);
        Corner {
            x: s[0],
            y: s[1],
            q: s[2],
            key: v as u64,
        }
    }
}
