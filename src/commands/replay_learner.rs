//! `unload replay-learner` (hidden): a synthetic learner process that samples batches
//! from a replay service, checks them, and sends priority updates.

use std::time::{Duration, Instant};

use unload_replay::transport::ipc::IpcLearner;
use unload_replay::{Batch, LearnerReplayClient, OBS_BYTES, Shutdown};

use unload_actors::sample_transitions::{synthetic_identity, synthetic_reward};

/// Arguments of `unload replay-learner`.
#[derive(clap::Args)]
pub struct Args {
    /// The service's config and name.
    #[command(flatten)]
    pub service: super::replay::ServiceArgs,
    /// Batches to sample.
    #[arg(long, default_value_t = 100)]
    pub batches: u64,
    /// Transitions per batch.
    #[arg(long, default_value_t = 64)]
    pub batch_size: usize,
    /// Gives up when one batch takes longer than this, seconds.
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..=86_400))]
    pub timeout_s: u64,
}

/// Samples, checks each transition against its synthetic identity, updates
/// priorities, and prints `{"batches", "seconds", "batches_per_s"}`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let config = args.service.load()?;
    let timeout = Duration::from_secs(args.timeout_s);
    let mut learner = IpcLearner::connect(&config, Shutdown::on_signals()?, timeout)?;
    let mut batch = Batch::default();
    let mut priorities = vec![0.0f32; args.batch_size];
    let start = Instant::now();
    for n in 0..args.batches {
        anyhow::ensure!(
            learner.sample_into(args.batch_size, timeout, &mut batch)?,
            "batch {n} did not arrive within {timeout:?}"
        );
        anyhow::ensure!(
            batch.len() == args.batch_size,
            "batch {n} has {} transitions",
            batch.len()
        );
        for (i, priority) in priorities.iter_mut().enumerate() {
            let (actor, episode, step) = synthetic_identity(&batch.obs[i * OBS_BYTES..]);
            anyhow::ensure!(
                batch.rewards[i] == synthetic_reward(actor, episode, step)
                    && batch.actions[i] == step,
                "batch {n} item {i}: reward/action do not match obs of actor {actor} episode {episode} step {step}"
            );
            let (_, _, next_step) = synthetic_identity(&batch.next_obs[i * OBS_BYTES..]);
            anyhow::ensure!(
                next_step == step + 1,
                "batch {n} item {i}: s' is not the next step"
            );
            *priority = 0.1 + (n + i as u64) as f32 % 5.0;
        }
        learner.update_priorities(&batch.keys, &priorities)?;
    }
    let seconds = start.elapsed().as_secs_f64();
    println!(
        "{}",
        serde_json::json!({ "batches": args.batches, "seconds": seconds, "batches_per_s": args.batches as f64 / seconds })
    );
    Ok(())
}
