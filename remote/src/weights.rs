//! A remote actor's weights end: asks the head for weights newer than its own at most
//! every `remote.weights_every_steps` env steps (the actor asks once per step), bf16
//! on the wire unless `remote.weights_fp32`.

use std::cell::Cell;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use unload_networks::PolicyWeights;
use zenoh::bytes::ZBytes;

use super::link::{Answer, HeadLink};
use super::wire::{ActorMessage, WeightsRequest};
use unload_actors::weights_source::WeightsSource;
use unload_launcher::training_config::TrainConfig;

/// A remote actor's [`WeightsSource`].
pub struct ZenohWeightsIn {
    link: Arc<HeadLink>,
    fingerprint: u64,
    fp32: bool,
    every: u64,
    timeout: Duration,
    /// Calls so far (env steps, once the actor has weights).
    calls: Cell<u64>,
    /// The call of the last request to the head.
    last_request: Cell<Option<u64>>,
}

impl ZenohWeightsIn {
    /// Weights from the head of `link`, at `config.remote`'s cadence and precision.
    pub fn new(link: Arc<HeadLink>, config: &TrainConfig) -> Self {
        Self {
            link,
            fingerprint: super::wire::run_fingerprint(config),
            fp32: config.remote.weights_fp32,
            every: config.remote.weights_every_steps,
            timeout: Duration::from_secs(config.remote.request_timeout_s),
            calls: Cell::new(0),
            last_request: Cell::new(None),
        }
    }
}

impl WeightsSource for ZenohWeightsIn {
    fn newer_than(&self, have: u64) -> anyhow::Result<Option<Arc<PolicyWeights>>> {
        let call = self.calls.get();
        self.calls.set(call + 1);
        let due = self
            .last_request
            .get()
            .is_none_or(|last| call - last >= self.every);
        if have != u64::MAX && !due {
            return Ok(None);
        }
        self.last_request.set(Some(call));
        let request = ActorMessage::WeightsRequest(WeightsRequest {
            have,
            fp32: self.fp32,
        });
        let bytes = ZBytes::from(request.encode(self.fingerprint));
        match self.link.request(request.service(), bytes, self.timeout) {
            Answer::Ok(bytes) if bytes.is_empty() => Ok(None),
            Answer::Ok(bytes) => {
                let weights = PolicyWeights::from_bytes(&bytes).context("weights from the head")?;
                anyhow::ensure!(
                    weights.version != have,
                    "the head sent version {have} again, asked for a newer one"
                );
                Ok(Some(Arc::new(weights)))
            }
            Answer::Refused(_, why) => anyhow::bail!("the head refused our weights request: {why}"),
            // The sink notices a lost head and reconnects; act on meanwhile.
            Answer::Silent => Ok(None),
        }
    }
}
