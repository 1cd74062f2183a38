//! Remote roles over Zenoh: actors (and a learner) on other hosts join a run whose
//! replay and local roles share one host's iceoryx2 shared memory.
//!
//! - [`bridge`]: the head's end (`unload bridge`, started by `unload train
//!   --zenoh-listen`): serves the run's config and the newest weights, accepts remote
//!   actors and feeds their transitions into the replay through one iceoryx2
//!   [`unload_replay::transport::ipc::IpcSink`] per actor, so the replay counts
//!   inserts and loss per actor exactly as for local actors;
//! - [`sink`] and [`weights`]: a remote actor's ends (transitions out, weights in);
//! - [`actor`]: the remote actor process (`unload actor --zenoh-connect`);
//! - [`learner`]: the remote learner process (`unload learner --zenoh-connect`), its
//!   ends ([`learner_link`]) and the bridge's end ([`learner_host`]);
//! - [`wire`]: the messages of both protocols, each decoded and checked by its
//!   receiver.
//!
//! Every exchange is a Zenoh query to the head (key expressions under [`PREFIX`]), so
//! a remote actor is throttled by the replay's rate limiter like a local one, and an
//! answer tells it whether the head has its data.

pub mod access;
pub mod actor;
pub mod bridge;
mod bridge_metrics;
pub mod credentials;
mod forwarder;
pub mod learner;
pub mod learner_host;
pub mod learner_link;
pub mod link;
mod peers;
mod queries;
pub mod sink;
pub mod weights;
pub mod wire;

use std::time::Duration;

use anyhow::Context;
use serde_json::{Value, json};
use unload_launcher::zenoh_link::{CertRole, Protocol, ZenohLink};
use zenoh::{Session, Wait};

/// The key expressions of a run's bridge start with this.
pub const PREFIX: &str = "unload";

/// Key expression of a bridge service: `config`, `hello`, `chunk`, `weights` or
/// `learner/...`.
pub fn key(service: &str) -> String {
    format!("{PREFIX}/{service}")
}

/// Opens a session; Zenoh's own log goes to stderr when `RUST_LOG` asks for it (e.g.
/// `RUST_LOG=zenoh::net::routing::interceptor=trace` shows access control decisions).
fn open(config: zenoh::Config, what: &str) -> anyhow::Result<Session> {
    zenoh::try_init_log_from_env();
    zenoh::open(config)
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot open the Zenoh session ({what}): {e}"))
}

/// The most bytes of one Zenoh message a remote role takes (the largest is a weights
/// blob); the head takes at most its largest valid message.
pub const MAX_MESSAGE_BYTES: usize = 64 << 20;

/// Room for Zenoh's own headers in a message of the largest valid size (its limit is on
/// a whole message).
const ZENOH_OVERHEAD: usize = 64 << 10;

/// The Zenoh config of `role` on `link`: no scouting, only the link's protocol, a
/// message size limit, and on TLS the run's CA and `role`'s certificate both ways.
fn session_config(
    link: &ZenohLink,
    role: CertRole,
    max_message: usize,
) -> anyhow::Result<zenoh::Config> {
    let (mode, endpoints) = match role {
        CertRole::Head => ("router", "listen/endpoints"),
        _ => ("client", "connect/endpoints"),
    };
    let protocol = match link.protocol {
        Protocol::Quic => "quic",
        Protocol::Tcp => "tcp",
    };
    let mut settings: Vec<(String, Value)> = [
        ("mode", json!(mode)),
        (endpoints, json!([link.endpoint])),
        ("scouting/multicast/enabled", json!(false)),
        ("transport/link/protocols", json!([protocol])),
        ("transport/link/rx/max_message_size", json!(max_message)),
    ]
    .map(|(key, value)| (key.to_string(), value))
    .into();
    if let Some(credentials) = &link.credentials {
        let (cert_key, key_key) = if role == CertRole::Head {
            ("listen_certificate", "listen_private_key")
        } else {
            ("connect_certificate", "connect_private_key")
        };
        let path = |p: std::path::PathBuf| json!(p.display().to_string());
        for (key, value) in [
            ("root_ca_certificate", path(credentials.ca())),
            ("enable_mtls", json!(true)),
            ("close_link_on_expiration", json!(true)),
            (cert_key, path(credentials.cert(role))),
            (key_key, path(credentials.key(role))),
        ] {
            settings.push((format!("transport/link/tls/{key}"), value));
        }
    }
    let mut config = zenoh::Config::default();
    for (key, value) in settings {
        config
            .insert_json5(&key, &value.to_string())
            .map_err(|e| anyhow::anyhow!("zenoh config {key} = {value}: {e}"))?;
    }
    Ok(config)
}

/// The head's session: a Zenoh router listening on `link`, taking messages of at most
/// `max_message` bytes, under `access` (its `access_control` section, see
/// [`access::access_control`]).
pub fn listen(link: &ZenohLink, max_message: usize, access: Value) -> anyhow::Result<Session> {
    let mut config = session_config(link, CertRole::Head, max_message)?;
    config
        .insert_json5("access_control", &access.to_string())
        .map_err(|e| anyhow::anyhow!("zenoh access control: {e}"))?;
    link.warn_if_plaintext("bridge");
    open(config, &format!("listening on {}", link.endpoint))
}

/// A remote role's session: a Zenoh client of the head on `link` as `role` (its
/// certificate on TLS), waiting up to `wait` for it; Zenoh reconnects it when the
/// link breaks.
pub fn connect(link: &ZenohLink, role: CertRole, wait: Duration) -> anyhow::Result<Session> {
    let mut config = session_config(link, role, MAX_MESSAGE_BYTES)?;
    config
        .insert_json5("connect/timeout_ms", &wait.as_millis().to_string())
        .map_err(|e| anyhow::anyhow!("zenoh config connect/timeout_ms: {e}"))?;
    link.warn_if_plaintext(&role.common_name());
    open(config, &format!("connecting to {}", link.endpoint)).context(
        "is the head running `unload train --zenoh-listen`, with the same credentials' CA?",
    )
}

#[cfg(test)]
mod tests {
    use unload_launcher::training_config::TrainConfig;

    #[test]
    fn the_paper_networks_weights_fit_the_message_limit() {
        let config = TrainConfig::preset("paper").unwrap();
        let learner = unload_learner::Learner::new(config.learner).unwrap();
        let bytes = learner.policy_weights().unwrap().to_bytes().len();
        assert!(
            bytes + super::ZENOH_OVERHEAD <= super::MAX_MESSAGE_BYTES,
            "{bytes} bytes"
        );
    }
}
