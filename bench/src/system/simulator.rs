//! The simulator phase: decisions/s with no other process running.

use super::*;

/// Scripted decisions/s (`unload bench sim`) and those of uniform random in W_I,
/// whose picks make columns collapse (more physics per decision).
pub(super) fn simulator() -> anyhow::Result<Value> {
    let config = EnvConfig::default();
    let scripted = bench_scripted(config.clone(), SIM_EPISODES, 0)?;
    let (mut rates, mut picks, mut fallen) = (Vec::new(), 0, 0);
    for seed in 0..SIM_EPISODES as u64 {
        let mut env = UnloadEnv::new(config.clone())?;
        let mut policy = PolicyKind::RANDOM_SAFE.build(seed, &config.episode);
        let start = Instant::now();
        let summary = run_episode(&mut env, policy.as_mut(), seed, |_, _| Ok(()))?;
        rates.push(summary.steps as f64 / start.elapsed().as_secs_f64());
        picks += summary.picks;
        fallen += summary.fallen;
    }
    let episodes = SIM_EPISODES as f64;
    Ok(json!({
        "scripted_decisions_per_s": scripted.decisions_per_s,
        "random_safe_decisions_per_s": median(&mut rates),
        "random_safe_picks_per_episode": picks as f64 / episodes,
        "random_safe_fallen_per_episode": fallen as f64 / episodes,
        "episodes": SIM_EPISODES,
        "scripted": scripted,
    }))
}
