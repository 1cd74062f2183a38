//! `unload bench precision`: what bf16 changes in an update of a trained run, against
//! fp32 on the same weights and the same replay batches: TD targets and priorities.

use std::path::PathBuf;

use anyhow::Context;
use unload_actors::training_config::TrainConfig;
use unload_learner::precision_effect::measure;
use unload_replay::PrioritizedReplay;

/// Arguments.
#[derive(clap::Args)]
pub struct Args {
    /// A `train --out` directory: its checkpoint/ and replay.snapshot.
    #[arg(long)]
    run: PathBuf,
    /// The run's training config, for its replay's capacity and alpha [default:
    /// RUN/config.toml, written by the launcher]. The learner's settings come from the
    /// checkpoint.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Batches of the run's batch size to compare.
    #[arg(long, default_value_t = 20)]
    batches: usize,
    /// Print only the JSON object (otherwise also a short summary on stderr).
    #[arg(long)]
    json: bool,
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    let path = args.config.unwrap_or_else(|| args.run.join("config.toml"));
    let config = TrainConfig::from_path(&path)
        .with_context(|| format!("cannot read the run's training config {}", path.display()))?;
    let snapshot = args.run.join("replay.snapshot");
    let mut replay = PrioritizedReplay::read_snapshot(&snapshot, &config.replay.replay)
        .with_context(|| format!("cannot read the replay snapshot {}", snapshot.display()))?;
    let effect = measure(&args.run.join("checkpoint"), &mut replay, args.batches)?;
    if !args.json {
        eprintln!(
            "bf16 vs fp32 over {} transitions: targets off by {:.4} on average (|y| {:.3}), \
             priorities by {:.4} (mean {:.4}); {:.1} % of priority pairs keep their order",
            effect.transitions,
            effect.mean_target_error,
            effect.mean_abs_target,
            effect.mean_priority_error,
            effect.mean_priority,
            100.0 * effect.priority_order_agreement
        );
    }
    println!("{}", serde_json::to_string(&effect)?);
    Ok(())
}
