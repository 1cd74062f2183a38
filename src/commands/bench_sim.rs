//! `unload bench sim`: decisions per second of the scripted policy and of random picks
//! in W_I on one core.

use anyhow::Result;
use serde::Serialize;
use unload_sim::EnvConfig;
use unload_sim::bench::{RandomBench, SimBench, bench_random_safe, bench_scripted};

/// What `unload bench sim --json` prints: the scripted benchmark's fields and, under
/// `random_in_workspace`, those of uniform random picks in W_I.
#[derive(Serialize)]
struct Report {
    #[serde(flatten)]
    scripted: SimBench,
    random_in_workspace: RandomBench,
}

/// Arguments of `unload bench sim`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Print the result as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Episodes per policy (the medians are over these).
    #[arg(long, default_value_t = 5)]
    pub episodes: usize,
    /// Seed of the first episode.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Runs the benchmark and prints its result.
pub fn run(args: Args) -> Result<()> {
    let report = bench_scripted(EnvConfig::default(), args.episodes, args.seed)?;
    let random = bench_random_safe(EnvConfig::default(), args.episodes, args.seed)?;
    if args.json {
        let both = Report {
            scripted: report,
            random_in_workspace: random,
        };
        println!("{}", serde_json::to_string(&both)?);
    } else {
        println!(
            "{:.0} decisions/s (median of {} scripted episodes, {:.1} picks each), per decision: \
             physics {:.2} ms ({:.1} steps), render {:.2} ms, IK {:.2} ms; {:.0}x the reference \
             ({} s/decision)",
            report.decisions_per_s,
            report.episodes,
            report.picks_per_episode,
            report.physics_ms,
            report.physics_steps,
            report.render_ms,
            report.ik_ms,
            report.speedup,
            report.reference_s_per_decision
        );
        println!(
            "random in W_I: {:.0} decisions/s, {:.1} picks and {:.1} physics steps per decision \
             (medians)",
            random.decisions_per_s, random.picks_per_episode, random.physics_steps
        );
    }
    Ok(())
}
