//! Real transitions for benchmarks and fuzz seeds: random picks in W_I on the paper wall.

use anyhow::Context;
use unload_replay::{OBS_BYTES, Transition, WorkspaceMask};
use unload_sim::{EnvConfig, Observation, PolicyKind, UnloadEnv};

/// The transitions of `episodes` random-in-W_I episodes (seeds 0, 1, ...), as actor 0 of
/// weights version 0 with priority 1 would send them.
pub fn random_safe(episodes: u64) -> anyhow::Result<Vec<Transition>> {
    let config = EnvConfig::default();
    let mut env = UnloadEnv::new(config.clone())?;
    let mut policy = PolicyKind::RandomSafe.build(0, &config.episode.scripted);
    let frame = |o: &Observation| -> anyhow::Result<[u8; OBS_BYTES]> {
        o.rgb.as_slice().try_into().context("observation size")
    };
    let mut out = Vec::new();
    for episode in 0..episodes {
        let mut obs = env.reset(episode);
        for step in 0u16.. {
            let action = policy.act(&obs);
            let result = env.step(action)?;
            out.push(Transition {
                obs: frame(&obs)?,
                next_obs: frame(&result.observation)?,
                next_mask: WorkspaceMask::from_bools(&result.observation.workspace_mask),
                reward: result.reward,
                discount: if result.done { 0.0 } else { 1.0 },
                priority: 1.0,
                action: action.index() as u16,
                step,
                actor_id: 0,
                episode_id: episode,
                weight_version: 0,
            });
            if result.done {
                break;
            }
            obs = result.observation;
        }
    }
    Ok(out)
}
