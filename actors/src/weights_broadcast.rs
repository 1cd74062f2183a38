//! Target-network weights from the learner to the actors, in one process: the learner
//! publishes, each actor picks up the newest version when it next looks.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use unload_networks::PolicyWeights;

use crate::weights_source::{WeightsPublisher, WeightsSource};

/// The latest published weights. Cloning gives another handle to the same cell.
#[derive(Clone, Default)]
pub struct WeightsBroadcast {
    version: Arc<AtomicU64>,
    latest: Arc<Mutex<Option<Arc<PolicyWeights>>>>,
}

impl WeightsBroadcast {
    /// Makes `weights` the newest version.
    pub fn publish(&self, weights: PolicyWeights) {
        let version = weights.version;
        *self.latest.lock().unwrap_or_else(|e| e.into_inner()) = Some(Arc::new(weights));
        self.version.store(version, Ordering::Release);
    }

    /// The newest weights, if any were published.
    pub fn latest(&self) -> Option<Arc<PolicyWeights>> {
        self.latest
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }
}

impl WeightsSource for WeightsBroadcast {
    /// A cheap atomic load when nothing changed.
    fn newer_than(&self, have: u64) -> anyhow::Result<Option<Arc<PolicyWeights>>> {
        if self.version.load(Ordering::Acquire) == have {
            return Ok(None);
        }
        Ok(self.latest())
    }
}

impl WeightsPublisher for WeightsBroadcast {
    fn publish(&mut self, weights: PolicyWeights) -> anyhow::Result<()> {
        WeightsBroadcast::publish(self, weights);
        Ok(())
    }
}
