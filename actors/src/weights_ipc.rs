//! Weights between processes over iceoryx2: the learner publishes each version as one
//! shared-memory payload; actors read the tensors straight from it. A corrupt or
//! mismatched payload is refused and the actor keeps its weights.

use std::sync::Arc;

use anyhow::Context;
use unload_learner::{PolicyWeights, WireFormat};
use unload_replay::ServiceConfig;
use unload_replay::transport::ipc::{IpcWeightsPublisher, IpcWeightsSubscriber};

use crate::weights_source::{WeightsPublisher, WeightsSource};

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
        // SAFETY: `encode_into` initialises all of its buffer or panics.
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
            let weights = PolicyWeights::from_bytes(bytes)
                .with_context(|| format!("weights version {version} cannot be read"))?;
            anyhow::ensure!(
                weights.version == version,
                "weights payload says version {} but its header {version}",
                weights.version
            );
            Ok(Arc::new(weights))
        })
    }
}
