//! What a role is told about its Zenoh link, checked before any role starts: the
//! endpoint (`quic/HOST:PORT`: QUIC, whose TLS 1.3 takes the run's certificates both
//! ways; or `tcp/HOST:PORT` on loopback), the run's credentials (`unload certs`) and
//! each role's certificate in them, and whether plain TCP off loopback is allowed
//! (`--insecure-plaintext`).
//!
//! Zenoh's `tls/` link is not offered: it reads and writes one rustls stream from two
//! tasks at once through an `UnsafeCell` (eclipse-zenoh/zenoh#2557), and under load it
//! corrupted memory here. Its QUIC link keeps a send and a receive stream apart.

use std::net::IpAddr;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

use unload_types::Shown;

/// The longest endpoint accepted.
const MAX_ENDPOINT: usize = 256;
/// The largest certificate or key file accepted.
const MAX_PEM_BYTES: u64 = 64 * 1024;
/// How to make credentials, for error messages.
pub const MAKE_CREDENTIALS: &str =
    "make the run's credentials with `unload certs --out DIR --actors N` (see docs/security.md)";

/// A role's certificate: its file names in the credentials and its common name, which
/// the head's access control reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CertRole {
    /// The head's bridge (the TLS server).
    Head,
    /// Remote actor `id`: it may send only as that id.
    Actor(u32),
    /// The remote learner.
    Learner,
}

impl CertRole {
    /// The certificate's common name (and file stem): `head`, `actor-3`, `learner`.
    pub fn common_name(self) -> String {
        match self {
            Self::Head => "head".into(),
            Self::Actor(id) => format!("actor-{id}"),
            Self::Learner => "learner".into(),
        }
    }
}

/// A run's credentials directory, as `unload certs` writes it: `ca.crt` (the run's
/// CA), and `ROLE.crt` with `ROLE.key` per role; `ca.key` stays with the operator.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Credentials {
    /// The directory (absolute).
    pub dir: PathBuf,
}

impl Credentials {
    /// The CA certificate every role trusts.
    pub fn ca(&self) -> PathBuf {
        self.dir.join("ca.crt")
    }

    /// The CA's private key (only `unload certs` reads it).
    pub fn ca_key(&self) -> PathBuf {
        self.dir.join("ca.key")
    }

    /// `role`'s certificate.
    pub fn cert(&self, role: CertRole) -> PathBuf {
        self.dir.join(format!("{}.crt", role.common_name()))
    }

    /// `role`'s private key.
    pub fn key(&self, role: CertRole) -> PathBuf {
        self.dir.join(format!("{}.key", role.common_name()))
    }

    /// Checks that `role`'s files are there, look like PEM, and that its key is readable
    /// by its owner only.
    pub fn check(&self, role: CertRole) -> anyhow::Result<()> {
        let what = role.common_name();
        check_pem(&self.ca(), "CERTIFICATE", "the run's CA certificate")?;
        check_pem(
            &self.cert(role),
            "CERTIFICATE",
            &format!("{what}'s certificate"),
        )?;
        let key = self.key(role);
        check_pem(&key, "PRIVATE KEY", &format!("{what}'s private key"))?;
        let mode = std::fs::metadata(&key)?.permissions().mode();
        anyhow::ensure!(
            mode & 0o077 == 0,
            "{} is readable by others (mode {:04o}): `chmod 600 {}`",
            key.display(),
            mode & 0o777,
            key.display()
        );
        Ok(())
    }
}

fn check_pem(path: &Path, label: &str, what: &str) -> anyhow::Result<()> {
    let size = std::fs::metadata(path)
        .map_err(|e| anyhow::anyhow!("{what} {}: {e}; {MAKE_CREDENTIALS}", path.display()))?
        .len();
    anyhow::ensure!(
        size <= MAX_PEM_BYTES,
        "{what} {} is {size} bytes; a PEM file of one {label} is far smaller",
        path.display()
    );
    let text = std::fs::read_to_string(path)
        .map_err(|e| anyhow::anyhow!("{what} {}: {e}", path.display()))?;
    anyhow::ensure!(
        text.contains(&format!("-----BEGIN {label}-----")),
        "{what} {} holds no PEM {label}; {MAKE_CREDENTIALS}",
        path.display()
    );
    Ok(())
}

/// The transport of an endpoint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Protocol {
    /// QUIC: TLS 1.3 with client certificates both ways (mutual TLS).
    Quic,
    /// Plain TCP: no authentication, no encryption.
    Tcp,
}

/// A checked Zenoh endpoint with what its link needs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ZenohLink {
    /// The endpoint as Zenoh reads it, e.g. `quic/head:7447`.
    pub endpoint: String,
    /// Its transport.
    pub protocol: Protocol,
    /// Its host (a name or an address).
    pub host: String,
    /// Its port.
    pub port: u16,
    /// The run's credentials (TLS only).
    pub credentials: Option<Credentials>,
    /// Plain TCP off loopback was allowed explicitly.
    pub insecure_plaintext: bool,
}

impl ZenohLink {
    /// Parses and checks `endpoint` with the credentials in `tls` (a directory made by
    /// `unload certs`) for `role`; plain TCP off loopback needs `insecure_plaintext`.
    pub fn parse(
        endpoint: &str,
        tls: Option<&Path>,
        insecure_plaintext: bool,
        role: CertRole,
    ) -> anyhow::Result<Self> {
        let shown = Shown(endpoint);
        anyhow::ensure!(
            endpoint.len() <= MAX_ENDPOINT,
            "Zenoh endpoint {shown} is longer than {MAX_ENDPOINT} bytes"
        );
        let usage =
            "write it as quic/HOST:PORT (or tcp/HOST:PORT on loopback), e.g. quic/head:7447";
        let (protocol, address) = match endpoint.split_once('/') {
            Some(("quic", address)) => (Protocol::Quic, address),
            Some(("tcp", address)) => (Protocol::Tcp, address),
            Some(("tls", _)) => anyhow::bail!(
                "Zenoh endpoint {shown}: Zenoh's tls/ link is unsound (eclipse-zenoh/zenoh#2557); \
                 use quic/, TLS 1.3 with the same credentials"
            ),
            _ => anyhow::bail!("Zenoh endpoint {shown} is not quic/ or tcp/: {usage}"),
        };
        let (host, port) = address
            .rsplit_once(':')
            .ok_or_else(|| anyhow::anyhow!("Zenoh endpoint {shown} has no :PORT: {usage}"))?;
        let port: u16 =
            port.parse().ok().filter(|p| *p > 0).ok_or_else(|| {
                anyhow::anyhow!("Zenoh endpoint {shown}: the port must be 1..=65535")
            })?;
        let valid_host = !host.is_empty()
            && host
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-.:[]_".contains(c));
        anyhow::ensure!(
            valid_host,
            "Zenoh endpoint {shown} has no valid host: {usage}"
        );
        let credentials = match (protocol, tls) {
            (Protocol::Quic, Some(dir)) => {
                let dir = std::path::absolute(dir)?;
                let credentials = Credentials { dir };
                credentials.check(role)?;
                Some(credentials)
            }
            (Protocol::Quic, None) => anyhow::bail!(
                "{shown} is a mutual TLS endpoint: pass the run's credentials with --tls DIR; {MAKE_CREDENTIALS}"
            ),
            (Protocol::Tcp, Some(_)) => {
                anyhow::bail!("--tls is for quic/ endpoints: use quic/{address} instead of {shown}")
            }
            (Protocol::Tcp, None) => None,
        };
        anyhow::ensure!(
            !(insecure_plaintext && protocol == Protocol::Quic),
            "--insecure-plaintext is for tcp/ endpoints; {shown} is mutual TLS"
        );
        let link = Self {
            endpoint: endpoint.to_string(),
            protocol,
            host: host.to_string(),
            port,
            credentials,
            insecure_plaintext,
        };
        anyhow::ensure!(
            !link.is_plaintext_off_loopback() || insecure_plaintext,
            "{shown} is plain TCP off loopback: anyone who reaches it could join the run, read \
             its config and send it data. {MAKE_CREDENTIALS} and use quic/{address} with --tls DIR, \
             or pass --insecure-plaintext on a network you trust"
        );
        Ok(link)
    }

    /// Whether the host is this machine's loopback.
    pub fn is_loopback(&self) -> bool {
        let host = self.host.trim_start_matches('[').trim_end_matches(']');
        host == "localhost" || host.parse::<IpAddr>().is_ok_and(|ip| ip.is_loopback())
    }

    /// The command-line arguments that hand this link to a role: `flag` (e.g.
    /// `--zenoh-listen`) with the endpoint, then `--tls` or `--insecure-plaintext`.
    pub fn args(&self, flag: &str) -> Vec<String> {
        let mut args = vec![flag.to_string(), self.endpoint.clone()];
        if let Some(credentials) = &self.credentials {
            args.extend(["--tls".to_string(), credentials.dir.display().to_string()]);
        }
        if self.insecure_plaintext {
            args.push("--insecure-plaintext".into());
        }
        args
    }

    /// Whether this link is plain TCP to another machine (allowed only with
    /// `--insecure-plaintext`).
    pub fn is_plaintext_off_loopback(&self) -> bool {
        self.protocol == Protocol::Tcp && !self.is_loopback()
    }

    /// Logs, when it is so, that this link is plain TCP off loopback.
    pub fn warn_if_plaintext(&self, role: &str) {
        if self.is_plaintext_off_loopback() {
            eprintln!(
                "{role}: WARNING: {} is plain TCP off loopback (--insecure-plaintext): no peer is \
                 authenticated and nothing is encrypted",
                self.endpoint
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(endpoint: &str, insecure: bool) -> anyhow::Result<ZenohLink> {
        ZenohLink::parse(endpoint, None, insecure, CertRole::Head)
    }

    #[test]
    fn plain_tcp_is_for_loopback_unless_allowed() {
        for loopback in ["tcp/127.0.0.1:7447", "tcp/localhost:1", "tcp/[::1]:7447"] {
            assert!(parse(loopback, false).unwrap().is_loopback(), "{loopback}");
        }
        for outside in ["tcp/0.0.0.0:7447", "tcp/10.0.0.2:7447", "tcp/head:7447"] {
            let error = parse(outside, false).unwrap_err().to_string();
            assert!(error.contains("unload certs"), "{outside}: {error}");
            assert!(parse(outside, true).is_ok(), "{outside}");
        }
    }

    #[test]
    fn bad_endpoints_say_what_is_wrong() {
        for (endpoint, says) in [
            ("udp/127.0.0.1:7447", "not quic/ or tcp/"),
            ("tls/127.0.0.1:7447", "zenoh#2557"),
            ("tcp/127.0.0.1", "no :PORT"),
            ("tcp/127.0.0.1:0", "1..=65535"),
            ("tcp/127.0.0.1:99999", "1..=65535"),
            ("tcp/:7447", "no valid host"),
            ("tcp/a\nb:7447", "no valid host"),
            ("quic/head:7447", "--tls DIR"),
        ] {
            let error = parse(endpoint, false).unwrap_err().to_string();
            assert!(error.contains(says), "{endpoint}: {error}");
        }
        let long = format!("tcp/{}:1", "a".repeat(300));
        assert!(
            parse(&long, false)
                .unwrap_err()
                .to_string()
                .contains("longer")
        );
    }

    #[test]
    fn credentials_must_be_there_and_keys_private() {
        let dir = std::env::temp_dir().join(format!("unload-link-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let tls = |role| ZenohLink::parse("quic/head:7447", Some(&dir), false, role);
        assert!(
            tls(CertRole::Head)
                .unwrap_err()
                .to_string()
                .contains("ca.crt")
        );
        let pem = |label: &str| format!("-----BEGIN {label}-----\nAA\n-----END {label}-----\n");
        std::fs::write(dir.join("ca.crt"), pem("CERTIFICATE")).unwrap();
        std::fs::write(dir.join("actor-3.crt"), pem("CERTIFICATE")).unwrap();
        std::fs::write(dir.join("actor-3.key"), pem("PRIVATE KEY")).unwrap();
        std::fs::set_permissions(dir.join("actor-3.key"), PermissionsExt::from_mode(0o644))
            .unwrap();
        let error = tls(CertRole::Actor(3)).unwrap_err().to_string();
        assert!(error.contains("chmod 600"), "{error}");
        std::fs::set_permissions(dir.join("actor-3.key"), PermissionsExt::from_mode(0o600))
            .unwrap();
        let link = tls(CertRole::Actor(3)).unwrap();
        assert_eq!(link.args("--zenoh-connect")[2], "--tls");
        let error = tls(CertRole::Actor(4)).unwrap_err().to_string();
        assert!(error.contains("actor-4.crt"), "{error}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
