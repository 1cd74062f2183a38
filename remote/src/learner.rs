//! The remote learner process (`unload learner --zenoh-connect quic/HEAD:7447`, e.g.
//! on a GPU node): takes the run's config from the head, trains with the same
//! [`unload_learner::learning_loop::LearnerLoop`] as a local learner over the head's replay
//! (through the bridge), publishes its weights to the head, and keeps its own
//! checkpoints, metrics and evaluations in its `--out`.

use std::sync::Arc;
use std::time::Duration;

use unload_replay::Shutdown;

use super::learner_link::{LearnerLink, ZenohLearner, ZenohWeightsOut};
use super::link::HeadLink;
use unload_launcher::processes::{LearnerRole, run_learner_with};
use unload_launcher::training_config::TrainConfig;
use unload_launcher::zenoh_link::{CertRole, ZenohLink};
use unload_learner::learning_loop::TrainSummary;

/// Trains as `role` from the replay of the head on `link` until the system has
/// taken the schedule's env steps or `shutdown`; see [`run_learner_with`]. Waits up
/// to `wait` for the head (also when it goes silent later).
pub fn run_remote_learner(
    link: &ZenohLink,
    role: &LearnerRole,
    shutdown: &Shutdown,
    wait: Duration,
) -> anyhow::Result<TrainSummary> {
    let link = Arc::new(HeadLink::connect(link, CertRole::Learner, wait)?);
    let config = TrainConfig::from_toml(&link.fetch_config(wait, shutdown)?)
        .map_err(|e| e.context("the head's config"))?;
    eprintln!(
        "learner: got the run's config from the head at {}",
        link.endpoint
    );
    let ends = LearnerLink::new(link, &config, wait, shutdown.clone());
    let fp32 = config.remote.weights_fp32;
    let connect = || {
        let client = ZenohLearner::new(ends.clone());
        Ok((client, ZenohWeightsOut { link: ends, fp32 }))
    };
    run_learner_with(&config, role, connect, shutdown)
}
