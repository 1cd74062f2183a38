//! `unload generalize`: checkpoints and the baselines (scripted, privileged; the search
//! oracle, privileged; the observation-only heuristic; random in W_I) on held-out seeds
//! of each scene family,
//! as `generalization.{csv,json,png}`.

use std::path::PathBuf;

use unload_actors::generalization::{GeneralizationPlan, run_generalization, write_report};
use unload_sim::{Approach, PickAim, PolicyKind, SceneFamily};

/// Arguments of `unload generalize`.
#[derive(clap::Args)]
pub struct Args {
    /// A checkpoint directory of a training run; repeat for several (any families).
    #[arg(long)]
    checkpoint: Vec<PathBuf>,
    /// Families to evaluate on, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "paper,mixed,messy",
        value_parser = super::scene_family()
    )]
    scenes: Vec<SceneFamily>,
    /// Built-in policies to play beside the checkpoints, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "scripted,oracle,heuristic,random-safe",
        value_parser = super::policy_kind()
    )]
    baselines: Vec<PolicyKind>,
    /// Approaches the baselines pick with, comma-separated, in channel order (the
    /// checkpoints keep the ones they were trained with).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "front",
        value_parser = super::approach()
    )]
    approaches: Vec<Approach>,
    /// The heuristic and the checkpoints check each action against the arm's reach and
    /// pass over those the arm cannot reach (without it, the checkpoints keep their run's
    /// setting).
    #[arg(long)]
    reach_check: bool,
    /// With --reach-check: where on its face they aim each action (without it, the
    /// heuristic aims at none and the checkpoints keep their run's setting).
    #[arg(long, requires = "reach_check", value_parser = super::pick_aim())]
    aim: Option<PickAim>,
    /// Every contender's mask leaves out the faces where picks failed until one succeeds
    /// (without it, the baselines' does not and the checkpoints keep their run's setting).
    #[arg(long)]
    mask_failed: bool,
    /// With --reach-check: it also refuses an approach that does not fit the surface at
    /// the pixel (without it, the heuristic's does not and the checkpoints keep their
    /// run's setting).
    #[arg(long, requires = "reach_check")]
    fit_approach: bool,
    /// The checkpoints and the random baseline pick among face centres only (without it,
    /// the random baseline does not and the checkpoints keep their run's setting).
    #[arg(long)]
    mask_centres: bool,
    /// The checkpoints play with this heuristic prior (`learner.heuristic_prior`; without
    /// it, their run's).
    #[arg(long, value_parser = non_negative_prior)]
    heuristic_prior: Option<f32>,
    /// Episodes per policy and family.
    #[arg(long, default_value_t = 10)]
    episodes: u64,
    /// Index of the first held-out seed of each family.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Directory for the table and the plot.
    #[arg(long, default_value = "runs/generalization")]
    out: PathBuf,
}

/// Plays every contender, printing one line per (policy, family), and writes the report.
pub fn run(args: Args) -> anyhow::Result<()> {
    let plan = GeneralizationPlan {
        checkpoints: args.checkpoint,
        scenes: args.scenes,
        baselines: args.baselines,
        episodes: args.episodes,
        first_seed: args.seed,
        approaches: args.approaches,
        reach_check: args.reach_check,
        aim: args.aim,
        mask_failed: args.mask_failed,
        fit_approach: args.fit_approach,
        mask_centres: args.mask_centres,
        heuristic_prior: args.heuristic_prior,
    };
    let cells = run_generalization(&plan, |cell| {
        let trained = cell
            .train_scene
            .map(|f| format!(" (trained on {})", f.name()));
        eprintln!(
            "{}{} on {}: picks {:.3}, IQM {:.3} [{:.3}, {:.3}], outside W_I {:.3}, fallen \
             {:.1}/episode",
            cell.policy,
            trained.unwrap_or_default(),
            cell.eval_scene.name(),
            cell.picks,
            cell.iqm,
            cell.iqm_ci[0],
            cell.iqm_ci[1],
            cell.outside_wi,
            cell.fallen
        );
    })?;
    write_report(&args.out, &cells)?;
    println!("{}", serde_json::to_string(&cells)?);
    eprintln!(
        "wrote {}/generalization.{{csv,json,png}}",
        args.out.display()
    );
    Ok(())
}

/// A heuristic prior from the command line: a finite number >= 0.
fn non_negative_prior(text: &str) -> Result<f32, String> {
    match text.parse::<f32>() {
        Ok(prior) if prior.is_finite() && prior >= 0.0 => Ok(prior),
        _ => Err(format!(
            "{text:?} is not a heuristic prior: give a finite number >= 0 (0 = off)"
        )),
    }
}
