//! Ape-X actors and the builder that wires actors, replay and learner.
//!
//! - [`actor::Actor`]: simulator + exploration policy -> transitions with initial
//!   priorities, to any [`unload_replay::TransitionSink`].
//! - [`evaluation`]: greedy (or baseline) episodes on fixed seeds.
//! - [`generalization`]: checkpoints against the baselines, train x eval scene family.
//! - [`builder::train_single_process`]: the whole system as threads of one process.
//! - [`learning_loop::LearnerLoop`]: the one learner loop of every deployment.
//! - [`processes`]: the actor and learner roles of a multi-process run.
//! - [`launcher`]: `unload train --actors N`, the supervised multi-process run.

pub mod ablation;
pub mod actor;
pub mod builder;
pub mod evaluation;
pub mod evaluator;
pub mod generalization;
pub mod launcher;
pub mod learning_loop;
pub mod metrics;
pub mod n_step;
pub mod processes;
pub mod remote;
pub mod run_lock;
pub mod run_state;
pub mod sample_transitions;
pub mod start_failure;
pub mod toml_location;
pub mod training_config;
pub mod weights_broadcast;
pub mod weights_ipc;
pub mod weights_source;
