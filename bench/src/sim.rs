//! `unload bench sim`: decisions per second of the scripted policy and of random picks
//! in W_I on one core, per scene family, with each family's random-in-W_I rate against
//! the `paper` family's of the same run, and the scripted policy's simulated seconds per
//! successful pick as cases per hour.

use anyhow::Result;
use serde::Serialize;
use unload_sim::bench::{RandomBench, SimBench, bench_random_safe, bench_scripted};
use unload_sim::{EnvConfig, SceneFamily};

/// One family's figures.
#[derive(Serialize)]
struct FamilyReport {
    scene: SceneFamily,
    #[serde(flatten)]
    scripted: SimBench,
    random_in_workspace: RandomBench,
    /// random_in_workspace.decisions_per_s / the paper family's (bar: >= 0.5).
    random_vs_paper: f64,
}

/// Arguments of `unload bench sim`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Print the result as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Episodes per policy and family (the medians are over these).
    #[arg(long, default_value_t = 5)]
    pub episodes: usize,
    /// Seed of the first episode.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Scene families, comma-separated; `paper` is always run as the baseline.
    #[arg(long, value_delimiter = ',', default_value = "paper,mixed,messy")]
    pub scene: Vec<SceneFamily>,
}

/// Runs the benchmark and prints its result.
pub fn run(args: Args) -> Result<()> {
    let mut families = vec![SceneFamily::PAPER];
    families.extend(args.scene.iter().filter(|&&f| f != SceneFamily::PAPER));
    let mut reports: Vec<FamilyReport> = Vec::new();
    for scene in families {
        let config = EnvConfig::default().with_scene(scene);
        let scripted = bench_scripted(config.clone(), args.episodes, args.seed)?;
        let random = bench_random_safe(config, args.episodes, args.seed)?;
        let paper = reports.first().map_or(random.decisions_per_s, |p| {
            p.random_in_workspace.decisions_per_s
        });
        reports.push(FamilyReport {
            scene,
            random_vs_paper: random.decisions_per_s / paper,
            scripted,
            random_in_workspace: random,
        });
        if !args.json {
            print(reports.last().expect("just pushed"));
        }
    }
    if args.json {
        let by_family: serde_json::Map<String, serde_json::Value> = reports
            .iter()
            .map(|r| Ok((r.scene.name().to_string(), serde_json::to_value(r)?)))
            .collect::<Result<_>>()?;
        println!("{}", serde_json::Value::Object(by_family));
    }
    Ok(())
}

fn print(r: &FamilyReport) {
    let s = &r.scripted;
    println!(
        "{}: scripted {:.0} decisions/s (median of {} episodes, {:.1} picks each, {:.0} cases/h \
         simulated), per decision: physics {:.2} ms ({:.1} steps), render {:.2} ms, IK {:.2} ms; \
         {:.0}x the reference ({} s/decision)",
        r.scene.name(),
        s.decisions_per_s,
        s.episodes,
        s.picks_per_episode,
        s.cases_per_hour,
        s.physics_ms,
        s.physics_steps,
        s.render_ms,
        s.ik_ms,
        s.speedup,
        s.reference_s_per_decision
    );
    let random = &r.random_in_workspace;
    println!(
        "{}: random in W_I {:.0} decisions/s ({:.2}x paper), {:.1} picks and {:.1} physics steps \
         per decision (medians)",
        r.scene.name(),
        random.decisions_per_s,
        r.random_vs_paper,
        random.picks_per_episode,
        random.physics_steps
    );
}
