//! Rendered sequences: still at first, then the object tilts out of plane and changes depth
//! within the asked amplitudes, smoothly; the truth is what the renderer drew (the projected
//! centroid inside the drawn mesh's box); the truth file round-trips. A case's render (when the
//! shared data is there) has the instrument's pass and the cut, in a PNG folder and an MP4 of the
//! same frames with camera.json; the same seed renders the same frames.

use incusreg_sequences::{
    Format, Header, RenderedOptions, Scene, SequenceTruth, rendered_sequence, write_sequence,
};
use incusreg_video::{EncodeOptions, FrameSource, SourceOptions};

fn angle_deg(a: &[f64; 9], b: &[f64; 9]) -> f64 {
    let ra = nalgebra::Matrix3::from_row_slice(a);
    let rb = nalgebra::Matrix3::from_row_slice(b);
    (((ra * rb.transpose()).trace() - 1.0) / 2.0)
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

#[test]
fn the_phantom_moves_out_of_plane_and_in_depth_and_its_truth_is_written() {
    // The motion alone: no cut (its jump is tested on a case below).
    let options = RenderedOptions {
        frames: 150,
        still_frames: 10,
        downscale: 4,
        seed: 5,
        cut_deg: None,
        ..RenderedOptions::default()
    };
    let seq = rendered_sequence(Scene::phantom(), options).unwrap();
    let header = Header {
        kind: "render".into(),
        source: "phantom".into(),
        object: "ossicles phantom".into(),
        seed: 5,
        fps: 30,
        camera: *seq.camera(),
        note: String::new(),
    };
    let dir = tempfile::tempdir().unwrap();
    let written = write_sequence(
        seq,
        header,
        dir.path(),
        Format::Png,
        EncodeOptions::default(),
        |_| {},
    )
    .unwrap();
    let truth = SequenceTruth::read(dir.path().join("truth.json")).unwrap();
    // The file holds what was returned (numbers to the last digit or so: JSON text is decimal).
    assert_eq!(truth.frames.len(), written.frames.len());
    for (a, b) in truth.frames.iter().zip(&written.frames) {
        let close = |x: &[f64], y: &[f64]| {
            x.iter()
                .zip(y)
                .all(|(p, q)| (p - q).abs() <= 1e-12 * p.abs().max(1.0))
        };
        assert!(
            close(&a.cam_r_m2c, &b.cam_r_m2c) && close(&a.cam_t_m2c, &b.cam_t_m2c),
            "frame {}",
            a.index
        );
        assert_eq!(
            (a.index, &a.file, a.flags, a.mask_bbox),
            (b.index, &b.file, b.flags, b.mask_bbox)
        );
    }
    let f = &truth.frames;
    assert_eq!(f.len(), 150);
    for i in 1..10 {
        assert_eq!(f[i].cam_r_m2c, f[0].cam_r_m2c);
        assert_eq!(f[i].cam_t_m2c, f[0].cam_t_m2c);
    }
    let (mut max_angle, mut max_step, mut z_lo, mut z_hi) = (0f64, 0f64, f64::MAX, f64::MIN);
    for (i, t) in f.iter().enumerate() {
        max_angle = max_angle.max(angle_deg(&t.cam_r_m2c, &f[0].cam_r_m2c));
        if i > 0 {
            max_step = max_step.max(angle_deg(&t.cam_r_m2c, &f[i - 1].cam_r_m2c));
        }
        let pose = t.pose();
        let c = pose.transform(&nalgebra::Point3::origin()).z;
        z_lo = z_lo.min(c);
        z_hi = z_hi.max(c);
        let [x, y, w, h] = t.mask_bbox.expect("the phantom is in view");
        let [u, v] = t.centroid_px.unwrap();
        assert!(
            u >= x as f64 && u <= (x + w) as f64 && v >= y as f64 && v <= (y + h) as f64,
            "frame {i}"
        );
        assert!(dir.path().join(t.file.as_deref().unwrap()).is_file());
    }
    // Amplitudes: tilts of 20° about two axes and a roll of 10° (the sum of sines seldom peaks
    // together in 5 s); depth ±10 % of ~884 mm; smooth: < 1° a frame at 30 fps.
    assert!(max_angle > 8.0 && max_angle < 35.0, "{max_angle:.1}°");
    assert!(max_step < 1.0, "{max_step:.2}° in one frame");
    assert!(
        z_hi - z_lo > 20.0 && z_hi - z_lo < 2.0 * 0.1 * 900.0,
        "{z_lo:.0}–{z_hi:.0} mm"
    );
    // Frames differ once moving, and the PNGs hold the mesh (bone is brighter than tissue).
    let a = image::open(dir.path().join(f[0].file.as_deref().unwrap()))
        .unwrap()
        .to_rgb8();
    let b = image::open(dir.path().join(f[149].file.as_deref().unwrap()))
        .unwrap()
        .to_rgb8();
    assert_ne!(a, b);
    let [x, y, w, h] = f[0].mask_bbox.unwrap();
    let p = a.get_pixel(x + w / 2, y + h / 2).0;
    assert!(p[1] > 100, "{p:?}");
}

fn shared_case(id: &str) -> Option<std::path::PathBuf> {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/ossicles/cases")
        .join(id);
    if p.join("ossicles.obj").is_file() {
        Some(p)
    } else {
        eprintln!(
            "skipped: the shared case mesh is not present at {}",
            p.display()
        );
        None
    }
}

/// What `incusreg track` is tested on: a case's meshes rendered under smooth motion, written as
/// a PNG folder and an MP4 of the same frames with one BOP pose a frame and camera.json; the
/// instrument passes over the incus for its frames, and the cut jumps by 60° once.
#[test]
fn a_case_render_has_the_instrument_pass_and_the_cut_in_both_formats() {
    let Some(case_dir) = shared_case("5997") else {
        return;
    };
    let options = RenderedOptions {
        frames: 60,
        still_frames: 6,
        downscale: 4,
        seed: 7,
        ..RenderedOptions::default()
    };
    let seq = rendered_sequence(Scene::case(&case_dir).unwrap(), options).unwrap();
    let timeline = *seq.timeline();
    let header = Header {
        kind: "render".into(),
        source: case_dir.display().to_string(),
        object: "ossicles".into(),
        seed: 7,
        fps: 30,
        camera: *seq.camera(),
        note: String::new(),
    };
    let dir = tempfile::tempdir().unwrap();
    let truth = write_sequence(
        seq,
        header,
        dir.path(),
        Format::Both,
        EncodeOptions::default(),
        |_| {},
    )
    .unwrap();
    let f = &truth.frames;
    assert_eq!(f.len(), 60);
    // camera.json is the frames' camera (1/4 of the case's), readable as the CLI reads one.
    let k = incusreg_pnp::Intrinsics::read_json(dir.path().join("camera.json")).unwrap();
    assert_eq!(k, truth.camera.intrinsics());
    assert_eq!((k.width, k.height), (truth.width, truth.height));
    // The folder and the video hold the same 60 frames.
    let pngs = FrameSource::open(&[dir.path()], SourceOptions::default()).unwrap();
    assert_eq!(pngs.info().frame_count, 60);
    let video =
        FrameSource::open(&[dir.path().join("video.mp4")], SourceOptions::default()).unwrap();
    assert_eq!(video.info().frame_count, 60);
    let decoded = video.count();
    assert_eq!(decoded, 60);
    // Smooth except at the cut, which turns the pose by 60° about the ray through the incus.
    let cut = timeline.cut.unwrap();
    for i in 1..60 {
        let step = angle_deg(&f[i].cam_r_m2c, &f[i - 1].cam_r_m2c);
        if i == cut {
            assert!(
                f[i].flags.cut && (step - 60.0).abs() < 1.5,
                "cut of {step:.2}°"
            );
        } else {
            assert!(!f[i].flags.cut && step < 1.0, "frame {i} moves {step:.2}°");
        }
    }
    // The instrument hides part of the incus only inside its window, most of it at the middle.
    let (s, e) = timeline.instrument;
    assert!(e - s == 15 && e <= cut, "{timeline:?}");
    let occluded: Vec<usize> = f
        .iter()
        .filter(|t| t.flags.occluded)
        .map(|t| t.index)
        .collect();
    assert!(occluded.iter().all(|&i| s <= i && i < e), "{occluded:?}");
    assert!(occluded.len() >= 5, "{occluded:?}");
    let mid = f[(s + e) / 2].occluded_fraction;
    assert!(mid > 0.3, "{mid:.2} of the incus hidden mid-pass");
}

#[test]
fn the_same_seed_renders_the_same_frames() {
    let options = RenderedOptions {
        frames: 40,
        still_frames: 4,
        downscale: 8,
        seed: 3,
        ..RenderedOptions::default()
    };
    // Frames 21–23: moving, with the instrument (frames 16–30) over the incus.
    let take = |o: RenderedOptions| -> Vec<_> {
        rendered_sequence(Scene::phantom(), o)
            .unwrap()
            .skip(21)
            .take(3)
            .map(|r| r.unwrap())
            .collect()
    };
    let (a, b, c) = (
        take(options),
        take(options),
        take(RenderedOptions { seed: 4, ..options }),
    );
    for ((x, y), z) in a.iter().zip(&b).zip(&c) {
        assert_eq!(x.0, y.0);
        assert_eq!(x.1, y.1);
        assert!(x.1.flags.occluded, "frame {}", x.1.index);
        assert_ne!(x.0, z.0);
    }
}
