//! `unload ablation --out DIR`: the paper's ablation ({mask off, on} x {R_b, R_v}, K
//! seeds each, single-process runs one after another), evaluated on fresh seeds and
//! written as `ablation.csv`, `ablation-curves.png` and `ablation-box.png`. Running it
//! again skips finished runs and resumes an interrupted one.

use std::path::PathBuf;

use anyhow::Context;

use unload_launcher::ablation::{AblationPlan, run_ablation};

use super::train::ConfigArgs;

/// Arguments of `unload ablation`.
#[derive(clap::Args)]
pub struct Args {
    /// Output directory (runs/<variant>-seed<k>/ and the report).
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    config: ConfigArgs,
    /// Seeds per variant (0..K).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..=20))]
    seeds: u64,
    /// Environment steps per run (overrides the config's schedule.env_steps).
    #[arg(long)]
    steps: Option<u64>,
    /// Fresh evaluation episodes per run, seeds EVAL_SEED.. (never played in training).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=1000))]
    eval_episodes: u64,
    /// Index of the first held-out evaluation seed (of the scene family trained on).
    #[arg(long, default_value_t = 100)]
    eval_seed: u64,
    /// Print every run's result as one JSON line (the last line of stdout).
    #[arg(long)]
    json: bool,
}

/// Runs the ablation and prints where its report is.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut base = args.config.load()?;
    if let Some(steps) = args.steps {
        base.schedule.env_steps = steps;
    }
    base.validate()?;
    let last_seed = args
        .eval_seed
        .checked_add(args.eval_episodes)
        .context("--eval-seed + --eval-episodes overflows u64: choose a smaller --eval-seed")?;
    let eval_seeds = (args.eval_seed..last_seed)
        .map(|i| unload_sim::seeds::held_out(base.env.scene, i))
        .collect();
    let plan = AblationPlan {
        out: args.out.clone(),
        base,
        seeds: args.seeds,
        eval_seeds,
        shutdown: unload_replay::Shutdown::on_signals()?,
    };
    let results = run_ablation(&plan)?;
    if args.json {
        println!("{}", serde_json::to_string(&results)?);
    }
    eprintln!(
        "ablation in {} (ablation.csv, ablation-curves.png, ablation-box.png)",
        args.out.display()
    );
    Ok(())
}
