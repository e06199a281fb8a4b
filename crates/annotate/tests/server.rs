//! The server over real sockets: traversal attempts (plain, encoded, absolute, through links),
//! oversized and malformed requests get a 4xx and read or write nothing outside the case folder;
//! a saved case reopens as it was and is one `incusreg eval` reads.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use incusreg_annotate::case::{CaseInputs, MeshRole};
use incusreg_annotate::{Server, Workspace};
use serde_json::{Value, json};

const SECRET: &str = "the-secret-outside-the-case";

/// A temp folder with `secret.txt` beside an empty case folder `case/`, and the meshes and frame
/// given from outside it (as on a command line).
struct Fixture {
    dir: tempfile::TempDir,
    inputs: CaseInputs,
}

impl Fixture {
    fn new() -> Fixture {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("secret.txt"), SECRET).unwrap();
        let given = dir.path().join("given");
        std::fs::create_dir(&given).unwrap();
        let mesh = incusreg_mesh::shapes::icosphere(2);
        incusreg_mesh::write_mesh(given.join("patient.obj"), &mesh).unwrap();
        let frame = image::RgbImage::from_fn(320, 240, |x, y| image::Rgb([x as u8, y as u8, 90]));
        frame.save(given.join("frame.jpg")).unwrap();
        Fixture {
            inputs: CaseInputs {
                frame: Some(given.join("frame.jpg")),
                meshes: vec![(MeshRole::Ossicles, given.join("patient.obj"))],
                camera: None,
            },
            dir,
        }
    }

    fn case(&self) -> PathBuf {
        self.dir.path().join("case")
    }

    /// Every file under the temp folder outside `case/`, with its bytes.
    fn outside(&self) -> Vec<(PathBuf, Vec<u8>)> {
        fn walk(p: &Path, skip: &Path, out: &mut Vec<(PathBuf, Vec<u8>)>) {
            for e in std::fs::read_dir(p).unwrap() {
                let p = e.unwrap().path();
                if p == skip {
                    continue;
                }
                let m = std::fs::symlink_metadata(&p).unwrap();
                if m.is_dir() {
                    walk(&p, skip, out);
                } else if m.is_file() {
                    out.push((p.clone(), std::fs::read(&p).unwrap()));
                }
            }
        }
        let mut out = Vec::new();
        walk(self.dir.path(), &self.case(), &mut out);
        out.sort();
        out
    }
}

struct Running {
    port: u16,
    stopper: incusreg_annotate::Stopper,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Running {
    fn start(ws: Workspace) -> Running {
        Running::start_with(ws, Server::bind(0).unwrap())
    }

    fn start_with(ws: Workspace, server: Server) -> Running {
        let port = server.addr().port();
        let stopper = server.stopper();
        let ws = Arc::new(Mutex::new(ws));
        let thread = std::thread::spawn(move || server.run(&ws));
        Running {
            port,
            stopper,
            thread: Some(thread),
        }
    }

    /// Send raw request bytes; the status code and body.
    fn raw(&self, request: &[u8]) -> (u16, Vec<u8>) {
        let mut s = TcpStream::connect(("127.0.0.1", self.port)).unwrap();
        s.write_all(request).unwrap();
        let mut out = Vec::new();
        let _ = s.read_to_end(&mut out);
        let text = String::from_utf8_lossy(&out);
        let status = text
            .split_whitespace()
            .nth(1)
            .and_then(|c| c.parse().ok())
            .unwrap_or(0);
        let body = match out.windows(4).position(|w| w == b"\r\n\r\n") {
            Some(i) => out[i + 4..].to_vec(),
            None => Vec::new(),
        };
        (status, body)
    }

    fn get(&self, target: &str) -> (u16, Vec<u8>) {
        self.raw(
            format!(
                "GET {target} HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nConnection: close\r\n\r\n",
                self.port
            )
            .as_bytes(),
        )
    }

    fn post(&self, target: &str, body: &[u8]) -> (u16, Vec<u8>) {
        let mut r = format!(
            "POST {target} HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
            self.port,
            body.len()
        )
        .into_bytes();
        r.extend_from_slice(body);
        self.raw(&r)
    }

    fn post_json(&self, target: &str, v: &Value) -> (u16, Value) {
        let (s, b) = self.post(target, &serde_json::to_vec(v).unwrap());
        (s, serde_json::from_slice(&b).unwrap_or(Value::Null))
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.stopper.stop();
        if let Some(t) = self.thread.take() {
            t.join().unwrap();
        }
    }
}

/// The status code of a raw response (0: none).
fn status_of(out: &[u8]) -> u16 {
    String::from_utf8_lossy(out)
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0)
}

/// Send `request` (a refusal may cut the sending short: that is not an error here) and read what
/// comes back until the server closes or `within` passes: the bytes and how long it took.
fn exchange(port: u16, request: &[u8], within: Duration) -> (Vec<u8>, Duration) {
    let t = Instant::now();
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(within)).unwrap();
    let _ = s.write_all(request);
    (read_until_closed(&mut s, t + within), t.elapsed())
}

/// What `s` gives until it is closed or `until` passes.
fn read_until_closed(s: &mut TcpStream, until: Instant) -> Vec<u8> {
    let mut out = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break;
        }
        s.set_read_timeout(Some(left)).unwrap();
        match s.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => out.extend_from_slice(&buf[..n]),
        }
    }
    out
}

/// A connection that sent `request` and is then held open, sending nothing more.
fn stall(port: u16, request: &[u8]) -> TcpStream {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.write_all(request).unwrap();
    s
}

/// What a test waits, at most, for an answer that should come at once.
const PROMPTLY: Duration = Duration::from_secs(5);

fn contains(hay: &[u8], needle: &str) -> bool {
    hay.windows(needle.len()).any(|w| w == needle.as_bytes())
}

#[test]
fn traversal_attempts_get_4xx_and_nothing_outside_is_read() {
    let f = Fixture::new();
    let before = f.outside();
    let ws = Workspace::open_case(&f.case(), &f.inputs).unwrap();
    let s = Running::start(ws);
    let secret = f.dir.path().join("secret.txt");
    let absolute = secret.display().to_string();
    let attempts = [
        "/../secret.txt".to_string(),
        "/../../secret.txt".to_string(),
        "/%2e%2e/secret.txt".to_string(),
        "/%2E%2E%2Fsecret.txt".to_string(),
        "/..%2f..%2fsecret.txt".to_string(),
        "/api/../../secret.txt".to_string(),
        format!("/{absolute}"),
        format!("/%2F{}", absolute.trim_start_matches('/')),
        format!("//{}", absolute.trim_start_matches('/')),
        "/api/frame.png?slot=../../secret.txt".to_string(),
        format!("/api/frame.png?slot={absolute}"),
        "/api/case?slot=%2e%2e".to_string(),
        "/api/frame.png?slot=0&path=/etc/passwd".to_string(),
        "/api/frame.png?slot=7".to_string(),
        "/app.js/../../secret.txt".to_string(),
        "/style.css?../../secret.txt".to_string(),
        "/annotation.json".to_string(),
        "/gt_cam_T_obj.txt".to_string(),
    ];
    for a in &attempts {
        let (status, body) = s.get(a);
        assert!((400..500).contains(&status), "{a}: {status}");
        assert!(!contains(&body, SECRET), "{a} leaked the file");
    }
    // Absolute-form request target.
    let (status, body) = s.raw(
        format!(
            "GET http://127.0.0.1:{}/../secret.txt HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nConnection: close\r\n\r\n",
            s.port, s.port
        )
        .as_bytes(),
    );
    assert!((400..500).contains(&status), "absolute-form: {status}");
    assert!(!contains(&body, SECRET));
    // The page itself is served.
    assert_eq!(s.get("/").0, 200);
    assert_eq!(s.get("/api/frame.png?slot=0").0, 200);
    drop(s);
    assert_eq!(
        f.outside(),
        before,
        "nothing outside the case folder changed"
    );
}

#[test]
fn other_hosts_origins_methods_oversized_and_malformed_bodies_get_4xx_and_write_nothing() {
    let f = Fixture::new();
    let before = f.outside();
    let ws = Workspace::open_case(&f.case(), &f.inputs).unwrap();
    let case_files = || {
        let mut v: Vec<_> = std::fs::read_dir(f.case())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        v.sort();
        v
    };
    let s = Running::start(ws);
    let listed = case_files();
    // A page elsewhere (DNS rebinding) or another site's form.
    let (status, _) =
        s.raw(b"GET /api/session HTTP/1.1\r\nHost: evil.example:80\r\nConnection: close\r\n\r\n");
    assert_eq!(status, 403);
    let (status, _) = s.raw(
        format!(
            "POST /api/save HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nOrigin: http://evil.example\r\nContent-Length: 2\r\nConnection: close\r\n\r\n{{}}",
            s.port
        )
        .as_bytes(),
    );
    assert_eq!(status, 403);
    let (status, _) = s.raw(
        format!(
            "PUT /api/save HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n",
            s.port
        )
        .as_bytes(),
    );
    assert_eq!(status, 405);
    assert_eq!(s.get("/api/save").0, 405);
    // Oversized: refused on the declared length, and on a chunked body as it arrives.
    let big = vec![b' '; incusreg_annotate::MAX_BODY + 10];
    assert_eq!(s.post("/api/save", &big).0, 413);
    let mut chunked = format!(
        "POST /api/save HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nTransfer-Encoding: chunked\r\nConnection: close\r\n\r\n",
        s.port
    )
    .into_bytes();
    let chunk = vec![b' '; 1 << 20];
    for _ in 0..9 {
        chunked.extend_from_slice(format!("{:x}\r\n", chunk.len()).as_bytes());
        chunked.extend_from_slice(&chunk);
        chunked.extend_from_slice(b"\r\n");
    }
    chunked.extend_from_slice(b"0\r\n\r\n");
    assert_eq!(s.raw(&chunked).0, 413);
    // Malformed.
    let good_pose = json!({"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 400]});
    let runs = json!([320 * 240]);
    let bad: Vec<(&str, Vec<u8>)> = vec![
        ("/api/save", b"not json".to_vec()),
        ("/api/save", b"[1, 2]".to_vec()),
        ("/api/save", b"{\"pose\": 1".to_vec()),
        ("/api/save", serde_json::to_vec(&json!({"pose": {"cam_R_m2c": [2, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 400]}, "mask": runs})).unwrap()),
        ("/api/save", serde_json::to_vec(&json!({"pose": good_pose, "mask": [1, 2, 3]})).unwrap()),
        ("/api/save", serde_json::to_vec(&json!({"pose": good_pose, "mask": runs, "pairs": [{"uv": [1, 2], "mesh": "ossicles", "face": 999_999, "barycentric": [1, 0, 0]}]})).unwrap()),
        ("/api/save", serde_json::to_vec(&json!({"pose": good_pose, "mask": runs, "view": {"opacity": 7}})).unwrap()),
        ("/api/save", serde_json::to_vec(&json!({"pose": good_pose, "mask": runs, "slot": 3})).unwrap()),
        ("/api/pick", serde_json::to_vec(&json!({"pose": good_pose, "uv": [-5, 1e30]})).unwrap()),
        ("/api/pick", serde_json::to_vec(&json!({"pose": good_pose, "uv": "x"})).unwrap()),
        ("/api/render", serde_json::to_vec(&json!({"pose": good_pose, "opacity": -1})).unwrap()),
        ("/api/render", serde_json::to_vec(&json!({"pose": {"cam_R_m2c": [1, 0, 0], "cam_t_m2c": [0, 0, 1]}, "opacity": 0.5})).unwrap()),
        ("/api/pnp", serde_json::to_vec(&json!({"pairs": [{"uv": [1, 2], "mesh": "ossicles", "face": 0, "barycentric": [1, 0, 0]}]})).unwrap()),
        ("/api/pnp", serde_json::to_vec(&json!({"pairs": "all of them"})).unwrap()),
        ("/api/decide", serde_json::to_vec(&json!({"status": "rejected"})).unwrap()),
        ("/api/save?x=1", b"{}".to_vec()),
        ("/api/nothing", b"{}".to_vec()),
    ];
    for (target, body) in &bad {
        let (status, reply) = s.post(target, body);
        assert!(
            (400..500).contains(&status),
            "{target} {}: {status}",
            String::from_utf8_lossy(body)
        );
        let v: Value = serde_json::from_slice(&reply).unwrap();
        assert!(
            v["error"]
                .as_str()
                .is_some_and(|e| !e.is_empty() && !e.contains('\n')),
            "{v}"
        );
    }
    // Garbage on the socket does not bring the server down.
    let _ = s.raw(b"\x00\x01\x02 nonsense\r\n\r\n");
    assert_eq!(s.get("/api/session").0, 200);
    assert_eq!(
        case_files(),
        listed,
        "nothing was written into the case folder"
    );
    drop(s);
    assert_eq!(
        f.outside(),
        before,
        "nothing outside the case folder changed"
    );
}

#[cfg(unix)]
#[test]
fn links_out_of_the_case_are_not_followed() {
    use std::os::unix::fs::symlink;
    let f = Fixture::new();
    std::fs::create_dir(f.case()).unwrap();
    let secret = f.dir.path().join("secret.txt");
    // A link where the tool reads is refused when the case opens.
    symlink(&secret, f.case().join("annotation.json")).unwrap();
    let e = Workspace::open_case(&f.case(), &f.inputs).err().unwrap();
    assert!(e.to_string().contains("outside the case folder"), "{e}");
    std::fs::remove_file(f.case().join("annotation.json")).unwrap();
    // A link where it writes is replaced, never written through.
    symlink(&secret, f.case().join("hand_mask.png")).unwrap();
    std::fs::remove_file(f.case().join("hand_mask.png")).unwrap();
    symlink(&secret, f.case().join("gt_bop.json")).unwrap();
    let before = f.outside();
    let ws = Workspace::open_case(&f.case(), &f.inputs).unwrap();
    let s = Running::start(ws);
    let (status, v) = s.post_json(
        "/api/save",
        &json!({"pose": {"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 400]}, "mask": [320 * 240]}),
    );
    assert_eq!(status, 200, "{v}");
    drop(s);
    assert_eq!(f.outside(), before);
    assert!(
        !std::fs::symlink_metadata(f.case().join("gt_bop.json"))
            .unwrap()
            .file_type()
            .is_symlink()
    );
    // A review's frames are cases inside the review's folder whatever the frame is called.
    let out = f.dir.path().join("out.json");
    std::fs::write(
        &out,
        serde_json::to_vec(&json!({"frames": [{"frame": f.inputs.frame.as_ref().unwrap().parent().unwrap().join("..").join("given").join("frame.jpg"), "found": false}]})).unwrap(),
    )
    .unwrap();
    let review_dir = f.dir.path().join("review");
    let inputs = CaseInputs {
        frame: None,
        ..f.inputs.clone()
    };
    let ws = Workspace::open_review(&review_dir, &out, &inputs).unwrap();
    let s = Running::start(ws);
    let (status, v) = s.post_json(
        "/api/save",
        &json!({"slot": 0, "status": "accepted", "pose": {"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 400]}, "mask": [320 * 240]}),
    );
    assert_eq!(status, 200, "{v}");
    assert!(
        v["folder"]
            .as_str()
            .unwrap()
            .starts_with(review_dir.canonicalize().unwrap().to_str().unwrap())
    );
    assert!(review_dir.join("frame").join("frame.png").is_file());
    let review: Value =
        serde_json::from_slice(&std::fs::read(review_dir.join("review.json")).unwrap()).unwrap();
    assert_eq!(review["frames"][0]["status"], "accepted");
}

#[test]
fn a_saved_case_reopens_as_it_was_and_eval_reads_it() {
    let f = Fixture::new();
    let ws = Workspace::open_case(&f.case(), &f.inputs).unwrap();
    let s = Running::start(ws);
    let (_, case) = {
        let (st, b) = s.get("/api/case?slot=0");
        (st, serde_json::from_slice::<Value>(&b).unwrap())
    };
    let pose = case["annotation"]["pose"].clone();
    // A pick on the mesh at the frame's centre (the default pose puts the mesh there).
    let (status, hit) = s.post_json("/api/pick", &json!({"pose": pose, "uv": [160.3, 120.6]}));
    assert_eq!(status, 200, "{hit}");
    let hit = &hit["hit"];
    assert_eq!(hit["mesh"], "ossicles");
    // A mask: a block of rows 100..110 fully set.
    let mut runs = vec![100 * 320];
    runs.push(10 * 320);
    runs.push(130 * 320);
    let saved = json!({
        "pose": pose,
        "pairs": [{"uv": [160.3, 120.6], "mesh": "ossicles", "face": hit["face"], "barycentric": hit["barycentric"]}],
        "view": {"opacity": 0.3, "show": {"ossicles": true}},
        "auto": null, "pnp": {"rmse_px": 0.1},
        "mask": runs,
    });
    let (status, v) = s.post_json("/api/save", &saved);
    assert_eq!(status, 200, "{v}");
    drop(s);
    for name in [
        "frame.png",
        "ossicles.obj",
        "camera.json",
        "gt_cam_T_obj.txt",
        "gt_bop.json",
        "hand_mask.png",
        "annotation.json",
    ] {
        assert!(f.case().join(name).is_file(), "{name}");
    }
    // The given OBJ is copied as it was; the JPEG frame becomes frame.png.
    assert_eq!(
        std::fs::read(f.case().join("ossicles.obj")).unwrap(),
        std::fs::read(&f.inputs.meshes[0].1).unwrap()
    );
    let mut reopened = Workspace::open_case(&f.case(), &CaseInputs::default()).unwrap();
    let again = reopened.case(0).unwrap();
    let a = &again["annotation"];
    assert_eq!(a["pose"], pose);
    assert_eq!(a["mask"], json!(runs));
    assert_eq!(a["view"]["opacity"], 0.3);
    assert_eq!(a["pairs"][0]["face"], hit["face"]);
    for i in 0..3 {
        let (p, q) = (
            a["pairs"][0]["point"][i].as_f64().unwrap(),
            hit["point"][i].as_f64().unwrap(),
        );
        assert!((p - q).abs() < 1e-12, "{p} {q}");
    }
    assert_eq!(a["pnp"]["rmse_px"], 0.1);
    // `incusreg eval` reads the case: the same frame, pose and mask.
    let c = incusreg_eval::Case::load(f.case()).unwrap();
    assert_eq!(c.frame.dimensions(), (320, 240));
    assert_eq!(c.hand_mask_pixels().unwrap().count(), 10 * 320);
    let t = c.gt.translation;
    assert_eq!(
        [t.x, t.y, t.z],
        [
            pose["cam_t_m2c"][0].as_f64().unwrap(),
            pose["cam_t_m2c"][1].as_f64().unwrap(),
            pose["cam_t_m2c"][2].as_f64().unwrap()
        ]
    );
    // Reopened with the same inputs it is the same case; with another frame it is refused.
    assert!(Workspace::open_case(&f.case(), &f.inputs).is_ok());
    let other = f.dir.path().join("other.png");
    image::RgbImage::new(320, 240).save(&other).unwrap();
    let e = Workspace::open_case(
        &f.case(),
        &CaseInputs {
            frame: Some(other),
            ..CaseInputs::default()
        },
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("already holds another frame"), "{e}");
}

#[test]
fn a_huge_declared_body_is_refused_without_reading_it_and_the_server_goes_on() {
    // tiny_http drained an unread body into one buffer of its declared length: one of these
    // requests aborted the process ("memory allocation of 99999999999 bytes failed").
    let f = Fixture::new();
    let ws = Workspace::open_case(&f.case(), &f.inputs).unwrap();
    let s = Running::start(ws);
    let own = format!("127.0.0.1:{}", s.port);
    for length in [
        "99999999999",
        "4611686018427387904",
        "18446744073709551615",
        "99999999999999999999999999999",
    ] {
        for (host, expected) in [(own.as_str(), 413), ("evil.example", 403)] {
            let request = format!(
                "POST /api/save HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json\r\nContent-Length: {length}\r\n\r\n{{}}"
            );
            let (out, took) = exchange(s.port, request.as_bytes(), PROMPTLY);
            assert_eq!(status_of(&out), expected, "{length} to {host}");
            assert!(
                took < PROMPTLY,
                "{length} to {host}: the connection was not closed"
            );
            assert_eq!(s.get("/api/session").0, 200, "after {length} to {host}");
        }
    }
    // The same for a header line that never ends (tiny_http buffered it whole) and a chunk
    // size past any body.
    let mut endless = format!("GET /api/session HTTP/1.1\r\nHost: {own}\r\nX: ").into_bytes();
    endless.resize(endless.len() + (256 << 10), b'a');
    let (out, _) = exchange(s.port, &endless, PROMPTLY);
    assert_eq!(status_of(&out), 431);
    let chunked = format!(
        "POST /api/save HTTP/1.1\r\nHost: {own}\r\nTransfer-Encoding: chunked\r\n\r\nFFFFFFFFFFFF\r\n{{}}"
    );
    let (out, took) = exchange(s.port, chunked.as_bytes(), PROMPTLY);
    assert_eq!(status_of(&out), 413);
    assert!(took < PROMPTLY);
    assert_eq!(s.get("/api/session").0, 200);
}

#[test]
fn a_stalled_client_holds_up_nobody_else() {
    let f = Fixture::new();
    let ws = Workspace::open_case(&f.case(), &f.inputs).unwrap();
    let s = Running::start(ws);
    let own = format!("127.0.0.1:{}", s.port);
    // Declared after `s`, so that they close first should an assertion fail (the server before
    // this fix could only stop once they had).
    let _stalled = [
        // A body that never arrives whole (the audit's case).
        stall(
            s.port,
            format!(
                "POST /api/save HTTP/1.1\r\nHost: {own}\r\nContent-Type: application/json\r\nContent-Length: 100000\r\n\r\n{{}}"
            )
            .as_bytes(),
        ),
        // A chunked body stalled inside a chunk.
        stall(
            s.port,
            format!(
                "POST /api/save HTTP/1.1\r\nHost: {own}\r\nTransfer-Encoding: chunked\r\n\r\n10\r\n{{}}"
            )
            .as_bytes(),
        ),
        // Headers that never end, and a connection that sends nothing.
        stall(s.port, format!("GET /api/session HTTP/1.1\r\nHost: {own}\r\n").as_bytes()),
        stall(s.port, b""),
    ];
    for _ in 0..3 {
        let (out, took) = exchange(
            s.port,
            format!("GET /api/session HTTP/1.1\r\nHost: {own}\r\nConnection: close\r\n\r\n")
                .as_bytes(),
            PROMPTLY,
        );
        assert_eq!(status_of(&out), 200, "took {took:?}");
        assert!(took < PROMPTLY, "{took:?}");
    }
    // A request that takes the workspace is not held up either: the stalled ones never took it.
    let (status, v) = s.post_json(
        "/api/save",
        &json!({"pose": {"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 400]}, "mask": [320 * 240]}),
    );
    assert_eq!(status, 200, "{v}");
    // Stopping (Ctrl-C) does not wait for the stalled clients (the deadline is 30 s).
    let t = Instant::now();
    drop(s);
    assert!(t.elapsed() < PROMPTLY, "stopping took {:?}", t.elapsed());
}

#[test]
fn a_request_not_in_by_its_deadline_is_answered_408_and_closed() {
    let f = Fixture::new();
    let ws = Workspace::open_case(&f.case(), &f.inputs).unwrap();
    let deadline = Duration::from_millis(300);
    let s = Running::start_with(ws, Server::bind(0).unwrap().with_deadline(deadline));
    let own = format!("127.0.0.1:{}", s.port);
    let partial = [
        format!("POST /api/save HTTP/1.1\r\nHost: {own}\r\nContent-Length: 100000\r\n\r\n{{}}"),
        format!(
            "POST /api/save HTTP/1.1\r\nHost: {own}\r\nTransfer-Encoding: chunked\r\n\r\n10\r\n{{}}"
        ),
        format!("GET /api/session HTTP/1.1\r\nHost: {own}\r\n"),
    ];
    for request in &partial {
        let mut c = stall(s.port, request.as_bytes());
        let t = Instant::now();
        let out = read_until_closed(&mut c, t + PROMPTLY);
        assert_eq!(status_of(&out), 408, "{request:?}");
        assert!(
            t.elapsed() >= deadline / 2 && t.elapsed() < PROMPTLY,
            "{:?}",
            t.elapsed()
        );
    }
    // One that sends nothing is closed without an answer (a browser's spare connection).
    let mut idle = stall(s.port, b"");
    let t = Instant::now();
    assert!(read_until_closed(&mut idle, t + PROMPTLY).is_empty());
    assert!(t.elapsed() < PROMPTLY);
    assert_eq!(s.get("/api/session").0, 200);
}

#[test]
fn connections_past_the_limit_are_answered_503_and_the_server_recovers() {
    let f = Fixture::new();
    let ws = Workspace::open_case(&f.case(), &f.inputs).unwrap();
    let s = Running::start(ws);
    let own = format!("127.0.0.1:{}", s.port);
    let held: Vec<TcpStream> = (0..incusreg_annotate::MAX_CONNECTIONS)
        .map(|_| {
            stall(
                s.port,
                format!("GET / HTTP/1.1\r\nHost: {own}\r\n").as_bytes(),
            )
        })
        .collect();
    // Accepted in order: this one is past the limit.
    let mut extra = TcpStream::connect(("127.0.0.1", s.port)).unwrap();
    let out = read_until_closed(&mut extra, Instant::now() + PROMPTLY);
    assert_eq!(status_of(&out), 503);
    drop(held);
    // Their slots come back as the server sees them close.
    let t = Instant::now();
    loop {
        let (out, _) = exchange(
            s.port,
            format!("GET /api/session HTTP/1.1\r\nHost: {own}\r\n\r\n").as_bytes(),
            PROMPTLY,
        );
        if status_of(&out) == 200 {
            break;
        }
        assert!(t.elapsed() < PROMPTLY, "still {}", status_of(&out));
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn expect_100_continue_is_answered_before_the_body_is_sent() {
    let f = Fixture::new();
    let ws = Workspace::open_case(&f.case(), &f.inputs).unwrap();
    let s = Running::start(ws);
    let mut c = stall(
        s.port,
        format!(
            "POST /api/pnp HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nExpect: 100-continue\r\nContent-Length: 2\r\n\r\n",
            s.port
        )
        .as_bytes(),
    );
    let mut interim = [0u8; 25];
    c.set_read_timeout(Some(PROMPTLY)).unwrap();
    c.read_exact(&mut interim).unwrap();
    assert_eq!(&interim, b"HTTP/1.1 100 Continue\r\n\r\n");
    c.write_all(b"{}").unwrap();
    let out = read_until_closed(&mut c, Instant::now() + PROMPTLY);
    assert_eq!(status_of(&out), 400, "{}", String::from_utf8_lossy(&out));
    let (status, _) = s.raw(
        format!(
            "POST /api/pnp HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nExpect: something-else\r\nContent-Length: 2\r\n\r\n{{}}",
            s.port
        )
        .as_bytes(),
    );
    assert_eq!(status, 417);
}
