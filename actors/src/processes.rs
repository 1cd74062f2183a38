//! The roles of a multi-process run: actor processes and one learner process that
//! reach a `unload replay` service over iceoryx2 and share weights through a file.
//! The same [`Actor`] and [`Learner`] as the single-process mode.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use serde::Serialize;
use unload_learner::{ActorPolicy, Learner};
use unload_replay::{Batch, LearnerReplayClient, TransitionSink};
use unload_sim::{EnvConfig, UnloadEnv};

use crate::actor::{Actor, ActorSettings};
use crate::metrics::LearnerMetrics;
use crate::training_config::TrainConfig;
use crate::weights_file::WeightsFile;
use crate::weights_source::WeightsSource;

/// What an actor process did.
#[derive(Clone, Debug, Serialize)]
pub struct ActorProcessSummary {
    /// Episodes finished.
    pub episodes: u64,
    /// Environment steps taken.
    pub env_steps: u64,
    /// Successful picks.
    pub picks: u64,
    /// Version of the last weights loaded.
    pub weights_version: u64,
}

/// Plays episodes until `shutdown` (checked between episodes), sending transitions to
/// `sink`, acting with the newest weights in `weights` (waits up to `wait` for the
/// learner's first ones).
pub fn run_actor_process(
    config: &TrainConfig,
    settings: ActorSettings,
    sink: impl TransitionSink,
    weights: WeightsFile,
    shutdown: &AtomicBool,
    wait: Duration,
) -> anyhow::Result<ActorProcessSummary> {
    let started = Instant::now();
    let first = loop {
        if let Some(first) = weights.newer_than(u64::MAX)? {
            break first;
        }
        anyhow::ensure!(
            started.elapsed() < wait && !shutdown.load(Ordering::Relaxed),
            "no weights were published within {wait:?}: start `unload learner` with the same --weights file"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let policy = ActorPolicy::new(&config.learner, &first)?;
    let env = UnloadEnv::new(EnvConfig::default().with_reward(config.env.reward))?;
    let env_steps = Arc::new(AtomicU64::new(0));
    let id = settings.id;
    let mut actor = Actor::new(settings, env, policy, sink, weights, env_steps.clone());
    let mut summary = ActorProcessSummary {
        episodes: 0,
        env_steps: 0,
        picks: 0,
        weights_version: actor.weights_version(),
    };
    while !shutdown.load(Ordering::Relaxed) {
        let episode = match actor.run_episode() {
            Ok(episode) => episode,
            // Stopped while waiting to deliver: the unfinished episode is dropped.
            Err(_) if shutdown.load(Ordering::Relaxed) => break,
            Err(error) => return Err(error),
        };
        summary.episodes += 1;
        summary.picks += episode.picks as u64;
        if actor.weights_version() != summary.weights_version {
            summary.weights_version = actor.weights_version();
            eprintln!(
                "actor {id}: acting with weights version {}",
                summary.weights_version
            );
        }
        eprintln!(
            "actor {id}: episode {} picks {}/42 return {:.2}",
            summary.episodes, episode.picks, episode.episode_return
        );
    }
    summary.env_steps = env_steps.load(Ordering::Relaxed);
    summary.weights_version = actor.weights_version();
    Ok(summary)
}

/// What the learner process did.
#[derive(Clone, Debug, Serialize)]
pub struct LearnerProcessSummary {
    /// Updates done (all runs of this checkpoint).
    pub updates: u64,
    /// Mean loss of the last 100 updates.
    pub loss: f32,
    /// Seconds of this invocation.
    pub wall_s: f64,
}

/// How long a learner process trains and how often it checkpoints.
#[derive(Clone, Copy, Debug)]
pub struct LearnerBudget {
    /// Updates to do in this invocation.
    pub updates: u64,
    /// Write the checkpoint every this many updates (and at the end).
    pub checkpoint_every: u64,
}

/// Does `budget.updates` learner updates from `client` (or until `shutdown`),
/// publishing the target weights to `weights` every `schedule.publish_every_updates`
/// updates, and writes the checkpoint to `checkpoint_dir` every
/// `budget.checkpoint_every` updates and at the end (a failed update leaves the last
/// one in place).
pub fn run_learner_process(
    config: &TrainConfig,
    mut learner: Learner,
    client: &mut impl LearnerReplayClient,
    weights: &WeightsFile,
    checkpoint_dir: &Path,
    budget: LearnerBudget,
    shutdown: &AtomicBool,
) -> anyhow::Result<LearnerProcessSummary> {
    let extra = serde_json::json!({ "env": config.env });
    let started = Instant::now();
    let metrics = LearnerMetrics::get();
    let target = learner.updates() + budget.updates;
    let mut batch = Batch::default();
    let mut recent = std::collections::VecDeque::with_capacity(100);
    weights.publish(&learner.policy_weights()?)?;
    while learner.updates() < target && !shutdown.load(Ordering::Relaxed) {
        if !client.sample_into(
            config.learner.batch_size,
            Duration::from_millis(100),
            &mut batch,
        )? {
            continue;
        }
        let stats = learner
            .update(&batch)
            .context("training stopped; no checkpoint was written for this run")?;
        client.update_priorities(&batch.keys, &stats.priorities)?;
        metrics.record(&stats);
        if recent.len() == 100 {
            recent.pop_front();
        }
        recent.push_back(stats.loss);
        if stats.updates % config.schedule.publish_every_updates == 0 {
            weights.publish(&learner.policy_weights()?)?;
        }
        if stats.updates % budget.checkpoint_every.max(1) == 0 {
            learner.save_checkpoint(checkpoint_dir, extra.clone())?;
        }
    }
    learner.save_checkpoint(checkpoint_dir, extra)?;
    Ok(LearnerProcessSummary {
        updates: learner.updates(),
        loss: recent.iter().sum::<f32>() / recent.len().max(1) as f32,
        wall_s: started.elapsed().as_secs_f64(),
    })
}
