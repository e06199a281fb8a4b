//! Fast marching on triangulated surfaces (Kimmel & Sethian 1998, "Computing geodesic paths on
//! manifolds", PNAS 95:8431): the viscosity solution of |∇U| = 1 with U = 0 (or a given value) at
//! the sources, accepted in increasing order from a binary heap.
//!
//! Triangle update. A vertex C is updated from a triangle (A, B, C) whose A and B are accepted by
//! laying the triangle flat (A at the origin, B on +x, C above) and finding where the front that
//! passed A at time T_A and B at time T_B reaches C. Two front models are offered
//! ([`FrontModel`]): the plane wave of Kimmel & Sethian §3 (T linear over the triangle, their
//! quadratic for t = T_C − T_A), and a circular front from a virtual point source S with
//! |SA| = T_A, |SB| = T_B on the far side of AB (Novotni & Klein 2002), which is exact for a
//! point source on a developable strip and is the default. Either update is accepted only when
//! the characteristic through C crosses the edge AB inside the segment ("the update comes from
//! within the triangle", KS eq. 4); otherwise C gets the Dijkstra-like edge values
//! T_A + |AC|, T_B + |BC|.
//!
//! Obtuse triangles (KS §4). At an obtuse corner C the characteristic may come from outside the
//! triangle and the update is not causal (T_C can be smaller than a neighbour that is not yet
//! accepted). KS split the obtuse angle by unfolding the neighbouring triangles across AB into
//! the plane of (A, B, C) until a vertex D falls inside the section of directions that make both
//! virtual triangles (A, D, C) and (D, B, C) acute at C; C is then updated from those two
//! triangles. The unfolding depends only on the mesh, so it is computed once per mesh, and every
//! vertex D remembers the corners that use it, so that accepting D updates them.
//!
//! Unreachable vertices (other components) keep no value: [`Distances::get`] gives `None`.
//! Degenerate triangles (zero-length edges or zero area) are skipped by the triangle update and
//! only contribute edge values, so they never produce NaN.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use incusreg_mesh::{MAX_COORDINATE_MM, Mesh};

use crate::GeodesicError;
use crate::topology::{VertexCorners, dist, dot};

/// How the front is modelled inside a triangle (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FrontModel {
    /// A point source unfolded into the triangle's plane (Novotni & Klein 2002).
    #[default]
    VirtualSource,
    /// The plane wave of Kimmel & Sethian 1998 §3.
    PlaneWave,
}

/// A source of the distance field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Source {
    /// A mesh vertex.
    Vertex(u32),
    /// A point inside (or on) a triangle, by barycentric coordinates w.r.t. its three corners.
    Point { triangle: u32, bary: [f64; 3] },
}

/// Geodesic distances from the sources, per vertex; `None` where no path reaches a vertex.
#[derive(Debug, Clone, PartialEq)]
pub struct Distances {
    values: Vec<f64>,
}

impl Distances {
    /// The distance at vertex `v`, `None` where the vertex is unreachable.
    #[inline]
    pub fn get(&self, v: usize) -> Option<f64> {
        let d = self.values[v];
        d.is_finite().then_some(d)
    }

    pub fn is_reachable(&self, v: usize) -> bool {
        self.values[v].is_finite()
    }

    pub fn len(&self) -> usize {
        self.values.len()
    }

    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// All values, `f64::INFINITY` where unreachable (the numpy convention of the Python API).
    pub fn as_slice_inf(&self) -> &[f64] {
        &self.values
    }

    /// One `Option` per vertex.
    pub fn to_options(&self) -> Vec<Option<f64>> {
        (0..self.values.len()).map(|v| self.get(v)).collect()
    }

    /// The reachable vertex farthest from the sources (lowest index on ties); `None` if none is.
    pub fn farthest(&self) -> Option<(u32, f64)> {
        let mut best: Option<(u32, f64)> = None;
        for (v, &d) in self.values.iter().enumerate() {
            if d.is_finite() && best.is_none_or(|(_, b)| d > b) {
                best = Some((v as u32, d));
            }
        }
        best
    }
}

/// The triangle (A, B, C) laid flat for updating C: A = (0, 0), B = (ab, 0), C = (cx, cy),
/// cy ≥ 0.
#[derive(Debug, Clone, Copy, Default)]
struct Frame {
    ab: f64,
    cx: f64,
    cy: f64,
}

impl Frame {
    fn new(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> Frame {
        let e = [b[0] - a[0], b[1] - a[1]];
        let ab = (e[0] * e[0] + e[1] * e[1]).sqrt();
        if ab <= 0.0 {
            return Frame::default();
        }
        let (ux, uy) = (e[0] / ab, e[1] / ab);
        let (px, py) = (c[0] - a[0], c[1] - a[1]);
        Frame {
            ab,
            cx: px * ux + py * uy,
            cy: (ux * py - uy * px).abs(),
        }
    }

    #[inline]
    fn from_lengths(ab: f64, ca: f64, cb: f64) -> Frame {
        if !(ab > 0.0) {
            return Frame::default();
        }
        let cx = (ca * ca - cb * cb + ab * ab) / (2.0 * ab);
        let cy = (ca * ca - cx * cx).max(0.0).sqrt();
        Frame { ab, cx, cy }
    }

    /// T_C from accepted T_A, T_B, or +∞ when the triangle cannot supply a causal update.
    #[inline]
    fn update(&self, ta: f64, tb: f64, model: FrontModel) -> f64 {
        let Frame { ab, cx, cy, .. } = *self;
        // Degenerate (zero-length base or zero height): leave C to the edge updates.
        if !(ab > 0.0) || !(cy > 1e-12 * ab) {
            return f64::INFINITY;
        }
        match model {
            FrontModel::VirtualSource => {
                // S with |SA| = T_A, |SB| = T_B below AB.
                let sx = (ta * ta - tb * tb + ab * ab) / (2.0 * ab);
                let mut h2 = ta * ta - sx * sx;
                if h2 < 0.0 {
                    // |T_A − T_B| > |AB| (the front cannot be consistent with both), or a
                    // source on AB up to rounding.
                    if h2 > -1e-12 * (ab * ab + ta * ta) {
                        h2 = 0.0;
                    } else {
                        return f64::INFINITY;
                    }
                }
                let sy = -h2.sqrt();
                // Where the ray S → C crosses y = 0 must lie on AB (causality, KS eq. 4).
                let x = sx + (-sy) * (cx - sx) / (cy - sy);
                if !(x >= 0.0 && x <= ab) {
                    return f64::INFINITY;
                }
                ((cx - sx).powi(2) + (cy - sy).powi(2)).sqrt()
            }
            FrontModel::PlaneWave => {
                // T(p) = T_A + n · p with |n| = 1 and T(B) = T_B gives n_x; n_y > 0 moves towards C.
                let nx = (tb - ta) / ab;
                if !(nx.abs() < 1.0) {
                    return f64::INFINITY;
                }
                let ny = (1.0 - nx * nx).sqrt();
                // The characteristic through C runs along n; traced back it must hit AB.
                let x = cx - nx * cy / ny;
                if !(x >= 0.0 && x <= ab) {
                    return f64::INFINITY;
                }
                ta + nx * cx + ny * cy
            }
        }
    }
}

/// The KS §4 split of an obtuse corner: the unfolded vertex D and the two virtual triangles.
#[derive(Debug, Clone, Copy)]
struct Split {
    d: u32,
    cd: f64,
    /// (A, D, C) laid flat, and (D, B, C).
    left: Frame,
    right: Frame,
}

/// Unfoldings tried per obtuse corner before giving up (KS report that a few suffice).
const MAX_UNFOLD: usize = 24;

/// A fast-marching solver for one mesh: the per-corner geometry and obtuse-angle splits are
/// computed once, then [`FastMarching::distances`] runs in O(n log n) per call.
#[derive(Debug, Clone)]
pub struct FastMarching {
    triangles: Vec<[u32; 3]>,
    vertices: Vec<[f64; 3]>,
    corners: VertexCorners,
    /// Per triangle: the edge lengths opposite its corners (the flat frames are derived from
    /// them on the fly: 24 bytes per triangle instead of 120 keeps 1M-vertex meshes in cache).
    lengths: Vec<[f64; 3]>,
    /// Per corner: index into `splits`, or `u32::MAX` for non-obtuse (or unsplittable) corners.
    split_of: Vec<u32>,
    splits: Vec<Split>,
    /// Per vertex D (compressed rows): the corners whose split uses D.
    virt_offsets: Vec<u32>,
    virt_corners: Vec<u32>,
    model: FrontModel,
}

impl FastMarching {
    /// Prepare a solver. The mesh must be valid (finite coordinates, indices in range); any
    /// triangle soup is accepted (open, non-manifold, several components, degenerate triangles).
    pub fn new(mesh: &Mesh) -> Result<FastMarching, GeodesicError> {
        Self::with_model(mesh, FrontModel::default())
    }

    pub fn with_model(mesh: &Mesh, model: FrontModel) -> Result<FastMarching, GeodesicError> {
        Self::from_parts(mesh.vertices.clone(), mesh.triangles.clone(), model)
    }

    pub fn from_parts(
        vertices: Vec<[f64; 3]>,
        triangles: Vec<[u32; 3]>,
        model: FrontModel,
    ) -> Result<FastMarching, GeodesicError> {
        validate(&vertices, &triangles)?;
        let n = vertices.len();
        let corners = VertexCorners::new(n, &triangles);
        let mut lengths = Vec::with_capacity(triangles.len());
        let mut split_of = vec![u32::MAX; triangles.len() * 3];
        let mut splits = Vec::new();
        for (t, tri) in triangles.iter().enumerate() {
            let p = tri.map(|v| vertices[v as usize]);
            let len = [dist(p[1], p[2]), dist(p[2], p[0]), dist(p[0], p[1])];
            for k in 0..3 {
                let (ia, ib) = ((k + 1) % 3, (k + 2) % 3);
                // len[k] is opposite corner k: |AB|; |CA| = len[ib]; |CB| = len[ia].
                let frame = Frame::from_lengths(len[k], len[ib], len[ia]);
                // Obtuse at C: |AB|² > |CA|² + |CB|².
                if len[k] * len[k] > len[ib] * len[ib] + len[ia] * len[ia]
                    && frame.cy > 1e-12 * frame.ab
                    && let Some(s) =
                        unfold_split(&vertices, &triangles, &corners, t as u32, k, frame)
                {
                    split_of[3 * t + k] = splits.len() as u32;
                    splits.push(s);
                }
            }
            lengths.push(len);
        }
        let mut virt_offsets = vec![0u32; n + 1];
        for s in &splits {
            virt_offsets[s.d as usize + 1] += 1;
        }
        for i in 0..n {
            virt_offsets[i + 1] += virt_offsets[i];
        }
        let mut fill = virt_offsets.clone();
        let mut virt_corners = vec![0u32; splits.len()];
        for (c, &s) in split_of.iter().enumerate() {
            if s != u32::MAX {
                let d = splits[s as usize].d as usize;
                virt_corners[fill[d] as usize] = c as u32;
                fill[d] += 1;
            }
        }
        Ok(FastMarching {
            triangles,
            vertices,
            corners,
            lengths,
            split_of,
            splits,
            virt_offsets,
            virt_corners,
            model,
        })
    }

    pub fn num_vertices(&self) -> usize {
        self.vertices.len()
    }

    pub fn vertices(&self) -> &[[f64; 3]] {
        &self.vertices
    }

    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// Number of obtuse corners that were split by unfolding.
    pub fn num_split_corners(&self) -> usize {
        self.splits.len()
    }

    /// Distances from the given sources.
    pub fn distances(&self, sources: &[Source]) -> Result<Distances, GeodesicError> {
        let seeds = self.seeds(sources)?;
        Ok(self.march(&seeds))
    }

    /// Distances from vertices with given initial values (a front that starts at different
    /// times); the values must be finite and non-negative.
    pub fn distances_from_values(&self, seeds: &[(u32, f64)]) -> Result<Distances, GeodesicError> {
        if seeds.is_empty() {
            return Err(GeodesicError::NoSources);
        }
        for &(v, d) in seeds {
            self.check_vertex(v)?;
            if !(d.is_finite() && d >= 0.0) {
                return Err(GeodesicError::Region(format!(
                    "initial distance {d} at vertex {v} is not finite and non-negative"
                )));
            }
        }
        Ok(self.march(seeds))
    }

    fn check_vertex(&self, v: u32) -> Result<(), GeodesicError> {
        if (v as usize) < self.vertices.len() {
            Ok(())
        } else {
            Err(GeodesicError::IndexOutOfRange {
                what: "source vertex",
                index: v as i64,
                count: self.vertices.len(),
                unit: "vertices",
            })
        }
    }

    fn seeds(&self, sources: &[Source]) -> Result<Vec<(u32, f64)>, GeodesicError> {
        if sources.is_empty() {
            return Err(GeodesicError::NoSources);
        }
        let mut seeds = Vec::with_capacity(sources.len());
        for s in sources {
            match *s {
                Source::Vertex(v) => {
                    self.check_vertex(v)?;
                    seeds.push((v, 0.0));
                }
                Source::Point { triangle, bary } => {
                    if triangle as usize >= self.triangles.len() {
                        return Err(GeodesicError::IndexOutOfRange {
                            what: "source triangle",
                            index: triangle as i64,
                            count: self.triangles.len(),
                            unit: "triangles",
                        });
                    }
                    let w = normalised_barycentric(bary)
                        .ok_or(GeodesicError::BadBarycentric { triangle, bary })?;
                    let tri = self.triangles[triangle as usize];
                    let p = tri.map(|v| self.vertices[v as usize]);
                    let mut x = [0.0; 3];
                    for (k, pk) in p.iter().enumerate() {
                        for i in 0..3 {
                            x[i] += w[k] * pk[i];
                        }
                    }
                    // Inside its triangle the geodesic from the point to a corner is the straight
                    // segment, so the corners start with their exact distances.
                    for (k, &v) in tri.iter().enumerate() {
                        seeds.push((v, dist(x, p[k])));
                    }
                }
            }
        }
        Ok(seeds)
    }

    fn march(&self, seeds: &[(u32, f64)]) -> Distances {
        let n = self.vertices.len();
        let mut values = vec![f64::INFINITY; n];
        let mut accepted = vec![false; n];
        // Distances are non-negative, so their IEEE bit patterns order like the values.
        let mut heap: BinaryHeap<Reverse<(u64, u32)>> = BinaryHeap::with_capacity(n / 8 + 16);
        for &(v, d) in seeds {
            if d < values[v as usize] {
                values[v as usize] = d;
                heap.push(Reverse((d.to_bits(), v)));
            }
        }
        while let Some(Reverse((bits, x))) = heap.pop() {
            let xi = x as usize;
            if accepted[xi] || bits != values[xi].to_bits() {
                continue;
            }
            accepted[xi] = true;
            for &corner in self.corners.of(x) {
                let t = (corner / 3) as usize;
                let k = (corner % 3) as usize;
                let tri = self.triangles[t];
                for j in [(k + 1) % 3, (k + 2) % 3] {
                    let c = tri[j] as usize;
                    if accepted[c] {
                        continue;
                    }
                    let cand = self.corner_update(3 * t + j, &values, &accepted);
                    if cand < values[c] {
                        values[c] = cand;
                        heap.push(Reverse((cand.to_bits(), c as u32)));
                    }
                }
            }
            let (a, b) = (
                self.virt_offsets[xi] as usize,
                self.virt_offsets[xi + 1] as usize,
            );
            for &corner in &self.virt_corners[a..b] {
                let c = self.triangles[corner as usize / 3][corner as usize % 3] as usize;
                if accepted[c] {
                    continue;
                }
                let cand = self.corner_update(corner as usize, &values, &accepted);
                if cand < values[c] {
                    values[c] = cand;
                    heap.push(Reverse((cand.to_bits(), c as u32)));
                }
            }
        }
        Distances { values }
    }

    /// The best value the triangle of `corner` offers its vertex C from accepted vertices only.
    #[inline]
    fn corner_update(&self, corner: usize, values: &[f64], accepted: &[bool]) -> f64 {
        let t = corner / 3;
        let k = corner % 3;
        let tri = self.triangles[t];
        let (a, b) = (tri[(k + 1) % 3] as usize, tri[(k + 2) % 3] as usize);
        let ta = if accepted[a] {
            values[a]
        } else {
            f64::INFINITY
        };
        let tb = if accepted[b] {
            values[b]
        } else {
            f64::INFINITY
        };
        let len = self.lengths[t];
        let (ab, ca, cb) = (len[k], len[(k + 2) % 3], len[(k + 1) % 3]);
        let mut best = (ta + ca).min(tb + cb);
        let s = self.split_of[corner];
        if s == u32::MAX {
            if ta.is_finite() && tb.is_finite() {
                best = best.min(Frame::from_lengths(ab, ca, cb).update(ta, tb, self.model));
            }
        } else {
            let split = &self.splits[s as usize];
            let d = split.d as usize;
            if accepted[d] {
                let td = values[d];
                best = best.min(td + split.cd);
                if ta.is_finite() {
                    best = best.min(split.left.update(ta, td, self.model));
                }
                if tb.is_finite() {
                    best = best.min(split.right.update(td, tb, self.model));
                }
            }
        }
        best
    }
}

/// Barycentric weights scaled to sum to 1, or `None` unless they are finite, non-negative up to
/// rounding and have a positive sum.
fn normalised_barycentric(bary: [f64; 3]) -> Option<[f64; 3]> {
    if !bary.iter().all(|b| b.is_finite()) {
        return None;
    }
    // Scaling by the largest magnitude first keeps the sum finite for any finite weights
    // (1e308 three times would overflow it to ∞ and collapse the point onto a corner), and
    // keeps weights as small as subnormals from underflowing.
    let scale = bary.iter().fold(0.0f64, |m, b| m.max(b.abs()));
    if !(scale > 0.0) {
        return None;
    }
    let scaled = bary.map(|b| b / scale);
    let sum: f64 = scaled.iter().sum();
    if !(sum > 0.0) {
        return None;
    }
    let w = scaled.map(|b| b / sum);
    // The rounding tolerance is on the normalised weights, so that it means the same for
    // weights given at any scale (an absolute −1e-9 would admit points far outside a triangle
    // whose weights are 1e-12).
    w.iter().all(|&b| b >= -1e-9).then_some(w)
}

/// Finite coordinates within ±[`MAX_COORDINATE_MM`], indices in range, at least one vertex and
/// one triangle.
pub(crate) fn validate(vertices: &[[f64; 3]], triangles: &[[u32; 3]]) -> Result<(), GeodesicError> {
    if vertices.is_empty() || triangles.is_empty() {
        return Err(GeodesicError::EmptyMesh);
    }
    if let Some(index) = vertices
        .iter()
        .position(|v| !v.iter().all(|c| c.is_finite()))
    {
        return Err(GeodesicError::NonFiniteVertex { index });
    }
    // The bound the mesh readers hold every mesh to: beyond it squared edge lengths and the
    // unfolding's products of coordinates overflow to ∞, and the march would then report
    // vertices of a connected mesh as unreachable instead of failing.
    for (index, v) in vertices.iter().enumerate() {
        if let Some(&coordinate) = v.iter().find(|c| c.abs() > MAX_COORDINATE_MM) {
            return Err(GeodesicError::VertexOutOfRange { index, coordinate });
        }
    }
    for (t, tri) in triangles.iter().enumerate() {
        if let Some(&v) = tri.iter().find(|&&v| v as usize >= vertices.len()) {
            return Err(GeodesicError::TriangleIndexOutOfRange {
                triangle: t,
                vertex: v,
                num_vertices: vertices.len(),
            });
        }
    }
    Ok(())
}

/// KS §4: unfold the triangles across the edge opposite the obtuse corner k of triangle t into
/// the corner's plane until a vertex lands in the section of directions from C that keeps both
/// virtual triangles acute at C.
fn unfold_split(
    vertices: &[[f64; 3]],
    triangles: &[[u32; 3]],
    corners: &VertexCorners,
    t: u32,
    k: usize,
    frame: Frame,
) -> Option<Split> {
    let tri = triangles[t as usize];
    let (va, vb, vc) = (tri[(k + 1) % 3], tri[(k + 2) % 3], tri[k]);
    let a2 = [0.0, 0.0];
    let b2 = [frame.ab, 0.0];
    let c2 = [frame.cx, frame.cy];
    let ea = [a2[0] - c2[0], a2[1] - c2[1]];
    let eb = [b2[0] - c2[0], b2[1] - c2[1]];
    // A is on the clockwise side: the section runs counter-clockwise from `lo` (CB turned
    // clockwise by 90°) to `hi` (CA turned counter-clockwise by 90°); both lie between CA and CB
    // because the angle at C is obtuse.
    let cross2 = |u: [f64; 2], v: [f64; 2]| u[0] * v[1] - u[1] * v[0];
    let orient = cross2(ea, eb).signum();
    let lo = [eb[1] * orient, -eb[0] * orient];
    let hi = [-ea[1] * orient, ea[0] * orient];
    // The current edge (P, Q), P on A's side of the section, with its 2-D positions, and the
    // triangle on this side of it with the 2-D position of its third vertex.
    let (mut p, mut q) = (va, vb);
    let (mut p2, mut q2) = (a2, b2);
    let mut cur = t;
    let mut far2 = c2;
    for _ in 0..MAX_UNFOLD {
        let next = corners.other_triangle(triangles, p, q, cur)?;
        let ntri = triangles[next as usize];
        let e = *ntri.iter().find(|&&v| v != p && v != q)?;
        if e == vc {
            return None;
        }
        let pe = dist(vertices[p as usize], vertices[e as usize]);
        let qe = dist(vertices[q as usize], vertices[e as usize]);
        let e2 = place_opposite(p2, q2, far2, pe, qe)?;
        let de = [e2[0] - c2[0], e2[1] - c2[1]];
        let before_lo = cross2(lo, de) * orient < 0.0;
        let after_hi = cross2(de, hi) * orient < 0.0;
        if !before_lo && !after_hi {
            let ad = Frame::new(a2, e2, c2);
            let db = Frame::new(e2, b2, c2);
            let cd = (de[0] * de[0] + de[1] * de[1]).sqrt();
            return Some(Split {
                d: e,
                cd,
                left: ad,
                right: db,
            });
        }
        far2 = if before_lo { p2 } else { q2 };
        if before_lo {
            p = e;
            p2 = e2;
        } else {
            q = e;
            q2 = e2;
        }
        cur = next;
    }
    None
}

/// The point at distances `pe`, `qe` from `p`, `q` on the side of line pq away from `away`.
fn place_opposite(p: [f64; 2], q: [f64; 2], away: [f64; 2], pe: f64, qe: f64) -> Option<[f64; 2]> {
    let e = [q[0] - p[0], q[1] - p[1]];
    let l = (e[0] * e[0] + e[1] * e[1]).sqrt();
    if !(l > 0.0) {
        return None;
    }
    let u = [e[0] / l, e[1] / l];
    let nrm = [-u[1], u[0]];
    let x = (pe * pe - qe * qe + l * l) / (2.0 * l);
    let y = (pe * pe - x * x).max(0.0).sqrt();
    let side = (away[0] - p[0]) * nrm[0] + (away[1] - p[1]) * nrm[1];
    let y = if side > 0.0 { -y } else { y };
    Some([p[0] + x * u[0] + y * nrm[0], p[1] + x * u[1] + y * nrm[1]])
}

/// Exact distance on the unit sphere (used by the tests and the benchmarks).
pub fn great_circle(a: [f64; 3], b: [f64; 3]) -> f64 {
    let c = crate::topology::cross(a, b);
    let s = dot(c, c).sqrt();
    s.atan2(dot(a, b))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetrahedron(scale: f64) -> Mesh {
        Mesh {
            vertices: vec![
                [0.0, 0.0, 0.0],
                [scale, 0.0, 0.0],
                [0.0, scale, 0.0],
                [0.0, 0.0, scale],
            ],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
            normals: None,
            colors: None,
        }
    }

    fn assert_close(got: &[f64], want: &[f64]) {
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-9, "{got:?} != {want:?}");
        }
    }

    #[test]
    fn huge_barycentric_weights_give_the_point_they_describe() {
        let fm = FastMarching::new(&tetrahedron(1.0)).unwrap();
        let from = |bary| {
            fm.distances(&[Source::Point { triangle: 0, bary }])
                .unwrap()
                .as_slice_inf()
                .to_vec()
        };
        // Face 0 is (0, 2, 1): equal weights are its centroid (1/3, 1/3, 0).
        let centroid = from([1.0, 1.0, 1.0]);
        let (r, s) = (2f64.sqrt() / 3.0, 5f64.sqrt() / 3.0);
        assert_close(&centroid[..3], &[r, s, s]);
        assert!(centroid[3].is_finite() && centroid[3] > 1.0);
        assert_close(&from([1e308; 3]), &centroid);
        assert_close(&from([1e-310; 3]), &centroid);
        // The midpoint of the edge from vertex 0 to vertex 2, (0, 0.5, 0).
        let mid = from([1e308, 1e308, 0.0]);
        assert_close(&mid, &from([0.5, 0.5, 0.0]));
        assert_close(&mid[..3], &[0.5, 1.25f64.sqrt(), 0.5]);
    }

    #[test]
    fn barycentric_weights_without_a_positive_finite_sum_are_refused() {
        let fm = FastMarching::new(&tetrahedron(1.0)).unwrap();
        for bary in [
            [0.0; 3],
            [f64::INFINITY, 1.0, 1.0],
            [f64::MAX, f64::MAX, -f64::MAX],
            [1.0, 1.0, -3.0],
            // Negative beyond rounding once normalised, however small the weights are.
            [1e-12, 0.0, -5e-13],
        ] {
            let e = fm
                .distances(&[Source::Point { triangle: 0, bary }])
                .unwrap_err();
            assert_eq!(e, GeodesicError::BadBarycentric { triangle: 0, bary });
            assert!(e.to_string().contains("barycentric"), "{e}");
        }
        // Rounding noise below zero is still a point on the edge.
        assert!(
            fm.distances(&[Source::Point {
                triangle: 0,
                bary: [0.5, 0.5 + 1e-12, -1e-12]
            }])
            .is_ok()
        );
    }

    #[test]
    fn coordinates_too_large_for_the_distances_are_refused() {
        // 1e300 mm edges: squared lengths overflow, and the march used to answer [0, ∞, ∞, ∞].
        let e = FastMarching::new(&tetrahedron(1e300)).unwrap_err();
        assert_eq!(
            e,
            GeodesicError::VertexOutOfRange {
                index: 1,
                coordinate: 1e300
            }
        );
        assert_eq!(
            e.to_string(),
            "vertex 1 has a coordinate of 1.000e300 mm, beyond the ±10000 mm (10 m) a mesh in \
             millimetres can hold"
        );
        let mut m = tetrahedron(1.0);
        m.vertices[2][2] = -(MAX_COORDINATE_MM * 1.5);
        assert!(matches!(
            FastMarching::from_parts(m.vertices, m.triangles, FrontModel::PlaneWave),
            Err(GeodesicError::VertexOutOfRange { index: 2, .. })
        ));
        // The bound itself is accepted, with finite distances everywhere.
        let fm = FastMarching::new(&tetrahedron(MAX_COORDINATE_MM)).unwrap();
        let d = fm.distances(&[Source::Vertex(0)]).unwrap();
        assert_close(d.as_slice_inf(), &[0.0, 1e4, 1e4, d.as_slice_inf()[3]]);
        assert!(d.is_reachable(3));
    }
}
