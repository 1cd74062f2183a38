//! What a supervisor reads from a child's output, each pipe on a thread of its own
//! (the pipes block): its stderr copied into a log file, with each metrics endpoint it
//! announces ([`metrics_line`]), and the last line of its stdout (a role's summary).

use std::io::{BufRead, BufReader, Read, Write};

/// A metrics endpoint announced on a child's stderr.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Announced<'a> {
    /// The child's own `HOST:PORT` (a [`metrics_line`]).
    Own(&'a str),
    /// A remote actor's id and `HOST:PORT`, announced by the bridge that admitted it
    /// (`remote actor ID ` and a [`metrics_line`]).
    RemoteActor(u32, &'a str),
}

/// The line a role prints to stderr once it serves its metrics on `addr`; the
/// launcher (and tests) read the address back with [`metrics_address`].
pub fn metrics_line(addr: impl std::fmt::Display) -> String {
    format!("metrics on http://{addr}/metrics")
}

/// The `HOST:PORT` of a [`metrics_line`].
pub fn metrics_address(line: &str) -> Option<&str> {
    line.strip_prefix("metrics on http://")?
        .strip_suffix("/metrics")
}

/// The endpoint a stderr line announces, if any.
pub fn announced(line: &str) -> Option<Announced<'_>> {
    if let Some(addr) = metrics_address(line) {
        return Some(Announced::Own(addr));
    }
    let (id, rest) = line.strip_prefix("remote actor ")?.split_once(' ')?;
    Some(Announced::RemoteActor(
        id.parse().ok()?,
        metrics_address(rest)?,
    ))
}

/// Calls `each` with every line of `pipe` (bytes that are not UTF-8 replaced) until the
/// child closes it. Reading goes on to the end whatever a line holds: a child whose
/// pipe closed early would die of EPIPE at its next print.
fn for_each_line(pipe: impl Read, mut each: impl FnMut(&str)) {
    let mut reader = BufReader::new(pipe);
    let mut line = Vec::new();
    loop {
        line.clear();
        match reader.read_until(b'\n', &mut line) {
            Ok(0) => return,
            Ok(_) => {
                let text = String::from_utf8_lossy(&line);
                each(text.trim_end_matches(['\n', '\r']));
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(_) => return,
        }
    }
}

/// Copies `stderr` to `log` line by line until the child closes it, calling `on` with
/// each endpoint a line announces.
pub fn copy_stderr(stderr: impl Read, log: &mut impl Write, mut on: impl FnMut(Announced<'_>)) {
    for_each_line(stderr, |line| {
        if let Some(endpoint) = announced(line) {
            on(endpoint);
        }
        let _ = writeln!(log, "{line}");
    });
    let _ = log.flush();
}

/// The last non-empty line of `stdout`, read until the child closes it.
pub fn last_line(stdout: impl Read) -> String {
    let mut last = String::new();
    for_each_line(stdout, |line| {
        if !line.trim().is_empty() {
            last = line.to_string();
        }
    });
    last
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_log_gets_every_line_and_the_endpoints_are_reported() {
        let stderr = format!(
            "starting\n{}\nremote actor 7 {}\nremote actor x {}\n",
            metrics_line("127.0.0.1:9100"),
            metrics_line("10.0.0.5:9102"),
            metrics_line("10.0.0.6:9102")
        );
        let (mut log, mut seen) = (Vec::new(), Vec::new());
        copy_stderr(stderr.as_bytes(), &mut log, |a| seen.push(format!("{a:?}")));
        assert_eq!(String::from_utf8(log).unwrap(), stderr);
        assert_eq!(
            seen,
            [
                "Own(\"127.0.0.1:9100\")",
                "RemoteActor(7, \"10.0.0.5:9102\")"
            ]
        );
    }

    #[test]
    fn a_line_that_is_not_utf8_does_not_end_the_reading() {
        let stderr = b"bad \xff byte\nmetrics on http://127.0.0.1:1/metrics\n";
        let (mut log, mut seen) = (Vec::new(), 0);
        copy_stderr(&stderr[..], &mut log, |_| seen += 1);
        assert_eq!(seen, 1);
        assert_eq!(String::from_utf8(log).unwrap().lines().count(), 2);
        assert_eq!(last_line(&b"\xff\nlast\n"[..]), "last");
    }

    #[test]
    fn the_last_line_skips_blank_ones() {
        assert_eq!(last_line("a\n{\"b\":1}\n\n  \n".as_bytes()), "{\"b\":1}");
        assert_eq!(last_line("".as_bytes()), "");
    }
}
