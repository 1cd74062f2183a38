//! `unload learner`: the learner process of a multi-process run. It samples batches
//! from the `unload replay` service over iceoryx2, sends priorities back, publishes
//! the acting weights to the actors, evaluates and checkpoints. With
//! `--zenoh-connect` it is a remote learner (e.g. on a GPU node): config, batches,
//! priorities and weights go through the head's bridge over Zenoh (the head runs
//! `unload train --zenoh-listen ... --remote-learner`).

use std::path::PathBuf;

use unload_launcher::processes::{LearnerRole, run_learner_process};
use unload_launcher::run_lock::RunLock;
use unload_launcher::start_failure::start_failed;
use unload_launcher::zenoh_link::CertRole;
use unload_remote::learner::run_remote_learner;

use super::role::Started;

/// Arguments of `unload learner`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    role: super::role::RoleArgs,
    /// Run directory: `checkpoint/`, `metrics.csv`, `curves.png`.
    #[arg(long)]
    out: PathBuf,
    /// Seed of the run: network init and evaluation seeds.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Continue from OUT/checkpoint when it exists (a restarted learner).
    #[arg(long)]
    resume_if_present: bool,
    /// Learn from the replay of a head over Zenoh at this endpoint (e.g.
    /// `quic/head:7447` with `--tls`); the config comes from the head
    /// (`--config`/`--preset` are ignored).
    #[arg(long)]
    zenoh_connect: Option<String>,
    #[command(flatten)]
    link: super::link::LinkArgs,
}

/// Trains until the system has taken the schedule's env steps or SIGTERM/SIGINT;
/// prints a JSON summary (`complete` says which).
pub fn run(args: Args) -> anyhow::Result<()> {
    let link = (args.zenoh_connect.as_deref())
        .map(|endpoint| args.link.link(endpoint, CertRole::Learner))
        .transpose()?;
    let _run = RunLock::join(&args.out).map_err(start_failed)?;
    let Started {
        config,
        wait,
        shutdown,
        ..
    } = args.role.start()?;
    let role = LearnerRole {
        out: args.out,
        seed: args.seed,
        resume_if_present: args.resume_if_present,
    };
    let summary = match &link {
        Some(link) => run_remote_learner(link, &role, &shutdown, wait)?,
        None => run_learner_process(&config, &role, &shutdown, wait)?,
    };
    println!("{}", serde_json::to_string(&summary)?);
    Ok(())
}
