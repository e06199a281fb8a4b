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
/// a given pose, before a frame has shown which part is visible; [`clip_to_frame`] makes it one
/// the estimator takes). `None` when a vertex projects behind the camera or the projection has
/// no area.
pub fn projected_box(k: &Intrinsics, vertices: &[[f64; 3]], pose: &Pose) -> Option<BBox> {
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for v in vertices {
        let p = k.project(&pose.transform(&Point3::new(v[0], v[1], v[2])).coords)?;
        (x0, y0, x1, y1) = (x0.min(p.x), y0.min(p.y), x1.max(p.x), y1.max(p.y));
    }
    BBox::new(x0, y0, x1 - x0, y1 - y0).ok()
}

/// `b` as the estimator takes a crop box in the frame `[0, width) × [0, height)`: unchanged where
/// it already does (it overlaps the frame and is no larger: `BBox::check_inside`; a crop may run
/// past the frame's edge, padded), else the part of it inside the frame; `None` where they do not
/// overlap.
///
/// A box derived from a pose (the mesh's projection, or the last box carried by the predicted
/// motion) can be larger than the frame when the incus is close to the camera or its box runs far
/// past an edge: the part in the frame is what the network can see. A box the estimator takes is
/// left alone, so that tracking where it worked is unchanged.
pub fn clip_to_frame(b: &BBox, width: u32, height: u32) -> Option<BBox> {
    if b.check_inside(width, height).is_ok() {
        return Some(*b);
    }
    let (w, h) = (f64::from(width), f64::from(height));
    let (x0, y0) = (b.x.max(0.0), b.y.max(0.0));
    let (x1, y1) = ((b.x + b.w).min(w), (b.y + b.h).min(h));
    // Written so that a NaN edge (a box built field by field) compares false and gives `None`.
    if x1 > x0 && y1 > y0 {
        BBox::new(x0, y0, x1 - x0, y1 - y0).ok()
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    /// The phantom at 910 mm under a long-focus camera with the principal point near the top of
    /// a 400×300 frame: the mesh's box runs 127 px above the frame and is taller than it.
    fn phantom_near_the_top() -> (Intrinsics, Vec<[f64; 3]>, Pose) {
        let k = Intrinsics::new(5e4, 5e4, -20.0, 200.0, 400, 300).unwrap();
        let mesh = incusreg_mesh::shapes::ossicles_phantom();
        let pose = Pose::new(Rotation3::identity(), Vector3::new(3.7, -0.7, 910.0));
        (k, mesh.vertices, pose)
    }

    #[test]
    fn a_pose_whose_box_spills_past_the_frame_gives_the_part_inside_it() {
        let (k, vertices, pose) = phantom_near_the_top();
        let whole = projected_box(&k, &vertices, &pose).unwrap();
        assert!(whole.y < -100.0 && whole.h > 300.0, "{whole:?}");
        assert!(whole.check_inside(400, 300).is_err());
        let b = clip_to_frame(&whole, 400, 300).unwrap();
        // The estimator's own check of a crop box, which failed every frame before.
        b.check_inside(400, 300).unwrap();
        assert_eq!((b.x, b.w), (whole.x, whole.w));
        assert_eq!(b.y, 0.0);
        assert!((b.h - (whole.y + whole.h)).abs() < 1e-9, "{b:?}");
        // A box larger than the frame on every side is the frame.
        let huge = BBox::new(-1e6, -1e6, 3e6, 3e6).unwrap();
        assert_eq!(
            clip_to_frame(&huge, 400, 300),
            Some(BBox::new(0.0, 0.0, 400.0, 300.0).unwrap())
        );
    }

    #[test]
    fn a_pose_whose_box_misses_the_frame_gives_no_box() {
        let (k, vertices, pose) = phantom_near_the_top();
        // 20 mm further left at 910 mm is about 1,100 px left of the frame.
        let beside = Pose::new(
            Rotation3::identity(),
            pose.translation - Vector3::x() * 20.0,
        );
        let whole = projected_box(&k, &vertices, &beside).unwrap();
        assert_eq!(clip_to_frame(&whole, 400, 300), None);
        for b in [
            BBox::new(400.0, 10.0, 50.0, 50.0).unwrap(),
            BBox::new(-50.0, 10.0, 50.0, 50.0).unwrap(),
            BBox::new(10.0, 300.0, 50.0, 50.0).unwrap(),
            BBox::new(10.0, -1e9, 50.0, 1e3).unwrap(),
        ] {
            assert_eq!(clip_to_frame(&b, 400, 300), None, "{b:?}");
        }
    }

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
