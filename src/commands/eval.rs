//! `unload eval --checkpoint DIR`: the greedy masked policy of a checkpoint on held-out
//! episodes of a scene family, one summary per episode and their mean, with the failed
//! picks by reason.

use std::path::PathBuf;

use anyhow::Context;
use unload_actors::evaluation::{CheckpointPlayer, Evaluation};
use unload_sim::SceneFamily;
use unload_sim::episode_recorder::EpisodeRecorder;
use unload_sim::seeds::held_out;

/// Arguments of `unload eval`.
#[derive(clap::Args)]
pub struct Args {
    /// A checkpoint directory written by `unload train` (e.g. runs/quick/checkpoint).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Scene family to play (default: the one trained on).
    #[arg(long, value_parser = super::scene_family())]
    scene: Option<SceneFamily>,
    /// Episodes to play.
    #[arg(long, default_value_t = 3)]
    episodes: u64,
    /// Index of the first episode in the family's held-out seed range (never a training
    /// seed); episode i plays held-out seed index + i.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// One JSON object per episode, then the mean.
    #[arg(long)]
    json: bool,
    /// Write every observation as PNG, the first full frame, each pick with the cups that
    /// sealed (`episodeNNN_pickTTT_APPROACH.png`), and a GIF per episode here.
    #[arg(long)]
    save_frames: Option<PathBuf>,
}

/// Plays the episodes and prints their summaries.
pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.episodes >= 1,
        "--episodes must be at least 1: a mean over no episodes says nothing"
    );
    let mut player = CheckpointPlayer::open(&args.checkpoint, args.scene)?;
    let (updates, env_steps) = (player.updates, player.state.env_steps);
    let family = args.scene.unwrap_or(player.state.env.scene);
    let seeds: Vec<u64> = (0..args.episodes)
        .map(|i| held_out(family, args.seed.wrapping_add(i)))
        .collect();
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
                "episode seed {seed} ({}): picks {}/{}  outside W_I {}  fallen {}  return {:.2}",
                summary.family.name(),
                summary.picks,
                summary.parcels,
                summary.out_of_workspace,
                summary.fallen,
                summary.episode_return
            );
        }
        summaries.push(summary);
    }
    let mean = Evaluation::mean(&summaries);
    let failures = unload_sim::EpisodeSummary::failures_of(&summaries);
    if args.json {
        println!(
            "{}",
            serde_json::json!({ "scene": family, "mean": mean, "failures": failures, "updates": updates, "env_steps": env_steps })
        );
    } else {
        println!(
            "mean over {} {} episodes: picks {:.3}  outside W_I {:.3}  return {:.2}  (checkpoint after {updates} updates, {env_steps} env steps)",
            seeds.len(),
            family.name(),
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
