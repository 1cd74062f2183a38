//! `unload train --single-process`: actors, replay and learner as threads of one
//! process, through the in-process transport.

use std::net::SocketAddr;
use std::path::PathBuf;

use unload_actors::builder::{RunOptions, train_single_process};
use unload_actors::training_config::TrainConfig;

/// Arguments of `unload train`.
#[derive(clap::Args)]
pub struct Args {
    /// Run actors, replay and learner as threads of this process (the only mode so far).
    #[arg(long)]
    single_process: bool,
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
    /// Serve Prometheus metrics here (port 0 picks one).
    #[arg(long)]
    metrics_addr: Option<SocketAddr>,
}

/// Which training config a role runs with (shared by train, actor and learner).
#[derive(clap::Args)]
pub struct ConfigArgs {
    /// A training config file (TOML, see assets/train/); overrides --preset.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Built-in preset: `paper` (the paper's hyperparameters) or `quick` (2-core CPU).
    #[arg(long, default_value = "paper")]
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
    anyhow::ensure!(
        args.single_process,
        "`unload train` runs everything in one process: pass --single-process (or run \
         `unload replay`, `unload learner` and `unload actor` as separate processes)"
    );
    let mut config = args.config.load()?;
    if let Some(steps) = args.steps {
        config.schedule.env_steps = steps;
        config.validate()?;
    }
    crate::metrics_server::serve_if_asked(args.metrics_addr)?;
    let existing = args.out.join("checkpoint");
    let resume = if args.resume_if_present && existing.is_dir() {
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
        },
    )?;
    println!("{}", serde_json::to_string(&summary)?);
    eprintln!(
        "results in {} (metrics.csv, curves.png, checkpoint/)",
        args.out.display()
    );
    Ok(())
}
