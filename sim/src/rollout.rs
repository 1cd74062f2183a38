//! Running whole episodes with a policy.

use crate::env::{EpisodeSummary, StepResult, UnloadEnv};
use crate::policy::Policy;
use anyhow::Result;

/// Plays one episode from `reset(seed)` to the end, calling `on_step` after every step.
pub fn run_episode(
    env: &mut UnloadEnv,
    policy: &mut dyn Policy,
    seed: u64,
    mut on_step: impl FnMut(&StepResult) -> Result<()>,
) -> Result<EpisodeSummary> {
    let mut observation = env.reset(seed);
    loop {
        let result = env.step(policy.act(&observation))?;
        on_step(&result)?;
        if result.done {
            return Ok(env.summary().clone());
        }
        observation = result.observation;
    }
}
