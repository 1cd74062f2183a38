//! Running whole episodes with a policy.

use crate::env::{EpisodeSummary, StepResult, UnloadEnv};
use crate::policy::Policy;
use anyhow::Result;

/// Plays one episode from `reset(seed)` to the end. `observe` sees the env after the
/// reset (with `None`) and after every step (with its result), e.g. to record frames.
pub fn run_episode(
    env: &mut UnloadEnv,
    policy: &mut dyn Policy,
    seed: u64,
    mut observe: impl FnMut(&UnloadEnv, Option<&StepResult>) -> Result<()>,
) -> Result<EpisodeSummary> {
    let mut observation = env.reset(seed);
    observe(env, None)?;
    // A scene can come to rest with no parcel left in W_I: an episode of no decisions.
    if env.is_done() {
        return Ok(env.summary().clone());
    }
    loop {
        let action = policy.act_in(env, &observation);
        let result = env.step(action)?;
        observe(env, Some(&result))?;
        if result.done {
            return Ok(env.summary().clone());
        }
        observation = result.observation;
    }
}
