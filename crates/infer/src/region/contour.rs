//! The projected contour of the patient's mesh at a pose: sampled contour points with their 3D
//! point on the mesh and their 2D outward normal, where SRT3D's correspondence lines start.
//!
//! SRT3D (its "sparse viewpoint model") pre-renders the object from a sphere of viewpoints and
//! stores contour points with their normals per view, then carries the closest view's points to
//! the current pose (the 3D point and normal rotated with the pose and projected). This
//! project's renderer is fast enough on the ossicles' window to render the silhouette at the
//! pose itself, once per coarse-to-fine scale; within a scale the points are carried the same
//! way ([`ContourPoint::at`]).
//!
//! A contour pixel is a covered pixel of the mesh with a 4-neighbour that is not; its 3D point is
//! the visible surface point at the pixel centre (the rendered triangle and barycentric
//! coordinates), its normal the direction away from the covered pixels around it (the negated
//! mean offset of the covered pixels in a (2r+1)² window, a smoothed mask gradient as in PWP3D,
//! Prisacariu & Reid 2012). The extents inside and outside are how far the line runs along the
//! normal before it leaves (or meets) the silhouette: SRT3D's foreground and background
//! distances, which keep lines off thin parts and the histograms off the other side.

use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::{Render, RenderOptions, Roi, SceneMesh, render_into};
use nalgebra::Vector3;

use super::edges::EdgeAdjacency;
use crate::InferError;
use crate::plane_hit::ray_plane_barycentrics;

/// One sampled contour point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContourPoint {
    /// The mesh point seen at the contour pixel (object frame, mm).
    pub object: Vector3<f64>,
    /// The contour pixel's centre (frame pixels, continuous coordinates).
    pub centre: [f64; 2],
    /// The unit outward normal of the silhouette there (image axes).
    pub normal: [f64; 2],
    /// That normal lifted into the object frame at the rendered pose (`Rᵀ (n_x, n_y, 0)`), to
    /// carry it to nearby poses.
    pub normal_object: Vector3<f64>,
    /// Pixels along −normal from the centre that stay inside the silhouette (capped).
    pub inside_px: f64,
    /// Pixels along +normal from the centre before the silhouette is met again (capped).
    pub outside_px: f64,
    /// The side of the rendered pixel the point was found on, in frame pixels (the render's
    /// downscale; 1 at the frame's resolution): the silhouette's edge lies within one such pixel
    /// beyond `centre`.
    pub pixel_px: f64,
}

impl ContourPoint {
    /// How far (px along the normal) the silhouette's edge lies beyond `centre`: between it and
    /// the next rendered pixel outwards, on average half a step, `n̄ p/2` with n̄ =
    /// max(|n_x|, |n_y|) and p = `pixel_px`.
    pub fn edge_offset(&self) -> f64 {
        0.5 * self.normal[0].abs().max(self.normal[1].abs()) * self.pixel_px
    }

    /// The point carried to `pose`: its mesh point projected, its normal rotated with the pose
    /// and projected onto the image plane; `None` behind the camera or for a normal seen edge-on.
    pub fn at(&self, k: &Intrinsics, pose: &Pose) -> Option<ContourPoint> {
        let y = pose.rotation * self.object + pose.translation;
        let u = k.project(&y)?;
        let n = pose.rotation * self.normal_object;
        let norm = n.x.hypot(n.y);
        (norm > 1e-6).then(|| ContourPoint {
            centre: [u.x, u.y],
            normal: [n.x / norm, n.y / norm],
            ..*self
        })
    }
}

/// How far the extents inside and outside are followed (px).
pub(crate) const EXTENT_CAP_PX: f64 = 96.0;
/// The window radius of the normal estimate (px).
const NORMAL_RADIUS: i64 = 3;

/// Renders the silhouette of one mesh into the window around its projection, reusing buffers
/// (one set per render resolution).
#[derive(Debug, Clone, Default)]
pub struct SilhouetteRenderer {
    renders: Vec<Resolution>,
    /// The mesh's edges with their triangles, for [`SilhouetteRenderer::contour_from_edges`]
    /// (kept while the triangles stay the same).
    pub(crate) edges: Option<EdgeAdjacency>,
}

/// The buffers of one render resolution.
#[derive(Debug, Clone)]
struct Resolution {
    /// Frame pixels per render pixel.
    downscale: u32,
    render: Option<Render>,
    /// The window's size (render pixels), grown to the largest projection seen (by a quarter,
    /// capped at the image) and never shrunk: a window that followed each pose's projection would
    /// reallocate the render's buffers whenever the object moved.
    size: (u32, u32),
    /// Covered pixels of the window (reused).
    inside: Vec<bool>,
}

/// `k` seen at 1/`f` of its resolution, the image padded to whole render pixels.
pub(crate) fn downscaled_camera(k: &Intrinsics, f: u32) -> Intrinsics {
    k.downscaled(f, k.width.div_ceil(f), k.height.div_ceil(f))
}

impl SilhouetteRenderer {
    pub fn new() -> SilhouetteRenderer {
        SilhouetteRenderer {
            renders: Vec::new(),
            edges: None,
        }
    }

    /// The mesh's silhouette at `pose` rendered at 1/`downscale` of the frame's resolution in a
    /// window around its projection (buffers reused per resolution); `None` when the mesh does
    /// not project into the image. Errors on invalid input to the renderer (a bad camera,
    /// indices out of range, a pose that is not finite).
    pub(crate) fn silhouette(
        &mut self,
        vertices: &[[f64; 3]],
        triangles: &[[u32; 3]],
        k: &Intrinsics,
        pose: &Pose,
        downscale: u32,
    ) -> Result<Option<Silhouette<'_>>, InferError> {
        let f = downscale.max(1);
        let kr = downscaled_camera(k, f);
        let Some(tight) = window(vertices, &kr, pose) else {
            return Ok(None);
        };
        let slot = match self.renders.iter().position(|r| r.downscale == f) {
            Some(i) => i,
            None => {
                self.renders.push(Resolution {
                    downscale: f,
                    render: None,
                    size: (0, 0),
                    inside: Vec::new(),
                });
                self.renders.len() - 1
            }
        };
        let res = &mut self.renders[slot];
        let grow = |need: u32, have: u32, limit: u32| {
            if need > have {
                (need + need / 4).min(limit)
            } else {
                have
            }
        };
        res.size = (
            grow(tight.width, res.size.0, kr.width),
            grow(tight.height, res.size.1, kr.height),
        );
        // The fixed-size window centred on the projection, shifted to lie inside the image.
        let place = |start: u32, len: u32, size: u32, limit: u32| {
            let centre = start as i64 + len as i64 / 2;
            (centre - size as i64 / 2).clamp(0, (limit - size) as i64) as u32
        };
        let roi = Roi::new(
            place(tight.x, tight.width, res.size.0, kr.width),
            place(tight.y, tight.height, res.size.1, kr.height),
            res.size.0,
            res.size.1,
        );
        let meshes = [SceneMesh {
            vertices,
            triangles,
            pose: *pose,
            attributes: None,
        }];
        // Coverage and the visible triangle only: the ~200 sampled points' surface points come
        // from their triangles' planes (`surface_point`) or the mesh's edges, not from a
        // barycentric buffer of the whole window (12 bytes a pixel, 14 MB for the ossicles'
        // window at f = 50,000 px).
        let opts = RenderOptions {
            barycentric: false,
            attributes: false,
        };
        let err = |e: incusreg_render::RenderError| {
            InferError::InvalidInput(format!("rendering the silhouette: {e}"))
        };
        match &mut res.render {
            Some(r) => render_into(r, &meshes, &kr, Some(roi), opts).map_err(err)?,
            None => {
                res.render =
                    Some(incusreg_render::render(&meshes, &kr, Some(roi), opts).map_err(err)?)
            }
        }
        let r = res.render.as_ref().expect("rendered above");
        let (w, h) = (roi.width as usize, roi.height as usize);
        res.inside.clear();
        res.inside.extend((0..w * h).map(|i| r.is_covered(i)));
        Ok(Some(Silhouette {
            render: r,
            inside: &res.inside,
            roi,
            camera: kr,
            scale: f as f64,
        }))
    }

    /// Up to `count` contour points of the mesh at `pose`, spread evenly over the contour
    /// (every ⌈n/count⌉-th contour pixel in scan order), from the silhouette rendered at
    /// 1/`downscale` of the frame's resolution (1: the frame's own pixels). Positions, normals
    /// and extents are in frame pixels whatever the resolution; each point's `pixel_px` says how
    /// coarse it is. Empty when the mesh does not project into the image. Errors as
    /// [`SilhouetteRenderer::silhouette`].
    pub fn contour(
        &mut self,
        vertices: &[[f64; 3]],
        triangles: &[[u32; 3]],
        k: &Intrinsics,
        pose: &Pose,
        count: usize,
        downscale: u32,
    ) -> Result<Vec<ContourPoint>, InferError> {
        let Some(sil) = self.silhouette(vertices, triangles, k, pose, downscale)? else {
            return Ok(Vec::new());
        };
        let (r, roi, kr, scale) = (sil.render, sil.roi, sil.camera, sil.scale);
        let (w, h) = (roi.width as usize, roi.height as usize);
        let mask = sil.inside;
        let inside = |x: i64, y: i64| sil.covered(x, y);
        // A contour pixel is covered with a 4-neighbour that is not. The window has a margin: a
        // covered pixel on its border is the image's edge cutting the silhouette, not a contour,
        // so the border rows and columns are not scanned.
        let mut pixels = Vec::new();
        for y in 1..h.saturating_sub(1) {
            let (up, row, down) = (
                &mask[(y - 1) * w..y * w],
                &mask[y * w..(y + 1) * w],
                &mask[(y + 1) * w..(y + 2) * w],
            );
            for x in 1..w - 1 {
                if row[x] && !(row[x - 1] && row[x + 1] && up[x] && down[x]) {
                    pixels.push((x as i64, y as i64));
                }
            }
        }
        if pixels.is_empty() || count == 0 {
            return Ok(Vec::new());
        }
        let stride = pixels.len().div_ceil(count).max(1);
        let mut out = Vec::with_capacity(count);
        for &(x, y) in pixels.iter().step_by(stride) {
            let i = y as usize * w + x as usize;
            let Some(hit) = r.hit(i) else { continue };
            let (mut mx, mut my) = (0.0f64, 0.0f64);
            for dy in -NORMAL_RADIUS..=NORMAL_RADIUS {
                for dx in -NORMAL_RADIUS..=NORMAL_RADIUS {
                    if inside(x + dx, y + dy) {
                        mx += dx as f64;
                        my += dy as f64;
                    }
                }
            }
            let norm = mx.hypot(my);
            if norm < 1e-9 {
                continue;
            }
            let normal = [-mx / norm, -my / norm];
            let (cx, cy) = (x as f64 + 0.5, y as f64 + 0.5);
            let tri = triangles[hit.face].map(|v| Vector3::from(vertices[v as usize]));
            let ray = Vector3::new(
                (cx + roi.x as f64 - kr.cx) / kr.fx,
                (cy + roi.y as f64 - kr.cy) / kr.fy,
                1.0,
            );
            let Some(object) = surface_point(&tri, pose, &ray) else {
                continue;
            };
            let centre = [(cx + roi.x as f64) * scale, (cy + roi.y as f64) * scale];
            out.push(ContourPoint {
                object,
                centre,
                normal,
                normal_object: pose.rotation.inverse() * Vector3::new(normal[0], normal[1], 0.0),
                inside_px: sil.extent(centre, normal, -1.0, true, 1.0),
                outside_px: sil.extent(centre, normal, 1.0, false, 1.0),
                pixel_px: scale,
            });
        }
        Ok(out)
    }
}

/// A rendered silhouette: coverage of a window of the frame at 1/`scale` of its resolution.
pub(crate) struct Silhouette<'a> {
    render: &'a Render,
    inside: &'a [bool],
    roi: Roi,
    /// The camera at the render's resolution.
    camera: Intrinsics,
    /// Frame pixels per render pixel.
    scale: f64,
}

impl Silhouette<'_> {
    /// Whether the render pixel (x, y) of the window is covered (outside the window: not).
    pub(crate) fn covered(&self, x: i64, y: i64) -> bool {
        let (w, h) = (self.roi.width as i64, self.roi.height as i64);
        x >= 0 && y >= 0 && x < w && y < h && self.inside[(y * w + x) as usize]
    }

    /// Whether the frame point `u` (frame pixels) falls on a covered render pixel.
    pub(crate) fn covers(&self, u: [f64; 2]) -> bool {
        self.covered(
            (u[0] / self.scale - self.roi.x as f64).floor() as i64,
            (u[1] / self.scale - self.roi.y as f64).floor() as i64,
        )
    }

    /// Frame pixels per render pixel.
    pub(crate) fn scale(&self) -> f64 {
        self.scale
    }

    /// How far (frame px, capped at [`EXTENT_CAP_PX`]) from the frame point `from` along
    /// `sign · normal` the coverage stays `want_inside`, starting `start` render pixels out and
    /// stepping one render pixel at a time: SRT3D's foreground / background distance.
    pub(crate) fn extent(
        &self,
        from: [f64; 2],
        normal: [f64; 2],
        sign: f64,
        want_inside: bool,
        start: f64,
    ) -> f64 {
        let cap = EXTENT_CAP_PX / self.scale;
        let mut r = start;
        while r < cap {
            let u = [
                from[0] + sign * normal[0] * r * self.scale,
                from[1] + sign * normal[1] * r * self.scale,
            ];
            if self.covers(u) != want_inside {
                break;
            }
            r += 1.0;
        }
        r * self.scale
    }
}

/// Where the camera ray `ray` (direction, camera frame) meets the plane of the triangle `tri`
/// (object frame) at `pose`, in the object frame: the visible surface point of a pixel whose
/// centre the ray passes through (the barycentric interpolation the renderer would do). `None`
/// for a ray parallel to the plane.
fn surface_point(tri: &[Vector3<f64>; 3], pose: &Pose, ray: &Vector3<f64>) -> Option<Vector3<f64>> {
    let b = ray_plane_barycentrics(&tri.map(|x| pose.rotation * x + pose.translation), ray)?;
    let point = tri[0] * b[0] + tri[1] * b[1] + tri[2] * b[2];
    point.iter().all(|x| x.is_finite()).then_some(point)
}

/// The window of the image the mesh projects into at `pose`, with a margin of 2 px; `None` when
/// it projects outside the image or lies behind the camera.
fn window(vertices: &[[f64; 3]], k: &Intrinsics, pose: &Pose) -> Option<Roi> {
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for v in vertices {
        let p = pose.rotation * Vector3::from(*v) + pose.translation;
        let q = k.project(&p)?;
        x0 = x0.min(q.x);
        y0 = y0.min(q.y);
        x1 = x1.max(q.x);
        y1 = y1.max(q.y);
    }
    let (w, h) = (k.width as f64, k.height as f64);
    let (x0, y0) = ((x0 - 2.0).floor().max(0.0), (y0 - 2.0).floor().max(0.0));
    let (x1, y1) = ((x1 + 3.0).ceil().min(w), (y1 + 3.0).ceil().min(h));
    (x1 > x0 && y1 > y0 && x0.is_finite())
        .then(|| Roi::new(x0 as u32, y0 as u32, (x1 - x0) as u32, (y1 - y0) as u32))
}
