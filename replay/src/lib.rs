//! Ape-X prioritized experience replay (Horgan et al. 2018; Schaul et al. 2016).
//!
//! Knows the transition layout (from unload-types, re-exported here) and nothing of
//! networks or of the simulator.
//!
//! - [`PrioritizedReplay`]: the data structure (FIFO ring, sum/min/max tree, IS
//!   weights, (slot, generation) keys, snapshots).
//! - [`RateLimiter`]: Reverb-style min size and samples-per-insert ratio.
//! - [`ReplayService`]: owns both and serves actors and a learner over a
//!   [`transport::ServerTransport`]: [`transport::in_process`] (threads) or
//!   [`transport::ipc`] (iceoryx2 between processes).
//!
//! Memory: s and s' frames are stored once each and shared when an actor's next
//! transition starts where its previous one ended, so one stored transition costs one
//! 16,384-byte frame (RGB and height) + 4 bytes of reference count + a 560-byte slot
//! (mask, scalars, frame indices) + 48 bytes of tree per leaf (rounded up to a power of
//! two): about 17.0 kB instead of the 33,320 bytes of a [`Transition`].

pub mod config;
mod cow_chunks;
mod frame_store;
pub mod metrics;
pub mod prioritized_replay;
mod priority_tree;
pub mod rate_limiter;
pub mod service;
pub mod shutdown;
mod slot;
pub mod snapshot;
pub mod transport;

pub use config::{RateLimiterConfig, ReplayConfig, ReplayParams, ServiceConfig};
pub use metrics::ReplayMetrics;
pub use prioritized_replay::{
    BatchWriter, Counters, PrioritizedReplay, Rejected, SampledTransition,
};
pub use rate_limiter::RateLimiter;
pub use service::ReplayService;
pub use shutdown::Shutdown;
pub use snapshot::SnapshotError;
pub use transition::{
    MASK_WORDS, NUM_ACTIONS, OBS_BYTES, OBS_SIDE, Transition, TransitionError, WorkspaceMask,
    mask_bit,
};
pub use transport::{LearnerReplayClient, SampleRequest, ServerTransport, TransitionSink};
// The layouts the replay stores and sends, from unload-types (shared with the learner
// and the simulator).
pub use unload_types::{Batch, Fnv1a, LeReader, ReplayProgress, SampleKey, fnv1a};
pub use unload_types::{batch, le_reader, transition};
