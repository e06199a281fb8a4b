//! CT-like segmentations of a mesh, for the tests and the measurements: what a user's own
//! segmentation of the same ossicles would look like.
//!
//! The mesh is voxelised at a CT spacing with partial volume (each voxel the fraction of its
//! sub-samples inside, by ray parity along z), blurred by the scanner's point-spread function,
//! given noise, thresholded at half — a label map, as a segmentation tool makes — with a few stray
//! voxels, and re-meshed by marching tetrahedra over the labels ([`incusreg_mesh::marching`]):
//! a fresh topology with the label map's staircase. [`random_ct_frame`] then puts it anywhere a
//! CT might, mirrored for the other ear.

use incusreg_mesh::{Mesh, marching};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::geometry::Similarity;

/// How the segmentation is simulated.
#[derive(Debug, Clone, Copy)]
pub struct ScanOptions {
    /// Voxel spacing (mm).
    pub spacing_mm: f64,
    /// Sub-samples per voxel and axis for the partial volume.
    pub supersample: usize,
    /// Gaussian point-spread function, σ in voxels.
    pub blur_voxels: f64,
    /// Standard deviation of the noise added to the [0, 1] partial-volume image.
    pub noise: f64,
    /// Isolated voxels labelled bone away from the ossicles (stray components).
    pub stray_voxels: usize,
    pub seed: u64,
}

impl ScanOptions {
    pub fn at(spacing_mm: f64, seed: u64) -> ScanOptions {
        ScanOptions {
            spacing_mm,
            supersample: 3,
            blur_voxels: 0.5,
            noise: 0.1,
            stray_voxels: 4,
            seed,
        }
    }
}

/// A standard normal sample (Box–Muller).
fn normal(rng: &mut Pcg64) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A closed mesh's CT-like segmentation, in the mesh's frame.
pub fn simulate_segmentation(mesh: &Mesh, o: &ScanOptions) -> Mesh {
    let h = o.spacing_mm;
    let s = o.supersample.max(1);
    let (bmin, bmax) = mesh.bounding_box().expect("a mesh with vertices");
    // Room for the blur and a border of background; the odd offset keeps grid rays off the
    // mesh's vertices and edges.
    let pad = 4.0 * h;
    let lo: [f64; 3] =
        std::array::from_fn(|d| bmin[d] - pad + h * [0.123_457, 0.234_568, 0.345_679][d]);
    let n: [usize; 3] = std::array::from_fn(|d| ((bmax[d] + pad - lo[d]) / h).ceil() as usize + 1);
    let idx = |i: usize, j: usize, k: usize| (k * n[1] + j) * n[0] + i;
    // Sub-sample coordinate along an axis: voxel i, sub-sample a.
    let sub =
        |d: usize, i: usize, a: usize| lo[d] + h * (i as f64 + (a as f64 + 0.5) / s as f64 - 0.5);
    let (cx, cy) = (n[0] * s, n[1] * s);
    let mut crossings: Vec<Vec<f64>> = vec![Vec::new(); cx * cy];
    for t in 0..mesh.num_triangles() {
        let [a, b, c] = mesh.triangle_corners(t);
        let xmin = a[0].min(b[0]).min(c[0]);
        let xmax = a[0].max(b[0]).max(c[0]);
        let ymin = a[1].min(b[1]).min(c[1]);
        let ymax = a[1].max(b[1]).max(c[1]);
        // Column index range whose sub-sample coordinates fall in [min, max].
        let range = |d: usize, lo_v: f64, hi_v: f64, count: usize| {
            let step = h / s as f64;
            let first = lo[d] - 0.5 * h + 0.5 * step;
            let i0 = ((lo_v - first) / step).ceil().max(0.0) as usize;
            let i1 = (((hi_v - first) / step).floor().max(-1.0) + 1.0) as usize;
            i0..i1.min(count)
        };
        let det = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]);
        if det.abs() < 1e-18 {
            continue; // parallel to the rays
        }
        for ci in range(0, xmin, xmax, cx) {
            let x = sub(0, ci / s, ci % s);
            for cj in range(1, ymin, ymax, cy) {
                let y = sub(1, cj / s, cj % s);
                let w1 = ((x - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (y - a[1])) / det;
                let w2 = ((b[0] - a[0]) * (y - a[1]) - (x - a[0]) * (b[1] - a[1])) / det;
                let w0 = 1.0 - w1 - w2;
                if w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0 {
                    crossings[cj * cx + ci].push(w0 * a[2] + w1 * b[2] + w2 * c[2]);
                }
            }
        }
    }
    let mut occupancy = vec![0.0f64; n[0] * n[1] * n[2]];
    let per_voxel = 1.0 / (s * s * s) as f64;
    for cj in 0..cy {
        for ci in 0..cx {
            let z = &mut crossings[cj * cx + ci];
            if z.is_empty() {
                continue;
            }
            z.sort_by(f64::total_cmp);
            // A ray through a shared edge meets both triangles at one height: count it once.
            z.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
            let mut next = 0;
            for k in 0..n[2] {
                for c in 0..s {
                    let zz = sub(2, k, c);
                    while next < z.len() && z[next] < zz {
                        next += 1;
                    }
                    if next % 2 == 1 {
                        occupancy[idx(ci / s, cj / s, k)] += per_voxel;
                    }
                }
            }
        }
    }
    let mut image = blur(&occupancy, n, o.blur_voxels);
    let mut rng = Pcg64::seed_from_u64(o.seed);
    for v in &mut image {
        *v += o.noise * normal(&mut rng);
    }
    let mut label: Vec<bool> = image.iter().map(|&v| v > 0.5).collect();
    // Stray voxels: isolated ones well away from the bone and the border.
    let mut placed = 0;
    let mut tries = 0;
    while placed < o.stray_voxels && tries < 100_000 {
        tries += 1;
        let (i, j, k) = (
            rng.random_range(2..n[0] - 2),
            rng.random_range(2..n[1] - 2),
            rng.random_range(2..n[2] - 2),
        );
        let far = (-1i64..=1).all(|dk| {
            (-1i64..=1).all(|dj| {
                (-1i64..=1).all(|di| {
                    let q = idx(
                        (i as i64 + di) as usize,
                        (j as i64 + dj) as usize,
                        (k as i64 + dk) as usize,
                    );
                    occupancy[q] == 0.0 && !label[q]
                })
            })
        });
        if far {
            label[idx(i, j, k)] = true;
            placed += 1;
        }
    }
    let hi: [f64; 3] = std::array::from_fn(|d| lo[d] + (n[d] - 1) as f64 * h);
    marching::polygonize(
        |p| {
            let g: [i64; 3] = std::array::from_fn(|d| ((p[d] - lo[d]) / h).round() as i64);
            let inside = (0..3).all(|d| g[d] >= 0 && (g[d] as usize) < n[d])
                && label[idx(g[0] as usize, g[1] as usize, g[2] as usize)];
            if inside { -0.5 } else { 0.5 }
        },
        lo,
        hi,
        h,
    )
}

/// Separable Gaussian blur of a volume, σ in voxels (none for σ ≤ 0).
fn blur(v: &[f64], n: [usize; 3], sigma: f64) -> Vec<f64> {
    if sigma <= 0.0 {
        return v.to_vec();
    }
    let r = (3.0 * sigma).ceil() as i64;
    let w: Vec<f64> = (-r..=r)
        .map(|x| (-(x * x) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let total: f64 = w.iter().sum();
    let w: Vec<f64> = w.iter().map(|x| x / total).collect();
    let mut cur = v.to_vec();
    let stride = [1, n[0], n[0] * n[1]];
    for axis in 0..3 {
        let mut out = vec![0.0; cur.len()];
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let pos = [i, j, k];
                    let at = (k * n[1] + j) * n[0] + i;
                    let mut acc = 0.0;
                    for (o, wt) in (-r..=r).zip(&w) {
                        let q = pos[axis] as i64 + o;
                        if q >= 0 && (q as usize) < n[axis] {
                            let shifted = at as i64 + o * stride[axis] as i64;
                            acc += wt * cur[shifted as usize];
                        }
                    }
                    out[at] = acc;
                }
            }
        }
        cur = out;
    }
    cur
}

/// A CT frame: a uniformly random rotation (Shoemake 1992) and a translation of up to 80 mm
/// along each axis, mirrored (x ↦ −x first) when asked.
pub fn random_ct_frame(seed: u64, mirror: bool) -> Similarity {
    let mut rng = Pcg64::seed_from_u64(seed);
    let q = nalgebra::Quaternion::new(
        normal(&mut rng),
        normal(&mut rng),
        normal(&mut rng),
        normal(&mut rng),
    );
    let r = *UnitQuaternion::from_quaternion(q)
        .to_rotation_matrix()
        .matrix();
    let m = if mirror {
        Matrix3::from_diagonal(&Vector3::new(-1.0, 1.0, 1.0))
    } else {
        Matrix3::identity()
    };
    Similarity {
        scale: 1.0,
        rotation: r * m,
        translation: Vector3::from_fn(|_, _| rng.random_range(-80.0..80.0)),
    }
}

/// `mesh` with every vertex moved by `s` (triangles unchanged).
pub fn transform_mesh(mesh: &Mesh, s: &Similarity) -> Mesh {
    Mesh {
        vertices: s.apply_all(&mesh.vertices),
        triangles: mesh.triangles.clone(),
        normals: None,
        colors: None,
    }
}
