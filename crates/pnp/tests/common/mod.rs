//! Synthetic correspondences shared by the tests and the benches.
#![allow(dead_code)]

use incusreg_pnp::{Intrinsics, Pose};
use nalgebra::{Point2, Point3, Rotation3, Unit, UnitQuaternion, Vector3, Vector4};
use rand::{Rng, SeedableRng};
use rand_distr_free::normal;
use rand_pcg::Pcg64;

/// Box–Muller normal deviates, so the tests need no distribution crate.
mod rand_distr_free {
    use rand::Rng;
    pub fn normal<R: Rng>(rng: &mut R) -> f64 {
        let u1: f64 = rng.random::<f64>().max(1e-300);
        let u2: f64 = rng.random();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

pub struct Scene {
    pub obj: Vec<Point3<f64>>,
    pub img: Vec<Point2<f64>>,
    pub k: Intrinsics,
    pub gt: Pose,
    /// Indices of the gross outliers.
    pub outliers: Vec<usize>,
}

pub fn random_rotation(rng: &mut Pcg64) -> Rotation3<f64> {
    let q = Vector4::new(normal(rng), normal(rng), normal(rng), normal(rng));
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(q)).to_rotation_matrix()
}

/// Points on a curved, incus-sized patch (~6 × 4 mm, ~1.5 mm of relief), 10 mm from the origin
/// like a CT-frame mesh.
pub fn incus_like_points(n: usize, rng: &mut Pcg64) -> Vec<Point3<f64>> {
    (0..n)
        .map(|_| {
            let x: f64 = rng.random_range(-3.0..3.0);
            let y: f64 = rng.random_range(-2.0..2.0);
            let z = 0.12 * x * x - 0.1 * y * y + 0.05 * x * y;
            Point3::new(x + 7.0, y + 6.0, z + 7.0)
        })
        .collect()
}

/// Project with `gt`, add Gaussian noise (px) and displace `outlier_frac` of the points by up to
/// ±200 px.
pub fn make_scene(
    obj: Vec<Point3<f64>>,
    k: Intrinsics,
    depth: f64,
    noise_px: f64,
    outlier_frac: f64,
    rng: &mut Pcg64,
) -> Scene {
    let r = random_rotation(rng);
    let c: Vector3<f64> = obj.iter().map(|p| p.coords).sum::<Vector3<f64>>() / obj.len() as f64;
    let target = Vector3::new(
        rng.random_range(-0.002..0.002) * depth,
        rng.random_range(-0.002..0.002) * depth,
        depth,
    );
    let gt = Pose::new(r, target - r * c);
    let n = obj.len();
    let mut img: Vec<Point2<f64>> = obj
        .iter()
        .map(|p| {
            let uv = k.project(&gt.transform(p).coords).expect("in front");
            Point2::new(uv.x + noise_px * normal(rng), uv.y + noise_px * normal(rng))
        })
        .collect();
    let n_out = (outlier_frac * n as f64).round() as usize;
    let outliers: Vec<usize> = rand::seq::index::sample(rng, n, n_out).into_vec();
    for &i in &outliers {
        img[i].x += rng.random_range(-200.0..200.0);
        img[i].y += rng.random_range(-200.0..200.0);
    }
    Scene {
        obj,
        img,
        k,
        gt,
        outliers,
    }
}

pub fn microscope_scene(n: usize, noise_px: f64, outlier_frac: f64, seed: u64) -> Scene {
    let mut rng = Pcg64::seed_from_u64(seed);
    let obj = incus_like_points(n, &mut rng);
    let depth = rng.random_range(400.0..950.0);
    make_scene(
        obj,
        Intrinsics::microscope(1920, 1080),
        depth,
        noise_px,
        outlier_frac,
        &mut rng,
    )
}

pub fn rotation_axis_angle(axis: Vector3<f64>, angle: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Unit::new_normalize(axis), angle)
}
