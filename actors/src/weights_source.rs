//! Where an actor gets the learner's target-network weights from.

use std::sync::Arc;

use unload_learner::PolicyWeights;

/// A place that holds the newest published weights: in-process
/// ([`crate::weights_broadcast::WeightsBroadcast`]) or a file another process writes
/// ([`crate::weights_file::WeightsFile`]).
pub trait WeightsSource {
    /// The newest weights if their version differs from `have`; cheap when nothing
    /// changed. An error means published weights exist but cannot be read.
    fn newer_than(&self, have: u64) -> anyhow::Result<Option<Arc<PolicyWeights>>>;
}
