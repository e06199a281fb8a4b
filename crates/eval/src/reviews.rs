//! Exact synthetic re-views of a real frame.
//!
//! A camera that only rotates about its centre (roll about the optical axis, pans) sees the same
//! scene through the homography H = K R K⁻¹ (Hartley & Zisserman, §8.4.2): warping the frame by H
//! gives the image that camera would have taken, and its pose becomes (R·R_gt, R·t_gt) exactly.
//! No re-rendering is involved, so the real appearance is kept and the truth stays exact.

use image::{GrayImage, Luma, Rgb, RgbImage};
use incusreg_pnp::{Intrinsics, Pose};
use nalgebra::{Matrix3, Point2, Rotation3, Unit, Vector3};

/// One re-view: the camera rotation applied and the warped frame, mask and true pose.
#[derive(Debug, Clone)]
pub struct ReView {
    pub rotation: Rotation3<f64>,
    pub frame: RgbImage,
    pub mask: GrayImage,
    pub pose: Pose,
}

/// A small deterministic generator (SplitMix64) so that the views depend only on the seed.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

/// The camera rotation that takes the viewing ray through `from` to the ray through `to`.
fn ray_alignment(k: &Intrinsics, from: &Point2<f64>, to: &Point2<f64>) -> Rotation3<f64> {
    let a = k.unproject(from).normalize();
    let b = k.unproject(to).normalize();
    Rotation3::rotation_between(&a, &b).unwrap_or_else(Rotation3::identity)
}

/// `n` re-views of a frame: a roll uniform in ±`max_roll_deg` about the optical axis, then a pan that
/// puts the object's projected `anchor` (e.g. the incus mask centroid) at a random point of the
/// central `keep_fraction` of the image, so the object stays in view.
pub fn random_camera_rotations(
    k: &Intrinsics,
    anchor: &Point2<f64>,
    n: usize,
    max_roll_deg: f64,
    keep_fraction: f64,
    seed: u64,
) -> Vec<Rotation3<f64>> {
    let mut rng = SplitMix64(seed ^ 0x005E_ED0F_1CE5);
    let (w, h) = (k.width as f64, k.height as f64);
    let principal = Point2::new(k.cx, k.cy);
    (0..n)
        .map(|_| {
            let roll_axis = Unit::new_normalize(k.unproject(&principal));
            let roll = Rotation3::from_axis_angle(
                &roll_axis,
                rng.uniform(-max_roll_deg, max_roll_deg).to_radians(),
            );
            let rolled = project_ray(k, &(roll * k.unproject(anchor)));
            let target = Point2::new(
                w / 2.0 + rng.uniform(-0.5, 0.5) * keep_fraction * w,
                h / 2.0 + rng.uniform(-0.5, 0.5) * keep_fraction * h,
            );
            ray_alignment(k, &rolled, &target) * roll
        })
        .collect()
}

fn project_ray(k: &Intrinsics, ray: &Vector3<f64>) -> Point2<f64> {
    Point2::new(k.fx * ray.x / ray.z + k.cx, k.fy * ray.y / ray.z + k.cy)
}

/// The homography H = K R K⁻¹ mapping pixels of the original view to the rotated view.
pub fn rotation_homography(k: &Intrinsics, rotation: &Rotation3<f64>) -> Matrix3<f64> {
    let km = k.matrix();
    let k_inv = km.try_inverse().expect("a validated K is invertible");
    km * rotation.matrix() * k_inv
}

/// Warp the frame and its mask into the view of a camera rotated by `rotation`, and the pose with it.
pub fn re_view(
    frame: &RgbImage,
    mask: &GrayImage,
    k: &Intrinsics,
    gt: &Pose,
    rotation: &Rotation3<f64>,
) -> ReView {
    // Inverse mapping: each output pixel centre p' samples the source at H⁻¹ p' = K Rᵀ K⁻¹ p'.
    let h_inv = rotation_homography(k, &rotation.inverse());
    let (w, h) = frame.dimensions();
    let mut out = RgbImage::new(w, h);
    let mut out_mask = GrayImage::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let p = h_inv * Vector3::new(x as f64 + 0.5, y as f64 + 0.5, 1.0);
            if p.z <= 0.0 {
                continue;
            }
            let (u, v) = (p.x / p.z, p.y / p.z);
            if let Some(rgb) = bilinear_rgb(frame, u, v) {
                out.put_pixel(x, y, Rgb(rgb));
            }
            // Masks are resampled by nearest neighbour so that they stay binary.
            let (mx, my) = (u.floor(), v.floor());
            if mx >= 0.0 && my >= 0.0 && (mx as u32) < mask.width() && (my as u32) < mask.height() {
                out_mask.put_pixel(x, y, Luma([mask.get_pixel(mx as u32, my as u32).0[0]]));
            }
        }
    }
    ReView {
        rotation: *rotation,
        frame: out,
        mask: out_mask,
        pose: Pose::new(rotation * gt.rotation, rotation * gt.translation),
    }
}

/// Bilinear interpolation between pixel centres (pixel (c, r) is centred at (c + 0.5, r + 0.5));
/// `None` outside the frame.
fn bilinear_rgb(img: &RgbImage, u: f64, v: f64) -> Option<[u8; 3]> {
    let (w, h) = (img.width() as f64, img.height() as f64);
    if !(u >= 0.0 && v >= 0.0 && u < w && v < h) {
        return None;
    }
    let x = (u - 0.5).clamp(0.0, w - 1.0);
    let y = (v - 0.5).clamp(0.0, h - 1.0);
    let (x0, y0) = (x.floor() as u32, y.floor() as u32);
    let (x1, y1) = (
        (x0 + 1).min(img.width() - 1),
        (y0 + 1).min(img.height() - 1),
    );
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let mut out = [0u8; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let p = |xx: u32, yy: u32| img.get_pixel(xx, yy).0[c] as f64;
        let top = p(x0, y0) * (1.0 - fx) + p(x1, y0) * fx;
        let bottom = p(x0, y1) * (1.0 - fx) + p(x1, y1) * fx;
        *o = (top * (1.0 - fy) + bottom * fy).round().clamp(0.0, 255.0) as u8;
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    fn camera() -> Intrinsics {
        Intrinsics::new(50_000.0, 50_000.0, 960.0, 540.0, 1920, 1080).unwrap()
    }

    #[test]
    fn a_point_projected_at_the_new_pose_lands_where_the_homography_sends_it() {
        let k = camera();
        let gt = Pose::new(
            Rotation3::from_euler_angles(0.3, -0.2, 1.0),
            Vector3::new(1.5, -0.7, 500.0),
        );
        let anchor = k.project(&gt.transform(&Point3::origin()).coords).unwrap();
        for r in random_camera_rotations(&k, &anchor, 20, 180.0, 0.6, 7) {
            let hm = rotation_homography(&k, &r);
            for p in [Point3::new(0.0, 0.0, 0.0), Point3::new(2.0, -1.0, 3.0)] {
                let before = k.project(&gt.transform(&p).coords).unwrap();
                let q = hm * Vector3::new(before.x, before.y, 1.0);
                let after = Pose::new(r * gt.rotation, r * gt.translation);
                let direct = k.project(&after.transform(&p).coords).unwrap();
                assert!((direct.x - q.x / q.z).abs() < 1e-6 && (direct.y - q.y / q.z).abs() < 1e-6);
            }
            // The anchor stays inside the central 60 % of the image.
            let a = hm * Vector3::new(anchor.x, anchor.y, 1.0);
            let (u, v) = (a.x / a.z, a.y / a.z);
            assert!(
                (u - 960.0).abs() <= 0.3 * 1920.0 + 1e-6
                    && (v - 540.0).abs() <= 0.3 * 1080.0 + 1e-6
            );
        }
    }

    #[test]
    fn warping_moves_a_marked_pixel_to_its_predicted_place() {
        let k = Intrinsics::new(50_000.0, 50_000.0, 32.0, 24.0, 64, 48).unwrap();
        let mut frame = RgbImage::new(64, 48);
        let mut mask = GrayImage::new(64, 48);
        for (x, y) in [(20u32, 10u32), (21, 10), (20, 11), (21, 11)] {
            frame.put_pixel(x, y, Rgb([255, 255, 255]));
            mask.put_pixel(x, y, Luma([255]));
        }
        let roll = Rotation3::from_axis_angle(&Vector3::z_axis(), 90f64.to_radians());
        let v = re_view(&frame, &mask, &k, &Pose::identity(), &roll);
        // The 2×2 block centred at (21, 11) rotates by 90° about (32, 24) to centre (45, 13).
        let hm = rotation_homography(&k, &roll);
        let q = hm * Vector3::new(21.0, 11.0, 1.0);
        assert!((q.x / q.z - 45.0).abs() < 1e-9 && (q.y / q.z - 13.0).abs() < 1e-9);
        for (x, y) in [(44u32, 12u32), (45, 12), (44, 13), (45, 13)] {
            assert_eq!(v.mask.get_pixel(x, y).0[0], 255, "mask at ({x}, {y})");
            assert!(v.frame.get_pixel(x, y).0[0] > 200);
        }
        assert_eq!(v.mask.pixels().filter(|p| p.0[0] > 0).count(), 4);
    }
}
