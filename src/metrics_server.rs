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
