//! The remote actor process (`unload actor --zenoh-connect quic/HEAD:7447`): takes
//! the run's config from the head, joins it over Zenoh and plays like a local actor
//! (same [`unload_actors::actor::Actor`]); it never touches shared memory.

use std::sync::Arc;
use std::time::Duration;

use unload_replay::Shutdown;

use super::link::HeadLink;
use super::sink::ZenohSink;
use super::weights::ZenohWeightsIn;
use unload_launcher::processes::{ActorProcessSummary, ActorRole, run_actor_with};
use unload_launcher::training_config::TrainConfig;
use unload_launcher::zenoh_link::{CertRole, ZenohLink};

/// Joins the head on `link` as `role` (with actor `role.id`'s certificate on TLS) and plays until `shutdown`; `metrics` is
/// the `HOST:PORT` of this process's `/metrics` the head advertises (may be empty).
/// Waits up to `wait` for the head, the first weights, and the head after it is lost.
pub fn run_remote_actor(
    link: &ZenohLink,
    role: &ActorRole,
    metrics: String,
    shutdown: &Shutdown,
    wait: Duration,
) -> anyhow::Result<ActorProcessSummary> {
    unload_networks::device::set_cpu_threads(1);
    let link = Arc::new(HeadLink::connect(link, CertRole::Actor(role.id), wait)?);
    let config = TrainConfig::from_toml(&link.fetch_config(wait, shutdown)?)
        .map_err(|e| e.context("the head's config"))?;
    eprintln!(
        "actor {}: got the run's config from the head at {}",
        role.id, link.endpoint
    );
    let sink = ZenohSink::connect(
        link.clone(),
        &config,
        role.id,
        metrics,
        shutdown.clone(),
        wait,
    )?;
    let weights = ZenohWeightsIn::new(link, &config);
    run_actor_with(&config, role, shutdown, wait, sink, weights)
}
