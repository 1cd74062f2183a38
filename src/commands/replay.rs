//! `unload replay`: the central prioritized replay service. Actors publish transitions
//! and the learner samples batches over iceoryx2; the replay is restored from its
//! snapshot at start and snapshotted on SIGTERM/SIGINT and periodically.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use unload_launcher::run_lock::RunLock;
use unload_launcher::start_failure::start_failed;
use unload_launcher::training_config::TrainConfig;
use unload_replay::transport::ipc::IpcServer;
use unload_replay::{ReplayConfig, ReplayMetrics, ReplayService, ServerTransport, Shutdown};

/// Which replay service a process serves or talks to: `--config` (or `--train-config`)
/// and `--name`, shared by `unload replay`, `replay-actor` and `replay-learner`.
#[derive(clap::Args)]
pub struct ServiceArgs {
    /// Replay config (TOML, keys of assets/replay.toml; missing keys keep the defaults).
    #[arg(long, conflicts_with = "train_config")]
    pub config: Option<PathBuf>,
    /// A training config (e.g. the DIR/config.toml a launcher wrote): its [replay.*]
    /// sections, so the replay agrees with the learner and the actors.
    #[arg(long)]
    pub train_config: Option<PathBuf>,
    /// Overrides service.name (the iceoryx2 service prefix actors and learner use).
    #[arg(long)]
    pub name: Option<String>,
}

impl ServiceArgs {
    /// Loads the config file (or the defaults) and applies the name override.
    pub fn load(&self) -> anyhow::Result<ReplayConfig> {
        let mut config = match (&self.config, &self.train_config) {
            (Some(path), _) => ReplayConfig::load(path)?,
            (None, Some(path)) => TrainConfig::from_path(path)?.replay,
            (None, None) => ReplayConfig::default(),
        };
        if let Some(name) = &self.name {
            config.service.name.clone_from(name);
            config.validate().context("--name")?;
        }
        Ok(config)
    }
}

/// Arguments of `unload replay`.
#[derive(clap::Args)]
pub struct Args {
    /// The config and service name.
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Overrides service.snapshot_path ("" = no snapshots).
    #[arg(long)]
    pub snapshot: Option<String>,
    /// Starts empty even when the snapshot file exists (it is overwritten on exit).
    #[arg(long)]
    pub fresh: bool,
    /// Serves Prometheus metrics on http://ADDR/metrics (e.g. 127.0.0.1:9101).
    #[arg(long)]
    pub metrics_addr: Option<SocketAddr>,
}

/// Runs the service until SIGTERM/SIGINT; prints a one-line JSON summary on exit.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut config = args.service.load().map_err(start_failed)?;
    if let Some(path) = args.snapshot {
        config.service.snapshot_path = PathBuf::from(path);
    }
    let snapshot = &config.service.snapshot_path;
    let _run = (!snapshot.as_os_str().is_empty())
        .then(|| RunLock::join_for_file(snapshot))
        .transpose()
        .map_err(start_failed)?;
    let shutdown = Shutdown::on_signals()?;
    let metrics = ReplayMetrics::register(prometheus::default_registry())
        .context("cannot register the replay metrics")?;
    crate::metrics_server::serve_if_asked(args.metrics_addr)?;
    let start = Instant::now();
    let service = if args.fresh {
        ReplayService::new(&config)
    } else {
        ReplayService::restore_or_new(&config).map_err(start_failed)?
    };
    let restored = service.replay().len();
    eprintln!(
        "replay: serving {} ({} transitions restored in {:.2} s)",
        config.service.name,
        restored,
        start.elapsed().as_secs_f64()
    );
    let mut transport = IpcServer::bind(&config)?;
    let replay = service
        .with_metrics(metrics)
        .run(&mut transport, &shutdown)?;
    let c = replay.counters();
    println!(
        "{}",
        serde_json::json!({
            "size": replay.len(),
            "restored": restored,
            "inserts": c.inserts,
            "batches": c.batches,
            "priority_updates": c.updates,
            "evictions": c.evictions,
            "lost": transport.lost(),
            "refused": transport.refused(),
        })
    );
    Ok(())
}
