//! How the learner's acting weights (encoder + target decoders) reach the actors:
//! in-process ([`crate::weights_broadcast::WeightsBroadcast`]) or over iceoryx2
//! shared memory (`unload_launcher::weights_ipc`) or Zenoh (`unload_remote`).

use std::sync::Arc;

use crate::policy::ActorPolicy;
use unload_networks::PolicyWeights;

/// A place that holds the newest published weights, seen from an actor.
pub trait WeightsSource {
    /// The newest weights if their version differs from `have`; cheap when nothing
    /// changed. An error means published weights exist but cannot be read (the
    /// caller keeps what it has).
    fn newer_than(&self, have: u64) -> anyhow::Result<Option<Arc<PolicyWeights>>>;

    /// Loads the newest weights into `policy` if their version differs from the
    /// policy's: `Ok(true)` when it did. Sources that hold the encoded payload read it
    /// in place. On an error the policy keeps its weights.
    fn load_newer(&self, policy: &mut ActorPolicy) -> anyhow::Result<bool> {
        match self.newer_than(policy.version())? {
            Some(weights) => policy.set_weights(&weights).map(|()| true),
            None => Ok(false),
        }
    }
}

/// The learner's side: publishes new versions. Never waits for an actor.
pub trait WeightsPublisher {
    /// Makes `weights` the newest version.
    fn publish(&mut self, weights: PolicyWeights) -> anyhow::Result<()>;

    /// Periodic upkeep (called every loop turn): hands the newest weights to actors
    /// that joined since the last publish.
    fn serve_late_joiners(&mut self) {}
}
