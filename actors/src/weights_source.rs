//! How the learner's acting weights (encoder + target decoders) reach the actors:
//! in-process ([`crate::weights_broadcast::WeightsBroadcast`]) or over iceoryx2
//! shared memory ([`crate::weights_ipc`]).

use std::sync::Arc;

use unload_learner::PolicyWeights;

/// A place that holds the newest published weights, seen from an actor.
pub trait WeightsSource {
    /// The newest weights if their version differs from `have`; cheap when nothing
    /// changed. An error means published weights exist but cannot be read (the
    /// caller keeps what it has).
    fn newer_than(&self, have: u64) -> anyhow::Result<Option<Arc<PolicyWeights>>>;
}

/// The learner's side: publishes new versions. Never waits for an actor.
pub trait WeightsPublisher {
    /// Makes `weights` the newest version.
    fn publish(&mut self, weights: PolicyWeights) -> anyhow::Result<()>;

    /// Periodic upkeep (called every loop turn): hands the newest weights to actors
    /// that joined since the last publish.
    fn serve_late_joiners(&mut self) {}
}
