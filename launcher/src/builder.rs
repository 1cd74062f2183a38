//! Wires one training run in a single process: a replay service thread, actor threads
//! and the learner on the calling thread, talking through the in-process transport —
//! the same replay, actor and learner code as the multi-process deployment.

use std::path::{Path, PathBuf};
use std::sync::{LazyLock, Mutex};

use anyhow::{Context, bail};
use unload_actors::policy::ActorPolicy;
use unload_learner::Learner;
use unload_networks::checkpoint_exists;
use unload_replay::transport::in_process;
use unload_replay::{ReplayMetrics, ReplayService, Shutdown};
use unload_sim::UnloadEnv;

use crate::run_lock::RunLock;
use crate::training_config::TrainConfig;
use unload_actors::actor::{Actor, ActorProgress, ActorSettings};
use unload_actors::run_state::RunState;
use unload_actors::weights_broadcast::WeightsBroadcast;
use unload_learner::learning_loop::{LearnerLoop, TrainSummary};

/// The replay's metrics in the default registry, registered once per process (a
/// process may train more than once, e.g. resume in tests).
static REPLAY_METRICS: LazyLock<ReplayMetrics> = LazyLock::new(|| {
    ReplayMetrics::register(prometheus::default_registry())
        .expect("replay metrics register once per process")
});

/// Where a run writes and how it starts.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output directory: metrics.csv, curves.png, checkpoint/, replay.snapshot.
    pub out: PathBuf,
    /// A checkpoint directory to continue from.
    pub resume: Option<PathBuf>,
    /// Seed of network init, exploration and episodes.
    pub seed: u64,
    /// Stops the run early (checkpoint and summary written), e.g. on SIGTERM.
    pub shutdown: Shutdown,
}

/// The learner and run state to start from: a fresh learner, or the checkpoint of
/// `resume` (refusing to start fresh over a run already in `out`).
pub fn start_learner(
    config: &TrainConfig,
    out: &Path,
    resume: Option<&Path>,
    seed: u64,
) -> anyhow::Result<(Learner, RunState)> {
    match resume {
        Some(dir) => {
            let (learner, meta) = Learner::resume(dir, config.learner.clone())
                .with_context(|| format!("cannot resume from {}", dir.display()))?;
            Ok((learner, RunState::from_checkpoint(meta.extra, dir)?))
        }
        None => {
            let checkpoint = out.join("checkpoint");
            if checkpoint_exists(&checkpoint) || config.replay.service.snapshot_path.exists() {
                bail!(
                    "{} already holds a run: pass --resume {} (or --resume-if-present) or choose another --out",
                    out.display(),
                    checkpoint.display()
                );
            }
            Ok((
                Learner::new(config.learner.clone())?,
                RunState::fresh(config.agent(), seed),
            ))
        }
    }
}

/// Trains until `config.schedule.env_steps` environment steps, evaluating every
/// `eval_every_episodes` episodes, checkpointing after each evaluation.
pub fn train_single_process(
    mut config: TrainConfig,
    options: RunOptions,
) -> anyhow::Result<TrainSummary> {
    let out = &options.out;
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create output directory {}", out.display()))?;
    let _lock = RunLock::acquire(out)?;
    config.learner.seed = options.seed;
    config.replay.service.snapshot_path = out.join("replay.snapshot");
    config.replay.service.snapshot_period_s = 0;

    let (mut learner, state) =
        start_learner(&config, out, options.resume.as_deref(), options.seed)?;
    let env_config = config.env.env_config();
    let service = ReplayService::restore_or_new(&config.replay)
        .context("cannot restore the replay snapshot of this run")?
        .with_metrics(REPLAY_METRICS.clone());
    let (mut server, mut connector) = in_process::channel(config.schedule.actors as usize * 2);
    let mut client = connector.learner().context("one learner per replay")?;

    let mut weights = WeightsBroadcast::default();
    weights.publish(learner.policy_weights()?);
    // The run stops its own threads at the end without stopping its caller.
    let shutdown = options.shutdown.child();
    let actor_error: Mutex<Option<anyhow::Error>> = Mutex::new(None);

    let result = std::thread::scope(|scope| {
        // The service thread owns the server end: when it stops, blocked actors see a
        // closed channel instead of waiting forever.
        let service_shutdown = &shutdown;
        let replay_thread = scope.spawn(move || service.run(&mut server, service_shutdown));
        for id in 0..config.schedule.actors {
            // A resumed run is past (part of) its random phase.
            let resume = ActorProgress {
                episodes: 0,
                env_steps: state.env_steps / u64::from(config.schedule.actors),
            };
            let settings = ActorSettings::of(
                config.agent(),
                id,
                options.seed.wrapping_add(state.episodes),
                resume,
            );
            let learner_config = config.actor_learner_config(id);
            let (env_config, sink, weights) =
                (env_config.clone(), connector.sink(), weights.clone());
            let (shutdown, actor_error) = (&shutdown, &actor_error);
            scope.spawn(move || {
                let run = || -> anyhow::Result<()> {
                    let policy = ActorPolicy::new(
                        &learner_config,
                        &*weights
                            .latest()
                            .context("weights are published before the actors start")?,
                    )?;
                    let mut actor =
                        Actor::new(settings, UnloadEnv::new(env_config)?, policy, sink, weights);
                    while !shutdown.requested() {
                        actor.run_episode()?;
                    }
                    Ok(())
                };
                // A panic is a failure like any other: the learner must not wait for an
                // actor that is gone.
                let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(run))
                    .unwrap_or_else(|panic| {
                        Err(anyhow::anyhow!("panicked: {}", panic_message(&panic)))
                    });
                // The first failure stops the run; errors after shutdown are the
                // replay closing under a blocked actor.
                if let Err(error) = result
                    && !shutdown.requested()
                {
                    shutdown.request();
                    *actor_error.lock().unwrap_or_else(|e| e.into_inner()) =
                        Some(error.context(format!("actor {id} failed")));
                }
            });
        }
        drop(connector);

        let learning = LearnerLoop {
            config: config.agent(),
            client: &mut client,
            weights: &mut weights,
            out,
            shutdown: &shutdown,
        }
        .run(&mut learner, state);
        shutdown.request();
        drop(client);
        let replay_result = replay_thread
            .join()
            .map_err(|_| anyhow::anyhow!("the replay thread panicked"))?;
        let summary = learning?;
        replay_result.context("replay service failed")?;
        Ok(summary)
    });
    if let Some(error) = actor_error.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(error);
    }
    result
}

fn panic_message(panic: &(dyn std::any::Any + Send)) -> &str {
    panic
        .downcast_ref::<&str>()
        .copied()
        .or_else(|| panic.downcast_ref::<String>().map(String::as_str))
        .unwrap_or("no message")
}
