//! `unload bench system`: the whole system's speed in one invocation, printed as one
//! JSON object with each figure next to its bar:
//! - an `unload replay` process alone: the CPU it takes idle, as a share of one core,
//!   and the time from an actor's send to its insert (`--baseline-exe`: also another
//!   build's replay, in the same run);
//! - actor scaling: decisions/s of 2 actor processes against twice those of 1, over
//!   a `unload replay` process, with weights the bench publishes once (no learner);
//! - the share of an actor's wall time spent in `sink.send` (`actor_send_seconds_total`);
//! - the paper-size network's weights broadcast to 4 iceoryx2 subscribers;
//! - env steps/s and updates/s of `unload train --actors 1|2` against
//!   `--single-process`, and the replay ratio a whole quick run achieved;
//! - the simulator's decisions/s, scripted and uniform random in W_I.
//!
//! Progress goes to stderr, one line per phase. Every child process is killed and
//! the temp directory removed on every exit path (SIGINT/SIGTERM included).

use std::fmt::Display;
use std::fs::File;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Context;
use serde_json::{Value, json};
use unload_actors::launcher::{metric_sum, metrics_address, scrape};
use unload_actors::training_config::TrainConfig;
use unload_actors::weights_ipc::{IpcWeightsIn, IpcWeightsOut};
use unload_actors::weights_source::{WeightsPublisher, WeightsSource};
use unload_learner::{Learner, PolicyWeights};
use unload_replay::TransitionSink;
use unload_replay::transport::ipc::{IpcSink, cleanup_stale};
use unload_replay::{ReplayConfig, ServiceConfig, Shutdown};
use unload_sim::bench::{bench_scripted, median};
use unload_sim::rollout::run_episode;
use unload_sim::{EnvConfig, PolicyKind, UnloadEnv};

/// Bar of `actor_scaling_efficiency`.
const SCALING_BAR: f64 = 0.85;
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
/// `rate_limiter.min_size` of the actor-scaling replay: never reached, nothing samples.
const NO_SAMPLING: usize = 1_000_000_000;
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
}

/// Runs every phase and prints the JSON object.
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
    let started = Instant::now();
    progress("simulator: scripted and random-in-W_I episodes");
    let sim = simulator()?;
    progress("weights broadcast: paper network to 4 subscribers");
    let broadcast = bench.weights_broadcast()?;
    progress("replay alone: idle CPU and send-to-insert latency");
    let mut replay_alone = json!({ "this_build": bench.replay_alone(&bench.exe, "this")? });
    if let Some(exe) = &args.baseline_exe {
        replay_alone["baseline_build"] = bench.replay_alone(exe, "baseline")?;
    }
    let idle = replay_alone["this_build"]["idle_core_share"].as_f64();
    let mut idle = barred(idle, "<= 0.01", |v| v <= IDLE_SHARE_BAR);
    idle["baseline_build"] = replay_alone["baseline_build"]["idle_core_share"].clone();
    let (scaling, ipc_share) = bench.actor_scaling()?;
    let (training, replay_ratio_error) = bench.training()?;
    let report = json!({
        "seconds": args.seconds,
        "cpus": std::thread::available_parallelism().map_or(0, |n| n.get()),
        "replay_idle_core_share": idle,
        "replay_alone": replay_alone,
        "actor_scaling_efficiency": scaling,
        "ipc_share": ipc_share,
        "weights_broadcast_p50_ms": broadcast,
        "replay_ratio_error": replay_ratio_error,
        "training": training,
        "simulator": sim,
        "wall_s": started.elapsed().as_secs_f64(),
    });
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

/// Scripted decisions/s (`unload bench sim`) and those of uniform random in W_I,
/// whose picks make columns collapse (more physics per decision).
fn simulator() -> anyhow::Result<Value> {
    let config = EnvConfig::default();
    let scripted = bench_scripted(config.clone(), SIM_EPISODES, 0)?;
    let (mut rates, mut picks, mut fallen) = (Vec::new(), 0, 0);
    for seed in 0..SIM_EPISODES as u64 {
        let mut env = UnloadEnv::new(config.clone())?;
        let mut policy = PolicyKind::RandomSafe.build(seed, &config.episode.scripted);
        let start = Instant::now();
        let summary = run_episode(&mut env, policy.as_mut(), seed, |_, _| Ok(()))?;
        rates.push(summary.steps as f64 / start.elapsed().as_secs_f64());
        picks += summary.picks;
        fallen += summary.fallen;
    }
    let episodes = SIM_EPISODES as f64;
    Ok(json!({
        "scripted_decisions_per_s": scripted.decisions_per_s,
        "random_safe_decisions_per_s": median(&mut rates),
        "random_safe_picks_per_episode": picks as f64 / episodes,
        "random_safe_fallen_per_episode": fallen as f64 / episodes,
        "episodes": SIM_EPISODES,
        "scripted": scripted,
    }))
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

/// One actor-scaling run: several actor processes over one replay.
struct ActorsRun {
    /// Transitions the replay inserted per second.
    decisions_per_s: f64,
    /// Per actor: fraction of its wall time spent in `sink.send`.
    ipc_share: Vec<f64>,
    /// Per actor: CPU seconds per second (1 = a whole core).
    actor_core_share: Vec<f64>,
    /// The replay's CPU seconds per second.
    replay_core_share: f64,
    /// Seconds of the window.
    window_s: f64,
}

/// One training run, measured over a window that starts at the first update.
struct TrainRun {
    env_steps_per_s: f64,
    updates_per_s: f64,
    /// Sampled per inserted transition within the window.
    samples_per_insert: f64,
    window_s: f64,
    /// The run's own JSON summary (the last stdout line), if it printed one.
    summary: Option<Value>,
}

impl Bench {
    fn spawn(&self, name: &str, args: &[&str]) -> anyhow::Result<Proc> {
        Proc::spawn(
            &self.exe,
            name,
            args,
            self.dir.0.join(format!("{name}.log")),
        )
    }

    /// The sum of metric `name` at `addr` (0 when it is not exported yet).
    fn metric(&self, addr: &str, name: &str) -> anyhow::Result<f64> {
        let body = self
            .runtime
            .block_on(scrape(addr))
            .with_context(|| format!("cannot scrape http://{addr}/metrics"))?;
        Ok(metric_sum(&body, name).unwrap_or(0.0))
    }

    /// Fails when interrupted or when one of `procs` has exited.
    fn check(&self, procs: &mut [&mut Proc]) -> anyhow::Result<()> {
        anyhow::ensure!(!self.shutdown.requested(), "interrupted");
        procs.iter_mut().try_for_each(|p| p.running())
    }

    /// Sleeps `duration`, checking `procs` as it goes.
    fn sleep(&self, duration: Duration, procs: &mut [&mut Proc]) -> anyhow::Result<()> {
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
    fn wait_for(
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
    fn write_config(&self, name: &str, config: &TrainConfig) -> anyhow::Result<String> {
        let path = self.dir.0.join(name);
        std::fs::write(&path, config.to_toml()?)
            .with_context(|| format!("cannot write {}", path.display()))?;
        path.to_str()
            .map(str::to_string)
            .context("temp path is not UTF-8")
    }

    /// The paper network's weights from one publisher to [`SUBSCRIBERS`] subscriber
    /// threads: time from the start of `publish` until every subscriber holds the
    /// version decoded, over [`PUBLISHES`] versions after a warm-up.
    fn weights_broadcast(&self) -> anyhow::Result<Value> {
        let mut config = ReplayConfig::default();
        config.service.name = format!("unload-bench/system-{}-weights", std::process::id());
        let learner = Learner::new(TrainConfig::preset("paper")?.learner)?;
        let weights = learner.policy_weights()?;
        let params = learner.architecture().param_count();
        drop(learner);
        let (mut encode, mut decode, mut bytes) = (Vec::new(), Vec::new(), 0);
        for _ in 0..3 {
            let start = Instant::now();
            let encoded = weights.to_bytes();
            encode.push(start.elapsed().as_secs_f64() * 1e3);
            let start = Instant::now();
            PolicyWeights::from_bytes(&encoded)?;
            decode.push(start.elapsed().as_secs_f64() * 1e3);
            bytes = encoded.len();
        }
        let result = self.broadcast(&config.service, &weights);
        if let Err(error) = cleanup_stale(&config) {
            progress(format_args!(
                "cannot clean up the weights service: {error:#}"
            ));
        }
        let (mut latencies, mut publishes) = result?;
        let max = latencies.iter().copied().fold(0.0, f64::max);
        let p50 = median(&mut latencies);
        let mut value = barred(Some(p50), "<= 50", |v| v <= BROADCAST_BAR_MS);
        value["max_ms"] = json!(max);
        value["publish_call_p50_ms"] = json!(median(&mut publishes));
        value["encode_ms"] = json!(median(&mut encode));
        value["decode_ms"] = json!(median(&mut decode));
        value["subscribers"] = json!(SUBSCRIBERS);
        value["publishes"] = json!(PUBLISHES);
        value["params"] = json!(params);
        value["bytes"] = json!(bytes);
        Ok(value)
    }

    /// Milliseconds until all subscribers hold each version, and of each publish call.
    fn broadcast(
        &self,
        service: &ServiceConfig,
        weights: &PolicyWeights,
    ) -> anyhow::Result<(Vec<f64>, Vec<f64>)> {
        let mut out = IpcWeightsOut::open(service)?;
        let (sender, received) = mpsc::channel::<anyhow::Result<(usize, u64, Instant)>>();
        let mut threads = Threads::default();
        for i in 0..SUBSCRIBERS {
            let (service, sender, stop) = (service.clone(), sender.clone(), threads.stop.clone());
            threads.spawn(move || {
                let poll = || -> anyhow::Result<()> {
                    let input = IpcWeightsIn::open(&service)?;
                    let mut have = u64::MAX;
                    while !stop.load(Ordering::Relaxed) {
                        match input.newer_than(have)? {
                            Some(weights) => {
                                have = weights.version;
                                let _ = sender.send(Ok((i, have, Instant::now())));
                            }
                            None => std::thread::sleep(Duration::from_micros(100)),
                        }
                    }
                    Ok(())
                };
                if let Err(error) = poll() {
                    let _ = sender.send(Err(error));
                }
            })?;
        }
        let (mut latencies, mut publishes) = (Vec::new(), Vec::new());
        // Version 1 warms up (the publisher is created, late subscribers connect).
        for version in 1..=PUBLISHES + 1 {
            let mut next = weights.clone();
            next.version = version;
            let start = Instant::now();
            out.publish(next)?;
            let published = start.elapsed();
            let mut seen: [Option<Instant>; SUBSCRIBERS] = [None; SUBSCRIBERS];
            while seen.iter().any(Option::is_none) {
                out.serve_late_joiners();
                match received.recv_timeout(Duration::from_millis(5)) {
                    Ok(Ok((i, v, at))) if v == version => seen[i] = Some(at),
                    Ok(Ok(_)) => {}
                    Ok(Err(error)) => return Err(error.context("a weights subscriber failed")),
                    Err(mpsc::RecvTimeoutError::Timeout) => {
                        anyhow::ensure!(!self.shutdown.requested(), "interrupted");
                        anyhow::ensure!(
                            start.elapsed() < Duration::from_secs(30),
                            "weights version {version} did not reach all {SUBSCRIBERS} subscribers within 30 s"
                        );
                    }
                    Err(mpsc::RecvTimeoutError::Disconnected) => {
                        anyhow::bail!("the weights subscribers are gone")
                    }
                }
            }
            if version > 1 {
                let last = seen.iter().flatten().max().expect("all seen");
                latencies.push(last.duration_since(start).as_secs_f64() * 1e3);
                publishes.push(published.as_secs_f64() * 1e3);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok((latencies, publishes))
    }

    /// Decisions/s of 1 and 2 actor processes (network policy, then uniform random)
    /// over one replay with the rate limiter off; no learner: the bench publishes
    /// the weights once. Returns the scaling efficiency and the send share.
    fn actor_scaling(&self) -> anyhow::Result<(Value, Value)> {
        let mut config = TrainConfig::preset("quick")?;
        config.replay.rate_limiter.tolerance = f64::INFINITY;
        config.replay.rate_limiter.min_size = NO_SAMPLING;
        config.replay.service.name = format!("unload-bench/system-{}", std::process::id());
        config.replay.service.snapshot_path = PathBuf::new();
        config.schedule.random_steps = 0;
        config.validate()?;
        let network = self.write_config("actors-network.toml", &config)?;
        config.schedule.random_steps = u64::from(u32::MAX);
        let random = self.write_config("actors-random.toml", &config)?;
        let result = self.scaling_runs(&config, &network, &random);
        if let Err(error) = cleanup_stale(&config.replay) {
            progress(format_args!(
                "cannot clean up the replay's services: {error:#}"
            ));
        }
        let [one, two, random_one, random_two] = result?;
        let efficiency = |one: &ActorsRun, two: &ActorsRun| {
            (one.decisions_per_s > 0.0).then(|| two.decisions_per_s / (2.0 * one.decisions_per_s))
        };
        let mut scaling = barred(efficiency(&one, &two), ">= 0.85", |v| v >= SCALING_BAR);
        scaling["decisions_per_s_1_actor"] = json!(one.decisions_per_s);
        scaling["decisions_per_s_2_actors"] = json!(two.decisions_per_s);
        scaling["window_s"] = json!([one.window_s, two.window_s]);
        scaling["actor_core_share"] = json!([one.actor_core_share, two.actor_core_share]);
        scaling["replay_core_share"] = json!([one.replay_core_share, two.replay_core_share]);
        scaling["random_policy"] = json!({
            "value": efficiency(&random_one, &random_two),
            "decisions_per_s_1_actor": random_one.decisions_per_s,
            "decisions_per_s_2_actors": random_two.decisions_per_s,
            "window_s": [random_one.window_s, random_two.window_s],
            "actor_core_share": [random_one.actor_core_share, random_two.actor_core_share],
            "replay_core_share": [random_one.replay_core_share, random_two.replay_core_share],
        });
        let max_share = |runs: &[&ActorsRun]| {
            runs.iter()
                .flat_map(|r| r.ipc_share.iter().copied())
                .reduce(f64::max)
        };
        let mut share = barred(max_share(&[&one, &two]), "<= 0.05", |v| v <= IPC_SHARE_BAR);
        share["per_actor_1_actor"] = json!(one.ipc_share);
        share["per_actor_2_actors"] = json!(two.ipc_share);
        share["random_policy"] = json!(max_share(&[&random_one, &random_two]));
        Ok((scaling, share))
    }

    fn scaling_runs(
        &self,
        config: &TrainConfig,
        network: &str,
        random: &str,
    ) -> anyhow::Result<[ActorsRun; 4]> {
        progress("actor scaling: starting a replay process and publishing weights");
        let mut replay = self.spawn(
            "replay",
            &[
                "replay",
                "--train-config",
                network,
                "--metrics-addr",
                "127.0.0.1:0",
            ],
        )?;
        let replay_addr = replay.metrics_addr(self)?;
        let weights = Learner::new(config.learner.clone())?.policy_weights()?;
        let _publisher = Threads::publisher(config.replay.service.clone(), weights)?;
        let short = (self.window / 3).max(Duration::from_secs(1));
        let mut run = |what: &str, config: &str, ids: &[u32], window: Duration| {
            progress(format_args!(
                "actor scaling: {what}, {} s window",
                window.as_secs_f64()
            ));
            self.actors(config, ids, window, &mut replay, &replay_addr)
        };
        let runs = [
            run("1 actor, network policy", network, &[0], self.window)?,
            run("2 actors, network policy", network, &[1, 2], self.window)?,
            run("1 actor, uniform random", random, &[3], short)?,
            run("2 actors, uniform random", random, &[4, 5], short)?,
        ];
        replay.stop(Duration::from_secs(10))?;
        Ok(runs)
    }

    /// An `unload replay` process of `exe` (rate limiter off): the CPU it takes with no
    /// peer, then the time from one actor's send of a chunk until the replay confirms
    /// it has it (`IpcSink::flush`), [`LATENCY_SENDS`] times, a chunk every
    /// [`LATENCY_GAP`] as an actor between decisions.
    fn replay_alone(&self, exe: &Path, label: &str) -> anyhow::Result<Value> {
        let overrides = "[rate_limiter]\nmin_size = 1000000000\ntolerance = inf\n";
        let path = self.dir.0.join(format!("replay-{label}.toml"));
        std::fs::write(&path, overrides)
            .with_context(|| format!("cannot write {}", path.display()))?;
        let mut config = ReplayConfig::from_toml_str(overrides)?;
        config.service.name = format!("unload-bench/system-{}-{label}", std::process::id());
        let config_arg = path.to_str().context("temp path is not UTF-8")?;
        let mut replay = Proc::spawn(
            exe,
            &format!("replay-{label}"),
            &[
                "replay",
                "--config",
                config_arg,
                "--name",
                &config.service.name,
                "--snapshot",
                "",
                "--metrics-addr",
                "127.0.0.1:0",
            ],
            self.dir.0.join(format!("replay-{label}.log")),
        )?;
        replay.metrics_addr(self)?;
        let result = self.idle_and_latency(&config, &mut replay);
        replay.stop(Duration::from_secs(10))?;
        if let Err(error) = cleanup_stale(&config) {
            progress(format_args!(
                "cannot clean up the replay's services: {error:#}"
            ));
        }
        let (idle, mut latencies) = result?;
        latencies.sort_by(f64::total_cmp);
        // Nearest rank: the smallest value at or above 99 % of them.
        let p99 = latencies[(latencies.len() * 99).div_ceil(100).saturating_sub(1)];
        let p50 = median(&mut latencies);
        progress(format_args!(
            "replay alone ({label} build): idle {idle:.4} of a core, send to insert p50 {p50:.3} ms, p99 {p99:.3} ms"
        ));
        Ok(json!({
            "exe": exe.display().to_string(),
            "idle_core_share": idle,
            "send_to_insert_p50_ms": p50,
            "send_to_insert_p99_ms": p99,
            "sends": LATENCY_SENDS,
        }))
    }

    fn idle_and_latency(
        &self,
        config: &ReplayConfig,
        replay: &mut Proc,
    ) -> anyhow::Result<(f64, Vec<f64>)> {
        let idle = self.idle_core_share(replay)?;
        let transitions = unload_actors::sample_transitions::random_safe(1)?;
        let chunk = &transitions[..transitions.len().min(4)];
        let mut sink = IpcSink::connect(config, self.shutdown.clone(), Duration::from_secs(60))?;
        let mut latencies = Vec::with_capacity(LATENCY_SENDS);
        for _ in 0..LATENCY_SENDS {
            self.check(&mut [&mut *replay])?;
            let start = Instant::now();
            sink.send(chunk)?;
            sink.flush(Duration::from_secs(10))?;
            latencies.push(start.elapsed().as_secs_f64() * 1e3);
            std::thread::sleep(LATENCY_GAP);
        }
        Ok((idle, latencies))
    }

    /// CPU seconds per second that `replay` takes with no peer, after 2 s of start-up,
    /// over the window (at most [`IDLE_WINDOW`]).
    fn idle_core_share(&self, replay: &mut Proc) -> anyhow::Result<f64> {
        let window = self.window.min(IDLE_WINDOW);
        progress(format_args!(
            "idle replay: its CPU over {} s",
            window.as_secs_f64()
        ));
        self.sleep(Duration::from_secs(2), &mut [&mut *replay])?;
        let (before, start) = (replay.cpu_seconds()?, Instant::now());
        self.sleep(window, &mut [&mut *replay])?;
        Ok((replay.cpu_seconds()? - before) / start.elapsed().as_secs_f64())
    }

    /// Starts actors `ids`, waits until each has sent transitions, measures the
    /// replay's inserts and each actor's send time over `window`, stops them.
    fn actors(
        &self,
        config: &str,
        ids: &[u32],
        window: Duration,
        replay: &mut Proc,
        replay_addr: &str,
    ) -> anyhow::Result<ActorsRun> {
        let mut actors = Vec::new();
        for id in ids {
            let id = id.to_string();
            actors.push(self.spawn(
                &format!("actor-{id}"),
                &[
                    "actor",
                    "--config",
                    config,
                    "--id",
                    &id,
                    "--seed",
                    &id,
                    "--wait-s",
                    "60",
                    "--metrics-addr",
                    "127.0.0.1:0",
                ],
            )?);
        }
        let addrs = actors
            .iter_mut()
            .map(|a| a.metrics_addr(self))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let mut procs: Vec<&mut Proc> = actors.iter_mut().collect();
        procs.push(replay);
        self.wait_for(
            "first transitions",
            Duration::from_secs(120),
            &mut procs,
            || {
                for addr in &addrs {
                    if self.metric(addr, "actor_env_steps_total")? < 1.0 {
                        return Ok(false);
                    }
                }
                Ok(true)
            },
        )?;
        let actor_reading = |addr: &str| -> anyhow::Result<(Instant, f64)> {
            Ok((
                Instant::now(),
                self.metric(addr, "actor_send_seconds_total")?,
            ))
        };
        let (start, inserts) = (
            Instant::now(),
            self.metric(replay_addr, "replay_inserts_total")?,
        );
        let before = addrs
            .iter()
            .map(|a| actor_reading(a))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let cpu_before = procs
            .iter()
            .map(|p| p.cpu_seconds())
            .collect::<anyhow::Result<Vec<_>>>()?;
        self.sleep(window, &mut procs)?;
        let inserted = self.metric(replay_addr, "replay_inserts_total")? - inserts;
        let window_s = start.elapsed().as_secs_f64();
        // Actors first, the replay last (as in `procs`).
        let core_share = procs
            .iter()
            .zip(cpu_before)
            .map(|(p, before)| Ok((p.cpu_seconds()? - before) / window_s))
            .collect::<anyhow::Result<Vec<f64>>>()?;
        let mut ipc_share = Vec::new();
        for (addr, (t0, sent0)) in addrs.iter().zip(before) {
            let (t1, sent1) = actor_reading(addr)?;
            ipc_share.push((sent1 - sent0) / t1.duration_since(t0).as_secs_f64());
        }
        drop(procs);
        for actor in actors {
            actor.stop(Duration::from_secs(5))?;
        }
        let (replay_core_share, actor_core_share) =
            core_share.split_last().expect("the replay is in procs");
        Ok(ActorsRun {
            decisions_per_s: inserted / window_s,
            ipc_share,
            actor_core_share: actor_core_share.to_vec(),
            replay_core_share: *replay_core_share,
            window_s,
        })
    }

    /// `unload train` with the quick preset: `--actors 1`, `--single-process`
    /// (1 actor thread), `--actors 2`, `--single-process --actors 2`. Returns the runs
    /// and the replay ratio error of the multi-process ones.
    fn training(&self) -> anyhow::Result<(Value, Value)> {
        let quick = TrainConfig::preset("quick")?;
        let spi = quick.replay.rate_limiter.samples_per_insert;
        let mut runs = serde_json::Map::new();
        let mut ratios = serde_json::Map::new();
        for actors in [1u32, 2] {
            let multi = self.train(false, actors)?;
            let single = self.train(true, actors)?;
            ratios.insert(
                format!("actors_{actors}"),
                json!({
                    "env_steps_per_s": multi.env_steps_per_s / single.env_steps_per_s,
                    "updates_per_s": multi.updates_per_s / single.updates_per_s,
                }),
            );
            runs.insert(format!("multi_process_{actors}"), multi.to_json(spi));
            runs.insert(format!("single_process_{actors}"), single.to_json(spi));
        }
        runs.insert("multi_over_single".into(), Value::Object(ratios));
        // The rate limiter lets either side run `tolerance` sampled transitions ahead
        // (100 updates at the quick preset), which swamps a short window: the ratio is
        // measured over a whole run.
        let whole = self.whole_run()?;
        let achieved = whole["samples_per_insert"].as_f64();
        let error = achieved.map(|a| (a - spi).abs() / spi);
        let mut ratio = barred(error, "<= 0.05", |v| v <= RATIO_ERROR_BAR);
        ratio["achieved_samples_per_insert"] = json!(achieved);
        ratio["configured_samples_per_insert"] = json!(spi);
        ratio["run"] = whole;
        Ok((Value::Object(runs), ratio))
    }

    /// The quick preset's whole run with 2 actors (`unload train --actors 2 --preset
    /// quick`): its summary, whose `samples_per_insert` is the ratio achieved from the
    /// end of the random phase to the end.
    fn whole_run(&self) -> anyhow::Result<Value> {
        progress("training: the quick preset's whole run, 2 actors (minutes)");
        let out = self.dir.0.join("train-whole");
        let out_arg = out.to_str().context("temp path is not UTF-8")?;
        let mut train = self.spawn(
            "train-whole",
            &[
                "train", "--preset", "quick", "--actors", "2", "--seed", "0", "--json", "--out",
                out_arg,
            ],
        )?;
        let deadline = Instant::now() + Duration::from_secs(3600);
        while train.child.try_wait()?.is_none() {
            anyhow::ensure!(!self.shutdown.requested(), "interrupted");
            anyhow::ensure!(
                Instant::now() < deadline,
                "the quick run did not finish within an hour"
            );
            std::thread::sleep(POLL);
        }
        let summary = train.stop(Duration::ZERO)?;
        let summary: Value = summary
            .as_deref()
            .and_then(|line| serde_json::from_str(line).ok())
            .context("the quick run printed no summary")?;
        Ok(json!({
            "env_steps": summary["env_steps"],
            "updates": summary["updates"],
            "wall_s": summary["wall_s"],
            "complete": summary["complete"],
            "samples_per_insert": summary["samples_per_insert"],
        }))
    }

    /// One `unload train` run: env steps (replay inserts) and updates per second over
    /// the window from its first update; then SIGTERM and its summary.
    fn train(&self, single: bool, actors: u32) -> anyhow::Result<TrainRun> {
        let mode = if single {
            "single-process"
        } else {
            "multi-process"
        };
        progress(format_args!(
            "training: {mode}, {actors} actor(s), {} s window after the first update",
            self.window.as_secs_f64()
        ));
        let name = format!("train-{mode}-{actors}");
        let out = self.dir.0.join(&name);
        let out_arg = out.to_str().context("temp path is not UTF-8")?;
        let (actors_arg, steps) = (actors.to_string(), TRAIN_STEPS.to_string());
        let mut args = vec![
            "train",
            "--preset",
            "quick",
            "--actors",
            &actors_arg,
            "--steps",
            &steps,
            "--seed",
            "0",
            "--json",
            "--out",
            out_arg,
            "--metrics-addr",
            "127.0.0.1:0",
        ];
        if single {
            args.push("--single-process");
        }
        let mut train = self.spawn(&name, &args)?;
        // Multi-process, this is the launcher's own; the roles' are in its targets file.
        let own = train.metrics_addr(self)?;
        let (replay, learner) = if single {
            (own.clone(), own)
        } else {
            self.role_addresses(&out.join("prometheus-targets.json"), &mut train)?
        };
        self.wait_for(
            "first update",
            Duration::from_secs(300),
            &mut [&mut train],
            || Ok(self.metric(&learner, "learner_updates_total")? >= 1.0),
        )?;
        let reading = || -> anyhow::Result<[f64; 3]> {
            Ok([
                self.metric(&replay, "replay_inserts_total")?,
                self.metric(&replay, "replay_sampled_total")?,
                self.metric(&learner, "learner_updates_total")?,
            ])
        };
        let (start, before) = (Instant::now(), reading()?);
        self.sleep(self.window, &mut [&mut train])?;
        let after = reading()?;
        let window_s = start.elapsed().as_secs_f64();
        let [inserts, sampled, updates] = [0, 1, 2].map(|i| after[i] - before[i]);
        // The launcher stops the actors (each ends its episode), the learner, the replay.
        let last = train.stop(Duration::from_secs(120))?;
        Ok(TrainRun {
            env_steps_per_s: inserts / window_s,
            updates_per_s: updates / window_s,
            samples_per_insert: if inserts > 0.0 {
                sampled / inserts
            } else {
                0.0
            },
            window_s,
            summary: last.and_then(|line| serde_json::from_str(&line).ok()),
        })
    }

    /// The replay's and the learner's metrics addresses of a launched run, from its
    /// `prometheus-targets.json`.
    fn role_addresses(&self, targets: &Path, train: &mut Proc) -> anyhow::Result<(String, String)> {
        let mut found = (None, None);
        self.wait_for(
            "replay and learner metrics",
            Duration::from_secs(120),
            &mut [train],
            || {
                let Ok(text) = std::fs::read_to_string(targets) else {
                    return Ok(false);
                };
                let groups: Vec<Value> = serde_json::from_str(&text).unwrap_or_default();
                let addr = |role: &str| {
                    groups
                        .iter()
                        .find(|g| g["labels"]["role"] == role)
                        .and_then(|g| g["targets"][0].as_str())
                        .map(str::to_string)
                };
                found = (addr("replay"), addr("learner"));
                Ok(found.0.is_some() && found.1.is_some())
            },
        )?;
        Ok((found.0.expect("found"), found.1.expect("found")))
    }
}

impl TrainRun {
    fn to_json(&self, configured: f64) -> Value {
        let summary = self.summary.as_ref().map(|s| {
            let rate = |key: &str| Some(s[key].as_f64()? / s["wall_s"].as_f64()?);
            json!({
                "env_steps": s["env_steps"],
                "updates": s["updates"],
                "wall_s": s["wall_s"],
                "env_steps_per_s": rate("env_steps"),
                "updates_per_s": rate("updates"),
            })
        });
        json!({
            "env_steps_per_s": self.env_steps_per_s,
            "updates_per_s": self.updates_per_s,
            "window_s": self.window_s,
            "samples_per_insert_window": self.samples_per_insert,
            "replay_ratio_error_window": (self.samples_per_insert - configured).abs() / configured,
            "summary": summary,
        })
    }
}

/// A temp directory removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> anyhow::Result<Self> {
        let path = std::env::temp_dir().join(format!("unload-bench-system-{}", std::process::id()));
        std::fs::create_dir_all(&path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        Ok(Self(path))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Background threads that run until dropped (`stop` is set, then they are joined).
#[derive(Default)]
struct Threads {
    stop: Arc<AtomicBool>,
    handles: Vec<JoinHandle<()>>,
}

impl Threads {
    fn spawn(&mut self, body: impl FnOnce() + Send + 'static) -> anyhow::Result<()> {
        let handle = std::thread::Builder::new()
            .spawn(body)
            .context("cannot start a thread")?;
        self.handles.push(handle);
        Ok(())
    }

    /// Publishes `weights` once on `service` and hands them to late subscribers
    /// (actors that start later) until dropped.
    fn publisher(service: ServiceConfig, weights: PolicyWeights) -> anyhow::Result<Self> {
        let mut threads = Self::default();
        let (published, result) = mpsc::channel();
        let stop = threads.stop.clone();
        threads.spawn(move || {
            let mut out = match IpcWeightsOut::open(&service).and_then(|mut out| {
                out.publish(weights)?;
                Ok(out)
            }) {
                Ok(out) => {
                    let _ = published.send(Ok(()));
                    out
                }
                Err(error) => {
                    let _ = published.send(Err(error));
                    return;
                }
            };
            while !stop.load(Ordering::Relaxed) {
                out.serve_late_joiners();
                std::thread::sleep(Duration::from_millis(20));
            }
        })?;
        result
            .recv_timeout(Duration::from_secs(60))
            .context("the weights publisher did not start")?
            .context("cannot publish the actors' weights")?;
        Ok(threads)
    }
}

impl Drop for Threads {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for handle in self.handles.drain(..) {
            let _ = handle.join();
        }
    }
}

/// A child process, killed and reaped when dropped. Its stderr goes to a log file;
/// the address of a `metrics on http://ADDR/metrics` line to `metrics`.
struct Proc {
    name: String,
    child: Child,
    log: PathBuf,
    metrics: mpsc::Receiver<String>,
    last_line: Option<JoinHandle<String>>,
}

impl Proc {
    fn spawn(exe: &Path, name: &str, args: &[&str], log: PathBuf) -> anyhow::Result<Self> {
        let file =
            File::create(&log).with_context(|| format!("cannot create {}", log.display()))?;
        let child = Command::new(exe)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .with_context(|| format!("cannot start {} {}", exe.display(), args.join(" ")))?;
        let (sender, metrics) = mpsc::channel();
        let mut proc = Self {
            name: name.to_string(),
            child,
            log,
            metrics,
            last_line: None,
        };
        let stderr = proc.child.stderr.take().context("stderr")?;
        let stdout = proc.child.stdout.take().context("stdout")?;
        std::thread::Builder::new()
            .spawn(move || copy_stderr(stderr, file, &sender))
            .context("cannot start a thread")?;
        proc.last_line = Some(
            std::thread::Builder::new()
                .spawn(move || last_line(stdout))
                .context("cannot start a thread")?,
        );
        Ok(proc)
    }

    /// Fails (with the end of its log) when the process has exited.
    fn running(&mut self) -> anyhow::Result<()> {
        match self.child.try_wait()? {
            None => Ok(()),
            Some(status) => anyhow::bail!(
                "{} exited ({status}); the end of its log:\n{}",
                self.name,
                self.log_tail()
            ),
        }
    }

    /// User and system CPU seconds the process has used so far.
    fn cpu_seconds(&self) -> anyhow::Result<f64> {
        let path = format!("/proc/{}/stat", self.child.id());
        let stat = std::fs::read_to_string(&path).with_context(|| format!("cannot read {path}"))?;
        // Fields after the command name (which may hold spaces): state is field 3,
        // utime and stime are fields 14 and 15.
        let fields: Vec<&str> = stat
            .rsplit_once(") ")
            .map_or("", |(_, rest)| rest)
            .split(' ')
            .collect();
        let ticks = |i: usize| fields.get(i - 3).and_then(|f| f.parse::<f64>().ok());
        match (ticks(14), ticks(15)) {
            (Some(user), Some(system)) => Ok((user + system) / USER_HZ),
            _ => anyhow::bail!("{path} has no utime and stime: {stat:?}"),
        }
    }

    fn log_tail(&self) -> String {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(8)..].join("\n")
    }

    /// The address the process serves its metrics on (it prints it at start).
    fn metrics_addr(&mut self, bench: &Bench) -> anyhow::Result<String> {
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            match self.metrics.recv_timeout(POLL) {
                Ok(addr) => return Ok(addr),
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    bench.check(&mut [&mut *self])?;
                    anyhow::ensure!(
                        Instant::now() < deadline,
                        "{} printed no metrics address within 120 s",
                        self.name
                    );
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    // Its stderr closed: it exited, or never prints one.
                    std::thread::sleep(POLL);
                    self.running()?;
                    anyhow::bail!("{} closed its stderr without a metrics address", self.name);
                }
            }
        }
    }

    /// SIGTERM, then SIGKILL after `grace`; returns the last stdout line, if any.
    fn stop(mut self, grace: Duration) -> anyhow::Result<Option<String>> {
        if self.child.try_wait()?.is_none() {
            let _ = Command::new("kill")
                .args(["-TERM", &self.child.id().to_string()])
                .stderr(Stdio::null())
                .status();
            let deadline = Instant::now() + grace;
            while self.child.try_wait()?.is_none() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(50));
            }
            if self.child.try_wait()?.is_none() {
                progress(format_args!(
                    "{} ignored SIGTERM for {grace:?}: killed",
                    self.name
                ));
                self.child.kill()?;
            }
            self.child.wait()?;
        }
        // The reader ends with the pipe; a descendant holding it open is not waited for.
        let reader = self.last_line.take().context("stdout reader")?;
        let deadline = Instant::now() + Duration::from_secs(5);
        while !reader.is_finished() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
        }
        if !reader.is_finished() {
            return Ok(None);
        }
        let line = reader.join().unwrap_or_default();
        Ok((!line.is_empty()).then_some(line))
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Copies a child's stderr into `log`, sending the address of its metrics line.
fn copy_stderr(stderr: impl Read, mut log: File, metrics: &mpsc::Sender<String>) {
    for line in BufReader::new(stderr).lines() {
        let Ok(line) = line else { return };
        if let Some(addr) = metrics_address(&line) {
            let _ = metrics.send(addr.to_string());
        }
        let _ = writeln!(log, "{line}");
    }
}

/// The last non-empty line of a child's stdout.
fn last_line(stdout: impl Read) -> String {
    let mut last = String::new();
    for line in BufReader::new(stdout).lines() {
        let Ok(line) = line else { break };
        if !line.trim().is_empty() {
            last = line;
        }
    }
    last
}
