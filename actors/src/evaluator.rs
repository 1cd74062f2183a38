//! The evaluator: greedy masked episodes on the run's fixed seeds, on its own thread,
//! so the learner keeps training while it plays. Each evaluation appends a row to
//! `metrics.csv` and redraws `curves.png`.

use std::path::Path;
use std::thread::JoinHandle;

use crate::policy::ActorPolicy;
use crossbeam_channel::{Receiver, Sender, TryRecvError, bounded};
use unload_networks::PolicyWeights;
use unload_sim::policy::SafeRandomPolicy;
use unload_sim::seeds::held_out;
use unload_sim::{SceneFamily, UnloadEnv};

use crate::evaluation::{Evaluation, GreedyPolicy, evaluate};
use crate::settings::AgentConfig;
use unload_report::training_log::{LogRow, TrainingLog};

/// Seeds of the evaluation episodes: fixed per run seed, held out of `family`'s range
/// and so never a training seed.
pub fn evaluation_seeds(family: SceneFamily, seed: u64, episodes: usize) -> Vec<u64> {
    (0..episodes as u64)
        .map(|i| {
            held_out(
                family,
                seed.wrapping_mul(1_000_003).wrapping_add(0xE7A1_0000 + i),
            )
        })
        .collect()
}

/// An evaluation to run: the weights, and the row to complete with its result.
struct Request {
    weights: PolicyWeights,
    row: LogRow,
}

/// The evaluator thread and its channels.
pub struct Evaluator {
    requests: Option<Sender<Request>>,
    results: Receiver<anyhow::Result<LogRow>>,
    thread: Option<JoinHandle<()>>,
    busy: bool,
    /// Uniform random in W_I on the same seeds (computed once, at start).
    pub baseline: Evaluation,
    /// The last finished evaluation.
    pub last: Evaluation,
}

impl Evaluator {
    /// Opens `out/metrics.csv`, plays the baseline and starts the thread.
    pub fn spawn(
        config: AgentConfig<'_>,
        first: &PolicyWeights,
        seed: u64,
        out: &Path,
    ) -> anyhow::Result<Self> {
        let mut env = UnloadEnv::new(config.env.env_config())?;
        let seeds = evaluation_seeds(config.env.scene, seed, config.schedule.eval_episodes);
        let baseline = evaluate(&mut env, &seeds, &mut SafeRandomPolicy::new(seed))?;
        let policy = ActorPolicy::new(config.learner, first)?;
        let log = TrainingLog::open(out)?;
        let (requests, inbox) = bounded::<Request>(1);
        let (outbox, results) = bounded(1);
        let thread = std::thread::Builder::new()
            .name("evaluator".into())
            .spawn(move || {
                let mut state = EvaluatorState {
                    env,
                    seeds,
                    policy,
                    log,
                    baseline,
                };
                for request in inbox {
                    let result = state.run(request);
                    let failed = result.is_err();
                    if outbox.send(result).is_err() || failed {
                        return;
                    }
                }
            })?;
        Ok(Self {
            requests: Some(requests),
            results,
            thread: Some(thread),
            busy: false,
            baseline,
            last: Evaluation::default(),
        })
    }

    /// Whether an evaluation is running.
    pub fn busy(&self) -> bool {
        self.busy
    }

    /// Starts an evaluation of `weights` (call when not [`Evaluator::busy`]).
    pub fn start(&mut self, weights: PolicyWeights, row: LogRow) -> anyhow::Result<()> {
        anyhow::ensure!(!self.busy, "an evaluation is already running");
        self.send(Request { weights, row })
    }

    fn send(&mut self, request: Request) -> anyhow::Result<()> {
        self.requests
            .as_ref()
            .and_then(|r| r.send(request).ok())
            .ok_or_else(|| anyhow::anyhow!("the evaluator thread has stopped"))?;
        self.busy = true;
        Ok(())
    }

    /// The row of an evaluation that finished since the last call.
    pub fn poll(&mut self) -> anyhow::Result<Option<LogRow>> {
        match self.results.try_recv() {
            Ok(result) => self.finished(result).map(Some),
            Err(TryRecvError::Empty) => Ok(None),
            Err(TryRecvError::Disconnected) if !self.busy => Ok(None),
            Err(TryRecvError::Disconnected) => anyhow::bail!("the evaluator thread died"),
        }
    }

    fn finished(&mut self, result: anyhow::Result<LogRow>) -> anyhow::Result<LogRow> {
        self.busy = false;
        let row = result?;
        self.last = Evaluation {
            picks: row.eval_picks,
            out_of_workspace: row.eval_out_of_workspace,
            episode_return: row.eval_return,
        };
        Ok(row)
    }

    /// Waits for a running evaluation, if any (its row is returned).
    pub fn wait(&mut self) -> anyhow::Result<Option<LogRow>> {
        if !self.busy {
            return Ok(None);
        }
        let result = self
            .results
            .recv()
            .map_err(|_| anyhow::anyhow!("the evaluator thread died"))?;
        self.finished(result).map(Some)
    }

    /// Runs one last evaluation and waits for it.
    pub fn run_now(&mut self, weights: PolicyWeights, row: LogRow) -> anyhow::Result<LogRow> {
        self.wait()?;
        self.send(Request { weights, row })?;
        Ok(self.wait()?.expect("an evaluation was sent"))
    }
}

impl Drop for Evaluator {
    fn drop(&mut self) {
        self.requests = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// What the evaluator thread owns.
struct EvaluatorState {
    env: UnloadEnv,
    seeds: Vec<u64>,
    policy: ActorPolicy,
    log: TrainingLog,
    baseline: Evaluation,
}

impl EvaluatorState {
    fn run(&mut self, request: Request) -> anyhow::Result<LogRow> {
        self.policy.set_weights(&request.weights)?;
        let eval = evaluate(
            &mut self.env,
            &self.seeds,
            &mut GreedyPolicy::new(&mut self.policy),
        )?;
        // A failed forward pass would otherwise play the argmax of zeros.
        if let Some(error) = self.policy.take_error() {
            return Err(error.context("the evaluation's network failed"));
        }
        let row = LogRow {
            eval_picks: eval.picks,
            eval_out_of_workspace: eval.out_of_workspace,
            eval_return: eval.episode_return,
            baseline_picks: self.baseline.picks,
            ..request.row
        };
        self.log.push(row)?;
        Ok(row)
    }
}
