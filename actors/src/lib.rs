//! The Ape-X agent, the same in every deployment.
//!
//! - [`actor::Actor`]: simulator + exploration policy -> transitions with initial
//!   priorities (n-step returns: [`n_step`]), to any [`unload_replay::TransitionSink`].
//! - [`policy::ActorPolicy`]: the target critics for batch-1 inference, the paper's
//!   exploration policy, greedy masked evaluation, and Ape-X initial priorities.
//! - [`evaluator`]: the greedy evaluation thread the learner loop (`unload-learner`)
//!   feeds; [`run_state`]: what a run has done, saved with each checkpoint.
//! - [`evaluation`]: greedy (or baseline) episodes on fixed seeds;
//!   [`generalization`]: checkpoints against the baselines, train x eval scene family.
//! - [`settings`]: what acting, evaluating and learning read of a run's config (the
//!   whole config, from a preset, is `unload-launcher`'s `TrainConfig`).
//! - [`weights_source`]: how the learner's weights reach the actors (the in-process
//!   [`weights_broadcast`] here; iceoryx2 and Zenoh in `unload-launcher` and
//!   `unload-remote`).
//! - [`metrics`]: the actors' Prometheus metrics; [`sample_transitions`]: transitions
//!   for benchmarks, tests and fuzz seeds.
//!
//! How the parts run (threads, processes, a supervised launcher) is `unload-launcher`.

pub mod actor;
pub mod evaluation;
pub mod evaluator;
pub mod generalization;
pub mod metrics;
pub mod n_step;
pub mod policy;
pub mod run_state;
pub mod sample_transitions;
pub mod settings;
pub mod weights_broadcast;
pub mod weights_source;
