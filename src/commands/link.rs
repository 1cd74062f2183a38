//! How a role's Zenoh link is secured on the command line (`unload train
//! --zenoh-listen`, `unload bridge`, and `unload actor`/`unload learner`
//! `--zenoh-connect`).

use std::path::PathBuf;

use unload_launcher::start_failure::start_failed;
use unload_launcher::zenoh_link::{CertRole, ZenohLink};

/// The link's credentials or its plaintext allowance.
#[derive(clap::Args)]
pub struct LinkArgs {
    /// The run's credentials for a quic/ endpoint: a directory made by `unload certs`
    /// holding ca.crt and this role's certificate and key.
    #[arg(long, value_name = "DIR")]
    tls: Option<PathBuf>,
    /// Allow a tcp/ endpoint off loopback: no peer is authenticated and nothing is
    /// encrypted (only on a network you trust).
    #[arg(long)]
    insecure_plaintext: bool,
}

impl LinkArgs {
    /// `endpoint` checked for `role`, with its credentials (a start failure if not).
    pub fn link(&self, endpoint: &str, role: CertRole) -> anyhow::Result<ZenohLink> {
        ZenohLink::parse(endpoint, self.tls.as_deref(), self.insecure_plaintext, role)
            .map_err(start_failed)
    }
}
