//! Refusals the HTTP layer writes itself get the same problem+json body as every other error.
//!
//! A request head hyper cannot parse never reaches the router: hyper answers it on its own, with
//! 400 (a malformed request line or header), 414 (a request target over its limit) or 431 (a
//! head over `MAX_HEADER_BYTES`), an empty body, and closes the connection. A client then gets
//! no hint of what was wrong. [`ProblemOnParseError`] sits between hyper and the socket and
//! rewrites exactly those responses, which it recognises by their shape: one of those statuses
//! with `content-length: 0` and no content type. Every response the router makes for such a
//! status carries a problem body (see [`super::error::finalize_problems`]), so none is touched.

use std::io;
use std::pin::Pin;
use std::task::{ready, Context, Poll};

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};

use axum::http::StatusCode;

use super::problem::{Problem, TYPE_PREFIX};

/// Largest request head (request line and headers); hyper answers 431 beyond.
pub const MAX_HEADER_BYTES: usize = 64 * 1024;

/// A connection whose automatic parse-error responses from hyper are given a problem body.
#[derive(Debug)]
pub struct ProblemOnParseError<T> {
    inner: T,
    /// A rewritten response being written: its bytes, how many are out, and the length of the
    /// original write it stands for (reported to hyper once all of it is out).
    rewrite: Option<Rewrite>,
}

#[derive(Debug)]
struct Rewrite {
    bytes: Vec<u8>,
    written: usize,
    replaces: usize,
}

impl<T> ProblemOnParseError<T> {
    /// Wraps a connection.
    pub fn new(inner: T) -> Self {
        Self {
            inner,
            rewrite: None,
        }
    }
}

/// The statuses hyper answers a bad request head with.
const PARSE_ERROR_STATUSES: [u16; 3] = [400, 414, 431];

/// If `head` is a whole response head that hyper wrote for a parse error, the same response
/// with a problem+json body.
fn rewrite_parse_error(head: &[u8]) -> Option<Vec<u8>> {
    let rest = head
        .strip_prefix(b"HTTP/1.1 ")
        .or_else(|| head.strip_prefix(b"HTTP/1.0 "))?;
    let status: u16 = std::str::from_utf8(rest.get(..3)?).ok()?.parse().ok()?;
    if !PARSE_ERROR_STATUSES.contains(&status) || !head.ends_with(b"\r\n\r\n") {
        return None;
    }
    let text = std::str::from_utf8(head).ok()?;
    let mut lines = text[..text.len() - 4].split("\r\n");
    let status_line = lines.next()?;
    let mut kept = Vec::new();
    let mut empty_body = false;
    for line in lines {
        let name = line.split(':').next().unwrap_or("").trim();
        if name.eq_ignore_ascii_case("content-type") {
            return None;
        }
        if name.eq_ignore_ascii_case("content-length") {
            empty_body = line[name.len() + 1..].trim() == "0";
            continue;
        }
        if !name.eq_ignore_ascii_case("connection") {
            kept.push(line);
        }
    }
    if !empty_body {
        return None;
    }
    let body = protocol_problem(status)?;
    let mut out = Vec::with_capacity(head.len() + body.len() + 96);
    out.extend_from_slice(status_line.as_bytes());
    out.extend_from_slice(b"\r\n");
    for line in kept {
        out.extend_from_slice(line.as_bytes());
        out.extend_from_slice(b"\r\n");
    }
    out.extend_from_slice(b"content-type: application/problem+json\r\nconnection: close\r\n");
    out.extend_from_slice(format!("content-length: {}\r\n\r\n", body.len()).as_bytes());
    out.extend_from_slice(&body);
    Some(out)
}

impl<T: AsyncRead + Unpin> AsyncRead for ProblemOnParseError<T> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

impl<T: AsyncWrite + Unpin> ProblemOnParseError<T> {
    /// Writes the pending rewrite to the end; then the original write counts as done.
    fn poll_rewrite(&mut self, cx: &mut Context<'_>) -> Poll<io::Result<usize>> {
        let Some(rewrite) = self.rewrite.as_mut() else {
            return Poll::Ready(Ok(0));
        };
        while rewrite.written < rewrite.bytes.len() {
            let n = ready!(
                Pin::new(&mut self.inner).poll_write(cx, &rewrite.bytes[rewrite.written..])
            )?;
            if n == 0 {
                return Poll::Ready(Err(io::ErrorKind::WriteZero.into()));
            }
            rewrite.written += n;
        }
        let replaces = rewrite.replaces;
        self.rewrite = None;
        Poll::Ready(Ok(replaces))
    }

    /// Starts a rewrite if `buf` is hyper's parse-error response.
    fn start_rewrite(&mut self, buf: &[u8]) -> bool {
        if self.rewrite.is_none() {
            if let Some(bytes) = rewrite_parse_error(buf) {
                self.rewrite = Some(Rewrite {
                    bytes,
                    written: 0,
                    replaces: buf.len(),
                });
            }
        }
        self.rewrite.is_some()
    }
}

impl<T: AsyncWrite + Unpin> AsyncWrite for ProblemOnParseError<T> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        if self.start_rewrite(buf) {
            return self.poll_rewrite(cx);
        }
        Pin::new(&mut self.inner).poll_write(cx, buf)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        // hyper's automatic response is a head without a body: one buffer.
        if let [head] = bufs {
            if self.start_rewrite(head) {
                return self.poll_rewrite(cx);
            }
        }
        Pin::new(&mut self.inner).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        ready!(self.poll_rewrite(cx))?;
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        ready!(self.poll_rewrite(cx))?;
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

/// The problem+json body for a refusal the HTTP layer makes before any route sees the request
/// (see the module docs): 400 a malformed head, 414 a request target too long, 431 a head
/// too large. `None` for any other status.
pub fn protocol_problem(status: u16) -> Option<Vec<u8>> {
    let (slug, detail) = match status {
        400 => (
            "malformed-request",
            "the request line or a header is not valid HTTP/1.1; the connection is closed"
                .to_string(),
        ),
        414 => (
            "uri-too-long",
            "the request target is longer than the server accepts; send parameters in a body"
                .to_string(),
        ),
        431 => (
            "headers-too-large",
            format!(
                "the request line and headers exceed {} KiB; the connection is closed",
                MAX_HEADER_BYTES / 1024
            ),
        ),
        _ => return None,
    };
    let code = StatusCode::from_u16(status).ok()?;
    let problem = Problem {
        type_uri: format!("{TYPE_PREFIX}{slug}"),
        title: code.canonical_reason().unwrap_or("Error").to_string(),
        status,
        detail,
        instance: None,
        request_id: None,
    };
    serde_json::to_vec(&problem).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body_of(response: &[u8]) -> serde_json::Value {
        let text = std::str::from_utf8(response).unwrap();
        let (head, body) = text.split_once("\r\n\r\n").unwrap();
        let length: usize = head
            .lines()
            .find_map(|l| l.strip_prefix("content-length: "))
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(length, body.len());
        serde_json::from_str(body).unwrap()
    }

    #[test]
    fn hypers_own_refusals_get_a_problem_body_and_keep_their_other_headers() {
        for status in PARSE_ERROR_STATUSES {
            let head = format!(
                "HTTP/1.1 {status} Whatever\r\ncontent-length: 0\r\ndate: Sun, 20 Dec 2026 09:00:00 GMT\r\n\r\n"
            );
            let out = rewrite_parse_error(head.as_bytes()).expect("rewritten");
            let text = String::from_utf8(out.clone()).unwrap();
            assert!(text.starts_with(&format!("HTTP/1.1 {status} Whatever\r\n")));
            assert!(text.contains("\r\ndate: Sun, 20 Dec 2026"));
            assert!(text.contains("content-type: application/problem+json"));
            let problem = body_of(&out);
            assert_eq!(problem["status"], status);
            assert!(problem["detail"].as_str().unwrap().len() > 20);
        }
    }

    #[test]
    fn responses_that_are_not_hypers_refusals_are_left_alone() {
        let cases: [&[u8]; 5] = [
            b"HTTP/1.1 200 OK\r\ncontent-length: 0\r\n\r\n",
            b"HTTP/1.1 404 Not Found\r\ncontent-length: 0\r\n\r\n",
            b"HTTP/1.1 400 Bad Request\r\ncontent-type: application/problem+json\r\ncontent-length: 0\r\n\r\n",
            b"HTTP/1.1 400 Bad Request\r\ncontent-length: 12\r\n\r\n",
            b"HTTP/1.1 400 Bad Request\r\ncontent-length: 0\r\n",
        ];
        for head in cases {
            assert!(
                rewrite_parse_error(head).is_none(),
                "{}",
                String::from_utf8_lossy(head)
            );
        }
        assert!(rewrite_parse_error(b"{\"x\": 1}").is_none());
    }
}
