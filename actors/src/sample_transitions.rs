//! Transitions for benchmarks, tests and fuzz seeds: real ones (random picks in W_I on
//! the paper wall) and synthetic ones whose bytes say where they came from.

use unload_replay::{OBS_BYTES, Transition, WorkspaceMask};
use unload_sim::{EnvConfig, PolicyKind, UnloadEnv};

/// The transitions of `episodes` random-in-W_I episodes (seeds 0, 1, ...), as actor 0 of
/// weights version 0 with priority 1 would send them.
pub fn random_safe(episodes: u64) -> anyhow::Result<Vec<Transition>> {
    let config = EnvConfig::default();
    let mut env = UnloadEnv::new(config.clone())?;
    let mut policy = PolicyKind::RANDOM_SAFE.build(0, &config.episode);
    let mut out = Vec::new();
    for episode in 0..episodes {
        let mut obs = env.reset(episode);
        for step in 0u16.. {
            let action = policy.act(&obs);
            let result = env.step(action)?;
            out.push(Transition {
                obs: obs.frame()?,
                next_obs: result.observation.frame()?,
                next_mask: WorkspaceMask::from_bools(&result.observation.workspace_mask),
                reward: result.reward,
                discount: if result.done { 0.0 } else { 1.0 },
                priority: 1.0,
                action: action.flat() as u16,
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

/// The synthetic transition `step` of `episode`: its obs encodes (actor, episode,
/// step), its s' is the next step's obs, and its reward is a checkable function of them.
pub fn synthetic_transition(actor: u32, episode: u64, step: u16, steps: u16) -> Transition {
    let frame = |s: u16| {
        let mut f = [0u8; OBS_BYTES];
        f[..4].copy_from_slice(&actor.to_le_bytes());
        f[4..12].copy_from_slice(&episode.to_le_bytes());
        f[12..14].copy_from_slice(&s.to_le_bytes());
        f[100..]
            .iter_mut()
            .enumerate()
            .for_each(|(i, b)| *b = (i as u64 ^ episode ^ u64::from(s)) as u8);
        f
    };
    let last = step + 1 == steps;
    Transition {
        obs: frame(step),
        next_obs: frame(step + 1),
        next_mask: WorkspaceMask([episode ^ u64::from(step); 64]),
        reward: synthetic_reward(actor, episode, step),
        discount: if last { 0.0 } else { 1.0 },
        priority: 1.0 + f32::from(step % 7),
        action: step,
        step,
        actor_id: actor,
        episode_id: episode,
        weight_version: episode,
    }
}

/// The reward [`synthetic_transition`] gives.
pub fn synthetic_reward(actor: u32, episode: u64, step: u16) -> f32 {
    ((u64::from(actor) * 7 + episode * 3 + u64::from(step)) % 1000) as f32
}

/// Decodes (actor, episode, step) from a synthetic obs.
pub fn synthetic_identity(obs: &[u8]) -> (u32, u64, u16) {
    let actor = u32::from_le_bytes(obs[..4].try_into().expect("4 bytes"));
    let episode = u64::from_le_bytes(obs[4..12].try_into().expect("8 bytes"));
    let step = u16::from_le_bytes(obs[12..14].try_into().expect("2 bytes"));
    (actor, episode, step)
}
