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

pub mod actor;
pub mod bridge;
mod bridge_metrics;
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
use zenoh::{Session, Wait};

/// The key expressions of a run's bridge start with this.
pub const PREFIX: &str = "unload";

/// Key expression of a bridge service: `config`, `hello`, `chunk`, `weights` or
/// `learner/...`.
pub fn key(service: &str) -> String {
    format!("{PREFIX}/{service}")
}

fn open(config: zenoh::Config, what: &str) -> anyhow::Result<Session> {
    zenoh::open(config)
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot open the Zenoh session ({what}): {e}"))
}

fn base_config(mode: &str, endpoints_key: &str, endpoint: &str) -> anyhow::Result<zenoh::Config> {
    let mut config = zenoh::Config::default();
    let endpoint = serde_json::to_string(&[endpoint])?;
    for (key, value) in [
        ("mode", format!("\"{mode}\"")),
        (endpoints_key, endpoint),
        ("scouting/multicast/enabled", "false".into()),
    ] {
        config
            .insert_json5(key, &value)
            .map_err(|e| anyhow::anyhow!("zenoh config {key} = {value}: {e}"))?;
    }
    Ok(config)
}

/// The head's session: a Zenoh router listening on `endpoint` (e.g. `tcp/0.0.0.0:7447`).
pub fn listen(endpoint: &str) -> anyhow::Result<Session> {
    let config = base_config("router", "listen/endpoints", endpoint)?;
    open(config, &format!("listening on {endpoint}"))
}

/// A remote role's session: a Zenoh client of the head at `endpoint` (e.g.
/// `tcp/head:7447`), waiting up to `wait` for it; Zenoh reconnects it when the
/// link breaks.
pub fn connect(endpoint: &str, wait: Duration) -> anyhow::Result<Session> {
    let mut config = base_config("client", "connect/endpoints", endpoint)?;
    config
        .insert_json5("connect/timeout_ms", &wait.as_millis().to_string())
        .map_err(|e| anyhow::anyhow!("zenoh config connect/timeout_ms: {e}"))?;
    open(config, &format!("connecting to {endpoint}"))
        .context("is the head running `unload train --zenoh-listen`?")
}
