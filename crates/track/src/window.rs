//! Where the network's crop goes in a tracked frame: the incus's visible box of the last frame,
//! carried by the predicted motion — moved with the projection of the visible part's centroid and
//! scaled with its depth. No locator runs while the track holds.

use incusreg_infer::BBox;
use incusreg_pnp::{Intrinsics, Pose};
use nalgebra::Point3;

/// The visible box `last_box` (seen at `last_pose`) moved to the `predicted` pose, through the
/// projection of `anchor` (a CT point on the visible incus). `None` when the anchor projects
/// behind the camera at either pose.
pub fn predicted_box(
    k: &Intrinsics,
    last_box: &BBox,
    last_pose: &Pose,
    predicted: &Pose,
    anchor: &Point3<f64>,
) -> Option<BBox> {
    let a = last_pose.transform(anchor);
    let b = predicted.transform(anchor);
    let (pa, pb) = (k.project(&a.coords)?, k.project(&b.coords)?);
    // Apparent size ∝ 1/z.
    let scale = (a.z / b.z).clamp(0.5, 2.0);
    let (cx, cy) = (last_box.x + last_box.w / 2.0, last_box.y + last_box.h / 2.0);
    let (w, h) = (last_box.w * scale, last_box.h * scale);
    let (ncx, ncy) = (pb.x + (cx - pa.x) * scale, pb.y + (cy - pa.y) * scale);
    BBox::new(ncx - w / 2.0, ncy - h / 2.0, w, h).ok()
}

/// The box of the mesh's vertices projected at `pose` (the first window of a track started from
/// a given pose, before a frame has shown which part is visible).
pub fn projected_box(k: &Intrinsics, vertices: &[[f64; 3]], pose: &Pose) -> Option<BBox> {
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for v in vertices {
        let p = k.project(&pose.transform(&Point3::new(v[0], v[1], v[2])).coords)?;
        (x0, y0, x1, y1) = (x0.min(p.x), y0.min(p.y), x1.max(p.x), y1.max(p.y));
    }
    BBox::new(x0, y0, x1 - x0, y1 - y0).ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    #[test]
    fn the_box_follows_the_anchor_and_keeps_its_offset() {
        let k = Intrinsics::microscope(1920, 1080);
        let anchor = Point3::new(0.0, 0.0, 0.0);
        let at = |x: f64| Pose::new(Rotation3::identity(), Vector3::new(x, 0.0, 500.0));
        let last = BBox::new(950.0, 520.0, 40.0, 30.0).unwrap();
        // 0.1 mm at 500 mm and f = 50,000 px: 10 px.
        let b = predicted_box(&k, &last, &at(0.0), &at(0.1), &anchor).unwrap();
        assert!((b.x - 960.0).abs() < 1e-6 && (b.y - 520.0).abs() < 1e-6);
        assert!((b.w - 40.0).abs() < 1e-9 && (b.h - 30.0).abs() < 1e-9);
    }
}
