//! Evaluation episodes: the greedy masked policy (or any baseline) on fixed seeds.

use unload_learner::ActorPolicy;
use unload_replay::WorkspaceMask;
use unload_sim::{Action, Observation, UnloadEnv};

use crate::episode_stats::EpisodeStats;

/// Means over the evaluation episodes.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Evaluation {
    /// Mean successful picks / 42.
    pub picks: f32,
    /// Mean attempted picks outside W_I / 42.
    pub out_of_workspace: f32,
    /// Mean episode return.
    pub episode_return: f32,
}

/// Plays one episode per seed with `choose` picking each action.
pub fn evaluate(
    env: &mut UnloadEnv,
    seeds: &[u64],
    mut choose: impl FnMut(&Observation) -> Action,
) -> anyhow::Result<Evaluation> {
    let mut total = Evaluation::default();
    for &seed in seeds {
        let stats = play_episode(env, seed, &mut choose)?;
        total.picks += stats.normalized_picks();
        total.out_of_workspace += stats.normalized_out_of_workspace();
        total.episode_return += stats.episode_return;
    }
    let n = seeds.len().max(1) as f32;
    Ok(Evaluation { picks: total.picks / n, out_of_workspace: total.out_of_workspace / n, episode_return: total.episode_return / n })
}

/// The greedy masked policy of the paper: argmax Mask(min_k Qbar_k(s, .)).
pub fn evaluate_greedy(env: &mut UnloadEnv, seeds: &[u64], policy: &mut ActorPolicy) -> anyhow::Result<Evaluation> {
    evaluate(env, seeds, |obs| {
        let mask = WorkspaceMask::from_bools(&obs.workspace_mask);
        Action::from_index(usize::from(policy.greedy(&obs.rgb, &mask)))
    })
}

/// One episode from `seed` to its end.
pub fn play_episode(
    env: &mut UnloadEnv,
    seed: u64,
    choose: &mut impl FnMut(&Observation) -> Action,
) -> anyhow::Result<EpisodeStats> {
    let mut obs = env.reset(seed);
    let mut stats = EpisodeStats::default();
    loop {
        let result = env.step(choose(&obs))?;
        stats.record(&result.info, result.reward);
        if result.done {
            return Ok(stats);
        }
        obs = result.observation;
    }
}
