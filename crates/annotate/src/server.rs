//! The HTTP side: a server on 127.0.0.1 (its wire format in `http.rs`), a fixed table of
//! routes, size-limited bodies, and every failure a 4xx (the request's fault) or 5xx (the
//! machine's) with a one-line JSON error, never a crash.
//!
//! Requests are checked before any route runs: the `Host` must be this server's own address
//! (a page elsewhere that resolves its name to 127.0.0.1 cannot drive the tool) and an `Origin`,
//! when sent, must be too (no other site's page can post to it).

use std::collections::HashMap;
use std::io::{BufReader, Cursor};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use image::ImageEncoder;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use incusreg_io::json;
use serde_json::Value;

use crate::AnnotateError;
use crate::http::{self, Framing, Head, ReadError};
use crate::workspace::Workspace;

/// The largest request body accepted (a mask's run lengths are far smaller for any drawn mask;
/// a checkerboard of a 1920×1080 frame would be ~15 MB, and is refused).
pub const MAX_BODY: usize = 8 << 20;

/// The page: its files, built into the binary.
const ASSETS: &[(&str, &str, &str)] = &[
    (
        "/",
        "text/html; charset=utf-8",
        include_str!("../assets/index.html"),
    ),
    (
        "/style.css",
        "text/css; charset=utf-8",
        include_str!("../assets/style.css"),
    ),
    (
        "/app.js",
        "text/javascript; charset=utf-8",
        include_str!("../assets/app.js"),
    ),
    (
        "/view.js",
        "text/javascript; charset=utf-8",
        include_str!("../assets/view.js"),
    ),
    (
        "/pose.js",
        "text/javascript; charset=utf-8",
        include_str!("../assets/pose.js"),
    ),
    (
        "/mask.js",
        "text/javascript; charset=utf-8",
        include_str!("../assets/mask.js"),
    ),
    (
        "/trust.js",
        "text/javascript; charset=utf-8",
        include_str!("../assets/trust.js"),
    ),
];

/// What a route answers.
#[derive(Debug)]
pub struct Reply {
    pub status: u16,
    pub content_type: &'static str,
    pub body: Vec<u8>,
    pub headers: Vec<(&'static str, String)>,
}

impl Reply {
    /// A JSON reply through the project's writer: a NaN or infinity in it (a failure of the
    /// tool, never the page's) is a 500 naming the field, not a `null` the page would take as
    /// "absent".
    fn json(status: u16, v: &Value) -> Reply {
        match incusreg_io::to_string(v) {
            Ok(text) => Reply {
                status,
                content_type: "application/json",
                body: text.into_bytes(),
                headers: Vec::new(),
            },
            Err(e) => Reply::error(500, e),
        }
    }

    fn error(status: u16, message: impl std::fmt::Display) -> Reply {
        Reply::json(status, &json!({"error": message.to_string()}))
    }

    fn from_result(r: Result<Value, AnnotateError>) -> Reply {
        match r {
            Ok(v) => Reply::json(200, &v),
            Err(e) => Reply::from_error(e),
        }
    }

    fn from_error(e: AnnotateError) -> Reply {
        let status = if e.is_input() { 400 } else { 500 };
        Reply::error(status, e)
    }
}

/// The `slot` of a GET's query string (`slot=N`, nothing else).
fn query_slot(query: &str) -> Result<usize, Reply> {
    if query.is_empty() {
        return Ok(0);
    }
    match query.strip_prefix("slot=").map(|s| s.parse::<usize>()) {
        Some(Ok(s)) => Ok(s),
        _ => Err(Reply::error(
            400,
            format!("bad query {query:?}: expected slot=N"),
        )),
    }
}

fn parse_body(body: &[u8]) -> Result<Value, Reply> {
    serde_json::from_slice(body)
        .map_err(|e| Reply::error(400, format!("the request body is not valid JSON ({e})")))
        .and_then(|v: Value| {
            if v.is_object() {
                Ok(v)
            } else {
                Err(Reply::error(400, "the request body must be a JSON object"))
            }
        })
}

fn png_rgba(img: &image::RgbaImage) -> Vec<u8> {
    let mut out = Vec::new();
    PngEncoder::new_with_quality(
        Cursor::new(&mut out),
        CompressionType::Fast,
        FilterType::Sub,
    )
    .write_image(
        img.as_raw(),
        img.width(),
        img.height(),
        image::ExtendedColorType::Rgba8,
    )
    .expect("PNG encoding into memory does not fail");
    out
}

/// Route one request (already size-checked) to the workspace.
pub fn route(ws: &mut Workspace, method: &str, url: &str, body: &[u8]) -> Reply {
    let (path, query) = url.split_once('?').unwrap_or((url, ""));
    if method == "GET" {
        if let Some((_, ct, text)) = ASSETS.iter().find(|(p, _, _)| *p == path) {
            if !query.is_empty() {
                return Reply::error(400, "the page's files take no query");
            }
            return Reply {
                status: 200,
                content_type: ct,
                body: text.as_bytes().to_vec(),
                headers: Vec::new(),
            };
        }
        return match path {
            "/api/session" => Reply::json(200, &ws.session()),
            "/api/case" => match query_slot(query) {
                Ok(s) => Reply::from_result(ws.case(s)),
                Err(r) => r,
            },
            "/api/frame.png" => match query_slot(query).map(|s| ws.frame_png(s)) {
                Ok(Ok(png)) => Reply {
                    status: 200,
                    content_type: "image/png",
                    body: png,
                    headers: Vec::new(),
                },
                Ok(Err(e)) => Reply::from_error(e),
                Err(r) => r,
            },
            _ if path.starts_with("/api/") && is_post_route(path) => {
                Reply::error(405, format!("{path} takes POST"))
            }
            _ => Reply::error(404, format!("no such page {path:?}")),
        };
    }
    if method != "POST" {
        return Reply::error(405, format!("method {method} is not used here"));
    }
    if !is_post_route(path) {
        return Reply::error(404, format!("no such action {path:?}"));
    }
    if !query.is_empty() {
        return Reply::error(400, "actions take a JSON body, not a query");
    }
    let v = match parse_body(body) {
        Ok(v) => v,
        Err(r) => return r,
    };
    match path {
        "/api/render" => match ws.render(&v) {
            Ok(None) => Reply {
                status: 204,
                content_type: "image/png",
                body: Vec::new(),
                headers: Vec::new(),
            },
            Ok(Some(layer)) => {
                let r = layer.roi;
                let pixels: Vec<String> = layer
                    .pixels
                    .iter()
                    .map(|(role, n)| format!("{}={n}", role.key()))
                    .collect();
                Reply {
                    status: 200,
                    content_type: "image/png",
                    body: png_rgba(&layer.image),
                    headers: vec![
                        ("X-Roi", format!("{},{},{},{}", r.x, r.y, r.width, r.height)),
                        ("X-Pixels", pixels.join(",")),
                    ],
                }
            }
            Err(e) => Reply::from_error(e),
        },
        "/api/pick" => Reply::from_result(ws.pick(&v)),
        "/api/pnp" => Reply::from_result(ws.pnp(&v)),
        "/api/auto" => Reply::from_result(ws.auto(&v)),
        "/api/save" => Reply::from_result(ws.save(&v)),
        "/api/decide" => Reply::from_result(ws.decide(&v)),
        _ => unreachable!("is_post_route lists these"),
    }
}

fn is_post_route(path: &str) -> bool {
    matches!(
        path,
        "/api/render" | "/api/pick" | "/api/pnp" | "/api/auto" | "/api/save" | "/api/decide"
    )
}

/// How long a connection has, from being accepted, to send its whole request (line, headers and
/// body); later it is answered 408 and closed. The page's requests arrive in milliseconds; the
/// bound is what a client that stalls can cost: one connection slot for this long.
pub const DEADLINE: Duration = Duration::from_secs(30);

/// The most connections served at once; more are answered 503 at once. Each may hold a body of
/// up to [`MAX_BODY`] while it is read, so this is what bounds the server's memory (a browser
/// opens at most 6 connections to one address).
pub const MAX_CONNECTIONS: usize = 32;

/// What the server and its [`Stopper`]s share.
struct Shared {
    addr: SocketAddr,
    stopping: AtomicBool,
    /// The connections being served (a clone of each socket, by id): stopping ends their reads,
    /// so that a client stalled mid-request does not hold the exit up to its deadline.
    open: Mutex<HashMap<u64, TcpStream>>,
}

impl Shared {
    fn open(&self) -> std::sync::MutexGuard<'_, HashMap<u64, TcpStream>> {
        self.open.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A connection's place in [`Shared::open`], given back when it ends however it ends.
struct Slot<'a> {
    shared: &'a Shared,
    id: u64,
}

impl Drop for Slot<'_> {
    fn drop(&mut self) {
        self.shared.open().remove(&self.id);
    }
}

/// The server, bound and ready to run.
pub struct Server {
    listener: TcpListener,
    shared: Arc<Shared>,
    deadline: Duration,
}

/// Stops a running [`Server`] from another thread (a Ctrl-C handler, a test).
#[derive(Clone)]
pub struct Stopper(Arc<Shared>);

impl Stopper {
    /// `run` returns once the requests being handled are answered; reads still waiting on a
    /// client end at once.
    pub fn stop(&self) {
        self.0.stopping.store(true, Ordering::SeqCst);
        // `accept` has no timeout: a connection of our own wakes it to see the flag.
        let _ = TcpStream::connect_timeout(&self.0.addr, Duration::from_secs(1));
    }
}

impl Server {
    /// Bind 127.0.0.1:`port` (0: a free port).
    pub fn bind(port: u16) -> Result<Server, AnnotateError> {
        let listener = TcpListener::bind(("127.0.0.1", port)).map_err(|e| {
            AnnotateError::Runtime(format!("cannot listen on 127.0.0.1:{port} ({e})"))
        })?;
        let addr = listener
            .local_addr()
            .map_err(|e| AnnotateError::Runtime(format!("the server has no address ({e})")))?;
        Ok(Server {
            listener,
            shared: Arc::new(Shared {
                addr,
                stopping: AtomicBool::new(false),
                open: Mutex::new(HashMap::new()),
            }),
            deadline: DEADLINE,
        })
    }

    /// The same server with another request deadline (tests use a short one).
    pub fn with_deadline(mut self, deadline: Duration) -> Server {
        self.deadline = deadline;
        self
    }

    pub fn addr(&self) -> SocketAddr {
        self.shared.addr
    }

    pub fn url(&self) -> String {
        format!("http://{}/", self.shared.addr)
    }

    pub fn stopper(&self) -> Stopper {
        Stopper(Arc::clone(&self.shared))
    }

    /// Serve until stopped. Each connection is read on its own thread and the workspace (one
    /// annotator's) is locked only once a whole request is in, so a client that is slow to send
    /// holds up nobody else; requests still take their turn on the workspace one at a time.
    pub fn run(&self, ws: &Mutex<Workspace>) {
        std::thread::scope(|scope| {
            let mut next_id = 0u64;
            while !self.shared.stopping.load(Ordering::SeqCst) {
                let stream = match self.listener.accept() {
                    Ok((s, _)) => s,
                    Err(_) => {
                        // Out of descriptors, say: give the open connections a moment to end
                        // rather than spin on the error.
                        std::thread::sleep(Duration::from_millis(50));
                        continue;
                    }
                };
                if self.shared.stopping.load(Ordering::SeqCst) {
                    break;
                }
                next_id += 1;
                let Some(slot) = self.admit(&stream, next_id) else {
                    // Answered from this thread, so without the linger: the reply may be lost to
                    // a reset, but accepting must not wait on a client.
                    let reply = Reply::error(503, "the server is busy: try again");
                    respond(&stream, reply, true, Duration::from_millis(100));
                    continue;
                };
                // Routes run on these threads: the main thread's stack size, as before.
                let spawned = std::thread::Builder::new()
                    .stack_size(8 << 20)
                    .spawn_scoped(scope, move || {
                        let _slot = slot;
                        self.serve_connection(&stream, ws);
                    });
                // A thread that cannot start drops its closure: the slot and the socket close.
                let _ = spawned;
            }
            // Stopping: connections still waiting on their client end now; those being handled
            // finish and are answered before the scope (and `run`) ends.
            for s in self.shared.open().values() {
                let _ = s.shutdown(Shutdown::Read);
            }
        });
    }

    fn admit(&self, stream: &TcpStream, id: u64) -> Option<Slot<'_>> {
        let mut open = self.shared.open();
        if open.len() >= MAX_CONNECTIONS {
            return None;
        }
        open.insert(id, stream.try_clone().ok()?);
        Some(Slot {
            shared: &self.shared,
            id,
        })
    }

    /// The `Host` must be this server's own address, and an `Origin`, when sent, too.
    fn check_origin(&self, head: &Head) -> Result<(), ReadError> {
        let port = self.shared.addr.port();
        let own = [format!("127.0.0.1:{port}"), format!("localhost:{port}")];
        match head.single("Host") {
            Some(h) if own.iter().any(|a| a == h) => {}
            _ => {
                return Err(ReadError::Refuse(
                    403,
                    "requests must be addressed to this tool's own address".into(),
                ));
            }
        }
        let mut origins = head.values("Origin");
        match (origins.next(), origins.next()) {
            (None, _) => Ok(()),
            (Some(o), None) if own.iter().any(|a| o == format!("http://{a}")) => Ok(()),
            (Some(o), _) => Err(ReadError::Refuse(
                403,
                format!("requests from {o} are refused"),
            )),
        }
    }

    /// Read one request: its head, the checks that need no body, then the body.
    fn read_request(&self, stream: &TcpStream) -> Result<(Head, Vec<u8>), ReadError> {
        let mut r = BufReader::with_capacity(8 << 10, http::Deadline::new(stream, self.deadline));
        let head = http::read_head(&mut r)?;
        self.check_origin(&head)?;
        let framing = http::framing(&head, MAX_BODY)?;
        match head.single("Expect") {
            None if head.values("Expect").next().is_none() => {}
            Some(e) if e.eq_ignore_ascii_case("100-continue") => {
                if head.http11 && framing != Framing::None {
                    http::write_continue(stream, self.deadline).map_err(|_| ReadError::Closed)?;
                }
            }
            _ => {
                return Err(ReadError::Refuse(
                    417,
                    "only Expect: 100-continue is understood".into(),
                ));
            }
        }
        let body = http::read_body(&mut r, framing, MAX_BODY)?;
        Ok((head, body))
    }

    /// Read, check, route and answer one connection's request; a panic in a route is answered
    /// 500 and the server goes on.
    fn serve_connection(&self, stream: &TcpStream, ws: &Mutex<Workspace>) {
        let (reply, send_body) = match self.read_request(stream) {
            Err(ReadError::Closed) => return,
            Err(ReadError::Refuse(status, message)) => (Reply::error(status, message), true),
            Ok((head, body)) => {
                let mut guard = ws.lock().unwrap_or_else(|e| e.into_inner());
                let reply = catch_unwind(AssertUnwindSafe(|| {
                    route(&mut guard, &head.method, &head.target, &body)
                }))
                .unwrap_or_else(|_| Reply::error(500, "internal error (a bug: please report it)"));
                (reply, head.method != "HEAD")
            }
        };
        respond(stream, reply, send_body, self.deadline);
        http::close(stream);
    }
}

/// Answer (the connection closes after it). A client that went away is not the server's failure.
fn respond(stream: &TcpStream, reply: Reply, send_body: bool, within: Duration) {
    let mut headers = vec![
        ("Content-Type", reply.content_type.to_string()),
        ("Cache-Control", "no-store".to_string()),
        ("X-Content-Type-Options", "nosniff".to_string()),
        (
            "Content-Security-Policy",
            "default-src 'self'; img-src 'self' blob: data:; style-src 'self'; script-src 'self'; \
             connect-src 'self'; frame-ancestors 'none'"
                .to_string(),
        ),
    ];
    headers.extend(reply.headers);
    let _ = http::write_response(
        stream,
        reply.status,
        &headers,
        &reply.body,
        send_body,
        within,
    );
}
