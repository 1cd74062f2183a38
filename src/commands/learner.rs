//! `unload learner`: the learner process of a multi-process run. It samples batches
//! from the `unload replay` service over iceoryx2, sends priorities back, publishes
//! the target weights to the `--weights` file for the actors, and checkpoints.

use std::path::PathBuf;

use anyhow::Context;
use unload_actors::processes::{LearnerBudget, run_learner_process};
use unload_actors::weights_file::WeightsFile;
use unload_learner::Learner;
use unload_replay::transport::ipc::IpcLearner;

use super::role::Started;

/// Arguments of `unload learner`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    role: super::role::RoleArgs,
    /// Output directory: `weights.bin` (read by the actors) and `checkpoint/`.
    #[arg(long)]
    out: PathBuf,
    /// Updates to do (default: the config's schedule.env_steps, one per env step).
    #[arg(long)]
    updates: Option<u64>,
    /// Write OUT/checkpoint every this many updates (and at the end).
    #[arg(long, default_value_t = 1000)]
    checkpoint_every: u64,
    /// Continue from OUT/checkpoint.
    #[arg(long)]
    resume: bool,
}

/// Trains until the update budget is spent or SIGTERM/SIGINT; prints a JSON summary.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Started {
        config,
        wait,
        shutdown,
    } = args.role.start()?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let checkpoint = args.out.join("checkpoint");
    let learner = if args.resume {
        Learner::resume(&checkpoint, config.learner.clone())?.0
    } else {
        anyhow::ensure!(
            !checkpoint.exists(),
            "{} exists: pass --resume or choose another --out",
            checkpoint.display()
        );
        Learner::new(config.learner.clone())?
    };
    let mut client = IpcLearner::connect(&config.replay.service, wait)?;
    let weights = WeightsFile::new(&args.out.join("weights.bin"));
    let updates = args.updates.unwrap_or(config.schedule.env_steps);
    let summary = run_learner_process(
        &config,
        learner,
        &mut client,
        &weights,
        &checkpoint,
        LearnerBudget {
            updates,
            checkpoint_every: args.checkpoint_every,
        },
        shutdown,
    )?;
    println!("{}", serde_json::to_string(&summary)?);
    Ok(())
}
