//! What the process roles of a multi-process run (`unload actor`, `unload learner`)
//! share on the command line and at start.

use std::net::SocketAddr;
use std::time::Duration;

use unload_launcher::start_failure::start_failed;
use unload_launcher::training_config::TrainConfig;
use unload_replay::Shutdown;

/// Arguments every process role takes.
#[derive(clap::Args)]
pub struct RoleArgs {
    #[command(flatten)]
    config: super::train::ConfigArgs,
    /// iceoryx2 name of the replay service (default: the config's replay.service.name).
    #[arg(long)]
    replay_name: Option<String>,
    /// Serve Prometheus metrics here (port 0 picks one).
    #[arg(long)]
    metrics_addr: Option<SocketAddr>,
    /// Seconds to wait for the replay service (also when it restarts) and, for an
    /// actor, the first weights (default: the config's launcher.connect_timeout_s).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=86_400))]
    wait_s: Option<u64>,
}

/// A started role: its config, how long to wait for peers, and the stop signal.
pub struct Started {
    /// The training config, with the replay name applied.
    pub config: TrainConfig,
    /// How long to wait for peers.
    pub wait: Duration,
    /// Set by SIGTERM/SIGINT.
    pub shutdown: Shutdown,
    /// Where this role serves its metrics, if it does.
    pub metrics: Option<SocketAddr>,
}

impl RoleArgs {
    /// Installs the signal handlers, serves metrics if asked and loads the config.
    pub fn start(&self) -> anyhow::Result<Started> {
        let shutdown = Shutdown::on_signals()?;
        let metrics = crate::metrics_server::serve_if_asked(self.metrics_addr)?;
        let mut config = self.config.load().map_err(start_failed)?;
        if let Some(name) = &self.replay_name {
            config.replay.service.name.clone_from(name);
            config.validate().map_err(start_failed)?;
        }
        let wait_s = self.wait_s.unwrap_or(config.launcher.connect_timeout_s);
        Ok(Started {
            config,
            wait: Duration::from_secs(wait_s),
            shutdown,
            metrics,
        })
    }
}
