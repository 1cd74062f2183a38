//! The benchmarks of `unload bench`: each measures the realistic case against a baseline
//! in the same run and prints one JSON object (figures with a bar say whether they met
//! it).
//!
//! - [`sim`]: simulator decisions per second on one core, per scene family.
//! - [`python`]: the simulator driven from Python (`unload_gym`) against Rust alone.
//! - [`replay`]: replay inserts, samples and updates, and iceoryx2 throughput.
//! - [`learner`]: the learner's update and action latency against PyTorch.
//! - [`precision`] and [`precision_effect`]: what bf16 changes in a trained run,
//!   against fp32.
//! - [`system`]: the whole system with real processes (replay, actors, weights, training).
//! - [`transport`] and [`links`]: the remote actors' wire format and live Zenoh links.

#![warn(missing_docs)]

pub mod learner;
pub mod links;
pub mod precision;
pub mod precision_effect;
pub mod python;
pub mod replay;
pub mod sim;
pub mod system;
pub mod transport;

/// A benchmark and its arguments (`unload bench TARGET`).
#[derive(clap::Subcommand)]
pub enum Target {
    /// Simulator decisions per second on one core.
    Sim(sim::Args),
    /// The simulator driven from Python (unload_gym) against Rust alone; the vector env.
    Python(python::Args),
    /// Replay inserts, samples, updates, and iceoryx2 throughput.
    Replay(replay::Args),
    /// Learner update and action latency against PyTorch.
    Learner(learner::Args),
    /// What bf16 changes in a trained run's TD targets and priorities, against fp32.
    Precision(precision::Args),
    /// Actor scaling, send share, weights broadcast and training throughput, with real processes.
    System(system::Args),
    /// Remote-actor wire format: encode + decode cost and size per codec.
    Transport(transport::Args),
}

/// Runs the benchmark `target`.
pub fn run(target: Target) -> anyhow::Result<()> {
    match target {
        Target::Sim(args) => sim::run(args),
        Target::Python(args) => python::run(args),
        Target::Replay(args) => replay::run(args),
        Target::Learner(args) => learner::run(args),
        Target::Precision(args) => precision::run(args),
        Target::System(args) => system::run(args),
        Target::Transport(args) => transport::run(args),
    }
}
