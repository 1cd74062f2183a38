//! `unload actor`: one actor process of a multi-process run. It plays episodes with
//! the newest weights the learner publishes over iceoryx2 and sends transitions to
//! the `unload replay` service, until SIGTERM/SIGINT. With `--zenoh-connect` it is a
//! remote actor instead: config, weights and transitions go through the head's
//! bridge over Zenoh, and it never touches shared memory.

use std::path::PathBuf;

use unload_launcher::processes::{ActorRole, run_actor_process};
use unload_launcher::run_lock::RunLock;
use unload_launcher::start_failure::start_failed;
use unload_launcher::zenoh_link::CertRole;
use unload_remote::actor::run_remote_actor;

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
    /// Join a head over Zenoh at this endpoint (e.g. `quic/head:7447` with `--tls`) as
    /// a remote actor; the config comes from the head (`--config`/`--preset` are
    /// ignored).
    #[arg(long)]
    zenoh_connect: Option<String>,
    #[command(flatten)]
    link: super::link::LinkArgs,
    /// The host the head advertises for this remote actor's metrics (default: the
    /// `--metrics-addr` host; set it when that is 0.0.0.0, e.g. to the pod IP).
    #[arg(long, requires = "zenoh_connect")]
    advertise_host: Option<String>,
}

/// Runs the actor until it is told to stop; prints a JSON summary.
pub fn run(args: Args) -> anyhow::Result<()> {
    let link = (args.zenoh_connect.as_deref())
        .map(|endpoint| args.link.link(endpoint, CertRole::Actor(args.id)))
        .transpose()?;
    let _run = args
        .state
        .as_deref()
        .map(RunLock::join_for_file)
        .transpose()
        .map_err(start_failed)?;
    let Started {
        config,
        wait,
        shutdown,
        metrics,
    } = args.role.start()?;
    let role = ActorRole {
        id: args.id,
        seed: args.seed,
        state: args.state,
    };
    let summary = match &link {
        Some(link) => {
            let advertised = metrics.map_or(String::new(), |addr| match &args.advertise_host {
                Some(host) => format!("{host}:{}", addr.port()),
                None => addr.to_string(),
            });
            run_remote_actor(link, &role, advertised, &shutdown, wait)?
        }
        None => run_actor_process(&config, &role, &shutdown, wait)?,
    };
    println!("{}", serde_json::to_string(&summary)?);
    Ok(())
}
