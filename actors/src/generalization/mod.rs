//! Generalization: learned checkpoints against the baselines on held-out seeds of each
//! scene family (`unload generalize`). Every contender plays the same episodes: for each
//! evaluation family F, held-out seeds `held_out(F, first..first + episodes)`, which no
//! actor ever trains on ([`unload_sim::seeds`]).

mod report;

pub use report::write_report;

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Serialize;
use unload_report::stats;
use unload_sim::rollout::run_episode;
use unload_sim::seeds::held_out;
use unload_sim::{Approach, EnvConfig, EpisodeSummary, PolicyKind, SceneFamily, UnloadEnv};

use crate::evaluation::CheckpointPlayer;

/// What `unload generalize` compares.
pub struct GeneralizationPlan {
    /// Checkpoint directories of training runs (any families).
    pub checkpoints: Vec<PathBuf>,
    /// The families to evaluate on.
    pub scenes: Vec<SceneFamily>,
    /// The built-in policies to play beside the checkpoints.
    pub baselines: Vec<PolicyKind>,
    /// Episodes per (contender, family).
    pub episodes: u64,
    /// Index of the first held-out seed.
    pub first_seed: u64,
    /// The approaches the baselines pick with, in channel order (the checkpoints keep
    /// their own).
    pub approaches: Vec<Approach>,
}

/// The bootstrap's seed: the intervals repeat from run to run.
const CI_SEED: u64 = 0;

/// One contender on one evaluation family.
#[derive(Clone, Debug, Serialize)]
pub struct Cell {
    /// `scripted (privileged)`, `oracle (privileged search)`, `heuristic`, `random in W_I`
    /// or `learned`.
    pub policy: String,
    /// The checkpoint it was loaded from (learned only).
    pub checkpoint: Option<PathBuf>,
    /// The family it was trained on (learned only).
    pub train_scene: Option<SceneFamily>,
    /// The family it played.
    pub eval_scene: SceneFamily,
    /// Fraction of each episode's initial parcels picked, per episode.
    pub pick_rates: Vec<f32>,
    /// Mean of `pick_rates`.
    pub picks: f32,
    /// Interquartile mean of `pick_rates`.
    pub iqm: f32,
    /// Its 95 % bootstrap confidence interval over the episodes.
    pub iqm_ci: [f32; 2],
    /// Mean picks attempted outside W_I per initial parcel.
    pub outside_wi: f32,
    /// Mean parcels removed for leaving W_I per episode.
    pub fallen: f32,
    /// Failed picks in W_I by reason, summed over the episodes.
    pub failures: BTreeMap<String, usize>,
    /// Cycle time as cartons picked per hour of simulated time (arm motion and
    /// settling; the policy's own compute not counted).
    pub cases_per_hour: f32,
}

impl Cell {
    fn of(policy: &str, eval_scene: SceneFamily, summaries: &[EpisodeSummary]) -> Self {
        let n = summaries.len().max(1) as f32;
        let pick_rates: Vec<f32> = summaries.iter().map(|s| s.pick_rate).collect();
        let rates: Vec<f64> = pick_rates.iter().map(|&r| f64::from(r)).collect();
        let (low, high) =
            stats::stratified_bootstrap_ci(std::slice::from_ref(&rates), stats::iqm, 0.95, CI_SEED);
        Self {
            iqm: stats::iqm(&rates) as f32,
            iqm_ci: [low as f32, high as f32],
            policy: policy.to_string(),
            checkpoint: None,
            train_scene: None,
            eval_scene,
            picks: pick_rates.iter().sum::<f32>() / n,
            pick_rates,
            outside_wi: summaries
                .iter()
                .map(|s| s.out_of_workspace_rate)
                .sum::<f32>()
                / n,
            fallen: summaries.iter().map(|s| s.fallen as f32).sum::<f32>() / n,
            failures: EpisodeSummary::failures_of(summaries),
            cases_per_hour: {
                let picks: usize = summaries.iter().map(|s| s.picks).sum();
                let seconds: f32 = summaries.iter().map(|s| s.sim_seconds).sum();
                if seconds > 0.0 {
                    picks as f32 * 3600.0 / seconds
                } else {
                    0.0
                }
            },
        }
    }
}

/// Plays every contender on every family of `plan`; `progress` hears of each cell done.
pub fn run_generalization(
    plan: &GeneralizationPlan,
    mut progress: impl FnMut(&Cell),
) -> anyhow::Result<Vec<Cell>> {
    anyhow::ensure!(plan.episodes >= 1, "--episodes must be at least 1");
    let mut cells = Vec::new();
    for &scene in &plan.scenes {
        let seeds: Vec<u64> = (0..plan.episodes)
            .map(|i| held_out(scene, plan.first_seed.wrapping_add(i)))
            .collect();
        let config = EnvConfig::default()
            .with_scene(scene)
            .with_approaches(plan.approaches.clone());
        let mut env = UnloadEnv::new(config.clone())?;
        for &kind in &plan.baselines {
            let summaries = seeds
                .iter()
                .map(|&seed| {
                    let mut policy = kind.build(seed, &config.episode);
                    run_episode(&mut env, policy.as_mut(), seed, |_, _| Ok(()))
                })
                .collect::<anyhow::Result<Vec<_>>>()?;
            let cell = Cell::of(kind.def().label, scene, &summaries);
            progress(&cell);
            cells.push(cell);
        }
        for checkpoint in &plan.checkpoints {
            let mut player = CheckpointPlayer::open(checkpoint, Some(scene))?;
            let summaries = seeds
                .iter()
                .map(|&seed| player.play(seed, |_, _| Ok(())))
                .collect::<anyhow::Result<Vec<_>>>()?;
            let mut cell = Cell::of("learned", scene, &summaries);
            cell.checkpoint = Some(checkpoint.clone());
            cell.train_scene = Some(player.state.env.scene);
            progress(&cell);
            cells.push(cell);
        }
    }
    Ok(cells)
}
