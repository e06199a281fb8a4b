//! Exact inversion of the per-vertex (μ, ν) map: a predicted (μ, ν) → the triangle whose
//! (μ, ν) image contains it, its barycentric coordinates there, and the 3D point with the same
//! barycentric coordinates on the patient's mesh (same topology as the atlas).
//!
//! The map is piecewise linear over the mesh, so the inverse is piecewise linear too: inside a
//! triangle, `(μ, ν) = Σ bᵢ (μᵢ, νᵢ)` ⇒ `X = Σ bᵢ Xᵢ`. Two places break a plain lookup:
//!
//! * the **seam**: ν is a longitude around the patch (ν = d_l / (d_l + d_r), Zhang et al.), so it
//!   jumps from ≈1 to ≈0 across the prime meridian. A triangle spanning the jump is unwrapped
//!   (its small ν values + 1) and stored twice, once as is and once shifted by −1, so that
//!   queries at ν ≈ 1 and at ν ≈ 0 both find it;
//! * the **poles** (μ = 0 at the north pole, 1 at the south): every ν meets there, so a fan
//!   triangle (pole, q, r) really covers the quadrilateral between the pole's line
//!   μ = μ_pole and the edge q r. It is stored as two triangles with the pole duplicated at
//!   (μ_pole, ν_q) and (μ_pole, ν_r), both mapping to the pole's 3D position.
//!
//! A uniform grid over the unit (μ, ν) square lists the triangles overlapping each cell
//! (inflated by the boundary tolerance), so a query costs one cell's few candidates. A prediction
//! outside every triangle (past the region's boundary) snaps to the nearest triangle within the
//! tolerance, and is rejected beyond it.

use crate::{AtlasMap, InferError};

/// One triangle in (μ, ν) space with the mesh vertices its corners map to.
#[derive(Debug, Clone, Copy)]
struct UvTri {
    /// Corners as (μ, ν).
    uv: [[f64; 2]; 3],
    /// Mesh vertex of each corner (a pole appears twice in a split fan triangle).
    verts: [u32; 3],
    /// The mesh triangle it came from.
    source: u32,
    /// Inverse of the 2×2 matrix [p1 − p0, p2 − p0], for barycentric coordinates.
    inv: [[f64; 2]; 2],
}

impl UvTri {
    fn new(uv: [[f64; 2]; 3], verts: [u32; 3], source: u32) -> Option<UvTri> {
        let (e1, e2) = (sub(uv[1], uv[0]), sub(uv[2], uv[0]));
        let det = e1[0] * e2[1] - e1[1] * e2[0];
        // Zero-area images (collapsed in the map) contain no point; their neighbours cover them.
        if det.abs() < 1e-14 {
            return None;
        }
        let inv = [[e2[1] / det, -e2[0] / det], [-e1[1] / det, e1[0] / det]];
        Some(UvTri {
            uv,
            verts,
            source,
            inv,
        })
    }

    /// Barycentric coordinates of q (b0, b1, b2), summing to one.
    #[inline]
    fn barycentric(&self, q: [f64; 2]) -> [f64; 3] {
        let d = sub(q, self.uv[0]);
        let b1 = self.inv[0][0] * d[0] + self.inv[0][1] * d[1];
        let b2 = self.inv[1][0] * d[0] + self.inv[1][1] * d[1];
        [1.0 - b1 - b2, b1, b2]
    }

    /// The closest point of the triangle's boundary to q: (distance, barycentric coordinates).
    fn closest_on_edges(&self, q: [f64; 2]) -> (f64, [f64; 3]) {
        let mut best = (f64::INFINITY, [0.0; 3]);
        for (i, j) in [(0, 1), (1, 2), (2, 0)] {
            let (a, b) = (self.uv[i], self.uv[j]);
            let ab = sub(b, a);
            let len2 = ab[0] * ab[0] + ab[1] * ab[1];
            let t = if len2 > 0.0 {
                ((q[0] - a[0]) * ab[0] + (q[1] - a[1]) * ab[1]) / len2
            } else {
                0.0
            }
            .clamp(0.0, 1.0);
            let p = [a[0] + t * ab[0], a[1] + t * ab[1]];
            let d = ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt();
            if d < best.0 {
                let mut bary = [0.0; 3];
                bary[i] = 1.0 - t;
                bary[j] = t;
                best = (d, bary);
            }
        }
        best
    }

    fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for p in &self.uv {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        (lo, hi)
    }
}

#[inline]
fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

/// Where a (μ, ν) prediction lands on the mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// The mesh triangle.
    pub triangle: u32,
    /// The mesh vertices the barycentric coordinates weight (a pole may repeat).
    pub vertices: [u32; 3],
    pub barycentric: [f64; 3],
    /// 0 inside a triangle; else the (μ, ν) distance snapped over to the nearest one.
    pub distance: f64,
}

impl Hit {
    /// The 3D point on a mesh with these vertex positions.
    #[inline]
    pub fn point(&self, positions: &[[f64; 3]]) -> [f64; 3] {
        let mut p = [0.0; 3];
        for (v, b) in self.vertices.iter().zip(self.barycentric) {
            let x = positions[*v as usize];
            for k in 0..3 {
                p[k] += b * x[k];
            }
        }
        p
    }
}

/// The (μ, ν) → mesh lookup index.
#[derive(Debug, Clone)]
pub struct UvInverter {
    tris: Vec<UvTri>,
    cells: usize,
    cell_start: Vec<u32>,
    cell_items: Vec<u32>,
    tolerance: f64,
}

impl UvInverter {
    /// Index the mapped triangles of `triangles` (the atlas topology) under `map`.
    ///
    /// `tolerance` is how far (in μ, ν units) outside every triangle a prediction may lie and
    /// still be snapped onto the nearest one.
    pub fn new(
        map: &AtlasMap,
        triangles: &[[u32; 3]],
        tolerance: f64,
    ) -> Result<UvInverter, InferError> {
        // A negative or NaN tolerance would silently locate nothing.
        if !(tolerance.is_finite() && tolerance >= 0.0) {
            return Err(InferError::InvalidInput(format!(
                "tolerance {tolerance}: expected a finite (μ, ν) distance ≥ 0"
            )));
        }
        let n = map.num_vertices();
        let mut tris = Vec::new();
        for (t, f) in triangles.iter().enumerate() {
            if f.iter().any(|&v| v as usize >= n) {
                return Err(InferError::InvalidInput(format!(
                    "triangle {t} refers to vertex {} but the map has {n} vertices",
                    f.iter().max().expect("three corners")
                )));
            }
            let Some(uv) = f
                .iter()
                .map(|&v| map.uv(v as usize))
                .collect::<Option<Vec<_>>>()
            else {
                continue;
            };
            let poles: Vec<usize> = (0..3)
                .filter(|&k| f[k] == map.north || f[k] == map.south)
                .collect();
            let mut nu: Vec<f64> = uv.iter().map(|p| p.1).collect();
            match poles.as_slice() {
                [] => {
                    unwrap_seam(&mut nu);
                    let corners = [[uv[0].0, nu[0]], [uv[1].0, nu[1]], [uv[2].0, nu[2]]];
                    push_with_seam_copy(&mut tris, corners, *f, t as u32);
                }
                [k] => {
                    let (q, r) = ((k + 1) % 3, (k + 2) % 3);
                    let mut ring = [nu[q], nu[r]];
                    unwrap_seam(&mut ring);
                    let mu_pole = uv[*k].0;
                    let (pq, pr) = ([mu_pole, ring[0]], [mu_pole, ring[1]]);
                    let (cq, cr) = ([uv[q].0, ring[0]], [uv[r].0, ring[1]]);
                    let p = f[*k];
                    push_with_seam_copy(&mut tris, [pq, pr, cr], [p, p, f[r]], t as u32);
                    push_with_seam_copy(&mut tris, [pq, cr, cq], [p, f[r], f[q]], t as u32);
                }
                // A triangle joining both poles has no meaningful (μ, ν) image.
                _ => {}
            }
        }
        if tris.is_empty() {
            return Err(InferError::InvalidInput(
                "no triangle of the mesh is fully mapped".into(),
            ));
        }
        // About one triangle per cell on average keeps both the cell lists and the grid small.
        let cells = ((tris.len() as f64).sqrt().ceil() as usize).clamp(8, 256);
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); cells * cells];
        let to_cell = |x: f64| ((x * cells as f64).floor().max(0.0) as usize).min(cells - 1);
        for (i, tri) in tris.iter().enumerate() {
            let (lo, hi) = tri.bounds();
            let (lo, hi) = (
                [lo[0] - tolerance, lo[1] - tolerance],
                [hi[0] + tolerance, hi[1] + tolerance],
            );
            if hi[0] < 0.0 || hi[1] < 0.0 || lo[0] > 1.0 || lo[1] > 1.0 {
                continue;
            }
            for cu in to_cell(lo[0])..=to_cell(hi[0]) {
                for cv in to_cell(lo[1])..=to_cell(hi[1]) {
                    lists[cu * cells + cv].push(i as u32);
                }
            }
        }
        let mut cell_start = Vec::with_capacity(cells * cells + 1);
        let mut cell_items = Vec::new();
        for l in &lists {
            cell_start.push(cell_items.len() as u32);
            cell_items.extend_from_slice(l);
        }
        cell_start.push(cell_items.len() as u32);
        Ok(UvInverter {
            tris,
            cells,
            cell_start,
            cell_items,
            tolerance,
        })
    }

    /// The mesh location of a predicted (μ, ν), `None` when it is farther than the tolerance
    /// from every mapped triangle (or not finite). ν is a longitude: values are read modulo 1.
    pub fn locate(&self, mu: f64, nu: f64) -> Option<Hit> {
        if !(mu.is_finite() && nu.is_finite()) {
            return None;
        }
        let nu = nu.rem_euclid(1.0);
        let q = [mu, nu];
        if !(-self.tolerance..=1.0 + self.tolerance).contains(&mu) {
            return None;
        }
        let to_cell =
            |x: f64| ((x * self.cells as f64).floor().max(0.0) as usize).min(self.cells - 1);
        let cell = to_cell(mu) * self.cells + to_cell(nu);
        let items =
            &self.cell_items[self.cell_start[cell] as usize..self.cell_start[cell + 1] as usize];
        let mut inside: Option<(f64, &UvTri, [f64; 3])> = None;
        let mut nearest: Option<(f64, &UvTri, [f64; 3])> = None;
        for &i in items {
            let tri = &self.tris[i as usize];
            let b = tri.barycentric(q);
            let min_b = b[0].min(b[1]).min(b[2]);
            if min_b >= -1e-12 {
                // Where a folded map overlaps itself, prefer the triangle q is deepest inside.
                if inside.is_none_or(|(m, _, _)| min_b > m) {
                    inside = Some((min_b, tri, b));
                }
            } else if inside.is_none() {
                let (d, bary) = tri.closest_on_edges(q);
                if d <= self.tolerance && nearest.is_none_or(|(best, _, _)| d < best) {
                    nearest = Some((d, tri, bary));
                }
            }
        }
        if let Some((_, tri, b)) = inside {
            let b = b.map(|x| x.max(0.0));
            let s = b[0] + b[1] + b[2];
            return Some(Hit {
                triangle: tri.source,
                vertices: tri.verts,
                barycentric: b.map(|x| x / s),
                distance: 0.0,
            });
        }
        nearest.map(|(d, tri, b)| Hit {
            triangle: tri.source,
            vertices: tri.verts,
            barycentric: b,
            distance: d,
        })
    }

    /// How many (μ, ν) triangles the index holds (seam and pole copies included).
    pub fn num_entries(&self) -> usize {
        self.tris.len()
    }

    pub fn tolerance(&self) -> f64 {
        self.tolerance
    }
}

/// Make a set of longitudes seam-free: when they span more than half a turn, the triangle
/// crosses the ν = 0 / 1 meridian, and the small ones move up by one.
fn unwrap_seam(nu: &mut [f64]) {
    let (lo, hi) = nu
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
            (l.min(x), h.max(x))
        });
    if hi - lo > 0.5 {
        for x in nu.iter_mut() {
            if *x < 0.5 {
                *x += 1.0;
            }
        }
    }
}

/// Store a triangle; one that reaches past ν = 1 after unwrapping is also stored shifted by −1,
/// so that it covers both ends of the unit square.
fn push_with_seam_copy(out: &mut Vec<UvTri>, uv: [[f64; 2]; 3], verts: [u32; 3], source: u32) {
    if let Some(t) = UvTri::new(uv, verts, source) {
        out.push(t);
    }
    if uv.iter().any(|p| p[1] > 1.0)
        && let Some(t) = UvTri::new(uv.map(|p| [p[0], p[1] - 1.0]), verts, source)
    {
        out.push(t);
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::f64::consts::PI;

    pub(crate) fn uv_sphere(
        rings: usize,
        segments: usize,
    ) -> (Vec<[f64; 3]>, Vec<[u32; 3]>, AtlasMap) {
        let (mesh, map) = crate::synthetic::uv_sphere(rings, segments);
        (mesh.vertices, mesh.triangles, map)
    }

    fn sphere_point(mu: f64, nu: f64) -> [f64; 3] {
        let (th, ph) = (PI * mu, 2.0 * PI * nu);
        [th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()]
    }

    fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    }

    #[test]
    fn every_query_of_a_closed_map_lands_near_its_sphere_point() {
        let (v, f, map) = uv_sphere(24, 48);
        let inv = UvInverter::new(&map, &f, 0.0).unwrap();
        // The chord error of a 24 × 48 sphere bounds how far the flat mesh is from the sphere.
        let chord = 1.0 - (PI / 48.0).cos() + 1e-9;
        let mut worst: f64 = 0.0;
        for a in 0..=100 {
            for b in 0..=100 {
                let (mu, nu) = (a as f64 / 100.0, b as f64 / 100.0);
                let hit = inv
                    .locate(mu, nu)
                    .unwrap_or_else(|| panic!("({mu}, {nu}) not found"));
                let want = sphere_point(mu, nu);
                let got = hit.point(&v);
                // Interpolation on a flat triangle: within the chord sag, radially, plus the
                // in-plane error of linear interpolation of the angles (second order).
                worst = worst.max(dist(got, want));
            }
        }
        assert!(worst < 4.0 * chord, "worst error {worst} vs chord {chord}");
    }

    #[test]
    fn interior_and_seam_points_round_trip_exactly() {
        let (v, f, map) = uv_sphere(12, 20);
        let inv = UvInverter::new(&map, &f, 0.0).unwrap();
        for (t, tri) in f.iter().enumerate() {
            if tri.contains(&map.north) || tri.contains(&map.south) {
                continue;
            }
            let mut nu: Vec<f64> = tri
                .iter()
                .map(|&k| map.longitude[k as usize].unwrap())
                .collect();
            unwrap_seam(&mut nu);
            for b in [[0.2, 0.3, 0.5], [0.6, 0.2, 0.2], [0.34, 0.33, 0.33]] {
                let mu: f64 = (0..3)
                    .map(|k| b[k] * map.latitude[tri[k] as usize].unwrap())
                    .sum();
                let n: f64 = (0..3).map(|k| b[k] * nu[k]).sum();
                let hit = inv.locate(mu, n.rem_euclid(1.0)).unwrap();
                assert_eq!(hit.triangle, t as u32);
                let mut want = [0.0; 3];
                for k in 0..3 {
                    for c in 0..3 {
                        want[c] += b[k] * v[tri[k] as usize][c];
                    }
                }
                assert!(dist(hit.point(&v), want) < 1e-9);
            }
        }
    }

    #[test]
    fn outside_the_region_snaps_within_tolerance_else_rejects() {
        // Map only the northern cap μ ≤ 0.5 (rings 0..=6 of 12).
        let (v, f, mut map) = uv_sphere(12, 20);
        for i in 0..v.len() {
            if map.latitude[i].unwrap() > 0.5 + 1e-9 {
                map.latitude[i] = None;
                map.longitude[i] = None;
            }
        }
        // The south pole stays a vertex, now unmapped: only the north fan is split.
        let inv = UvInverter::new(&map, &f, 0.02).unwrap();
        assert!(inv.locate(0.3, 0.4).unwrap().distance == 0.0);
        let near = inv.locate(0.51, 0.4).expect("0.01 past the boundary snaps");
        assert!(near.distance > 0.0 && near.distance <= 0.02);
        let p = near.point(&v);
        assert!(dist(p, sphere_point(0.5, 0.4)) < 0.05);
        assert!(inv.locate(0.6, 0.4).is_none());
        assert!(inv.locate(f64::NAN, 0.4).is_none());
    }

    #[test]
    fn rejects_an_index_beyond_the_map() {
        let (_, mut f, map) = uv_sphere(6, 8);
        f.push([0, 1, 9999]);
        assert!(UvInverter::new(&map, &f, 0.0).is_err());
    }
}
