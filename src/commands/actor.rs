//! `unload actor`: one actor process of a multi-process run. It plays episodes with
//! the newest weights the learner publishes over iceoryx2 and sends transitions to
//! the `unload replay` service, until SIGTERM/SIGINT.

use std::path::PathBuf;

use unload_actors::processes::{ActorRole, run_actor_process};

use super::role::Started;

/// Arguments of `unload actor`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    role: super::role::RoleArgs,
    /// This actor's id (recorded in its transitions; one id per actor process).
    #[arg(long, default_value_t = 0)]
    id: u32,
    /// Seed of the run (this actor's episodes derive from it, its id and the episode number).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Progress file: read at start and rewritten after every episode, so a restarted
    /// actor continues its episode numbering.
    #[arg(long)]
    state: Option<PathBuf>,
}

/// Runs the actor until it is told to stop; prints a JSON summary.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Started {
        config,
        wait,
        shutdown,
    } = args.role.start()?;
    let role = ActorRole {
        id: args.id,
        seed: args.seed,
        state: args.state,
    };
    let summary = run_actor_process(&config, &role, &shutdown, wait)?;
    println!("{}", serde_json::to_string(&summary)?);
    Ok(())
}
