//! How the agent runs: a run's whole config ([`training_config::TrainConfig`], from a
//! preset), as threads of one process ([`builder::train_single_process`]), as the actor
//! and learner process roles ([`processes`]) over iceoryx2 ([`weights_ipc`] for the
//! weights), and as a supervised multi-process run ([`supervisor`]: `unload train
//! --actors N`), one run per directory ([`run_lock`]), with the exit code that tells the
//! supervisor a role cannot start ([`start_failure`]), what a role is told about its
//! Zenoh link ([`zenoh_link`]); and the paper's [`ablation`], which runs the
//! single-process builder per variant.

pub mod ablation;
pub mod builder;
pub mod processes;
pub mod run_lock;
pub mod start_failure;
pub mod supervisor;
mod toml_location;
pub mod training_config;
pub mod weights_ipc;
pub mod zenoh_link;
