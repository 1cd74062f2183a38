//! What the process roles of a multi-process run (`unload actor`, `unload learner`)
//! share on the command line and at start.

use std::net::SocketAddr;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use unload_actors::training_config::TrainConfig;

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
    /// Seconds to wait for the replay service (and, for an actor, the first weights).
    #[arg(long, default_value_t = 60)]
    wait_s: u64,
}

/// A started role: its config, how long to wait for peers, and the SIGTERM/SIGINT flag.
pub struct Started {
    /// The training config, with the replay name applied.
    pub config: TrainConfig,
    /// How long to wait for peers.
    pub wait: Duration,
    /// Set by SIGTERM/SIGINT.
    pub shutdown: &'static AtomicBool,
}

impl RoleArgs {
    /// Installs the signal handlers, serves metrics if asked and loads the config.
    pub fn start(&self) -> anyhow::Result<Started> {
        let shutdown = unload_replay::signal::termination_flag()?;
        crate::metrics_server::serve_if_asked(self.metrics_addr)?;
        let mut config = self.config.load()?;
        if let Some(name) = &self.replay_name {
            config.replay.service.name.clone_from(name);
        }
        Ok(Started {
            config,
            wait: Duration::from_secs(self.wait_s),
            shutdown,
        })
    }
}
