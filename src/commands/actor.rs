//! `unload actor`: one actor process of a multi-process run. It plays episodes with
//! the newest weights of the `--weights` file and publishes transitions to the
//! `unload replay` service over iceoryx2, until SIGTERM/SIGINT.

use std::path::PathBuf;
use std::time::Duration;

use unload_actors::actor::ActorSettings;
use unload_actors::processes::run_actor_process;
use unload_actors::weights_file::WeightsFile;
use unload_replay::signal::termination_flag;
use unload_replay::transport::ipc::IpcSink;

/// Arguments of `unload actor`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: super::train::ConfigArgs,
    /// iceoryx2 name of the replay service (default: the config's replay.service.name).
    #[arg(long)]
    replay_name: Option<String>,
    /// Weights file the learner publishes (`unload learner --weights`).
    #[arg(long)]
    weights: PathBuf,
    /// This actor's id (recorded in its transitions; one id per actor process).
    #[arg(long, default_value_t = 0)]
    id: u32,
    /// Seed of this actor's episodes and exploration.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Serve Prometheus metrics here (port 0 picks one).
    #[arg(long)]
    metrics_addr: Option<std::net::SocketAddr>,
    /// Seconds to wait for the replay service and the first weights.
    #[arg(long, default_value_t = 60)]
    wait_s: u64,
}

/// Runs the actor until it is told to stop; prints a JSON summary.
pub fn run(args: Args) -> anyhow::Result<()> {
    let shutdown = termination_flag()?;
    crate::metrics_server::serve_if_asked(args.metrics_addr)?;
    let mut config = args.config.load()?;
    if let Some(name) = args.replay_name {
        config.replay.service.name = name;
    }
    let wait = Duration::from_secs(args.wait_s);
    let sink = IpcSink::connect(&config.replay.service, wait)?;
    let settings = ActorSettings {
        id: args.id,
        seed: args.seed,
        random_steps: config.schedule.random_steps,
        mask: config.learner.mask,
        send_batch: config.schedule.send_batch,
    };
    let summary = run_actor_process(
        &config,
        settings,
        sink,
        WeightsFile::new(&args.weights),
        shutdown,
        wait,
    )?;
    println!("{}", serde_json::to_string(&summary)?);
    Ok(())
}
