//! `unload train`: the multi-process Ape-X run on this machine (replay, learner and
//! `--actors N` actor processes, supervised by a launcher), or with
//! `--single-process` the same code as threads of one process.

use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::Context;
use unload_launcher::builder::{RunOptions, train_single_process};
use unload_launcher::supervisor::{LaunchOptions, launch};
use unload_launcher::training_config::{MAX_ACTORS, TrainConfig};
use unload_launcher::zenoh_link::CertRole;

/// Arguments of `unload train`.
#[derive(clap::Args)]
pub struct Args {
    /// Run actors, replay and learner as threads of this process (tests, laptops).
    #[arg(long)]
    single_process: bool,
    /// Actor processes (default: the config's schedule.actors).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=i64::from(MAX_ACTORS)))]
    actors: Option<u32>,
    /// Print the final summary as one JSON line (the last line of stdout).
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    config: ConfigArgs,
    /// Environment steps to train for (overrides the config's schedule.env_steps).
    #[arg(long)]
    steps: Option<u64>,
    /// Seed of the run: network init, exploration and episode seeds.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output directory: metrics.csv, curves.png, config.toml, checkpoints.
    #[arg(long)]
    out: PathBuf,
    /// Continue the run whose checkpoint directory this is.
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Continue from OUT/checkpoint when it exists, else start fresh (for restarts
    /// under a supervisor such as Kubernetes).
    #[arg(long, conflicts_with = "resume")]
    resume_if_present: bool,
    /// Serve Prometheus metrics here (port 0 picks one); in multi-process mode every
    /// role serves on this host at a free port (listed in OUT/prometheus-targets.json).
    #[arg(long)]
    metrics_addr: Option<SocketAddr>,
    /// Also accept remote actors (`unload actor --zenoh-connect`) over Zenoh on this
    /// endpoint, e.g. `quic/0.0.0.0:7447` with `--tls` (multi-process mode only).
    #[arg(long, conflicts_with = "single_process")]
    zenoh_listen: Option<String>,
    #[command(flatten)]
    link: super::link::LinkArgs,
    /// Run no learner here: the bridge serves a remote one (`unload learner
    /// --zenoh-connect`), which keeps its own checkpoints and evaluations; this head
    /// then runs until SIGINT/SIGTERM.
    #[arg(long, requires = "zenoh_listen")]
    remote_learner: bool,
}

/// Which training config a role runs with (shared by train, actor and learner).
#[derive(clap::Args)]
pub struct ConfigArgs {
    /// A training config file (TOML, see assets/train/); overrides --preset.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Built-in preset (or --config FILE).
    #[arg(long, default_value = "paper", value_parser = super::preset())]
    preset: String,
}

impl ConfigArgs {
    /// The config file, or else the preset.
    pub fn load(&self) -> anyhow::Result<TrainConfig> {
        match &self.config {
            Some(path) => TrainConfig::from_path(path),
            None => TrainConfig::preset(&self.preset),
        }
    }
}

/// Runs training and prints where its results are.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut config = args.config.load()?;
    if let Some(steps) = args.steps {
        config.schedule.env_steps = steps;
    }
    if let Some(actors) = args.actors {
        config.schedule.actors = actors;
    }
    config.validate()?;
    let zenoh_listen = (args.zenoh_listen.as_deref())
        .map(|endpoint| args.link.link(endpoint, CertRole::Head))
        .transpose()?;
    let mut failed_stops = Vec::new();
    let summary = if args.single_process {
        crate::metrics_server::serve_if_asked(args.metrics_addr)?;
        let existing = args.out.join("checkpoint");
        let resume = if args.resume_if_present && unload_networks::checkpoint_exists(&existing) {
            Some(existing)
        } else {
            args.resume
        };
        let summary = train_single_process(
            config,
            RunOptions {
                out: args.out.clone(),
                resume,
                seed: args.seed,
                shutdown: unload_replay::Shutdown::on_signals()?,
            },
        )?;
        serde_json::to_string(&summary)?
    } else {
        anyhow::ensure!(
            args.resume.is_none(),
            "--resume is for --single-process; a multi-process run continues with --resume-if-present"
        );
        if args.remote_learner {
            unload_remote::bridge::check_batches_fit(config.replay.service.max_batch)?;
        }
        let metrics = args
            .metrics_addr
            .unwrap_or_else(|| SocketAddr::from(([127, 0, 0, 1], 0)));
        let bound = crate::metrics_server::spawn(metrics)?;
        eprintln!("{}", unload_launcher::supervisor::metrics_line(bound));
        let launched = launch(
            config.clone(),
            LaunchOptions {
                out: args.out.clone(),
                actors: config.schedule.actors,
                seed: args.seed,
                metrics_host: bound.ip(),
                launcher_metrics: Some(bound.to_string()),
                resume_if_present: args.resume_if_present,
                binary: std::env::current_exe().context("cannot find the unload binary")?,
                zenoh_listen,
                remote_learner: args.remote_learner,
            },
        )?;
        failed_stops = launched.failed_stops.clone();
        serde_json::to_string(&launched)?
    };
    if args.json {
        println!("{summary}");
    } else {
        eprintln!("{summary}");
    }
    anyhow::ensure!(
        failed_stops.is_empty(),
        "the run is not complete: {}",
        failed_stops.join("; ")
    );
    eprintln!(
        "results in {} (metrics.csv, curves.png, checkpoint/)",
        args.out.display()
    );
    Ok(())
}
