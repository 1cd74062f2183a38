//! `unload bench precision`: what bf16 changes in an update of a trained run, against
//! fp32 on the same weights and the same replay batches: TD targets and priorities;
//! and whether weights sent as bf16 act as the fp32 ones do: the greedy pick of both
//! at every state of the run's evaluation episodes.

use std::path::{Path, PathBuf};

use crate::precision_effect::measure;
use anyhow::Context;
use unload_actors::evaluation::{Agreement, CheckpointPlayer, Evaluation};
use unload_actors::evaluator::evaluation_seeds;
use unload_actors::policy::ActorPolicy;
use unload_launcher::training_config::TrainConfig;
use unload_networks::{PolicyWeights, WireFormat, load_policy_weights};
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
    let checkpoint = args.run.join("checkpoint");
    let effect = measure(&checkpoint, &mut replay, args.batches)?;
    let wire = wire_bf16_effect(&checkpoint, &config)?;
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
        let a = &wire.agreement;
        eprintln!(
            "weights sent as bf16: the same greedy pick at {} of {} states of the run's evaluation episodes \
             ({:.1} px apart on average where not); picks {:.3} against {:.3} with fp32 weights",
            a.same, a.decisions, a.mean_distance_px, wire.bf16.picks, wire.fp32.picks
        );
    }
    let mut report = serde_json::to_value(&effect)?;
    let a = &wire.agreement;
    report["wire_bf16"] = serde_json::json!({
        "decisions": a.decisions,
        "same": a.same,
        "agreement": a.same as f64 / a.decisions.max(1) as f64,
        "mean_distance_px": a.mean_distance_px,
        "eval_fp32": wire.fp32,
        "eval_bf16": wire.bf16,
    });
    println!("{report}");
    Ok(())
}

/// What weights sent as bf16 change in acting.
struct WireEffect {
    /// Their greedy picks against the fp32 ones, state by state.
    agreement: Agreement,
    /// The evaluation with fp32 and with bf16 weights.
    fp32: Evaluation,
    bf16: Evaluation,
}

/// Plays the run's evaluation episodes with the checkpoint's weights, asking at every
/// state what the same weights after a bf16 round trip would pick; then plays them
/// with those weights.
fn wire_bf16_effect(checkpoint: &Path, config: &TrainConfig) -> anyhow::Result<WireEffect> {
    let mut player = CheckpointPlayer::open(checkpoint, None)?;
    let (weights, learner) = load_policy_weights(checkpoint)?;
    let rounded = PolicyWeights::from_bytes(&weights.encode(WireFormat::Bf16))?;
    let mut other = ActorPolicy::new(&learner, &rounded)?;
    let seeds = evaluation_seeds(
        player.state.env.scene,
        player.state.seed,
        config.schedule.eval_episodes,
    );
    let agreement = player.greedy_agreement(&mut other, &seeds)?;
    let fp32 = player.evaluate(&seeds)?;
    player.set_weights(&rounded)?;
    let bf16 = player.evaluate(&seeds)?;
    Ok(WireEffect {
        agreement,
        fp32,
        bf16,
    })
}
