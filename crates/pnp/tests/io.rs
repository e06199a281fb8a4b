//! Camera and pose I/O: round trips, the shared cases' files, and errors that name the file.

use std::path::{Path, PathBuf};

use incusreg_pnp::{Intrinsics, PnpError, Pose, read_pose};
use nalgebra::{Point3, Rotation3, Vector3};

fn shared() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/ossicles");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!(
            "skipping: the shared ossicles data is not present at {}",
            p.display()
        );
        None
    }
}

fn sample_pose() -> Pose {
    Pose::new(
        Rotation3::from_euler_angles(0.3, -1.1, 2.5),
        Vector3::new(29.364366290962895, -13.54538253350849, 395.9363370871615),
    )
}

#[test]
fn text_and_bop_json_round_trips_are_exact() {
    let dir = tempfile::tempdir().unwrap();
    let p = sample_pose();
    let txt = dir.path().join("pose.txt");
    let json = dir.path().join("pose.json");
    p.write_text(&txt).unwrap();
    p.write_bop_json(&json).unwrap();
    let a = Pose::read_text(&txt).unwrap();
    let b = Pose::read_bop_json(&json, None).unwrap();
    let c = read_pose(&txt).unwrap();
    let d = read_pose(&json).unwrap();
    for q in [a, b, c, d] {
        assert!((q.to_homogeneous() - p.to_homogeneous()).abs().max() <= 1e-15);
    }
    // text → struct → JSON → struct → text.
    let again = Pose::from_bop_value(&a.to_bop_json(), None, &json).unwrap();
    let t2 = Pose::from_text(&again.to_text(), &txt).unwrap();
    assert!((t2.to_homogeneous() - p.to_homogeneous()).abs().max() <= 1e-15);
}

#[test]
fn intrinsics_round_trip_and_layouts() {
    let dir = tempfile::tempdir().unwrap();
    let k = Intrinsics::new(50000.0, 49999.5, 960.0, 540.0, 1920, 1080).unwrap();
    let path = dir.path().join("camera.json");
    k.write_json(&path).unwrap();
    assert_eq!(Intrinsics::read_json(&path).unwrap(), k);
    let bop = r#"{"cx": 325.26, "cy": 242.04, "depth_scale": 0.1, "fx": 572.41, "fy": 573.57, "height": 480, "width": 640}"#;
    let k = Intrinsics::from_json_str(bop, Path::new("bop.json")).unwrap();
    assert_eq!(
        (k.fx, k.fy, k.cx, k.cy, k.width, k.height),
        (572.41, 573.57, 325.26, 242.04, 640, 480)
    );
    let flat = r#"{"cam_K": [600, 0, 320, 0, 610, 240, 0, 0, 1], "width": 640, "height": 480}"#;
    let k = Intrinsics::from_json_str(flat, Path::new("scene_camera.json")).unwrap();
    assert_eq!((k.fx, k.fy, k.cx, k.cy), (600.0, 610.0, 320.0, 240.0));
    let m = Intrinsics::microscope(1920, 1080);
    assert_eq!((m.fx, m.fy, m.cx, m.cy), (50000.0, 50000.0, 960.0, 540.0));
}

#[test]
fn intrinsics_errors_name_the_file() {
    let cases = [
        ("not json", "not valid JSON"),
        ("[1, 2]", "expected a JSON object"),
        (r#"{"width": 640, "height": 480}"#, "no intrinsics"),
        (
            r#"{"fx": 600, "fy": 600, "cx": 320, "cy": 240}"#,
            "no image size",
        ),
        (
            r#"{"fx": -600, "fy": 600, "cx": 320, "cy": 240, "width": 640, "height": 480}"#,
            "positive",
        ),
        (
            r#"{"fx": "a", "fy": 600, "cx": 320, "cy": 240, "width": 640, "height": 480}"#,
            "\"fx\" must be a number",
        ),
        (
            r#"{"K": [[600, 1, 320], [0, 600, 240], [0, 0, 1]], "image_size_wh": [640, 480]}"#,
            "no skew",
        ),
        (
            r#"{"K": [[600, 0, 320], [0, 600, 240]], "image_size_wh": [640, 480]}"#,
            "3×3",
        ),
        (
            r#"{"K": [600, 0, 320, 0, 600, 240, 0, 0, 1], "image_size_wh": [640.5, 480]}"#,
            "positive integer",
        ),
    ];
    for (text, what) in cases {
        let e = Intrinsics::from_json_str(text, Path::new("/data/cam.json")).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.starts_with("/data/cam.json: ") && msg.contains(what),
            "{text}: {msg}"
        );
    }
    let e = Intrinsics::read_json("/nonexistent/camera.json").unwrap_err();
    assert!(matches!(e, PnpError::Io { .. }) && e.to_string().contains("/nonexistent/camera.json"));
}

#[test]
fn pose_errors_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("", "empty file"),
        ("# only a comment\n", "expected 4 rows"),
        ("1 0 0 0\n0 1 0 0\n0 0 1 0\n", "expected 4 rows"),
        (
            "1 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
            "line 1: expected 4 numbers",
        ),
        (
            "1 0 0 0\n0 1 x 0\n0 0 1 0\n0 0 0 1\n",
            "line 2: not a number",
        ),
        ("2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", "not a rotation"),
        ("1 0 0 0\n0 1 0 0\n0 0 -1 0\n0 0 0 1\n", "not a rotation"),
        ("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 1 1\n", "last row"),
        ("1 0 0 nan\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", "non-finite"),
        ("{\"cam_R_m2c\": [1, 0, 0, 0, 1, 0, 0, 0, 1]}", "cam_t_m2c"),
        (
            "{\"cam_R_m2c\": [1, 0, 0], \"cam_t_m2c\": [0, 0, 1]}",
            "cam_R_m2c",
        ),
        (
            "{\"a\": {\"cam_R_m2c\": [1,0,0,0,1,0,0,0,1], \"cam_t_m2c\": [0,0,1]}, \"b\": {}}",
            r#"holds 2 poses ("a", "b")"#,
        ),
        ("[]", "exactly one pose"),
        (
            "{\"cam_R_m2c\": [1, 0, 0, 0, 1, 0, 0, 0, 1], \"cam_t_m2c\": [0, 0, ",
            "not valid JSON",
        ),
    ];
    for (i, (text, what)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("bad{i}.txt"));
        std::fs::write(&path, text).unwrap();
        let e = read_pose(&path).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, PnpError::Parse { .. }), "{text:?}: {e:?}");
        assert!(
            msg.contains(path.to_str().unwrap()) && msg.contains(what),
            "{text:?}: {msg}"
        );
    }
    let e = read_pose(dir.path().join("missing.txt")).unwrap_err();
    assert!(matches!(e, PnpError::Io { .. }) && e.to_string().contains("missing.txt"));
}

#[test]
fn bop_json_with_several_entries_and_lists() {
    let p = sample_pose();
    let mut v = serde_json::Map::new();
    v.insert("5997".into(), p.to_bop_json());
    v.insert("6088".into(), Pose::identity().to_bop_json());
    let v = serde_json::Value::Object(v);
    let path = Path::new("gt.json");
    let a = Pose::from_bop_value(&v, Some("5997"), path).unwrap();
    assert!((a.to_homogeneous() - p.to_homogeneous()).abs().max() <= 1e-15);
    let e = Pose::from_bop_value(&v, Some("1234"), path).unwrap_err();
    assert!(
        e.to_string()
            .contains(r#"no pose "1234" (keys: "5997", "6088")"#)
    );
    let list = serde_json::json!([p.to_bop_json()]);
    assert!(Pose::from_bop_value(&list, None, path).is_ok());
    // 3×3 nested rotation is accepted too.
    let nested =
        serde_json::json!({"cam_R_m2c": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "cam_t_m2c": [1, 2, 3]});
    assert_eq!(
        Pose::from_bop_value(&nested, None, path)
            .unwrap()
            .translation,
        Vector3::new(1.0, 2.0, 3.0)
    );
}

#[test]
fn shared_cases_text_and_json_agree() {
    let Some(root) = shared() else { return };
    let k = Intrinsics::read_json(root.join("camera.json")).unwrap();
    assert_eq!(k, Intrinsics::microscope(1920, 1080));
    for case in ["5997", "6088", "6742"] {
        let txt = read_pose(root.join("cases").join(case).join("gt_cam_T_obj.txt")).unwrap();
        let json = Pose::read_bop_json(root.join("gt_bop_style.json"), Some(case)).unwrap();
        // The text file carries 10 decimals.
        assert!(
            (txt.to_homogeneous() - json.to_homogeneous()).abs().max() < 1e-8,
            "case {case}"
        );
    }
}

fn obj_vertices(path: &Path) -> Vec<Point3<f64>> {
    // The OBJ `v` lines, read here so that this crate stays independent of the mesh crate.
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|l| {
            let c: Vec<f64> = l
                .split_whitespace()
                .take(3)
                .map(|w| w.parse().unwrap())
                .collect();
            Point3::new(c[0], c[1], c[2])
        })
        .collect()
}

#[test]
fn ossicles_project_inside_the_frame_at_the_ground_truth_pose() {
    let Some(root) = shared() else { return };
    let k = Intrinsics::read_json(root.join("camera.json")).unwrap();
    for case in ["5997", "6088", "6742"] {
        let dir = root.join("cases").join(case);
        let pose = read_pose(dir.join("gt_cam_T_obj.txt")).unwrap();
        let v = obj_vertices(&dir.join("ossicles.obj"));
        assert_eq!(v.len(), 2454);
        let (mut umin, mut umax, mut vmin, mut vmax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        let mut inside = 0;
        let mut mean = nalgebra::Vector2::zeros();
        for p in &v {
            let uv = k
                .project(&pose.transform(p).coords)
                .expect("every vertex is in front of the camera");
            if uv.x >= 0.0 && uv.x < k.width as f64 && uv.y >= 0.0 && uv.y < k.height as f64 {
                inside += 1;
            }
            mean += uv.coords / v.len() as f64;
            umin = umin.min(uv.x);
            umax = umax.max(uv.x);
            vmin = vmin.min(uv.y);
            vmax = vmax.max(uv.y);
        }
        // The frame is framed on the incus: in case 5997 the top edge cuts off part of the malleus
        // head (about 7 % of the vertices project up to ~90 px above the frame); everything else
        // and the centroid lie inside.
        assert!(
            inside as f64 >= 0.9 * v.len() as f64,
            "case {case}: {inside} of {} inside",
            v.len()
        );
        assert!(
            mean.x > 0.0 && mean.x < 1920.0 && mean.y > 0.0 && mean.y < 1080.0,
            "case {case}: {mean}"
        );
        assert!(
            umin > -200.0 && umax < 2120.0 && vmin > -200.0 && vmax < 1280.0,
            "case {case}"
        );
        // The ossicles (~5-10 mm) at 400-950 mm and f = 50,000 px span hundreds of pixels.
        assert!(
            umax - umin > 200.0 && vmax - vmin > 200.0,
            "case {case}: {umin}..{umax} × {vmin}..{vmax}"
        );
        // unproject inverts project.
        let c = pose.transform(&v[0]).coords;
        let ray = k.unproject(&k.project(&c).unwrap());
        assert!((ray * c.z - c).norm() < 1e-9);
    }
}

/// `incusreg pose -o` output chains into `render --pose`: a file of one frame needs no key,
/// `FILE:frames/N` picks a frame of several, and a frame without a pose says why.
#[test]
fn a_pose_output_file_gives_its_frames_poses() {
    use incusreg_pnp::{read_pose_arg, read_pose_keyed};
    let dir = tempfile::tempdir().unwrap();
    let pose = Pose::new(
        Rotation3::from_euler_angles(0.1, -0.2, 0.3),
        Vector3::new(1.0, 2.0, 400.0),
    );
    let mut found = pose.to_bop_json();
    found["found"] = serde_json::json!(true);
    let missing = serde_json::json!({"found": false, "reason": "incus not found"});
    let one = dir.path().join("one.json");
    std::fs::write(
        &one,
        serde_json::json!({"frames": [found], "model": {}}).to_string(),
    )
    .unwrap();
    let two = dir.path().join("two.json");
    std::fs::write(
        &two,
        serde_json::json!({"frames": [missing, found], "model": {}}).to_string(),
    )
    .unwrap();
    let close = |p: &Pose| (p.translation - pose.translation).norm() < 1e-9;
    assert!(close(&read_pose(&one).unwrap()));
    assert!(close(
        &read_pose_arg(&format!("{}:frames/1", two.display())).unwrap()
    ));
    let e = read_pose(&two).unwrap_err().to_string();
    assert!(e.contains("choose one as FILE:frames/N"), "{e}");
    let e = read_pose_keyed(&two, Some("frames/0"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("frame 0 has no pose (incus not found)"), "{e}");
    let e = read_pose_keyed(&two, Some("frames/7"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no frame 7"), "{e}");
    // A key on a file of one pose is refused, not ignored (it drew the one pose as "frame 7").
    let bop = dir.path().join("bop.json");
    std::fs::write(&bop, pose.to_bop_json().to_string()).unwrap();
    let text = dir.path().join("pose.txt");
    pose.write_text(&text).unwrap();
    for file in [&bop, &text] {
        assert!(close(&read_pose(file).unwrap()));
        let e = read_pose_arg(&format!("{}:frames/7", file.display()))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("holds a single pose, so there is nothing to choose by \"frames/7\""),
            "{e}"
        );
    }
    assert!(close(&read_pose_keyed(&one, Some("frames/0")).unwrap()));
}

#[test]
fn a_frame_of_a_pose_output_says_when_its_pose_is_not_trusted() {
    use incusreg_pnp::read_pose_entry;
    let dir = tempfile::tempdir().unwrap();
    let pose = Pose::new(
        Rotation3::from_euler_angles(0.1, -0.2, 0.3),
        Vector3::new(1.0, 2.0, 400.0),
    );
    let mut trusted = pose.to_bop_json();
    trusted["trusted"] = serde_json::json!(true);
    let mut untrusted = pose.to_bop_json();
    untrusted["trusted"] = serde_json::json!(false);
    untrusted["trust"] = serde_json::json!({"reasons": ["depth 900 mm is outside the range"]});
    let out = dir.path().join("out.json");
    std::fs::write(
        &out,
        serde_json::json!({"frames": [trusted, untrusted]}).to_string(),
    )
    .unwrap();
    let bop = dir.path().join("bop.json");
    pose.write_bop_json(&bop).unwrap();
    let text = dir.path().join("pose.txt");
    pose.write_text(&text).unwrap();
    let at = |key: &str| read_pose_entry(&format!("{}:{key}", out.display())).unwrap();
    assert_eq!(at("frames/0").untrusted, None);
    let e = at("frames/1");
    assert_eq!(
        e.untrusted.as_deref(),
        Some("depth 900 mm is outside the range")
    );
    assert!((e.pose.translation - pose.translation).norm() < 1e-9);
    for plain in [&bop, &text] {
        let e = read_pose_entry(plain.to_str().unwrap()).unwrap();
        assert_eq!(e.untrusted, None, "{}", plain.display());
    }
}
