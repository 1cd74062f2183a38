//! Weights between processes over iceoryx2: the learner publishes each version as one
//! shared-memory payload ([`channel`]); actors decode it straight into their network's
//! tensors. A corrupt or mismatched payload is refused and the actor keeps its weights.

pub mod channel;

use std::sync::Arc;

use anyhow::Context;
use channel::{IpcWeightsPublisher, IpcWeightsSubscriber};
use unload_actors::policy::ActorPolicy;
use unload_networks::{EncodedWeights, PolicyWeights, WireFormat};
use unload_replay::ServiceConfig;

use unload_actors::weights_source::{WeightsPublisher, WeightsSource};

/// The learner's end.
pub struct IpcWeightsOut(IpcWeightsPublisher);

impl IpcWeightsOut {
    /// Opens the weights service of the replay named in `config`.
    pub fn open(config: &ServiceConfig) -> anyhow::Result<Self> {
        Ok(Self(IpcWeightsPublisher::open(config)?))
    }
}

impl WeightsPublisher for IpcWeightsOut {
    fn publish(&mut self, weights: PolicyWeights) -> anyhow::Result<()> {
        let format = WireFormat::Fp32;
        let len = weights.encoded_len(format);
        // SAFETY: `encode_into` initialises all of its buffer or panics, and returns
        // the CRC32 of what it wrote.
        unsafe {
            self.0
                .publish_with(weights.version, len, |out| weights.encode_into(out, format))
        }
    }

    fn serve_late_joiners(&mut self) {
        self.0.serve_late_joiners();
    }
}

/// An actor's (or evaluator's) end.
pub struct IpcWeightsIn(IpcWeightsSubscriber);

impl IpcWeightsIn {
    /// Subscribes to the weights of the replay named in `config`.
    pub fn open(config: &ServiceConfig) -> anyhow::Result<Self> {
        Ok(Self(IpcWeightsSubscriber::open(config)?))
    }
}

impl WeightsSource for IpcWeightsIn {
    fn newer_than(&self, have: u64) -> anyhow::Result<Option<Arc<PolicyWeights>>> {
        self.0.newest(have, |version, bytes| {
            Ok(Arc::new(parse(version, bytes)?.to_policy_weights()?))
        })
    }

    fn load_newer(&self, policy: &mut ActorPolicy) -> anyhow::Result<bool> {
        // The checksum is computed as the payload is copied, not in a pass of its own.
        let loaded = self
            .0
            .newest_unverified(policy.version(), |version, bytes, checksum| {
                policy.set_weights_encoded(&parse(version, bytes)?, Some(checksum))
            })?;
        Ok(loaded.is_some())
    }
}

/// The payload of weights `version`, parsed where it lies in shared memory.
fn parse(version: u64, bytes: &[u8]) -> anyhow::Result<EncodedWeights<'_>> {
    let weights = EncodedWeights::parse(bytes)
        .with_context(|| format!("weights version {version} cannot be read"))?;
    anyhow::ensure!(
        weights.version == version,
        "weights payload says version {} but its header {version}",
        weights.version
    );
    Ok(weights)
}

#[cfg(test)]
mod tests {
    use std::time::{Duration, Instant};

    use unload_learner::Learner;
    use unload_networks::Precision;

    use super::*;

    /// Calls `load` until it returns something other than `Ok(false)`, for 10 s at most.
    fn poll(mut load: impl FnMut() -> anyhow::Result<bool>) -> anyhow::Result<bool> {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            match load() {
                Ok(false) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(2))
                }
                other => return other,
            }
        }
    }

    #[test]
    fn an_actor_loads_weights_in_place_and_refuses_a_payload_that_arrived_corrupt() {
        let mut service = unload_replay::ReplayConfig::default().service;
        service.name = format!("unload-test/weights-ipc-{}", std::process::id());
        let mut config = crate::training_config::TrainConfig::preset("quick")
            .unwrap()
            .learner;
        config.network.width_divisor = 16;
        config.precision = Precision::Fp32;
        let first = Learner::new(config.clone())
            .unwrap()
            .policy_weights()
            .unwrap();
        let mut policy = ActorPolicy::new(&config, &first).unwrap();
        let mut reseeded = config.clone();
        reseeded.seed += 1;
        let mut newer = Learner::new(reseeded).unwrap().policy_weights().unwrap();
        newer.version = 1;
        let image = [7u8; unload_replay::OBS_BYTES];
        let expected = ActorPolicy::new(&config, &newer)
            .unwrap()
            .q_values(&image)
            .unwrap();

        let mut out = IpcWeightsOut::open(&service).unwrap();
        let input = IpcWeightsIn::open(&service).unwrap();
        out.publish(newer.clone()).unwrap();
        assert!(poll(|| input.load_newer(&mut policy)).unwrap());
        assert_eq!(policy.version(), 1);
        assert_eq!(policy.q_values(&image).unwrap(), expected);

        newer.version = 2;
        let len = newer.encoded_len(WireFormat::Fp32);
        // SAFETY: `encode_into` initialises all of its buffer; the checksum is wrong.
        unsafe {
            out.0.publish_with(2, len, |bytes| {
                newer.encode_into(bytes, WireFormat::Fp32) ^ 1
            })
        }
        .unwrap();
        let error = poll(|| input.load_newer(&mut policy)).unwrap_err();
        assert!(
            format!("{error:#}").contains("arrived corrupt"),
            "{error:#}"
        );
        assert_eq!(policy.version(), 1);
    }
}
