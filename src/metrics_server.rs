//! The HTTP endpoint that serves the process's Prometheus metrics on
//! `GET /metrics` (text exposition format), for every role.
//!
//! It runs hyper (HTTP/1) on a small tokio runtime of its own, in a background
//! thread, so the synchronous callers need no runtime. Each connection is its
//! own task with a header read timeout, a bound on the header size and an
//! overall time limit. Every connection is accepted at once; past
//! `MAX_CONNECTIONS` the oldest open one is hung up on, so idle or slow clients
//! can neither keep a scrape waiting nor grow memory (a scrape takes
//! milliseconds: the oldest connections are the stalled ones).

use std::collections::VecDeque;
use std::convert::Infallible;
use std::net::SocketAddr;
use std::time::Duration;

use anyhow::Context;
use http_body_util::Full;
use hyper::body::Bytes;
use hyper::header::{ALLOW, CONTENT_TYPE, HeaderValue};
use hyper::server::conn::http1;
use hyper::service::service_fn;
use hyper::{Method, Request, Response, StatusCode};
use hyper_util::rt::{TokioIo, TokioTimer};
use prometheus::{Encoder, TEXT_FORMAT, TextEncoder};
use tokio::net::{TcpListener, TcpStream};
use tokio::task::AbortHandle;

/// A client must send a request's whole head within this, or is hung up on.
const HEADER_READ_TIMEOUT: Duration = Duration::from_secs(5);
/// No connection lives longer than this, however busy.
const CONNECTION_TIMEOUT: Duration = Duration::from_secs(30);
/// The largest request head (request line and headers) read, in bytes.
const MAX_HEAD_BYTES: usize = 16 * 1024;
/// Connections open at once; a new one past this closes the oldest.
const MAX_CONNECTIONS: usize = 256;
/// Pause after a failed accept (e.g. out of file descriptors) before the next.
const ACCEPT_BACKOFF: Duration = Duration::from_millis(100);

/// Binds `addr` (port 0 picks a free port) and serves the default Prometheus
/// registry from a background thread for the life of the process. Returns the
/// bound address.
pub fn spawn(addr: SocketAddr) -> anyhow::Result<SocketAddr> {
    let listener = std::net::TcpListener::bind(addr).map_err(|e| {
        anyhow::anyhow!("cannot serve metrics on {addr}: {e} (pick another --metrics-addr)")
    })?;
    let bound = listener.local_addr()?;
    listener.set_nonblocking(true)?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the metrics runtime")?;
    let listener = {
        let _runtime = runtime.enter();
        TcpListener::from_std(listener)?
    };
    std::thread::Builder::new()
        .name("metrics-http".into())
        .spawn(move || runtime.block_on(serve(listener)))
        .context("cannot start the metrics thread")?;
    Ok(bound)
}

/// Serves the metrics on `addr` when one is given, printing
/// `metrics on http://{bound}/metrics` to stderr; returns the bound address.
pub fn serve_if_asked(addr: Option<SocketAddr>) -> anyhow::Result<Option<SocketAddr>> {
    let Some(addr) = addr else { return Ok(None) };
    let bound = spawn(addr)?;
    eprintln!("{}", unload_launcher::supervisor::metrics_line(bound));
    Ok(Some(bound))
}

/// Accepts connections for ever, each served by its own task; past
/// `MAX_CONNECTIONS` open ones, the oldest is closed.
async fn serve(listener: TcpListener) {
    let mut open: VecDeque<AbortHandle> = VecDeque::new();
    loop {
        match listener.accept().await {
            Ok((stream, _)) => {
                open.retain(|task| !task.is_finished());
                if open.len() >= MAX_CONNECTIONS
                    && let Some(oldest) = open.pop_front()
                {
                    oldest.abort();
                }
                open.push_back(tokio::spawn(serve_connection(stream)).abort_handle());
            }
            Err(e) => {
                eprintln!("metrics: cannot accept a connection: {e}");
                tokio::time::sleep(ACCEPT_BACKOFF).await;
            }
        }
    }
}

/// Serves one connection.
async fn serve_connection(stream: TcpStream) {
    let connection = http1::Builder::new()
        .timer(TokioTimer::new())
        .header_read_timeout(HEADER_READ_TIMEOUT)
        .max_buf_size(MAX_HEAD_BYTES)
        .serve_connection(
            TokioIo::new(stream),
            service_fn(|request| std::future::ready(Ok::<_, Infallible>(respond(&request)))),
        );
    // A client's errors and timeouts end its connection only.
    let _ = tokio::time::timeout(CONNECTION_TIMEOUT, connection).await;
}

/// The response to one request: the metrics on `/metrics` (any query), else an error.
fn respond<B>(request: &Request<B>) -> Response<Full<Bytes>> {
    if request.uri().path() != "/metrics" {
        return plain(StatusCode::NOT_FOUND, "try /metrics\n".into());
    }
    if !matches!(*request.method(), Method::GET | Method::HEAD) {
        let mut response = plain(StatusCode::METHOD_NOT_ALLOWED, "use GET or HEAD\n".into());
        response
            .headers_mut()
            .insert(ALLOW, HeaderValue::from_static("GET, HEAD"));
        return response;
    }
    let mut body = Vec::new();
    match TextEncoder::new().encode(&prometheus::gather(), &mut body) {
        // For HEAD, hyper sends the headers (content-length included) without the body.
        Ok(()) => reply(StatusCode::OK, TEXT_FORMAT, body.into()),
        Err(e) => plain(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("cannot encode the metrics: {e}\n").into(),
        ),
    }
}

/// A plain-text response.
fn plain(status: StatusCode, body: Bytes) -> Response<Full<Bytes>> {
    reply(status, "text/plain; charset=utf-8", body)
}

/// A response of `content_type`.
fn reply(status: StatusCode, content_type: &'static str, body: Bytes) -> Response<Full<Bytes>> {
    let mut response = Response::new(Full::new(body));
    *response.status_mut() = status;
    response
        .headers_mut()
        .insert(CONTENT_TYPE, HeaderValue::from_static(content_type));
    response
}

#[cfg(test)]
mod tests {
    use std::io::{ErrorKind, Read, Write};
    use std::net::{SocketAddr, TcpListener, TcpStream};
    use std::time::Duration;

    use super::{HEADER_READ_TIMEOUT, MAX_HEAD_BYTES, spawn};

    /// A healthy server answers within this. It is shorter than the header
    /// timeout, so a server held up by another client's idle connection misses it.
    fn deadline() -> Duration {
        HEADER_READ_TIMEOUT / 2
    }

    fn server() -> SocketAddr {
        spawn("127.0.0.1:0".parse().unwrap()).unwrap()
    }

    fn connect(addr: SocketAddr) -> TcpStream {
        let stream = TcpStream::connect(addr).unwrap();
        stream.set_read_timeout(Some(deadline())).unwrap();
        stream.set_write_timeout(Some(deadline())).unwrap();
        stream
    }

    fn request(method: &str, target: &str) -> String {
        format!(
            "{method} {target} HTTP/1.1\r\nHost: localhost\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
        )
    }

    /// Sends `request` and reads the whole response: (head, lowercased; body).
    fn exchange(addr: SocketAddr, request: &str) -> (String, Vec<u8>) {
        let mut stream = connect(addr);
        stream.write_all(request.as_bytes()).unwrap();
        let mut response = Vec::new();
        stream
            .read_to_end(&mut response)
            .unwrap_or_else(|e| panic!("no whole response to {request:?} in time: {e}"));
        let end = response
            .windows(4)
            .position(|w| w == b"\r\n\r\n")
            .unwrap_or_else(|| panic!("no head in {:?}", String::from_utf8_lossy(&response)));
        let head = String::from_utf8(response[..end].to_vec()).unwrap();
        (head.to_lowercase(), response[end + 4..].to_vec())
    }

    fn content_length(head: &str) -> usize {
        let line = head.lines().find(|l| l.starts_with("content-length:"));
        let line = line.unwrap_or_else(|| panic!("no content-length in {head}"));
        line["content-length:".len()..].trim().parse().unwrap()
    }

    fn assert_serves_metrics(addr: SocketAddr) {
        let (head, _) = exchange(addr, &request("GET", "/metrics"));
        assert!(head.starts_with("http/1.1 200 ok"), "{head}");
    }

    #[test]
    fn serves_the_default_registry_as_prometheus_text() {
        let counter =
            prometheus::register_int_counter!("metrics_server_test_total", "A test counter")
                .unwrap();
        counter.inc_by(7);
        let addr = server();
        for target in ["/metrics", "/metrics?name[]=metrics_server_test_total"] {
            let (head, body) = exchange(addr, &request("GET", target));
            assert!(head.starts_with("http/1.1 200 ok"), "{target}: {head}");
            assert!(
                head.contains("content-type: text/plain; version=0.0.4"),
                "{target}: {head}"
            );
            let body = String::from_utf8(body).unwrap();
            assert!(body.contains("metrics_server_test_total 7"), "{body}");
        }
    }

    #[test]
    fn a_body_larger_than_the_head_limit_is_sent_whole() {
        let wide = prometheus::register_int_counter_vec!(
            "metrics_server_test_wide_total",
            "A counter with many series",
            &["n"]
        )
        .unwrap();
        for n in 0..MAX_HEAD_BYTES / 10 {
            wide.with_label_values(&[n.to_string()]).inc();
        }
        let (head, body) = exchange(server(), &request("GET", "/metrics"));
        assert!(body.len() > 2 * MAX_HEAD_BYTES, "{}", body.len());
        assert_eq!(content_length(&head), body.len(), "{head}");
        let last = format!("n=\"{}\"}} 1", MAX_HEAD_BYTES / 10 - 1);
        assert!(String::from_utf8(body).unwrap().contains(&last));
    }

    #[test]
    fn other_paths_are_not_found() {
        let addr = server();
        for target in ["/", "/metricsx", "/metrics/"] {
            let (head, _) = exchange(addr, &request("GET", target));
            assert!(head.starts_with("http/1.1 404"), "{target}: {head}");
        }
    }

    #[test]
    fn other_methods_are_not_allowed() {
        let addr = server();
        for method in ["POST", "PUT", "DELETE"] {
            let (head, _) = exchange(addr, &request(method, "/metrics"));
            assert!(head.starts_with("http/1.1 405"), "{method}: {head}");
            assert!(head.contains("\r\nallow: get, head"), "{method}: {head}");
        }
    }

    #[test]
    fn head_sends_the_headers_without_the_body() {
        let (head, body) = exchange(server(), &request("HEAD", "/metrics"));
        assert!(head.starts_with("http/1.1 200 ok"), "{head}");
        assert!(head.contains("content-type: text/plain; version=0.0.4"));
        assert!(content_length(&head) > 0, "{head}");
        assert!(body.is_empty(), "{}", String::from_utf8_lossy(&body));
    }

    #[test]
    fn an_idle_connection_neither_blocks_others_nor_stays_open() {
        let addr = server();
        let mut idle = TcpStream::connect(addr).unwrap();
        assert_serves_metrics(addr);
        // The server hangs up on the idle client once the header timeout has passed.
        idle.set_read_timeout(Some(HEADER_READ_TIMEOUT * 3))
            .unwrap();
        match idle.read(&mut [0; 64]) {
            Ok(0) => {}
            Err(e) if e.kind() == ErrorKind::ConnectionReset => {}
            other => panic!("the idle connection was not closed: {other:?}"),
        }
    }

    #[test]
    fn a_scrape_is_answered_within_a_second_while_300_idle_clients_are_connected() {
        let addr = server();
        let mut idle: Vec<_> = (0..300)
            .map(|_| TcpStream::connect(addr).unwrap())
            .collect();
        for _ in 0..3 {
            let mut scrape = TcpStream::connect(addr).unwrap();
            scrape
                .set_read_timeout(Some(Duration::from_secs(1)))
                .unwrap();
            scrape
                .write_all(request("GET", "/metrics").as_bytes())
                .unwrap();
            let mut response = String::new();
            scrape
                .read_to_string(&mut response)
                .unwrap_or_else(|e| panic!("no answer within 1 s: {e}"));
            assert!(response.starts_with("HTTP/1.1 200 OK"), "{response}");
        }
        // The oldest idle clients were hung up on to make room, long before the
        // header timeout.
        let first = &mut idle[0];
        first.set_read_timeout(Some(deadline())).unwrap();
        match first.read(&mut [0; 64]) {
            Ok(0) => {}
            Err(e) if e.kind() == ErrorKind::ConnectionReset => {}
            other => panic!("the oldest idle connection is still open: {other:?}"),
        }
    }

    #[test]
    fn an_oversized_request_head_is_cut_off() {
        let addr = server();
        // Past our limit but under hyper's default one; and huge.
        for size in [4 * MAX_HEAD_BYTES, 2 << 20] {
            let mut stream = connect(addr);
            // The server may hang up before it is all sent.
            let _ = stream.write_all(&vec![b'a'; size]);
            let mut response = Vec::new();
            match stream.read_to_end(&mut response) {
                Ok(_) => {
                    let response = String::from_utf8_lossy(&response);
                    assert!(
                        response.is_empty() || response.starts_with("HTTP/1.1 4"),
                        "{size} bytes: {response}"
                    );
                }
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    panic!("{size} bytes: the server neither answered nor hung up")
                }
                Err(_) => {}
            }
            assert_serves_metrics(addr);
        }
    }

    #[test]
    fn a_taken_port_is_a_clear_error() {
        let taken = TcpListener::bind("127.0.0.1:0").unwrap();
        let error = spawn(taken.local_addr().unwrap()).unwrap_err().to_string();
        assert!(error.contains("cannot serve metrics"), "{error}");
        assert!(error.contains("--metrics-addr"), "{error}");
    }
}
