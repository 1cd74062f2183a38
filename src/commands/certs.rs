//! `unload certs`: makes a run's credentials for mutual TLS on its Zenoh links: a CA,
//! the head's certificate and one per remote role (`actor-N`, `learner`), in one
//! directory. On a directory that holds them it adds roles with the same CA.

use std::ops::Range;
use std::path::PathBuf;
use std::time::{Duration, SystemTime};

use unload_remote::credentials::{CertPlan, make_credentials};

/// Arguments of `unload certs`.
#[derive(clap::Args)]
pub struct Args {
    /// The credentials directory (created 0700).
    #[arg(long)]
    out: PathBuf,
    /// Remote actors to make certificates for: ids FIRST_ID..FIRST_ID+N, the ids they
    /// join with (`unload actor --id`); the head's own actors take 0..(its --actors).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=256))]
    actors: u32,
    /// The first remote actor id.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=255))]
    first_id: u32,
    /// Also make the remote learner's certificate.
    #[arg(long)]
    learner: bool,
    /// A name or address remote roles reach the head by (repeat it; the head's
    /// certificate holds them all).
    #[arg(long = "head-name", default_values_t = ["localhost".to_string(), "127.0.0.1".to_string()])]
    head_names: Vec<String>,
    /// Days the certificates are valid.
    #[arg(long, default_value_t = 365, value_parser = clap::value_parser!(u64).range(1..=3650))]
    days: u64,
}

/// Writes the credentials and lists the files.
pub fn run(args: Args) -> anyhow::Result<()> {
    let now = SystemTime::now();
    let plan = CertPlan {
        actors: ids(args.first_id, args.actors)?,
        learner: args.learner,
        head_names: args.head_names,
        // An hour back, for clocks a little behind.
        valid: now - Duration::from_secs(3600)..now + Duration::from_secs(args.days * 86_400),
    };
    for file in make_credentials(&args.out, &plan)? {
        eprintln!("certs: wrote {}", file.display());
    }
    eprintln!(
        "certs: ca.crt and each role's ROLE.crt and ROLE.key go to that role's host; \
         ca.key stays with you (it signs more roles later)"
    );
    Ok(())
}

fn ids(first: u32, count: u32) -> anyhow::Result<Range<u32>> {
    let end = first + count;
    anyhow::ensure!(
        end <= unload_replay::config::MAX_ACTORS as u32,
        "actor ids {first}..{end} reach past the most a replay serves ({})",
        unload_replay::config::MAX_ACTORS
    );
    Ok(first..end)
}
