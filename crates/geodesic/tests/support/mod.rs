//! Test meshes: the random convex-hull sphere and a reader for the shared OBJ files.
#![allow(dead_code)]

use incusreg_mesh::Mesh;
use rand::{Rng, SeedableRng};

/// `n` uniformly random points on the unit sphere (seeded) and their convex hull, built by the
/// plain incremental algorithm: each new point removes the faces it sees and fans the horizon.
/// Random points give a Delaunay-like triangulation of the sphere with about half of its
/// triangles obtuse.
pub fn random_hull_sphere(n: usize, seed: u64) -> Mesh {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut pts: Vec<[f64; 3]> = Vec::with_capacity(n);
    while pts.len() < n {
        let p: [f64; 3] = [
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ];
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        if r > 0.1 && r <= 1.0 {
            pts.push([p[0] / r, p[1] / r, p[2] / r]);
        }
    }
    // (triangle, unit normal, offset) with outward normals.
    let plane = |t: [u32; 3]| -> ([f64; 3], f64) {
        let (a, b, c) = (pts[t[0] as usize], pts[t[1] as usize], pts[t[2] as usize]);
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let nn = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        (nn, nn[0] * a[0] + nn[1] * a[1] + nn[2] * a[2])
    };
    let mut faces: Vec<[u32; 3]> = Vec::new();
    for t in [[0u32, 1, 2], [0, 3, 1], [1, 3, 2], [0, 2, 3]] {
        let (nn, off) = plane(t);
        let c: [f64; 3] = (0..3)
            .map(|i| (pts[0][i] + pts[1][i] + pts[2][i] + pts[3][i]) / 4.0)
            .collect::<Vec<_>>()
            .try_into()
            .unwrap();
        let inside = nn[0] * c[0] + nn[1] * c[1] + nn[2] * c[2] - off;
        faces.push(if inside > 0.0 { [t[0], t[2], t[1]] } else { t });
    }
    let mut planes: Vec<([f64; 3], f64)> = faces.iter().map(|&t| plane(t)).collect();
    for i in 4..n as u32 {
        let p = pts[i as usize];
        let mut visible = Vec::new();
        for (f, (nn, off)) in planes.iter().enumerate() {
            if nn[0] * p[0] + nn[1] * p[1] + nn[2] * p[2] - off > 1e-14 {
                visible.push(f);
            }
        }
        let mut edges = std::collections::HashSet::new();
        for &f in &visible {
            let t = faces[f];
            for k in 0..3 {
                edges.insert((t[k], t[(k + 1) % 3]));
            }
        }
        let horizon: Vec<(u32, u32)> = edges
            .iter()
            .copied()
            .filter(|&(a, b)| !edges.contains(&(b, a)))
            .collect();
        visible.sort_unstable();
        for &f in visible.iter().rev() {
            faces.swap_remove(f);
            planes.swap_remove(f);
        }
        for (a, b) in horizon {
            faces.push([a, b, i]);
            planes.push(plane([a, b, i]));
        }
    }
    Mesh {
        vertices: pts,
        triangles: faces,
        normals: None,
        colors: None,
    }
}

/// Mean relative error of `d` against the great-circle distance from `src` (source excluded).
pub fn mean_relative_error(mesh: &Mesh, src: usize, d: &incusreg_geodesic::Distances) -> f64 {
    let s = mesh.vertices[src];
    let mut sum = 0.0;
    let mut count = 0usize;
    for (v, &p) in mesh.vertices.iter().enumerate() {
        let exact = incusreg_geodesic::great_circle(s, p);
        if v == src || exact <= 0.0 {
            continue;
        }
        sum += (d.get(v).unwrap() - exact).abs() / exact;
        count += 1;
    }
    sum / count as f64
}

/// Minimal OBJ reader (`v` and triangular `f` lines) for the shared data.
pub fn read_obj_vf(path: &std::path::Path) -> Mesh {
    let text = std::fs::read_to_string(path).unwrap();
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for line in text.lines() {
        let mut w = line.split_whitespace();
        match w.next() {
            Some("v") => {
                let c: Vec<f64> = w.take(3).map(|x| x.parse().unwrap()).collect();
                vertices.push([c[0], c[1], c[2]]);
            }
            Some("f") => {
                let c: Vec<u32> = w
                    .map(|x| x.split('/').next().unwrap().parse::<u32>().unwrap() - 1)
                    .collect();
                triangles.push([c[0], c[1], c[2]]);
            }
            _ => {}
        }
    }
    Mesh {
        vertices,
        triangles,
        normals: None,
        colors: None,
    }
}

pub fn shared_data() -> Option<std::path::PathBuf> {
    let p = incusreg_mesh::shared_data_path();
    p.is_dir().then_some(p)
}

/// Spearman rank correlation (average ranks for ties).
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    fn ranks(v: &[f64]) -> Vec<f64> {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
        let mut r = vec![0.0; v.len()];
        let mut i = 0;
        while i < idx.len() {
            let mut j = i;
            while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
                j += 1;
            }
            for k in i..=j {
                r[idx[k]] = (i + j) as f64 / 2.0;
            }
            i = j + 1;
        }
        r
    }
    let (rx, ry) = (ranks(x), ranks(y));
    let n = x.len() as f64;
    let (mx, my) = (rx.iter().sum::<f64>() / n, ry.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for i in 0..x.len() {
        sxy += (rx[i] - mx) * (ry[i] - my);
        sxx += (rx[i] - mx).powi(2);
        syy += (ry[i] - my).powi(2);
    }
    sxy / (sxx * syy).sqrt()
}
