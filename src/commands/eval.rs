//! `unload eval --checkpoint DIR`: the greedy masked policy of a checkpoint on fresh
//! episodes, one summary per episode and their mean.

use std::path::PathBuf;

use anyhow::Context;
use unload_actors::evaluation::{Evaluation, GreedyPolicy};
use unload_actors::learning_loop::RunState;
use unload_learner::{ActorPolicy, load_policy_weights, read_meta};
use unload_sim::episode_recorder::EpisodeRecorder;
use unload_sim::rollout::run_episode;
use unload_sim::{EnvConfig, UnloadEnv};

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
    let meta = read_meta(&args.checkpoint)?;
    let state = RunState::from_checkpoint(meta.extra.clone(), &args.checkpoint)?;
    let env_steps = Some(state.env_steps);
    let (weights, config) = load_policy_weights(&args.checkpoint)?;
    let mut policy = ActorPolicy::new(&config, &weights)?;
    let mut env = UnloadEnv::new(EnvConfig::default().with_reward(state.env.reward))?;
    let seeds: Vec<u64> = (0..args.episodes).map(|i| args.seed + i).collect();
    if let Some(dir) = &args.save_frames {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create the frames directory {}", dir.display()))?;
    }
    let mut summaries = Vec::new();
    for (episode, &seed) in seeds.iter().enumerate() {
        let mut recorder = EpisodeRecorder::new(args.save_frames.as_deref(), episode);
        let summary = run_episode(&mut env, &mut GreedyPolicy(&mut policy), seed, |env, _| {
            recorder.record(env)
        })?;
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
    if args.json {
        println!(
            "{}",
            serde_json::json!({ "mean": mean, "updates": meta.updates, "env_steps": env_steps })
        );
    } else {
        println!(
            "mean over {} episodes: picks {:.3}  outside W_I {:.3}  return {:.2}  (checkpoint after {} updates{})",
            seeds.len(),
            mean.picks,
            mean.out_of_workspace,
            mean.episode_return,
            meta.updates,
            env_steps.map_or(String::new(), |steps| format!(", {steps} env steps"))
        );
    }
    Ok(())
}
