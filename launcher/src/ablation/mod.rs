//! The paper's ablation: {mask off, mask on} x {R_b, R_v}, each trained for K seeds in
//! single-process mode (one run after another, so runs do not share the CPU), then
//! evaluated greedily on fresh seeds. Every finished run leaves `result.json` in its
//! directory and is skipped when the ablation is run again; an interrupted one resumes
//! from its checkpoint. The CSV and pictures are redrawn after every run.

mod report;

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};
use unload_networks::checkpoint_exists;
use unload_replay::Shutdown;
use unload_sim::RewardKind;

use crate::builder::{RunOptions, train_single_process};
use crate::run_lock::RunLock;
use crate::training_config::TrainConfig;
use unload_actors::evaluation::CheckpointPlayer;

pub use report::write_report;

/// One of the four variants.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Variant {
    /// The workspace mask: in the Q map of the policy and (when the config says so) in
    /// the target. Off: plain DQN over all 4096 pixels.
    pub mask: bool,
    /// R_b (binary) or R_v (vertical bonus).
    pub reward: RewardKind,
}

/// The paper's four variants, its best (mask + R_v) last.
pub const VARIANTS: [Variant; 4] = [
    Variant {
        mask: false,
        reward: RewardKind::Binary,
    },
    Variant {
        mask: false,
        reward: RewardKind::Vertical,
    },
    Variant {
        mask: true,
        reward: RewardKind::Binary,
    },
    Variant {
        mask: true,
        reward: RewardKind::Vertical,
    },
];

impl Variant {
    /// Directory-safe name, e.g. `mask-on-rv`.
    pub fn name(self) -> String {
        format!("mask-{}-{}", on_off(self.mask), reward_name(self.reward))
    }

    /// Legend text, e.g. `mask + R_v`.
    pub fn label(self) -> String {
        let reward = self.reward.symbol();
        format!("{} {reward}", if self.mask { "mask +" } else { "no mask," })
    }

    /// This variant's settings on top of `base`.
    pub fn apply(self, base: &TrainConfig) -> TrainConfig {
        let mut config = base.clone();
        config.learner.mask = self.mask;
        config.env.reward = self.reward;
        config
    }
}

fn on_off(flag: bool) -> &'static str {
    if flag { "on" } else { "off" }
}

/// `rb`, `rv`, `rc`.
fn reward_name(reward: RewardKind) -> String {
    reward.symbol().replace('_', "").to_lowercase()
}

/// What one (variant, seed) run gave: a row of `ablation.csv`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// The mask was on.
    pub mask: bool,
    /// `binary` (R_b) or `vertical` (R_v).
    pub reward: RewardKind,
    /// The run's seed.
    pub seed: u64,
    /// Environment steps trained.
    pub env_steps: u64,
    /// Mean successful picks / parcels on the held-out evaluation seeds.
    pub picks: f32,
    /// Mean picks attempted outside W_I / parcels on the held-out evaluation seeds.
    pub outside_wi: f32,
    /// Wall seconds of the training run, over all its invocations (without the
    /// fresh-seed evaluation).
    pub wall_s: f64,
}

impl RunResult {
    /// The variant this run belongs to.
    pub fn variant(&self) -> Variant {
        Variant {
            mask: self.mask,
            reward: self.reward,
        }
    }
}

/// What to run.
pub struct AblationPlan {
    /// Output directory: `runs/<variant>-seed<k>/`, `ablation.csv`, the pictures.
    pub out: PathBuf,
    /// The config every variant starts from (a preset with its steps).
    pub base: TrainConfig,
    /// Seeds 0..seeds per variant.
    pub seeds: u64,
    /// Fresh evaluation seeds (never played in training).
    pub eval_seeds: Vec<u64>,
    /// Stops after the current run's checkpoint (SIGINT/SIGTERM).
    pub shutdown: Shutdown,
}

/// Trains and evaluates every (variant, seed) not already done, writing the report
/// after each; returns every run's result.
pub fn run_ablation(plan: &AblationPlan) -> anyhow::Result<Vec<RunResult>> {
    std::fs::create_dir_all(&plan.out)
        .with_context(|| format!("cannot create {}", plan.out.display()))?;
    let _lock = RunLock::acquire(&plan.out)?;
    check_same_plan(plan)?;
    // Seed by seed, so that a cut-short ablation still has every variant.
    let runs: Vec<(Variant, u64)> = (0..plan.seeds)
        .flat_map(|seed| VARIANTS.map(|v| (v, seed)))
        .collect();
    let mut results = Vec::new();
    for (i, &(variant, seed)) in runs.iter().enumerate() {
        let dir = plan
            .out
            .join("runs")
            .join(format!("{}-seed{seed}", variant.name()));
        let progress = format!("[{}/{}] {} seed {seed}", i + 1, runs.len(), variant.label());
        let result = match read_result(&dir)? {
            Some(done) => {
                eprintln!("ablation {progress}: done earlier, picks {:.3}", done.picks);
                done
            }
            None => {
                eprintln!("ablation {progress}: training");
                let result = train_and_evaluate(plan, variant, seed, &dir)?;
                eprintln!(
                    "ablation {progress}: picks {:.3}, outside W_I {:.3} on fresh seeds ({:.0} s)",
                    result.picks, result.outside_wi, result.wall_s
                );
                result
            }
        };
        results.push(result);
        write_report(&plan.out, &results)?;
    }
    Ok(results)
}

fn train_and_evaluate(
    plan: &AblationPlan,
    variant: Variant,
    seed: u64,
    dir: &Path,
) -> anyhow::Result<RunResult> {
    let checkpoint = dir.join("checkpoint");
    // A run stopped before its first checkpoint holds nothing worth keeping.
    if dir.exists() && !checkpoint_exists(&checkpoint) {
        std::fs::remove_dir_all(dir)
            .with_context(|| format!("cannot clear the unfinished run {}", dir.display()))?;
    }
    let summary = train_single_process(
        variant.apply(&plan.base),
        RunOptions {
            out: dir.to_path_buf(),
            resume: checkpoint_exists(&checkpoint).then(|| checkpoint.clone()),
            seed,
            shutdown: plan.shutdown.child(),
        },
    )
    .with_context(|| format!("training {}", dir.display()))?;
    if !summary.complete {
        bail!(
            "stopped during {} at {} env steps; run the same command again to continue",
            dir.display(),
            summary.env_steps
        );
    }
    let mut player = CheckpointPlayer::open(&checkpoint, None)?;
    let eval = player.evaluate(&plan.eval_seeds)?;
    let result = RunResult {
        mask: variant.mask,
        reward: variant.reward,
        seed,
        env_steps: summary.env_steps,
        picks: eval.picks,
        outside_wi: eval.out_of_workspace,
        // All invocations of a resumed run, as its last checkpoint counts them.
        wall_s: player.state.wall_s,
    };
    let path = dir.join("result.json");
    std::fs::write(&path, serde_json::to_string_pretty(&result)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    // The finished run's replay is not needed again (and can be gigabytes).
    let _ = std::fs::remove_file(dir.join("replay.snapshot"));
    Ok(result)
}

/// Records the base config and the evaluation seeds in `OUT/ablation.toml` on the first
/// run, and refuses to go on with different ones: finished runs are reused, so mixing
/// configs would mix results.
fn check_same_plan(plan: &AblationPlan) -> anyhow::Result<()> {
    let path = plan.out.join("ablation.toml");
    let text = format!(
        "# The ablation's plan: every run trains this config; fresh evaluation seeds {:?}.\n{}",
        plan.eval_seeds,
        plan.base.to_toml()?
    );
    match std::fs::read_to_string(&path) {
        Ok(recorded) if recorded == text => Ok(()),
        Ok(_) => bail!(
            "{} was started with another config or other evaluation seeds (see {}): use the \
             same options, or another --out",
            plan.out.display(),
            path.display()
        ),
        Err(_) => {
            std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))
        }
    }
}

fn read_result(dir: &Path) -> anyhow::Result<Option<RunResult>> {
    let path = dir.join("result.json");
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).map(Some).with_context(|| {
        format!(
            "{} is not an ablation result: delete it to rerun that run",
            path.display()
        )
    })
}
