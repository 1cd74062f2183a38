//! `unload actor`: one actor process of a multi-process run. It plays episodes with
//! the newest weights of the `--weights` file and publishes transitions to the
//! `unload replay` service over iceoryx2, until SIGTERM/SIGINT.

use std::path::PathBuf;

use unload_actors::actor::ActorSettings;
use unload_actors::processes::run_actor_process;
use unload_actors::weights_file::WeightsFile;
use unload_replay::transport::ipc::IpcSink;

use super::role::Started;

/// Arguments of `unload actor`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    role: super::role::RoleArgs,
    /// Weights file the learner publishes (OUT/weights.bin of `unload learner`).
    #[arg(long)]
    weights: PathBuf,
    /// This actor's id (recorded in its transitions; one id per actor process).
    #[arg(long, default_value_t = 0)]
    id: u32,
    /// Seed of this actor's episodes and exploration.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Runs the actor until it is told to stop; prints a JSON summary.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Started {
        config,
        wait,
        shutdown,
    } = args.role.start()?;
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
