//! Wires one training run in a single process: a replay service thread, actor threads
//! and the learner on the calling thread, talking through the in-process transport —
//! the same replay, actor and learner code as the multi-process deployment.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{LazyLock, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};
use unload_learner::{ActorPolicy, Learner};
use unload_replay::transport::in_process;
use unload_replay::{Batch, LearnerReplayClient, ReplayMetrics, ReplayService};
use unload_sim::policy::SafeRandomPolicy;
use unload_sim::{EnvConfig, UnloadEnv};

use crate::actor::{Actor, ActorSettings};
use crate::evaluation::{Evaluation, GreedyPolicy, evaluate};
use crate::metrics::LearnerMetrics;
use crate::report::training_log::{LogRow, TrainingLog};
use crate::training_config::{EnvSettings, Schedule, TrainConfig};
use crate::weights_broadcast::WeightsBroadcast;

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
}

/// What the run achieved, printed as JSON at the end.
#[derive(Clone, Debug, Serialize)]
pub struct TrainSummary {
    /// Environment steps taken (all actors).
    pub env_steps: u64,
    /// Learner updates.
    pub updates: u64,
    /// Actor episodes finished.
    pub episodes: u64,
    /// Seconds of this invocation.
    pub wall_s: f64,
    /// The last greedy evaluation.
    pub final_eval: Evaluation,
    /// Uniform random over in-workspace pixels on the same evaluation seeds.
    pub baseline_random_safe: Evaluation,
    /// Network parameters.
    pub params: usize,
    /// Device and precision of the learner.
    pub mode: String,
}

/// Run state stored in the checkpoint next to the learner's own.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunState {
    /// Environment steps so far.
    pub env_steps: u64,
    /// Actor episodes so far.
    pub episodes: u64,
    /// The run's seed.
    pub seed: u64,
    /// Wall seconds of earlier invocations.
    pub wall_s: f64,
    /// The task settings of the run (eval needs the reward).
    pub env: EnvSettings,
    /// The schedule of the run.
    pub schedule: Schedule,
}

/// Seeds of the evaluation episodes: fixed per run seed, disjoint from the actors'.
pub fn evaluation_seeds(seed: u64, episodes: usize) -> Vec<u64> {
    (0..episodes as u64)
        .map(|i| seed.wrapping_mul(1_000_003).wrapping_add(0xE7A1_0000 + i))
        .collect()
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
    let checkpoint_dir = out.join("checkpoint");
    config.learner.seed = options.seed;
    config.replay.service.snapshot_path = out.join("replay.snapshot");
    config.replay.service.snapshot_period_s = 0;

    let (mut learner, state) = match &options.resume {
        Some(dir) => {
            let (learner, meta) = Learner::resume(dir, config.learner.clone())
                .with_context(|| format!("cannot resume from {}", dir.display()))?;
            let state: RunState = serde_json::from_value(meta.extra)
                .with_context(|| format!("{} was not written by `unload train`", dir.display()))?;
            (learner, state)
        }
        None => {
            if checkpoint_dir.exists() || config.replay.service.snapshot_path.exists() {
                bail!(
                    "{} already holds a run: pass --resume {} or choose another --out",
                    out.display(),
                    checkpoint_dir.display()
                );
            }
            let state = RunState {
                env_steps: 0,
                episodes: 0,
                seed: options.seed,
                wall_s: 0.0,
                env: config.env.clone(),
                schedule: config.schedule.clone(),
            };
            (Learner::new(config.learner.clone())?, state)
        }
    };
    let env_config = EnvConfig::default().with_reward(config.env.reward);
    let service = ReplayService::restore_or_new(&config.replay)
        .context("cannot restore the replay snapshot of this run")?
        .with_metrics(REPLAY_METRICS.clone());
    let (mut server, mut connector) = in_process::channel(config.schedule.actors as usize * 2);
    let mut client = connector.learner().context("one learner per replay")?;

    let weights = WeightsBroadcast::default();
    weights.publish(learner.policy_weights()?);
    let env_steps = std::sync::Arc::new(AtomicU64::new(state.env_steps));
    let episodes = AtomicU64::new(state.episodes);
    let shutdown = AtomicBool::new(false);
    let actor_error: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    let started = Instant::now();

    let result = std::thread::scope(|scope| {
        // The service thread owns the server end: when it stops, blocked actors see a
        // closed channel instead of waiting forever.
        let shutdown_ref = &shutdown;
        let replay_thread = scope.spawn(move || service.run(&mut server, shutdown_ref));
        for id in 0..config.schedule.actors {
            let settings = ActorSettings {
                id,
                seed: options.seed.wrapping_add(state.episodes),
                random_steps: config.schedule.random_steps,
                mask: config.learner.mask,
                send_batch: config.schedule.send_batch,
            };
            let (env_config, sink, weights, env_steps) = (
                env_config.clone(),
                connector.sink(),
                weights.clone(),
                env_steps.clone(),
            );
            let (learner_config, shutdown, episodes, actor_error) =
                (&config.learner, &shutdown, &episodes, &actor_error);
            scope.spawn(move || {
                let run = || -> anyhow::Result<()> {
                    let policy = ActorPolicy::new(
                        learner_config,
                        &*weights
                            .latest()
                            .context("weights are published before the actors start")?,
                    )?;
                    let mut actor = Actor::new(
                        settings,
                        UnloadEnv::new(env_config)?,
                        policy,
                        sink,
                        weights,
                        env_steps,
                    );
                    while !shutdown.load(Ordering::Relaxed) {
                        actor.run_episode()?;
                        episodes.fetch_add(1, Ordering::Relaxed);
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
                    && !shutdown.swap(true, Ordering::Relaxed)
                {
                    *actor_error.lock().unwrap_or_else(|e| e.into_inner()) =
                        Some(error.context(format!("actor {id} failed")));
                }
            });
        }
        drop(connector);

        let learning = LearnerLoop {
            config: &config,
            env_config: &env_config,
            checkpoint_dir: &checkpoint_dir,
            out,
            env_steps: &env_steps,
            episodes: &episodes,
            shutdown: &shutdown,
            state: &state,
            started,
            weights: &weights,
        }
        .run(&mut learner, &mut client);
        shutdown.store(true, Ordering::Relaxed);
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

struct LearnerLoop<'a> {
    config: &'a TrainConfig,
    env_config: &'a EnvConfig,
    checkpoint_dir: &'a Path,
    out: &'a Path,
    env_steps: &'a AtomicU64,
    episodes: &'a AtomicU64,
    shutdown: &'a AtomicBool,
    state: &'a RunState,
    started: Instant,
    weights: &'a WeightsBroadcast,
}

/// Running means of the update statistics between two log rows.
#[derive(Default)]
struct UpdateWindow {
    loss: f64,
    q: f64,
    n: u32,
}

impl LearnerLoop<'_> {
    fn run(
        &self,
        learner: &mut Learner,
        client: &mut impl LearnerReplayClient,
    ) -> anyhow::Result<TrainSummary> {
        let schedule = &self.config.schedule;
        let metrics = LearnerMetrics::get();
        let mut log = TrainingLog::open(self.out)?;
        let mut eval_env = UnloadEnv::new(self.env_config.clone())?;
        let seeds = evaluation_seeds(self.state.seed, schedule.eval_episodes);
        let baseline = evaluate(
            &mut eval_env,
            &seeds,
            &mut SafeRandomPolicy::new(self.state.seed),
        )?;
        let mut eval_policy = ActorPolicy::new(&self.config.learner, &learner.policy_weights()?)?;
        let mut next_eval = self.episodes.load(Ordering::Relaxed) + schedule.eval_every_episodes;
        let mut window = UpdateWindow::default();
        let mut batch = Batch::default();
        let mut last_status = Instant::now();
        let mut last_eval = Evaluation::default();

        let mut evaluate_now = |learner: &Learner,
                                window: &mut UpdateWindow,
                                last_eval: &mut Evaluation|
         -> anyhow::Result<()> {
            eval_policy.set_weights(&learner.policy_weights()?)?;
            *last_eval = evaluate(&mut eval_env, &seeds, &mut GreedyPolicy(&mut eval_policy))?;
            let n = f64::from(window.n.max(1));
            let row = LogRow {
                env_steps: self.env_steps.load(Ordering::Relaxed),
                updates: learner.updates(),
                episodes: self.episodes.load(Ordering::Relaxed),
                wall_s: self.wall_s(),
                eval_picks: last_eval.picks,
                eval_out_of_workspace: last_eval.out_of_workspace,
                eval_return: last_eval.episode_return,
                loss: (window.loss / n) as f32,
                mean_q: (window.q / n) as f32,
                baseline_picks: baseline.picks,
            };
            *window = UpdateWindow::default();
            metrics.eval_picks.set(f64::from(row.eval_picks));
            log.push(row)?;
            self.checkpoint(learner)?;
            eprintln!(
                "eval  env steps {:>7}  updates {:>7}  picks {:.3}  outside W_I {:.3}  return {:.2}  (random in W_I: picks {:.3})",
                row.env_steps,
                row.updates,
                row.eval_picks,
                row.eval_out_of_workspace,
                row.eval_return,
                baseline.picks
            );
            Ok(())
        };

        while self.env_steps.load(Ordering::Relaxed) < schedule.env_steps {
            anyhow::ensure!(
                !self.shutdown.load(Ordering::Relaxed),
                "an actor stopped the run"
            );
            if self.episodes.load(Ordering::Relaxed) >= next_eval {
                evaluate_now(learner, &mut window, &mut last_eval)?;
                next_eval += schedule.eval_every_episodes;
            }
            if client.sample_into(
                self.config.learner.batch_size,
                Duration::from_millis(50),
                &mut batch,
            )? {
                let stats = learner.update(&batch).context(
                    "training stopped; the last good checkpoint is kept: resume from it with a lower learning rate",
                )?;
                client.update_priorities(&batch.keys, &stats.priorities)?;
                window.loss += f64::from(stats.loss);
                window.q += f64::from(stats.mean_q);
                window.n += 1;
                metrics.record(&stats);
                if stats.updates % schedule.publish_every_updates == 0 {
                    self.weights.publish(learner.policy_weights()?);
                }
            }
            if last_status.elapsed() >= Duration::from_secs(10) {
                last_status = Instant::now();
                let steps = self.env_steps.load(Ordering::Relaxed);
                eprintln!(
                    "train env steps {steps:>7}/{} ({:.0}%)  updates {:>7}  episodes {:>5}  loss {:.4}  {:.0} s",
                    schedule.env_steps,
                    100.0 * steps as f64 / schedule.env_steps as f64,
                    learner.updates(),
                    self.episodes.load(Ordering::Relaxed),
                    window.loss / f64::from(window.n.max(1)),
                    self.wall_s()
                );
            }
        }
        evaluate_now(learner, &mut window, &mut last_eval)?;
        Ok(TrainSummary {
            env_steps: self.env_steps.load(Ordering::Relaxed),
            updates: learner.updates(),
            episodes: self.episodes.load(Ordering::Relaxed),
            wall_s: self.started.elapsed().as_secs_f64(),
            final_eval: last_eval,
            baseline_random_safe: baseline,
            params: learner.architecture().param_count(),
            mode: learner.runtime().mode(),
        })
    }

    fn wall_s(&self) -> f64 {
        self.state.wall_s + self.started.elapsed().as_secs_f64()
    }

    fn checkpoint(&self, learner: &Learner) -> anyhow::Result<()> {
        let state = RunState {
            env_steps: self.env_steps.load(Ordering::Relaxed),
            episodes: self.episodes.load(Ordering::Relaxed),
            wall_s: self.wall_s(),
            ..self.state.clone()
        };
        learner.save_checkpoint(self.checkpoint_dir, serde_json::to_value(state)?)
    }
}
