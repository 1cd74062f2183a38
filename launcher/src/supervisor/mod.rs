//! `unload train --actors N`: the Ape-X layout on one machine as one command. The
//! launcher writes one resolved config (`DIR/config.toml`) that every role reads,
//! starts the replay service, the learner and N actors as processes of the `unload`
//! binary, restarts a role that dies (with backoff, at most `launcher.max_restarts`
//! crashes per `launcher.restart_window_s`), prints a status line, lists every
//! role's metrics endpoint in `DIR/prometheus-targets.json`, and on SIGINT/SIGTERM
//! (or when the learner is done) stops the actors, then the learner (checkpoint),
//! then the replay (snapshot), and removes the run's iceoryx2 files.

mod child_guard;
pub mod child_output;
pub mod inspect;
mod observe;
mod roles;

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::net::IpAddr;
use std::path::PathBuf;
use std::sync::LazyLock;
use std::time::{Duration, Instant};

use anyhow::Context;
use prometheus::{IntCounterVec, register_int_counter_vec};
use serde::Serialize;
use tokio::signal::unix::{SignalKind, signal};
use tokio::sync::{mpsc, watch};

use crate::processes::{ActorProcessSummary, read_actor_progress};
use crate::run_lock::RunLock;
use crate::training_config::TrainConfig;
pub use child_guard::ChildGuard;
pub use child_output::{metrics_address, metrics_line};
use observe::{Reading, write_targets};
pub use observe::{metric_sum, scrape};
pub use roles::RoleKind;
use roles::{Event, RoleSpec, log_tail, supervise};
use unload_actors::evaluation::Evaluation;
use unload_actors::run_state::RunState;
use unload_learner::learning_loop::TrainSummary;
use unload_replay::transport::ipc::{IpcNamespace, cleanup_stale};

static RESTARTS: LazyLock<IntCounterVec> = LazyLock::new(|| {
    register_int_counter_vec!(
        "launcher_restarts_total",
        "Roles restarted after they died",
        &["role"]
    )
    .expect("metric registers once")
});

/// How to launch a run.
#[derive(Clone, Debug)]
pub struct LaunchOptions {
    /// Run directory.
    pub out: PathBuf,
    /// Actor processes.
    pub actors: u32,
    /// Seed of the run.
    pub seed: u64,
    /// Host every role serves its metrics on (each on a free port).
    pub metrics_host: IpAddr,
    /// Where the launcher itself serves metrics (listed in the targets file).
    pub launcher_metrics: Option<String>,
    /// Continue the run in `out` when it holds one.
    pub resume_if_present: bool,
    /// The `unload` binary the roles run.
    pub binary: PathBuf,
    /// Also run a Zenoh bridge for remote actors listening on this link (e.g.
    /// `quic/0.0.0.0:7447` with the run's credentials).
    pub zenoh_listen: Option<crate::zenoh_link::ZenohLink>,
    /// Start no learner: the bridge serves a remote one; the run goes on until a
    /// signal stops it.
    pub remote_learner: bool,
}

/// Restarts per role kind.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Restarts {
    /// Of the replay service.
    pub replay: u64,
    /// Of the learner.
    pub learner: u64,
    /// Of all actors.
    pub actor: u64,
    /// Of the Zenoh bridge.
    pub bridge: u64,
}

/// One actor at the end of the run.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ActorReport {
    /// Its id.
    pub id: u32,
    /// Environment steps it took (all its incarnations).
    pub env_steps: u64,
    /// The weights version it acted with at the end.
    pub weights_version: u64,
}

/// What a launched run achieved (the last stdout line with `--json`): the learner's
/// summary, and what the launcher saw.
#[derive(Clone, Debug, Serialize)]
pub struct LaunchSummary {
    /// The learner's summary (env steps, updates, episodes, final evaluation, ...);
    /// `wall_s` is the launcher's.
    #[serde(flatten)]
    pub run: TrainSummary,
    /// Roles restarted.
    pub restarts: Restarts,
    /// Every actor.
    pub actors: Vec<ActorReport>,
    /// Gaps in the actors' sequence numbers seen by the last replay incarnation.
    pub lost: u64,
    /// Roles that did not exit cleanly when stopped (a final snapshot or checkpoint
    /// that could not be written), each with what it logged last; when there are any,
    /// the run is not `complete` and `unload train` exits non-zero.
    pub failed_stops: Vec<String>,
}

/// The config every role of the run reads: `config` with the actor count, a replay
/// service name of this run directory (`options.out`, absolute), and the snapshot in it.
pub fn resolve_config(
    mut config: TrainConfig,
    options: &LaunchOptions,
) -> anyhow::Result<TrainConfig> {
    let out = &options.out;
    config.schedule.actors = options.actors;
    let id = unload_replay::fnv1a(out.as_os_str().as_encoded_bytes());
    config.replay.service.name = format!("unload/{id:016x}");
    config.replay.service.snapshot_path = out.join("replay.snapshot");
    config.validate()?;
    Ok(config)
}

/// Runs the whole system until the learner has trained for the schedule's env steps
/// or a signal stops it; see the module docs.
pub fn launch(config: TrainConfig, mut options: LaunchOptions) -> anyhow::Result<LaunchSummary> {
    std::fs::create_dir_all(options.out.join("logs"))
        .and_then(|()| std::fs::create_dir_all(options.out.join("actors")))
        .with_context(|| format!("cannot create {}", options.out.display()))?;
    // Roles get absolute paths: they do not depend on the working directory.
    options.out = std::fs::canonicalize(&options.out)?;
    let lock = RunLock::acquire(&options.out)?;
    let config = resolve_config(config, &options)?;
    let used = unload_networks::checkpoint_exists(&options.out.join("checkpoint"))
        || config.replay.service.snapshot_path.exists();
    anyhow::ensure!(
        !used || options.resume_if_present,
        "{} already holds a run: pass --resume-if-present to continue it or choose another --out",
        options.out.display()
    );
    let config_path = options.out.join("config.toml");
    std::fs::write(&config_path, config.to_toml()?)
        .with_context(|| format!("cannot write {}", config_path.display()))?;
    let replay = config.replay.clone();
    if let Err(e) = cleanup_stale(&replay) {
        eprintln!("launcher: warning: cannot clean up stale shared memory: {e:#}");
    }
    let summary = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the launcher's runtime")?
        .block_on(Supervisor::new(config, config_path, options, lock.token().into()).run());
    // Every role has stopped, and the run lock keeps the service name to this run.
    if let Err(e) = IpcNamespace::of(&replay.service).remove() {
        eprintln!("launcher: warning: cannot remove the run's shared memory: {e:#}");
    }
    summary
}

/// The state of one launched run.
struct Supervisor {
    config: TrainConfig,
    config_path: PathBuf,
    options: LaunchOptions,
    events: mpsc::UnboundedReceiver<Event>,
    sender: mpsc::UnboundedSender<Event>,
    targets: BTreeMap<String, (RoleKind, String)>,
    restarts: Restarts,
    crashes: VecDeque<Instant>,
    learner: Option<TrainSummary>,
    replay_summary: Option<serde_json::Value>,
    actor_summaries: HashMap<u32, ActorProcessSummary>,
    failed_stops: Vec<String>,
    /// The run lock's token, handed to every role (`RUN_TOKEN_ENV`).
    run_token: String,
}

impl Supervisor {
    fn new(
        config: TrainConfig,
        config_path: PathBuf,
        options: LaunchOptions,
        run_token: String,
    ) -> Self {
        let (sender, events) = mpsc::unbounded_channel();
        let started = [
            Some(RoleKind::Replay),
            (!options.remote_learner).then_some(RoleKind::Learner),
            (options.actors > 0).then_some(RoleKind::Actor(0)),
            options.zenoh_listen.as_ref().map(|_| RoleKind::Bridge),
        ];
        for kind in started.into_iter().flatten() {
            // Each started role's counter is exported from the start, at 0.
            RESTARTS.with_label_values(&[kind.label()]);
        }
        let mut targets = BTreeMap::new();
        if let Some(addr) = &options.launcher_metrics {
            targets.insert("launcher".into(), (RoleKind::Launcher, addr.clone()));
        }
        Self {
            config,
            config_path,
            options,
            events,
            sender,
            targets,
            restarts: Restarts::default(),
            crashes: VecDeque::new(),
            learner: None,
            replay_summary: None,
            actor_summaries: HashMap::new(),
            failed_stops: Vec::new(),
            run_token,
        }
    }

    fn spec(&self, kind: RoleKind) -> RoleSpec {
        let o = &self.options;
        let config = self.config_path.display().to_string();
        let metrics = std::net::SocketAddr::new(o.metrics_host, 0).to_string();
        let mut args: Vec<String> = match kind {
            RoleKind::Replay => vec!["replay".into(), "--train-config".into(), config],
            RoleKind::Learner => vec![
                "learner".into(),
                "--config".into(),
                config,
                "--out".into(),
                o.out.display().to_string(),
                "--seed".into(),
                o.seed.to_string(),
                "--resume-if-present".into(),
            ],
            RoleKind::Launcher | RoleKind::RemoteActor(_) => {
                unreachable!("{} is not started by the launcher", kind.name())
            }
            RoleKind::Bridge => ["bridge".into(), "--config".into(), config]
                .into_iter()
                .chain(o.zenoh_listen.iter().flat_map(|l| l.args("--zenoh-listen")))
                .chain(o.remote_learner.then(|| "--remote-learner".into()))
                .collect(),
            RoleKind::Actor(id) => vec![
                "actor".into(),
                "--config".into(),
                config,
                "--id".into(),
                id.to_string(),
                "--seed".into(),
                o.seed.to_string(),
                "--state".into(),
                self.actor_state(id).display().to_string(),
            ],
        };
        args.extend(["--metrics-addr".into(), metrics]);
        RoleSpec {
            kind,
            binary: o.binary.clone(),
            args,
            log: o.out.join("logs").join(format!("{}.log", kind.name())),
            run_token: self.run_token.clone(),
        }
    }

    fn actor_state(&self, id: u32) -> PathBuf {
        self.options
            .out
            .join("actors")
            .join(format!("actor-{id}.json"))
    }

    fn start(&self, kind: RoleKind, stop: &watch::Receiver<bool>) -> tokio::task::JoinHandle<()> {
        let spec = self.spec(kind);
        let (events, stop) = (self.sender.clone(), stop.clone());
        tokio::spawn(async move {
            if kind == RoleKind::Learner {
                // A learner that exits 0 before the schedule is done was stopped by
                // someone else: start it again.
                let incomplete = |line: &str| {
                    serde_json::from_str::<TrainSummary>(line).map_or(true, |s| !s.complete)
                };
                supervise(spec, events, stop, incomplete).await;
            } else {
                supervise(spec, events, stop, |_| true).await;
            }
        })
    }

    async fn run(mut self) -> anyhow::Result<LaunchSummary> {
        let started = Instant::now();
        let (stop_replay, replay_stop) = watch::channel(false);
        let (stop_learner, learner_stop) = watch::channel(false);
        let (stop_actors, actors_stop) = watch::channel(false);
        let mut interrupt = signal(SignalKind::interrupt())?;
        let mut terminate = signal(SignalKind::terminate())?;
        let mut tasks = vec![self.start(RoleKind::Replay, &replay_stop)];
        let learner: Vec<RoleKind> = (!self.options.remote_learner)
            .then_some(RoleKind::Learner)
            .into_iter()
            .collect();
        for kind in &learner {
            tasks.push(self.start(*kind, &learner_stop));
        }
        for id in 0..self.options.actors {
            tasks.push(self.start(RoleKind::Actor(id), &actors_stop));
        }
        let bridge: Vec<RoleKind> = self
            .options
            .zenoh_listen
            .iter()
            .map(|_| RoleKind::Bridge)
            .collect();
        for kind in &bridge {
            tasks.push(self.start(*kind, &actors_stop));
        }
        eprintln!(
            "launcher: replay, {} and {} actors started; logs in {}",
            if self.options.remote_learner {
                "no learner (the bridge waits for a remote one)"
            } else {
                "learner"
            },
            self.options.actors,
            self.options.out.join("logs").display()
        );
        let mut status =
            tokio::time::interval(Duration::from_secs(self.config.launcher.status_every_s));
        status.tick().await;
        let mut last = (Instant::now(), Reading::default());
        let failure = loop {
            tokio::select! {
                event = self.events.recv() => {
                    let Some(event) = event else { break None };
                    match self.on_event(event) {
                        Ok(true) => break None,
                        Ok(false) => {}
                        Err(error) => break Some(error),
                    }
                }
                _ = interrupt.recv() => { eprintln!("launcher: SIGINT, stopping"); break None }
                _ = terminate.recv() => { eprintln!("launcher: SIGTERM, stopping"); break None }
                _ = status.tick() => last = self.status_line(started, last).await,
            }
        };
        // In order: actors (nothing new arrives), learner (checkpoint), replay (snapshot).
        for (stop, kinds) in [
            (
                &stop_actors,
                (0..self.options.actors)
                    .map(RoleKind::Actor)
                    .chain(bridge.iter().copied())
                    .collect::<Vec<_>>(),
            ),
            (&stop_learner, learner),
            (&stop_replay, vec![RoleKind::Replay]),
        ] {
            let _ = stop.send(true);
            self.wait_stopped(&kinds).await;
        }
        for task in tasks {
            let _ = task.await;
        }
        if let Some(error) = failure {
            return Err(error);
        }
        Ok(self.summary(started))
    }

    /// Handles one event; true when the run is done.
    fn on_event(&mut self, event: Event) -> anyhow::Result<bool> {
        match event {
            Event::Metrics(kind, addr) => {
                self.targets.insert(kind.name(), (kind, addr));
                write_targets(
                    &self.options.out.join("prometheus-targets.json"),
                    &self.targets,
                )?;
            }
            Event::Crashed(kind, why) => {
                self.targets.remove(&kind.name());
                let count = match kind {
                    RoleKind::Replay => &mut self.restarts.replay,
                    RoleKind::Learner => &mut self.restarts.learner,
                    RoleKind::Bridge => &mut self.restarts.bridge,
                    RoleKind::Actor(_) | RoleKind::RemoteActor(_) | RoleKind::Launcher => {
                        &mut self.restarts.actor
                    }
                };
                *count += 1;
                RESTARTS.with_label_values(&[kind.label()]).inc();
                let log = self.spec(kind).log;
                eprintln!(
                    "launcher: {} {why}; restarting it (see {}; last lines:)\n{}",
                    kind.name(),
                    log.display(),
                    log_tail(&log, 3)
                );
                let window = Duration::from_secs(self.config.launcher.restart_window_s);
                self.crashes.push_back(Instant::now());
                while self.crashes.front().is_some_and(|t| t.elapsed() > window) {
                    self.crashes.pop_front();
                }
                let limit = self.config.launcher.max_restarts as usize;
                anyhow::ensure!(
                    self.crashes.len() <= limit,
                    "giving up: {} crashes within {window:?} (launcher.max_restarts = {limit}); the last was {} ({why}); see {}",
                    self.crashes.len(),
                    kind.name(),
                    log.display()
                );
            }
            Event::CannotStart(kind) => {
                let log = self.spec(kind).log;
                anyhow::bail!(
                    "{} cannot start, and a restart would fail the same way: {} (see {})",
                    kind.name(),
                    log_tail(&log, 1),
                    log.display()
                );
            }
            Event::Stopped(kind, line, failure) => {
                if let Some(why) = failure {
                    let log = self.spec(kind).log;
                    let message = format!(
                        "{} {why} when stopped: {} (see {})",
                        kind.name(),
                        log_tail(&log, 1),
                        log.display()
                    );
                    eprintln!("launcher: {message}");
                    self.failed_stops.push(message);
                }
                return Ok(self.record_stop(kind, &line));
            }
            Event::Finished(kind, line) => return Ok(self.record_stop(kind, &line)),
        }
        Ok(false)
    }

    /// Keeps the summary line of a role that ended; true for the learner (the run is
    /// done).
    fn record_stop(&mut self, kind: RoleKind, line: &str) -> bool {
        match kind {
            RoleKind::Replay => self.replay_summary = serde_json::from_str(line).ok(),
            RoleKind::Actor(id) => {
                if let Ok(summary) = serde_json::from_str(line) {
                    self.actor_summaries.insert(id, summary);
                }
            }
            RoleKind::Learner => {
                self.learner = serde_json::from_str(line).ok().or(self.learner.take());
                return true;
            }
            RoleKind::Launcher | RoleKind::Bridge | RoleKind::RemoteActor(_) => {}
        }
        false
    }

    /// Handles events until every role of `kinds` has stopped.
    async fn wait_stopped(&mut self, kinds: &[RoleKind]) {
        let mut waiting: Vec<RoleKind> = kinds.to_vec();
        if waiting == [RoleKind::Learner] && self.learner.as_ref().is_some_and(|s| s.complete) {
            return;
        }
        while !waiting.is_empty() {
            let Some(event) = self.events.recv().await else {
                return;
            };
            let kind = match &event {
                Event::Stopped(kind, _, _) | Event::Finished(kind, _) => Some(*kind),
                _ => None,
            };
            if let Err(error) = self.on_event(event) {
                eprintln!("launcher: {error:#}");
            }
            if let Some(kind) = kind {
                waiting.retain(|k| *k != kind);
                self.targets.remove(&kind.name());
            }
        }
    }

    async fn status_line(&self, started: Instant, last: (Instant, Reading)) -> (Instant, Reading) {
        let body = |name: &str| self.targets.get(name).map(|(_, addr)| addr.clone());
        let (replay, learner) = (body("replay"), body("learner"));
        let replay = match replay {
            Some(addr) => scrape(&addr).await.ok(),
            None => None,
        };
        let learner = match learner {
            Some(addr) => scrape(&addr).await.ok(),
            None => None,
        };
        let now = Reading::from_bodies(replay.as_deref(), learner.as_deref(), &last.1);
        let dt = last.0.elapsed().as_secs_f64().max(1e-9);
        let inserted = now.inserts - last.1.inserts;
        let ratio = if inserted > 0.0 {
            (now.sampled - last.1.sampled) / inserted
        } else {
            0.0
        };
        let r = &self.restarts;
        eprintln!(
            "[{:>6.0} s] env steps {:>7} ({:.1}/s)  updates {:>7} ({:.1}/s)  replay {:>6}  ratio {:.1}/{:.1}  eval picks {}  restarts replay {} learner {} actors {} bridge {}",
            started.elapsed().as_secs_f64(),
            now.inserts,
            inserted / dt,
            now.updates,
            (now.updates - last.1.updates) / dt,
            now.size,
            ratio,
            self.config.replay.rate_limiter.samples_per_insert,
            now.eval_picks.map_or("-".into(), |p| format!("{p:.3}")),
            r.replay,
            r.learner,
            r.actor,
            r.bridge
        );
        (Instant::now(), now)
    }

    /// What the checkpoint holds, for a learner stopped before it printed a summary
    /// (a SIGTERM during its start-up).
    fn progress_in_checkpoint(&self) -> TrainSummary {
        let checkpoint = self.options.out.join("checkpoint");
        let meta = unload_networks::read_meta(&checkpoint).ok();
        let state = meta
            .as_ref()
            .and_then(|m| RunState::from_checkpoint(m.extra.clone(), &checkpoint).ok());
        TrainSummary {
            env_steps: state.as_ref().map_or(0, |s| s.env_steps),
            updates: meta.as_ref().map_or(0, |m| m.updates),
            episodes: state.as_ref().map_or(0, |s| s.episodes),
            wall_s: 0.0,
            complete: false,
            samples_per_insert: None,
            final_eval: Evaluation::default(),
            baseline_random_safe: Evaluation::default(),
            params: 0,
            mode: "unknown: the learner left no summary (progress from its checkpoint)".into(),
        }
    }

    fn summary(&self, started: Instant) -> LaunchSummary {
        let learner = self.learner.clone();
        let actors = (0..self.options.actors)
            .map(|id| {
                let progress = read_actor_progress(&self.actor_state(id)).unwrap_or_default();
                let summary = self.actor_summaries.get(&id);
                ActorReport {
                    id,
                    env_steps: summary.map_or(progress.env_steps, |s| s.env_steps),
                    weights_version: summary.map_or(0, |s| s.weights_version),
                }
            })
            .collect();
        let mut run = learner.unwrap_or_else(|| self.progress_in_checkpoint());
        run.wall_s = started.elapsed().as_secs_f64();
        run.complete &= self.failed_stops.is_empty();
        LaunchSummary {
            run,
            restarts: self.restarts,
            actors,
            lost: self
                .replay_summary
                .as_ref()
                .and_then(|s| s["lost"].as_u64())
                .unwrap_or(0),
            failed_stops: self.failed_stops.clone(),
        }
    }
}
