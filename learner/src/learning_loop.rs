//! The one learner loop of every deployment (threads or processes): sample a batch ->
//! update -> send priorities -> metrics -> publish weights -> evaluate and checkpoint,
//! generic over the replay client and the weights publisher. Env steps and episodes
//! are the whole system's, as the replay counts them (they come with every batch).

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Context;
use serde::{Deserialize, Serialize};
use unload_actors::evaluation::Evaluation;
use unload_actors::evaluator::Evaluator;
use unload_actors::run_state::RunState;
use unload_actors::settings::AgentConfig;
use unload_actors::weights_source::WeightsPublisher;
use unload_replay::{Batch, LearnerReplayClient, ReplayProgress, Shutdown};
use unload_report::training_log::LogRow;

use crate::Learner;
use crate::metrics::LearnerMetrics;

/// What the run achieved, printed as JSON at the end.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainSummary {
    /// Environment steps taken (all actors).
    pub env_steps: u64,
    /// Learner updates.
    pub updates: u64,
    /// Actor episodes finished.
    pub episodes: u64,
    /// Seconds of this invocation.
    pub wall_s: f64,
    /// Whether the schedule's env steps were reached (false: stopped early).
    pub complete: bool,
    /// Transitions sampled per transition inserted from the end of the random phase
    /// (`schedule.random_steps`) to the end of this learner's run: what the rate
    /// limiter holds near `samples_per_insert` (`null`: the run ended before).
    #[serde(default)]
    pub samples_per_insert: Option<f64>,
    /// The last greedy evaluation.
    pub final_eval: Evaluation,
    /// Uniform random over in-workspace pixels on the same evaluation seeds.
    pub baseline_random_safe: Evaluation,
    /// Network parameters.
    pub params: usize,
    /// Device and precision of the learner.
    pub mode: String,
}

/// The replay ratio achieved after the random phase: sampled transitions per
/// inserted one, counted from the first batch past `schedule.random_steps`.
struct AchievedRatio {
    random_steps: u64,
    batch_size: u64,
    /// Env steps and updates at that batch.
    start: Option<(u64, u64)>,
}

impl AchievedRatio {
    fn new(config: AgentConfig<'_>) -> Self {
        Self {
            random_steps: config.schedule.random_steps,
            batch_size: config.learner.batch_size as u64,
            start: None,
        }
    }

    /// Notes the counters after a batch.
    fn observe(&mut self, env_steps: u64, updates: u64) {
        if self.start.is_none() && env_steps >= self.random_steps {
            self.start = Some((env_steps, updates));
        }
    }

    fn achieved(&self, env_steps: u64, updates: u64) -> Option<f64> {
        let (steps0, updates0) = self.start?;
        let inserted = env_steps.checked_sub(steps0).filter(|&n| n > 0)?;
        Some(((updates - updates0) * self.batch_size) as f64 / inserted as f64)
    }
}

/// The learner loop of one run.
pub struct LearnerLoop<'a, C: LearnerReplayClient, P: WeightsPublisher> {
    /// The run's config.
    pub config: AgentConfig<'a>,
    /// Where batches come from and priorities go.
    pub client: &'a mut C,
    /// Where the acting weights go.
    pub weights: &'a mut P,
    /// Run directory: metrics.csv, curves.png, checkpoint/.
    pub out: &'a Path,
    /// Stops the loop (checkpoint written, summary returned with `complete: false`).
    pub shutdown: &'a Shutdown,
}

/// Running means of the update statistics between two log rows.
#[derive(Default)]
struct UpdateWindow {
    loss: f64,
    q: f64,
    n: u32,
}

impl<C: LearnerReplayClient, P: WeightsPublisher> LearnerLoop<'_, C, P> {
    /// Trains `learner` from `state` until the system has taken
    /// `schedule.env_steps` environment steps (or shutdown), evaluating every
    /// `eval_every_episodes` episodes (on the evaluator thread) and checkpointing
    /// when an evaluation starts and every `checkpoint_every_updates` updates.
    pub fn run(self, learner: &mut Learner, state: RunState) -> anyhow::Result<TrainSummary> {
        let started = Instant::now();
        let schedule = &self.config.schedule;
        let checkpoint_dir = self.out.join("checkpoint");
        let metrics = LearnerMetrics::get();
        let mut evaluator = Evaluator::spawn(
            self.config,
            &learner.policy_weights()?,
            state.seed,
            self.out,
        )?;
        let mut progress = ReplayProgress {
            inserts: state.env_steps,
            episodes: state.episodes,
        };
        let mut next_eval = progress.episodes + schedule.eval_every_episodes;
        let mut window = UpdateWindow::default();
        let mut ratio = AchievedRatio::new(self.config);
        let mut batch = Batch::default();
        let mut last_status = Instant::now();
        let wall_s = |state: &RunState| state.wall_s + started.elapsed().as_secs_f64();
        let checkpoint = |learner: &Learner, progress: ReplayProgress| {
            let state = RunState {
                env_steps: progress.inserts,
                episodes: progress.episodes,
                wall_s: wall_s(&state),
                ..state.clone()
            };
            learner.save_checkpoint(&checkpoint_dir, serde_json::to_value(state)?)
        };
        // The row of an evaluation of the weights as they are now (the evaluator
        // fills in the evaluation's columns).
        let row = |learner: &Learner, progress: ReplayProgress, window: &mut UpdateWindow| {
            let n = f64::from(window.n.max(1));
            let row = LogRow {
                env_steps: progress.inserts,
                updates: learner.updates(),
                episodes: progress.episodes,
                wall_s: wall_s(&state),
                loss: (window.loss / n) as f32,
                mean_q: (window.q / n) as f32,
                ..LogRow::default()
            };
            *window = UpdateWindow::default();
            row
        };
        let report = |row: LogRow| {
            metrics.eval_picks.set(f64::from(row.eval_picks));
            metrics
                .eval_out_of_workspace
                .set(f64::from(row.eval_out_of_workspace));
            eprintln!(
                "eval  env steps {:>7}  updates {:>7}  picks {:.3}  outside W_I {:.3}  return {:.2}  (random in W_I: picks {:.3})",
                row.env_steps,
                row.updates,
                row.eval_picks,
                row.eval_out_of_workspace,
                row.eval_return,
                row.baseline_picks
            );
        };

        self.weights.publish(learner.policy_weights()?)?;
        while progress.inserts < schedule.env_steps && !self.shutdown.requested() {
            self.weights.serve_late_joiners();
            if let Some(done) = evaluator.poll()? {
                report(done);
            }
            if progress.episodes >= next_eval && !evaluator.busy() {
                evaluator.start(
                    learner.policy_weights()?,
                    row(learner, progress, &mut window),
                )?;
                checkpoint(learner, progress)?;
                next_eval = progress.episodes + schedule.eval_every_episodes;
            }
            let sampled = self.client.sample_into(
                self.config.learner.batch_size,
                Duration::from_millis(50),
                &mut batch,
            );
            // On shutdown the replay may stop first: that ends the run, it is no error.
            let sampled = match sampled {
                Err(_) if self.shutdown.requested() => break,
                sampled => sampled?,
            };
            if sampled {
                // A restored replay may count a little less than we saw: keep the max.
                progress.inserts = progress.inserts.max(batch.progress.inserts);
                progress.episodes = progress.episodes.max(batch.progress.episodes);
                metrics.record_progress(progress.inserts, progress.episodes);
                // Trap: a NaN loss must not overwrite the last good checkpoint.
                let stats = learner.update(&batch).context(
                    "training stopped; the last good checkpoint is kept: resume from it with a lower learning rate",
                )?;
                match self
                    .client
                    .update_priorities(&batch.keys, &stats.priorities)
                {
                    Err(_) if self.shutdown.requested() => break,
                    updated => updated?,
                }
                window.loss += f64::from(stats.loss);
                window.q += f64::from(stats.mean_q);
                window.n += 1;
                metrics.record(&stats);
                // After the update: the batch that starts the count is not in it.
                ratio.observe(progress.inserts, learner.updates());
                if stats.updates % schedule.publish_every_updates == 0 {
                    self.weights.publish(learner.policy_weights()?)?;
                }
                if stats.updates % schedule.checkpoint_every_updates == 0 {
                    checkpoint(learner, progress)?;
                }
            }
            if last_status.elapsed() >= Duration::from_secs(10) {
                last_status = Instant::now();
                eprintln!(
                    "train env steps {:>7}/{} ({:.0}%)  updates {:>7}  episodes {:>5}  loss {:.4}  {:.0} s",
                    progress.inserts,
                    schedule.env_steps,
                    100.0 * progress.inserts as f64 / schedule.env_steps as f64,
                    learner.updates(),
                    progress.episodes,
                    window.loss / f64::from(window.n.max(1)),
                    wall_s(&state)
                );
            }
        }
        let complete = progress.inserts >= schedule.env_steps;
        // Checkpoint first: a stopped learner must not wait on an evaluation to keep
        // its updates.
        checkpoint(learner, progress)?;
        if let Some(done) = evaluator.wait()? {
            report(done);
        }
        if complete {
            let last = row(learner, progress, &mut window);
            report(evaluator.run_now(learner.policy_weights()?, last)?);
        }
        Ok(TrainSummary {
            env_steps: progress.inserts,
            updates: learner.updates(),
            episodes: progress.episodes,
            wall_s: started.elapsed().as_secs_f64(),
            complete,
            samples_per_insert: ratio.achieved(progress.inserts, learner.updates()),
            final_eval: evaluator.last,
            baseline_random_safe: evaluator.baseline,
            params: learner.architecture().param_count(),
            mode: learner.runtime().mode(),
        })
    }
}
