//! The wire side of the server: just the HTTP/1.1 the page needs, read with fixed bounds.
//!
//! This is written on `std::net` rather than left to `tiny_http` because that crate (0.12) cannot
//! be made safe from outside: an unread body is drained when its request is dropped — on every
//! path, refusals and a client's early close included — into one buffer of the whole length the
//! client *declared* (`Content-Length: 99999999999` aborts the process), a header line is
//! buffered however long it grows, and no read ever times out. Here every buffer has a fixed
//! bound (the head [`MAX_HEAD`], a chunk-size line [`MAX_LINE`], the body `MAX_BODY`), every
//! read runs against the request's deadline, and each response closes its connection, so that
//! no state carries from one request to the next (the page's requests are few and local: a new
//! connection costs nothing measurable).

use std::io::{self, BufRead, ErrorKind, Read, Write};
use std::net::{Shutdown, TcpStream};
use std::time::{Duration, Instant};

/// The largest request line and headers accepted together (a browser's are well under 2 KiB).
pub const MAX_HEAD: usize = 16 << 10;

/// The longest chunk-size line of a chunked body (the size in hex, maybe an extension).
pub const MAX_LINE: usize = 1 << 10;

/// How long, at most, a connection is read after its response before it is closed. Closing at
/// once with unread bytes in the socket makes the kernel reset the connection, which can destroy
/// the response before the client reads it (a refused body is still arriving); a short wait lets
/// the client take the answer and close first, and the wait is bounded so that a client which
/// never closes costs no more.
const LINGER: Duration = Duration::from_secs(1);

/// A request's line and headers.
#[derive(Debug)]
pub struct Head {
    pub method: String,
    pub target: String,
    /// HTTP/1.0 knows no `100 Continue`.
    pub http11: bool,
    headers: Vec<(String, String)>,
}

impl Head {
    /// Every value sent under `name` (compared without case), in order.
    pub fn values<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a str> + 'a {
        self.headers
            .iter()
            .filter(move |(n, _)| n.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }

    /// The value of a header sent exactly once (sent twice it is taken as absent, so that a
    /// check cannot pass on one copy while the other is the one acted on).
    pub fn single(&self, name: &str) -> Option<&str> {
        let mut it = self
            .headers
            .iter()
            .filter(|(n, _)| n.eq_ignore_ascii_case(name));
        match (it.next(), it.next()) {
            (Some((_, v)), None) => Some(v),
            _ => None,
        }
    }
}

/// Why no request was read.
#[derive(Debug)]
pub enum ReadError {
    /// Nothing to answer: the client closed or reset the connection, or sent nothing before the
    /// deadline (a browser's speculative connection; it retries on a fresh one).
    Closed,
    /// Answer with this status and one-line reason, then close.
    Refuse(u16, String),
}

fn refuse(status: u16, message: impl Into<String>) -> ReadError {
    ReadError::Refuse(status, message.into())
}

/// What a read error means for the request: past the deadline a 408 once something was sent,
/// otherwise the client is gone and there is nobody to answer.
fn io_error(e: io::Error, anything_read: bool) -> ReadError {
    match e.kind() {
        ErrorKind::TimedOut | ErrorKind::WouldBlock if anything_read => refuse(
            408,
            "the request did not arrive in time (the connection is closed)",
        ),
        _ => ReadError::Closed,
    }
}

/// The connection as a reader that fails with `TimedOut` once the request's deadline passes. A
/// per-read timeout alone is not enough: a client sending a byte now and then would hold its
/// connection for ever.
pub struct Deadline<'a> {
    stream: &'a TcpStream,
    until: Instant,
}

impl<'a> Deadline<'a> {
    pub fn new(stream: &'a TcpStream, within: Duration) -> Deadline<'a> {
        Deadline {
            stream,
            until: Instant::now() + within,
        }
    }
}

impl Read for Deadline<'_> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let left = self.until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(ErrorKind::TimedOut.into());
        }
        self.stream.set_read_timeout(Some(left))?;
        let mut s = self.stream;
        match s.read(buf) {
            Err(e) if e.kind() == ErrorKind::WouldBlock => Err(ErrorKind::TimedOut.into()),
            r => r,
        }
    }
}

/// One line ending in CRLF, at most `budget` bytes (taken from it), without the CRLF.
fn read_line(
    r: &mut impl BufRead,
    budget: &mut usize,
    too_long: (u16, &str),
    anything_read: bool,
) -> Result<Vec<u8>, ReadError> {
    let mut line = Vec::new();
    let got = r
        .by_ref()
        .take(*budget as u64)
        .read_until(b'\n', &mut line)
        .map_err(|e| io_error(e, anything_read || !line.is_empty()))?;
    *budget -= got;
    if line.last() != Some(&b'\n') {
        return Err(if *budget == 0 {
            refuse(too_long.0, too_long.1)
        } else if anything_read || !line.is_empty() {
            // The client closed mid-request; the answer is for the record, if it still reads.
            refuse(400, "the request ended early")
        } else {
            ReadError::Closed
        });
    }
    line.pop();
    if line.pop() != Some(b'\r') {
        return Err(refuse(400, "a line of the request does not end in CRLF"));
    }
    Ok(line)
}

fn is_token(s: &str) -> bool {
    !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"!#$%&'*+-.^_`|~".contains(&b))
}

/// Read the request line and headers (at most [`MAX_HEAD`] bytes).
pub fn read_head(r: &mut impl BufRead) -> Result<Head, ReadError> {
    let mut budget = MAX_HEAD;
    let too_long = (431, "the request's line and headers are over 16 KiB");
    let line = read_line(r, &mut budget, too_long, false)?;
    let bad_line = || refuse(400, "malformed request line");
    let line = String::from_utf8(line).map_err(|_| bad_line())?;
    let mut parts = line.split(' ');
    let (Some(method), Some(target), Some(version), None) =
        (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return Err(bad_line());
    };
    let http11 = match version {
        "HTTP/1.1" => true,
        "HTTP/1.0" => false,
        _ => return Err(bad_line()),
    };
    if !is_token(method) || target.is_empty() || !target.bytes().all(|b| b.is_ascii_graphic()) {
        return Err(bad_line());
    }
    let mut headers = Vec::new();
    loop {
        let line = read_line(r, &mut budget, too_long, true)?;
        if line.is_empty() {
            break;
        }
        let bad = || refuse(400, "malformed header line");
        // Visible ASCII, spaces and tabs only: no obs-fold, no bytes a later reader might take
        // for a line end.
        if !line
            .iter()
            .all(|&b| b.is_ascii_graphic() || b == b' ' || b == b'\t')
        {
            return Err(bad());
        }
        let line = String::from_utf8(line).map_err(|_| bad())?;
        let (name, value) = line.split_once(':').ok_or_else(bad)?;
        if !is_token(name) {
            return Err(bad());
        }
        headers.push((
            name.to_string(),
            value.trim_matches([' ', '\t']).to_string(),
        ));
    }
    Ok(Head {
        method: method.to_string(),
        target: target.to_string(),
        http11,
        headers,
    })
}

/// How the body is delimited.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Framing {
    None,
    Length(usize),
    Chunked,
}

/// The body's framing, refusing one declared over `max` before a byte of it is read.
pub fn framing(head: &Head, max: usize) -> Result<Framing, ReadError> {
    let te: Vec<&str> = head.values("Transfer-Encoding").collect();
    let cl: Vec<&str> = head.values("Content-Length").collect();
    let too_big = || refuse(413, format!("the request body is over {max} bytes"));
    match (te.as_slice(), cl.as_slice()) {
        ([], []) => Ok(Framing::None),
        // Both, or either twice: which one delimits the body would be a guess.
        (_, [_, ..]) if !te.is_empty() => Err(refuse(
            400,
            "both Transfer-Encoding and Content-Length were sent",
        )),
        ([t], []) if t.eq_ignore_ascii_case("chunked") => Ok(Framing::Chunked),
        ([_], []) | ([_, _, ..], []) => {
            Err(refuse(400, "only a chunked Transfer-Encoding is accepted"))
        }
        ([], [n]) if !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) => {
            match n.parse::<usize>() {
                Ok(0) => Ok(Framing::None),
                Ok(n) if n <= max => Ok(Framing::Length(n)),
                _ => Err(too_big()),
            }
        }
        _ => Err(refuse(400, "malformed Content-Length")),
    }
}

/// Read the body (at most `max` bytes: a chunked body is refused as soon as its chunks pass it).
pub fn read_body(r: &mut impl BufRead, framing: Framing, max: usize) -> Result<Vec<u8>, ReadError> {
    let too_big = || refuse(413, format!("the request body is over {max} bytes"));
    let early = || refuse(400, "the request body ended early");
    let mut body = Vec::new();
    match framing {
        Framing::None => {}
        Framing::Length(n) => {
            r.by_ref()
                .take(n as u64)
                .read_to_end(&mut body)
                .map_err(|e| io_error(e, true))?;
            if body.len() < n {
                return Err(early());
            }
        }
        Framing::Chunked => loop {
            let mut budget = MAX_LINE;
            let line = read_line(r, &mut budget, (400, "a chunk-size line is too long"), true)?;
            let line = String::from_utf8(line).map_err(|_| refuse(400, "malformed chunk size"))?;
            let hex = line
                .split(';')
                .next()
                .unwrap_or("")
                .trim_matches([' ', '\t']);
            if hex.is_empty() || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
                return Err(refuse(400, "malformed chunk size"));
            }
            let size = usize::from_str_radix(hex, 16).unwrap_or(usize::MAX);
            if size == 0 {
                // Trailers, up to the empty line; read and ignored.
                let mut budget = MAX_HEAD;
                while !read_line(r, &mut budget, (431, "the trailers are over 16 KiB"), true)?
                    .is_empty()
                {}
                break;
            }
            if size > max - body.len() {
                return Err(too_big());
            }
            let start = body.len();
            r.by_ref()
                .take(size as u64)
                .read_to_end(&mut body)
                .map_err(|e| io_error(e, true))?;
            if body.len() - start < size {
                return Err(early());
            }
            let mut crlf = [0; 2];
            r.read_exact(&mut crlf).map_err(|e| match e.kind() {
                ErrorKind::UnexpectedEof => early(),
                _ => io_error(e, true),
            })?;
            if &crlf != b"\r\n" {
                return Err(refuse(400, "a chunk does not end in CRLF"));
            }
        },
    }
    Ok(body)
}

fn reason(status: u16) -> &'static str {
    match status {
        100 => "Continue",
        200 => "OK",
        204 => "No Content",
        400 => "Bad Request",
        403 => "Forbidden",
        404 => "Not Found",
        405 => "Method Not Allowed",
        408 => "Request Timeout",
        413 => "Content Too Large",
        417 => "Expectation Failed",
        431 => "Request Header Fields Too Large",
        500 => "Internal Server Error",
        503 => "Service Unavailable",
        _ => "",
    }
}

/// Write all of `bytes` within `within`: a client that stops reading must not hold the
/// connection (and its thread) for ever either.
fn write_within(stream: &TcpStream, bytes: &[u8], within: Duration) -> io::Result<()> {
    let until = Instant::now() + within;
    let mut s = stream;
    let mut rest = bytes;
    while !rest.is_empty() {
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(ErrorKind::TimedOut.into());
        }
        s.set_write_timeout(Some(left))?;
        match s.write(rest) {
            Ok(0) => return Err(ErrorKind::WriteZero.into()),
            Ok(n) => rest = &rest[n..],
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// `100 Continue`: a client that asked for it waits for it before sending the body.
pub fn write_continue(stream: &TcpStream, within: Duration) -> io::Result<()> {
    write_within(stream, b"HTTP/1.1 100 Continue\r\n\r\n", within)
}

/// Write a response that closes the connection (`send_body` false for HEAD: the headers only).
pub fn write_response(
    stream: &TcpStream,
    status: u16,
    headers: &[(&str, String)],
    body: &[u8],
    send_body: bool,
    within: Duration,
) -> io::Result<()> {
    let mut out = format!("HTTP/1.1 {status} {}\r\n", reason(status)).into_bytes();
    for (k, v) in headers {
        // Values are the server's own; one with a line break would split the response.
        if !v.contains(['\r', '\n']) {
            out.extend_from_slice(format!("{k}: {v}\r\n").as_bytes());
        }
    }
    let no_body = status == 204 || status == 304 || (100..200).contains(&status);
    if !no_body {
        out.extend_from_slice(format!("Content-Length: {}\r\n", body.len()).as_bytes());
    }
    out.extend_from_slice(b"Connection: close\r\n\r\n");
    if send_body && !no_body {
        out.extend_from_slice(body);
    }
    write_within(stream, &out, within)
}

/// Close after the response (see [`LINGER`]): end the sending side, then discard what the client
/// still sends, through a fixed buffer, until it closes or the linger is over.
pub fn close(stream: &TcpStream) {
    let _ = stream.shutdown(Shutdown::Write);
    let mut r = Deadline::new(stream, LINGER);
    let mut buf = [0u8; 8 << 10];
    while matches!(r.read(&mut buf), Ok(n) if n > 0) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;

    fn head(text: &str) -> Result<Head, ReadError> {
        read_head(&mut Cursor::new(text.as_bytes().to_vec()))
    }

    fn status(r: Result<impl std::fmt::Debug, ReadError>) -> u16 {
        match r {
            Err(ReadError::Refuse(s, _)) => s,
            Err(ReadError::Closed) => 0,
            Ok(v) => panic!("accepted: {v:?}"),
        }
    }

    #[test]
    fn heads_are_parsed_and_bounded() {
        let h =
            head("POST /api/save HTTP/1.1\r\nHost: a:1\r\ncontent-length:  12 \r\n\r\n").unwrap();
        assert_eq!(
            (h.method.as_str(), h.target.as_str(), h.http11),
            ("POST", "/api/save", true)
        );
        assert_eq!(h.single("Content-Length"), Some("12"));
        assert_eq!(framing(&h, 100).unwrap(), Framing::Length(12));
        assert_eq!(status(head("")), 0);
        assert_eq!(status(head("GET / HTTP/1.1\r\nHost: a")), 400);
        assert_eq!(status(head("GET / HTTP/1.1\nHost: a\n\n")), 400);
        assert_eq!(status(head("GET /  HTTP/1.1\r\n\r\n")), 400);
        assert_eq!(status(head("GET / HTTP/2\r\n\r\n")), 400);
        assert_eq!(status(head("GET / HTTP/1.1\r\n folded\r\n\r\n")), 400);
        assert_eq!(status(head("GET / HTTP/1.1\r\nX: caf\u{e9}\r\n\r\n")), 400);
        let long = format!("GET / HTTP/1.1\r\nX: {}\r\n\r\n", "a".repeat(MAX_HEAD));
        assert_eq!(status(head(&long)), 431);
        let h = head("GET / HTTP/1.1\r\nHost: a\r\nHost: b\r\n\r\n").unwrap();
        assert_eq!(h.single("host"), None);
    }

    #[test]
    fn bodies_are_framed_and_bounded() {
        let f = |headers: &str| {
            framing(
                &head(&format!("POST / HTTP/1.1\r\n{headers}\r\n")).unwrap(),
                100,
            )
        };
        assert_eq!(f("").unwrap(), Framing::None);
        assert_eq!(f("Content-Length: 0\r\n").unwrap(), Framing::None);
        assert_eq!(
            f("Transfer-Encoding: Chunked\r\n").unwrap(),
            Framing::Chunked
        );
        assert_eq!(status(f("Content-Length: 101\r\n")), 413);
        assert_eq!(
            status(f("Content-Length: 99999999999999999999999999\r\n")),
            413
        );
        assert_eq!(status(f("Content-Length: -1\r\n")), 400);
        assert_eq!(status(f("Content-Length: 1, 1\r\n")), 400);
        assert_eq!(status(f("Content-Length: 1\r\nContent-Length: 1\r\n")), 400);
        assert_eq!(
            status(f("Content-Length: 1\r\nTransfer-Encoding: chunked\r\n")),
            400
        );
        assert_eq!(status(f("Transfer-Encoding: gzip, chunked\r\n")), 400);
        let body = |framing, text: &str| {
            read_body(&mut Cursor::new(text.as_bytes().to_vec()), framing, 10)
        };
        assert_eq!(body(Framing::Length(3), "abcd").unwrap(), b"abc");
        assert_eq!(status(body(Framing::Length(5), "abcd")), 400);
        let chunked = "3;ext=1\r\nabc\r\n2\r\nde\r\n0\r\nTrailer: x\r\n\r\n";
        assert_eq!(body(Framing::Chunked, chunked).unwrap(), b"abcde");
        assert_eq!(
            status(body(
                Framing::Chunked,
                "8\r\nabcdefgh\r\n3\r\nijk\r\n0\r\n\r\n"
            )),
            413
        );
        assert_eq!(
            status(body(Framing::Chunked, "FFFFFFFFFFFFFFFFFFFFFFFF\r\n")),
            413
        );
        assert_eq!(
            status(body(Framing::Chunked, "3\r\nabcX\r\n0\r\n\r\n")),
            400
        );
        assert_eq!(status(body(Framing::Chunked, "3\r\nab")), 400);
        assert_eq!(status(body(Framing::Chunked, "x\r\n")), 400);
    }
}
