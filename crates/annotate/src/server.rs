//! The HTTP side: a `tiny_http` server on 127.0.0.1, a fixed table of routes, size-limited
//! bodies, and every failure a 4xx (the request's fault) or 5xx (the machine's) with a one-line
//! JSON error, never a crash.
//!
//! Requests are checked before any route runs: the `Host` must be this server's own address
//! (a page elsewhere that resolves its name to 127.0.0.1 cannot drive the tool) and an `Origin`,
//! when sent, must be too (no other site's page can post to it).

use std::io::{Cursor, Read};
use std::net::SocketAddr;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Mutex};

use image::ImageEncoder;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use incusreg_io::json;
use serde_json::Value;
use tiny_http::{Header, Request, Response};

use crate::AnnotateError;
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

/// The server, bound and ready to run.
pub struct Server {
    http: Arc<tiny_http::Server>,
    addr: SocketAddr,
}

/// Stops a running [`Server`] from another thread (a Ctrl-C handler, a test).
#[derive(Clone)]
pub struct Stopper(Arc<tiny_http::Server>);

impl Stopper {
    pub fn stop(&self) {
        self.0.unblock();
    }
}

impl Server {
    /// Bind 127.0.0.1:`port` (0: a free port).
    pub fn bind(port: u16) -> Result<Server, AnnotateError> {
        let http = tiny_http::Server::http(("127.0.0.1", port)).map_err(|e| {
            AnnotateError::Runtime(format!("cannot listen on 127.0.0.1:{port} ({e})"))
        })?;
        let addr = http
            .server_addr()
            .to_ip()
            .ok_or_else(|| AnnotateError::Runtime("the server has no IP address".into()))?;
        Ok(Server {
            http: Arc::new(http),
            addr,
        })
    }

    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    pub fn url(&self) -> String {
        format!("http://{}/", self.addr)
    }

    pub fn stopper(&self) -> Stopper {
        Stopper(Arc::clone(&self.http))
    }

    /// Serve until stopped, one request at a time (the workspace is one annotator's).
    pub fn run(&self, ws: &Mutex<Workspace>) {
        for request in self.http.incoming_requests() {
            self.serve_one(ws, request);
        }
    }

    /// The `Host` must be this server's own address, and an `Origin`, when sent, too.
    fn check_origin(&self, request: &Request) -> Result<(), Reply> {
        let own = [
            format!("127.0.0.1:{}", self.addr.port()),
            format!("localhost:{}", self.addr.port()),
        ];
        let header = |name: &'static str| {
            request
                .headers()
                .iter()
                .find(|h| h.field.equiv(name))
                .map(|h| h.value.as_str().to_string())
        };
        match header("Host") {
            Some(h) if own.contains(&h) => {}
            _ => {
                return Err(Reply::error(
                    403,
                    "requests must be addressed to this tool's own address",
                ));
            }
        }
        if let Some(o) = header("Origin")
            && !own.iter().any(|a| o == format!("http://{a}"))
        {
            return Err(Reply::error(403, format!("requests from {o} are refused")));
        }
        Ok(())
    }

    /// Check, read and route one request; a panic in a route is answered 500 and the server
    /// goes on.
    fn serve_one(&self, ws: &Mutex<Workspace>, mut request: Request) {
        let reply = match self
            .check_origin(&request)
            .and_then(|()| read_body(&mut request))
        {
            Err(r) => r,
            Ok(body) => {
                let method = request.method().as_str().to_string();
                let url = request.url().to_string();
                let mut guard = ws.lock().unwrap_or_else(|e| e.into_inner());
                catch_unwind(AssertUnwindSafe(|| route(&mut guard, &method, &url, &body)))
                    .unwrap_or_else(|_| {
                        Reply::error(500, "internal error (a bug: please report it)")
                    })
            }
        };
        respond(request, reply);
    }
}

/// Read a request's body, refusing one over [`MAX_BODY`] before or while reading it.
fn read_body(request: &mut Request) -> Result<Vec<u8>, Reply> {
    if request.body_length().is_some_and(|n| n > MAX_BODY) {
        return Err(Reply::error(
            413,
            format!("the request body is over {MAX_BODY} bytes"),
        ));
    }
    let mut body = Vec::new();
    request
        .as_reader()
        .take(MAX_BODY as u64 + 1)
        .read_to_end(&mut body)
        .map_err(|e| Reply::error(400, format!("cannot read the request body ({e})")))?;
    if body.len() > MAX_BODY {
        return Err(Reply::error(
            413,
            format!("the request body is over {MAX_BODY} bytes"),
        ));
    }
    Ok(body)
}

fn respond(request: Request, reply: Reply) {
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
    let mut response = Response::from_data(reply.body).with_status_code(reply.status);
    for (k, v) in headers {
        if let Ok(h) = Header::from_bytes(k.as_bytes(), v.as_bytes()) {
            response.add_header(h);
        }
    }
    // A client that went away is not the server's failure.
    let _ = request.respond(response);
}
