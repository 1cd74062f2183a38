//! `unload bench system`: the whole system's speed in one invocation, printed as one
//! JSON object with each figure next to its bar:
//! - an `unload replay` process alone: the CPU it takes idle, as a share of one core,
//!   and the time from an actor's send to its insert (`--baseline-exe`: also another
//!   build's replay, in the same run);
//! - actor scaling: decisions/s of 2 actor processes against twice those of 1, over
//!   a `unload replay` process, with weights the bench publishes once (no learner);
//! - the share of an actor's wall time spent in `sink.send` (`actor_send_seconds_total`);
//! - the paper-size network's weights broadcast to 4 iceoryx2 subscribers, until each
//!   actor's policy acts with them;
//! - env steps/s and updates/s of `unload train --actors 1|2` against
//!   `--single-process`, and the replay ratio a whole quick run achieved;
//! - the simulator's decisions/s, scripted and uniform random in W_I.
//!
//! Progress goes to stderr, one line per phase. Every child process is killed and
//! the temp directory removed on every exit path (SIGINT/SIGTERM included).

use std::fmt::Display;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Context;
use serde_json::{Value, json};
use unload_actors::policy::ActorPolicy;
use unload_actors::weights_source::{WeightsPublisher, WeightsSource};
use unload_launcher::supervisor::child_output::{Announced, copy_stderr, last_line};
use unload_launcher::supervisor::{ChildGuard, metric_sum, scrape};
use unload_launcher::training_config::TrainConfig;
use unload_launcher::weights_ipc::{IpcWeightsIn, IpcWeightsOut};
use unload_learner::Learner;
use unload_networks::{EncodedWeights, LearnerConfig, PolicyWeights};
use unload_replay::transport::ipc::cleanup_stale;
use unload_replay::{ReplayConfig, ServiceConfig, Shutdown};
use unload_sim::bench::{bench_scripted, median};
use unload_sim::rollout::run_episode;
use unload_sim::{EnvConfig, PolicyKind, UnloadEnv};

mod children;
mod replay_alone;
mod scaling;
mod simulator;
mod training;
mod weights;

use children::{Proc, TempDir, Threads};
use simulator::simulator;

/// Bar of `actor_scaling_efficiency`.
const SCALING_BAR: f64 = 0.9;
/// Bar of `ipc_share`.
const IPC_SHARE_BAR: f64 = 0.05;
/// Bar of `weights_broadcast_p50_ms`.
const BROADCAST_BAR_MS: f64 = 50.0;
/// Bar of `replay_idle_core_share`.
const IDLE_SHARE_BAR: f64 = 0.01;
/// Longest window of `replay_idle_core_share`.
const IDLE_WINDOW: Duration = Duration::from_secs(10);
/// Timed sends of `replay_alone`.
const LATENCY_SENDS: usize = 300;
/// Pause between them.
const LATENCY_GAP: Duration = Duration::from_millis(20);
/// Clock ticks per second of `/proc/PID/stat` (Linux's USER_HZ).
const USER_HZ: f64 = 100.0;
/// Bar of `replay_ratio_error`.
const RATIO_ERROR_BAR: f64 = 0.05;
/// Subscribers of the weights broadcast.
const SUBSCRIBERS: usize = 4;
/// Timed publishes of the weights broadcast (after one warm-up).
const PUBLISHES: u64 = 10;
/// Simulator episodes per policy.
const SIM_EPISODES: usize = 5;
/// `--steps` of the training runs: never reached, they are stopped after the window.
const TRAIN_STEPS: u64 = 1_000_000_000;
/// How often conditions and children are checked.
const POLL: Duration = Duration::from_millis(200);

/// Arguments of `unload bench system`.
#[derive(clap::Args)]
pub struct Args {
    /// Print the JSON object (the only output format).
    #[arg(long)]
    pub json: bool,
    /// Seconds of each measured window (each actor count, each training run).
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..=3600))]
    pub seconds: u64,
    /// Another build's `unload` binary (e.g. of the previous commit): its replay
    /// process is measured alone beside this build's (idle CPU, send-to-insert
    /// latency), in the same run.
    #[arg(long)]
    pub baseline_exe: Option<PathBuf>,
    /// Run only these phases (comma-separated); all of them when not given.
    #[arg(long, value_enum, value_delimiter = ',')]
    pub only: Vec<Phase>,
}

/// A phase of the bench, in the order they run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Phase {
    /// A replay process alone (and the baseline build's).
    Replay,
    /// Actor scaling and the send share.
    Scaling,
    /// The weights broadcast.
    Weights,
    /// Multi- against single-process training, and a whole quick run's ratio.
    Training,
    /// The simulator's decisions/s.
    Simulator,
}

/// Runs the phases and prints the JSON object.
pub fn run(args: Args) -> anyhow::Result<()> {
    let bench = Bench {
        exe: std::env::current_exe().context("cannot find the unload binary")?,
        window: Duration::from_secs(args.seconds),
        shutdown: Shutdown::on_signals()?,
        runtime: tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .context("cannot start the scraping runtime")?,
        dir: TempDir::new()?,
    };
    let runs = |phase| args.only.is_empty() || args.only.contains(&phase);
    let started = Instant::now();
    let mut report = json!({
        "seconds": args.seconds,
        "cpus": std::thread::available_parallelism().map_or(0, |n| n.get()),
    });
    if runs(Phase::Replay) {
        progress("replay alone: idle CPU and send-to-insert latency");
        let mut replay_alone = json!({ "this_build": bench.replay_alone(&bench.exe, "this")? });
        if let Some(exe) = &args.baseline_exe {
            replay_alone["baseline_build"] = bench.replay_alone(exe, "baseline")?;
        }
        let idle = replay_alone["this_build"]["idle_core_share"].as_f64();
        let mut idle = barred(idle, "<= 0.01", |v| v <= IDLE_SHARE_BAR);
        idle["baseline_build"] = replay_alone["baseline_build"]["idle_core_share"].clone();
        report["replay_idle_core_share"] = idle;
        report["replay_alone"] = replay_alone;
    }
    if runs(Phase::Scaling) {
        let (scaling, ipc_share) = bench.actor_scaling()?;
        report["actor_scaling_efficiency"] = scaling;
        report["ipc_share"] = ipc_share;
    }
    if runs(Phase::Weights) {
        progress("weights broadcast: paper network to 4 subscribers");
        report["weights_broadcast_p50_ms"] = bench.weights_broadcast()?;
    }
    if runs(Phase::Training) {
        let (training, replay_ratio_error) = bench.training()?;
        report["replay_ratio_error"] = replay_ratio_error;
        report["training"] = training;
    }
    if runs(Phase::Simulator) {
        progress("simulator: scripted and random-in-W_I episodes");
        report["simulator"] = simulator()?;
    }
    report["wall_s"] = json!(started.elapsed().as_secs_f64());
    println!("{report}");
    Ok(())
}

fn progress(message: impl Display) {
    eprintln!("bench system: {message}");
}

/// A figure with its bar (`bar` says how `met` was decided).
pub(crate) fn barred(value: Option<f64>, bar: &str, met: impl Fn(f64) -> bool) -> Value {
    json!({ "value": value, "bar": bar, "met": value.is_some_and(met) })
}

/// What the bench holds while it runs. `dir` is declared last: it is removed after
/// everything else is dropped.
struct Bench {
    exe: PathBuf,
    window: Duration,
    shutdown: Shutdown,
    runtime: tokio::runtime::Runtime,
    dir: TempDir,
}

impl Bench {
    pub(super) fn spawn(&self, name: &str, args: &[&str]) -> anyhow::Result<Proc> {
        Proc::spawn(
            &self.exe,
            name,
            args,
            self.dir.0.join(format!("{name}.log")),
        )
    }

    /// The sum of metric `name` at `addr` (0 when it is not exported yet).
    pub(super) fn metric(&self, addr: &str, name: &str) -> anyhow::Result<f64> {
        let body = self
            .runtime
            .block_on(scrape(addr))
            .with_context(|| format!("cannot scrape http://{addr}/metrics"))?;
        Ok(metric_sum(&body, name).unwrap_or(0.0))
    }

    /// Fails when interrupted or when one of `procs` has exited.
    pub(super) fn check(&self, procs: &mut [&mut Proc]) -> anyhow::Result<()> {
        anyhow::ensure!(!self.shutdown.requested(), "interrupted");
        procs.iter_mut().try_for_each(|p| p.running())
    }

    /// Sleeps `duration`, checking `procs` as it goes.
    pub(super) fn sleep(&self, duration: Duration, procs: &mut [&mut Proc]) -> anyhow::Result<()> {
        let end = Instant::now() + duration;
        loop {
            self.check(procs)?;
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(());
            }
            std::thread::sleep(left.min(POLL));
        }
    }

    /// Polls `done` until it holds, checking `procs`; fails after `timeout`.
    pub(super) fn wait_for(
        &self,
        what: &str,
        timeout: Duration,
        procs: &mut [&mut Proc],
        mut done: impl FnMut() -> anyhow::Result<bool>,
    ) -> anyhow::Result<()> {
        let deadline = Instant::now() + timeout;
        loop {
            self.check(procs)?;
            if done()? {
                return Ok(());
            }
            anyhow::ensure!(Instant::now() < deadline, "no {what} within {timeout:?}");
            std::thread::sleep(POLL);
        }
    }

    /// `config` as a training config file in the temp directory.
    pub(super) fn write_config(&self, name: &str, config: &TrainConfig) -> anyhow::Result<String> {
        let path = self.dir.0.join(name);
        std::fs::write(&path, config.to_toml()?)
            .with_context(|| format!("cannot write {}", path.display()))?;
        path.to_str()
            .map(str::to_string)
            .context("temp path is not UTF-8")
    }
}
