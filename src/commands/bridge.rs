//! `unload bridge`: the head's Zenoh bridge for remote actors (started by `unload
//! train --zenoh-listen`): serves the run's config and weights, feeds remote actors'
//! transitions into the replay over iceoryx2 and, with `--remote-learner`, serves a
//! remote learner, until SIGTERM/SIGINT.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use unload_launcher::start_failure::start_failed;
use unload_launcher::zenoh_link::CertRole;
use unload_remote::bridge::{check_batches_fit, run_bridge};
use unload_replay::Shutdown;

/// Arguments of `unload bridge`.
#[derive(clap::Args)]
pub struct Args {
    /// The run's config file (DIR/config.toml, as the launcher writes it): served
    /// verbatim to remote actors.
    #[arg(long)]
    config: PathBuf,
    /// The Zenoh endpoint to listen on, e.g. `quic/0.0.0.0:7447` (with `--tls`).
    #[arg(long)]
    zenoh_listen: String,
    #[command(flatten)]
    link: super::link::LinkArgs,
    /// Also serve a remote learner (`unload learner --zenoh-connect`): the head runs
    /// no learner of its own.
    #[arg(long)]
    remote_learner: bool,
    /// Serve Prometheus metrics here (port 0 picks one).
    #[arg(long)]
    metrics_addr: Option<SocketAddr>,
}

/// Runs the bridge until it is told to stop; prints a JSON summary.
pub fn run(args: Args) -> anyhow::Result<()> {
    let link = args.link.link(&args.zenoh_listen, CertRole::Head)?;
    let shutdown = Shutdown::on_signals()?;
    crate::metrics_server::serve_if_asked(args.metrics_addr)?;
    let text = unload_types::config_text::read_config_text(&args.config, "config")?;
    let config = unload_launcher::training_config::TrainConfig::from_toml(&text)?;
    if args.remote_learner {
        check_batches_fit(config.replay.service.max_batch).map_err(start_failed)?;
    }
    let wait = config.launcher.connect_timeout_s;
    let summary = run_bridge(
        text,
        &link,
        args.remote_learner,
        &shutdown,
        Duration::from_secs(wait),
    )?;
    println!("{}", serde_json::to_string(&summary)?);
    Ok(())
}
