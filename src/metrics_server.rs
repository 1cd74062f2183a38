//! A minimal HTTP endpoint that serves the process's Prometheus metrics on
//! `GET /metrics` (text exposition format), for every role.

use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};

use prometheus::{Encoder, TextEncoder};

/// Binds `addr` (port 0 picks a free port) and serves the default registry from a
/// background thread. Returns the bound address.
pub fn spawn(addr: SocketAddr) -> anyhow::Result<SocketAddr> {
    let listener = TcpListener::bind(addr).map_err(|e| {
        anyhow::anyhow!("cannot serve metrics on {addr}: {e} (pick another --metrics-addr)")
    })?;
    let bound = listener.local_addr()?;
    std::thread::Builder::new()
        .name("metrics-http".into())
        .spawn(move || {
            for stream in listener.incoming().flatten() {
                // A broken client must not take the endpoint down.
                let _ = respond(stream);
            }
        })?;
    Ok(bound)
}

/// Serves the metrics on `addr` when one is given, saying where on stderr.
pub fn serve_if_asked(addr: Option<SocketAddr>) -> anyhow::Result<()> {
    if let Some(addr) = addr {
        eprintln!("metrics on http://{}/metrics", spawn(addr)?);
    }
    Ok(())
}

fn respond(mut stream: TcpStream) -> std::io::Result<()> {
    let mut request_line = String::new();
    BufReader::new(&stream).read_line(&mut request_line)?;
    let path = request_line.split_whitespace().nth(1).unwrap_or("");
    let (status, content_type, body) = if path == "/metrics" {
        let mut body = Vec::new();
        TextEncoder::new()
            .encode(&prometheus::gather(), &mut body)
            .map_err(std::io::Error::other)?;
        ("200 OK", TextEncoder::new().format_type().to_string(), body)
    } else {
        (
            "404 Not Found",
            "text/plain".to_string(),
            b"try /metrics\n".to_vec(),
        )
    };
    write!(
        stream,
        "HTTP/1.1 {status}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    )?;
    stream.write_all(&body)
}

#[cfg(test)]
mod tests {
    use std::io::Read;

    use super::*;

    fn get(addr: SocketAddr, path: &str) -> String {
        let mut stream = TcpStream::connect(addr).unwrap();
        write!(stream, "GET {path} HTTP/1.1\r\nHost: localhost\r\n\r\n").unwrap();
        let mut response = String::new();
        stream.read_to_string(&mut response).unwrap();
        response
    }

    #[test]
    fn serves_the_default_registry_as_prometheus_text() {
        let counter =
            prometheus::register_int_counter!("metrics_server_test_total", "A test counter")
                .unwrap();
        counter.inc_by(7);
        let addr = spawn("127.0.0.1:0".parse().unwrap()).unwrap();
        let response = get(addr, "/metrics");
        assert!(response.starts_with("HTTP/1.1 200 OK"), "{response}");
        assert!(response.contains("text/plain; version=0.0.4"), "{response}");
        assert!(
            response.contains("metrics_server_test_total 7"),
            "{response}"
        );
        assert!(get(addr, "/").starts_with("HTTP/1.1 404"));
    }

    #[test]
    fn a_taken_port_is_a_clear_error() {
        let taken = TcpListener::bind("127.0.0.1:0").unwrap();
        let error = spawn(taken.local_addr().unwrap()).unwrap_err().to_string();
        assert!(error.contains("cannot serve metrics"), "{error}");
    }
}
