//! `unload eval --checkpoint DIR`: the greedy masked policy of a checkpoint on fresh
//! episodes, one summary per episode and their mean, with the failed picks by reason.

use std::path::PathBuf;

use anyhow::Context;
use unload_actors::evaluation::{CheckpointPlayer, Evaluation};
use unload_sim::episode_recorder::EpisodeRecorder;

/// Arguments of `unload eval`.
#[derive(clap::Args)]
pub struct Args {
    /// A checkpoint directory written by `unload train` (e.g. runs/quick/checkpoint).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Episodes to play.
    #[arg(long, default_value_t = 3)]
    episodes: u64,
    /// Seed of the first episode; episode i uses seed + i.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// One JSON object per episode, then the mean.
    #[arg(long)]
    json: bool,
    /// Write every observation as PNG, the first full frame, and a GIF per episode here.
    #[arg(long)]
    save_frames: Option<PathBuf>,
}

/// Plays the episodes and prints their summaries.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut player = CheckpointPlayer::open(&args.checkpoint)?;
    let (updates, env_steps) = (player.updates, player.state.env_steps);
    let seeds: Vec<u64> = (0..args.episodes).map(|i| args.seed + i).collect();
    if let Some(dir) = &args.save_frames {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create the frames directory {}", dir.display()))?;
    }
    let mut summaries = Vec::new();
    for (episode, &seed) in seeds.iter().enumerate() {
        let mut recorder = EpisodeRecorder::new(args.save_frames.as_deref(), episode);
        let summary = player.play(seed, |env, _| recorder.record(env))?;
        recorder.finish()?;
        if args.json {
            println!("{}", serde_json::to_string(&summary)?);
        } else {
            println!(
                "episode seed {seed}: picks {}/42  outside W_I {}  fallen {}  return {:.2}",
                summary.picks, summary.out_of_workspace, summary.fallen, summary.episode_return
            );
        }
        summaries.push(summary);
    }
    let mean = Evaluation::mean(&summaries);
    let mut failures = std::collections::BTreeMap::<&str, usize>::new();
    for (kind, n) in summaries.iter().flat_map(|s| &s.failures) {
        *failures.entry(kind).or_default() += n;
    }
    if args.json {
        println!(
            "{}",
            serde_json::json!({ "mean": mean, "failures": failures, "updates": updates, "env_steps": env_steps })
        );
    } else {
        println!(
            "mean over {} episodes: picks {:.3}  outside W_I {:.3}  return {:.2}  (checkpoint after {updates} updates, {env_steps} env steps)",
            seeds.len(),
            mean.picks,
            mean.out_of_workspace,
            mean.episode_return,
        );
        for (kind, n) in &failures {
            println!("  failed picks in W_I, {kind}: {n}");
        }
    }
    Ok(())
}
