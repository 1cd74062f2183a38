//! Generalization: learned checkpoints against the baselines on held-out seeds of each
//! scene family (`unload generalize`). Every contender plays the same episodes: for each
//! evaluation family F, held-out seeds `held_out(F, first..first + episodes)`, which no
//! actor ever trains on ([`unload_sim::seeds`]).

mod report;

pub use report::write_report;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::Serialize;
use unload_report::stats;
use unload_sim::rollout::run_episode;
use unload_sim::seeds::held_out;
use unload_sim::{
    Approach, EnvConfig, EpisodeSummary, PickAim, PolicyKind, SceneFamily, UnloadEnv,
};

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
    /// True: the contenders that see only the observation (the heuristic, the
    /// checkpoints) check the arm's reach; false: the heuristic does not and the
    /// checkpoints keep their runs' setting
    /// ([`unload_sim::config::EpisodeConfig::reach_check`]).
    pub reach_check: bool,
    /// Some: those contenders aim each action so on its face (needs `reach_check`);
    /// None: the heuristic does not and the checkpoints keep their runs' setting
    /// ([`unload_sim::config::EpisodeConfig::aim`]).
    pub aim: Option<PickAim>,
    /// True: every contender's mask leaves out the faces of failed picks until one
    /// succeeds; false: the baselines' does not and the checkpoints keep their runs'
    /// setting ([`unload_sim::config::EpisodeConfig::mask_failed`]).
    pub mask_failed: bool,
    /// True: the reach check of those contenders also refuses approaches that do not fit
    /// the surface (needs `reach_check`); false: the heuristic's does not and the
    /// checkpoints keep their runs' setting
    /// ([`unload_sim::config::EpisodeConfig::fit_approach`]).
    pub fit_approach: bool,
    /// True: the checkpoints and the random baseline pick among face centres only;
    /// false: the random baseline does not and the checkpoints keep their runs' setting
    /// ([`unload_sim::config::EpisodeConfig::mask_centres`]).
    pub mask_centres: bool,
    /// Some: the checkpoints play with this heuristic prior; None: with their runs'
    /// ([`unload_networks::LearnerConfig::heuristic_prior`]).
    pub heuristic_prior: Option<f32>,
}

impl GeneralizationPlan {
    /// The player of `checkpoint` on `scene` with this plan's settings.
    fn player(&self, checkpoint: &Path, scene: SceneFamily) -> anyhow::Result<CheckpointPlayer> {
        let mut player = CheckpointPlayer::open(checkpoint, Some(scene))?;
        if self.reach_check {
            player = player.with_reach_check(true)?;
        }
        if let Some(aim) = self.aim {
            player = player.with_aim(aim)?;
        }
        if self.mask_failed {
            player = player.with_mask_failed(true)?;
        }
        if self.fit_approach {
            player = player.with_fit_approach(true)?;
        }
        if self.mask_centres {
            player = player.with_mask_centres(true)?;
        }
        if let Some(prior) = self.heuristic_prior {
            player = player.with_heuristic_prior(prior)?;
        }
        Ok(player)
    }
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
    /// Training seeds pooled in it: 1, or the checkpoints of one training family (see
    /// [`pooled`]).
    pub seeds: usize,
    /// The evaluations of the checkpoint's training run (learned only, where its
    /// `metrics.csv` lies beside the checkpoint).
    pub training: Option<TrainingEvals>,
}

/// What a training run's own evaluations say of its stability: its curve, the last
/// evaluation and the best.
#[derive(Clone, Debug, Serialize)]
pub struct TrainingEvals {
    /// (env steps, mean picks) of every evaluation, in order.
    pub curve: Vec<(u64, f32)>,
    /// The last evaluation's picks.
    pub last: f32,
    /// The best evaluation's picks.
    pub best: f32,
}

impl TrainingEvals {
    /// The evaluations in `run/metrics.csv`; None where it is missing, unreadable or
    /// empty (a checkpoint copied without its run).
    pub fn of_run(run: &Path) -> Option<Self> {
        let rows = unload_report::training_log::read_rows(&run.join("metrics.csv")).ok()?;
        let curve: Vec<(u64, f32)> = rows.iter().map(|r| (r.env_steps, r.eval_picks)).collect();
        Some(Self {
            last: curve.last()?.1,
            best: curve.iter().map(|p| p.1).fold(f32::NEG_INFINITY, f32::max),
            curve,
        })
    }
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
            seeds: 1,
            training: None,
        }
    }
}

/// The checkpoints of each training family that has several, on one evaluation family,
/// as one contender `learned, N seeds`: every seed's episodes together, and an IQM
/// interval from rliable's stratified bootstrap with the held-out episodes as the tasks
/// and the seeds as the runs (each episode's seeds resampled within it).
fn pooled(scene: SceneFamily, runs: &[(SceneFamily, Vec<EpisodeSummary>)]) -> Vec<Cell> {
    let mut families: Vec<SceneFamily> = runs.iter().map(|(f, _)| *f).collect();
    families.dedup();
    let mut cells = Vec::new();
    for family in families {
        let seeds: Vec<&Vec<EpisodeSummary>> = (runs.iter())
            .filter(|(f, _)| *f == family)
            .map(|(_, s)| s)
            .collect();
        if seeds.len() < 2 {
            continue;
        }
        let all: Vec<EpisodeSummary> = seeds.iter().flat_map(|s| s.iter().cloned()).collect();
        let mut cell = Cell::of(&format!("learned, {} seeds", seeds.len()), scene, &all);
        let episodes = seeds.iter().map(|s| s.len()).min().unwrap_or(0);
        let strata: Vec<Vec<f64>> = (0..episodes)
            .map(|i| seeds.iter().map(|s| f64::from(s[i].pick_rate)).collect())
            .collect();
        let (low, high) = stats::stratified_bootstrap_ci(&strata, stats::iqm, 0.95, CI_SEED);
        cell.iqm_ci = [low as f32, high as f32];
        cell.train_scene = Some(family);
        cell.seeds = seeds.len();
        cells.push(cell);
    }
    cells
}

/// Plays every contender on every family of `plan`; `progress` hears of each cell done.
pub fn run_generalization(
    plan: &GeneralizationPlan,
    mut progress: impl FnMut(&Cell),
) -> anyhow::Result<Vec<Cell>> {
    anyhow::ensure!(plan.episodes >= 1, "--episodes must be at least 1");
    // Every checkpoint with the plan's settings first: a refused one stops the run
    // before the baselines' episodes.
    if let Some(&scene) = plan.scenes.first() {
        for checkpoint in &plan.checkpoints {
            plan.player(checkpoint, scene)
                .with_context(|| format!("checkpoint {}", checkpoint.display()))?;
        }
    }
    let mut cells = Vec::new();
    for &scene in &plan.scenes {
        let seeds: Vec<u64> = (0..plan.episodes)
            .map(|i| held_out(scene, plan.first_seed.wrapping_add(i)))
            .collect();
        let config = EnvConfig::default()
            .with_scene(scene)
            .with_approaches(plan.approaches.clone())
            .with_reach_check(plan.reach_check)
            .with_aim(plan.aim.unwrap_or_default())
            .with_mask_failed(plan.mask_failed)
            .with_fit_approach(plan.fit_approach)
            .with_mask_centres(plan.mask_centres);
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
        let mut runs = Vec::new();
        for checkpoint in &plan.checkpoints {
            let mut player = plan.player(checkpoint, scene)?;
            let summaries = seeds
                .iter()
                .map(|&seed| player.play(seed, |_, _| Ok(())))
                .collect::<anyhow::Result<Vec<_>>>()?;
            let mut cell = Cell::of("learned", scene, &summaries);
            cell.checkpoint = Some(checkpoint.clone());
            cell.training = checkpoint
                .parent()
                .filter(|run| !run.as_os_str().is_empty())
                .and_then(TrainingEvals::of_run);
            cell.train_scene = Some(player.state.env.scene);
            progress(&cell);
            cells.push(cell);
            runs.push((player.state.env.scene, summaries));
        }
        runs.sort_by_key(|(family, _)| family.name());
        for cell in pooled(scene, &runs) {
            progress(&cell);
            cells.push(cell);
        }
    }
    Ok(cells)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episodes(rates: &[f32]) -> Vec<EpisodeSummary> {
        (rates.iter())
            .map(|&pick_rate| EpisodeSummary {
                pick_rate,
                ..EpisodeSummary::default()
            })
            .collect()
    }

    #[test]
    fn several_seeds_of_one_family_pool_into_one_contender() {
        let runs = vec![
            (SceneFamily::MESSY, episodes(&[0.2, 0.4, 0.6, 0.8])),
            (SceneFamily::MESSY, episodes(&[0.4, 0.6, 0.8, 1.0])),
            (SceneFamily::PAPER, episodes(&[1.0, 1.0, 1.0, 1.0])),
        ];
        let cells = pooled(SceneFamily::MESSY, &runs);
        assert_eq!(cells.len(), 1, "one family has two seeds, the other one");
        let cell = &cells[0];
        assert_eq!((cell.policy.as_str(), cell.seeds), ("learned, 2 seeds", 2));
        assert_eq!(cell.pick_rates.len(), 8);
        assert!((cell.picks - 0.6).abs() < 1e-6, "{}", cell.picks);
        let [low, high] = cell.iqm_ci;
        assert!(
            low > 0.2 && low <= cell.iqm && cell.iqm <= high && high < 1.0,
            "{cell:?}"
        );
    }

    #[test]
    fn a_checkpoint_s_run_gives_its_last_and_best_evaluation_and_its_curves_are_drawn() {
        use unload_report::training_log::{LogRow, TrainingLog};
        let dir = std::env::temp_dir().join(format!("unload-gen-curves-{}", std::process::id()));
        let run = dir.join("run");
        std::fs::create_dir_all(run.join("checkpoint")).unwrap();
        let mut log = TrainingLog::open(&run).unwrap();
        for (env_steps, eval_picks) in [(100, 0.3), (200, 0.9), (300, 0.7)] {
            log.push(LogRow {
                env_steps,
                eval_picks,
                ..LogRow::default()
            })
            .unwrap();
        }
        let evals = TrainingEvals::of_run(&run).unwrap();
        assert_eq!(evals.curve, vec![(100, 0.3), (200, 0.9), (300, 0.7)]);
        assert_eq!((evals.last, evals.best), (0.7, 0.9));
        assert!(TrainingEvals::of_run(&dir.join("elsewhere")).is_none());

        let mut learned = Cell::of("learned", SceneFamily::MESSY, &episodes(&[0.5]));
        learned.train_scene = Some(SceneFamily::MESSY);
        learned.checkpoint = Some(run.join("checkpoint"));
        let plain = Cell::of("heuristic", SceneFamily::MESSY, &episodes(&[0.5]));
        let out = dir.join("report");
        write_report(&out, std::slice::from_ref(&plain)).unwrap();
        assert!(
            !out.join("generalization-curves.png").exists(),
            "no run, no curves"
        );
        learned.training = Some(evals);
        write_report(&out, &[plain, learned]).unwrap();
        assert!(out.join("generalization-curves.png").exists());
        let csv = std::fs::read_to_string(out.join("generalization.csv")).unwrap();
        assert!(csv.contains(",0.7000,0.9000,"), "{csv}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
