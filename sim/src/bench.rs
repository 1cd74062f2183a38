//! `unload bench sim`: decisions per second of the scripted policy and of random picks in
//! W_I over whole episodes.

use crate::config::EnvConfig;
use crate::env::UnloadEnv;
use crate::policy::{SafeRandomPolicy, ScriptedPolicy};
use crate::rollout::run_episode;
use anyhow::Result;
use serde::Serialize;
use std::time::Instant;

/// Median seconds per decision of the reference Python/PyBullet implementation.
pub const REFERENCE_S_PER_DECISION: f64 = 6.0;

/// The benchmark's result (medians over episodes; times per decision).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimBench {
    /// Episodes run.
    pub episodes: usize,
    /// Median decisions per second of wall-clock time (one thread).
    pub decisions_per_s: f64,
    /// Median successful picks per episode.
    pub picks_per_episode: f64,
    /// Fewest successful picks in an episode.
    pub min_picks: usize,
    /// Median milliseconds per decision in arm motion and physics.
    pub physics_ms: f64,
    /// Median physics steps per decision (deterministic: the same on every machine).
    pub physics_steps: f64,
    /// Median milliseconds per decision rendering the observation.
    pub render_ms: f64,
    /// Median milliseconds per decision in inverse kinematics.
    pub ik_ms: f64,
    /// The reference implementation's seconds per decision.
    pub reference_s_per_decision: f64,
    /// decisions_per_s * reference_s_per_decision.
    pub speedup: f64,
    /// Simulated seconds (arm motion and settling) per successful pick, over all episodes.
    pub sim_s_per_pick: f64,
    /// 3600 / sim_s_per_pick: cases an hour at the simulated arm's pace.
    pub cases_per_hour: f64,
}

/// Runs `episodes` scripted episodes with seeds `seed`, `seed + 1`, ...
pub fn bench_scripted(config: EnvConfig, episodes: usize, seed: u64) -> Result<SimBench> {
    anyhow::ensure!(episodes >= 1, "the benchmark needs at least one episode");
    let scripted = config.episode.scripted.clone();
    let mut rates = Vec::new();
    let mut picks = Vec::new();
    let (mut physics, mut render, mut ik) = (Vec::new(), Vec::new(), Vec::new());
    let mut steps = Vec::new();
    let (mut sim_seconds, mut picked) = (0.0, 0);
    for e in 0..episodes {
        // A fresh environment per episode keeps each timing on its own.
        let mut env = UnloadEnv::new(config.clone())?;
        let mut policy = ScriptedPolicy::new(scripted.clone());
        let start = Instant::now();
        let summary = run_episode(&mut env, &mut policy, seed + e as u64, |_, _| Ok(()))?;
        let wall = start.elapsed().as_secs_f64();
        let timings = env.timings();
        let per = |d: std::time::Duration| d.as_secs_f64() * 1e3 / summary.steps as f64;
        rates.push(summary.steps as f64 / wall);
        picks.push(summary.picks as f64);
        sim_seconds += f64::from(summary.sim_seconds);
        picked += summary.picks;
        steps.push(physics_steps_per_decision(&env, summary.steps));
        physics.push(per(timings.physics));
        render.push(per(timings.render));
        ik.push(per(timings.ik));
    }
    let decisions_per_s = median(&mut rates);
    // Over all episodes: an episode without a pick adds its time and no pick.
    let sim_s_per_pick = sim_seconds / picked.max(1) as f64;
    Ok(SimBench {
        sim_s_per_pick,
        cases_per_hour: 3600.0 / sim_s_per_pick,
        episodes,
        decisions_per_s,
        min_picks: picks.iter().copied().fold(f64::INFINITY, f64::min) as usize,
        picks_per_episode: median(&mut picks),
        physics_ms: median(&mut physics),
        physics_steps: median(&mut steps),
        render_ms: median(&mut render),
        ik_ms: median(&mut ik),
        reference_s_per_decision: REFERENCE_S_PER_DECISION,
        speedup: decisions_per_s * REFERENCE_S_PER_DECISION,
    })
}

/// Decisions per second of uniform random picks inside W_I, whose picks make columns
/// collapse (more physics per decision than the scripted policy).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RandomBench {
    /// Median decisions per second of wall-clock time (one thread).
    pub decisions_per_s: f64,
    /// Median successful picks per episode.
    pub picks_per_episode: f64,
    /// Median physics steps per decision.
    pub physics_steps: f64,
}

/// Runs `episodes` random-in-W_I episodes with seeds `seed`, `seed + 1`, ... (the policy
/// draws from the episode's seed).
pub fn bench_random_safe(config: EnvConfig, episodes: usize, seed: u64) -> Result<RandomBench> {
    anyhow::ensure!(episodes >= 1, "the benchmark needs at least one episode");
    let (mut rates, mut picks, mut steps) = (Vec::new(), Vec::new(), Vec::new());
    for e in 0..episodes as u64 {
        let mut env = UnloadEnv::new(config.clone())?;
        let mut policy = SafeRandomPolicy::new(seed + e);
        let start = Instant::now();
        let summary = run_episode(&mut env, &mut policy, seed + e, |_, _| Ok(()))?;
        rates.push(summary.steps as f64 / start.elapsed().as_secs_f64());
        picks.push(summary.picks as f64);
        steps.push(physics_steps_per_decision(&env, summary.steps));
    }
    Ok(RandomBench {
        decisions_per_s: median(&mut rates),
        picks_per_episode: median(&mut picks),
        physics_steps: median(&mut steps),
    })
}

/// Physics steps of the episode `env` just ran (its reset's settling included), per decision.
fn physics_steps_per_decision(env: &UnloadEnv, decisions: usize) -> f64 {
    let steps = env.scene().map_or(0, |scene| scene.steps());
    steps as f64 / decisions.max(1) as f64
}

/// Median of `values` (the mean of the middle two for an even count; NaN for none).
pub fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        values[n / 2]
    } else {
        (values[n / 2 - 1] + values[n / 2]) / 2.0
    }
}
