//! `unload`: the command line of unload-rl. Parses arguments and hands each
//! subcommand to its module in `commands/`; the work itself lives in the crates.

mod commands;
mod metrics_server;

use clap::{Parser, Subcommand};

/// Teach a robot arm to unload a wall of parcels from camera images (Ape-X DQN).
#[derive(Parser)]
#[command(name = "unload", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run simulator episodes of any scene family with a built-in or recorded policy.
    Sim(commands::sim::Args),
    /// Count how each family's initial scenes settle over many held-out seeds (JSON).
    Scenes(commands::scenes::Args),
    /// Run the central prioritized replay service (iceoryx2).
    Replay(commands::replay::Args),
    /// Synthetic actor process publishing transitions to a replay service (tests, bench).
    #[command(hide = true)]
    ReplayActor(commands::replay_actor::Args),
    /// Synthetic learner process sampling from a replay service (tests, bench).
    #[command(hide = true)]
    ReplayLearner(commands::replay_learner::Args),
    /// Train the Q-network: replay, learner and N actor processes, supervised (or threads
    /// of one process with --single-process).
    Train(commands::train::Args),
    /// One actor process: episodes -> transitions to the replay service (iceoryx2).
    Actor(commands::actor::Args),
    /// The learner process: batches from the replay service, weights to the actors.
    Learner(commands::learner::Args),
    /// The head's Zenoh bridge: remote actors in, config and weights out.
    Bridge(commands::bridge::Args),
    /// Make a run's credentials for mutual TLS on its Zenoh links: a CA, the head's
    /// certificate and one per remote actor or learner.
    Certs(commands::certs::Args),
    /// Evaluate a checkpoint with the greedy masked policy on held-out seeds.
    Eval(commands::eval::Args),
    /// Checkpoints against the baselines on held-out seeds of each scene family.
    Generalize(commands::generalize::Args),
    /// The paper's ablation: mask off/on x R_b/R_v, K seeds each, with CSV and plots.
    Ablation(commands::ablation::Args),
    /// A training run under kill -9 of random roles: memory, descriptors, IPC files and
    /// counters checked, as CSV, PNG and JSON.
    Soak(commands::soak::Args),
    /// Benchmarks that print one JSON object.
    Bench {
        #[command(subcommand)]
        target: unload_bench::Target,
    },
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Sim(args) => commands::sim::run(args),
        Command::Scenes(args) => commands::scenes::run(args),
        Command::Replay(args) => commands::replay::run(args),
        Command::ReplayActor(args) => commands::replay_actor::run(args),
        Command::ReplayLearner(args) => commands::replay_learner::run(args),
        Command::Train(args) => commands::train::run(args),
        Command::Eval(args) => commands::eval::run(args),
        Command::Generalize(args) => commands::generalize::run(args),
        Command::Ablation(args) => commands::ablation::run(args),
        Command::Soak(args) => commands::soak::run(args),
        Command::Actor(args) => commands::actor::run(args),
        Command::Learner(args) => commands::learner::run(args),
        Command::Bridge(args) => commands::bridge::run(args),
        Command::Certs(args) => commands::certs::run(args),
        Command::Bench { target } => unload_bench::run(target),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            std::process::ExitCode::from(unload_launcher::start_failure::exit_code(&error))
        }
    }
}
