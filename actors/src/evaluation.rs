//! Evaluation episodes: the greedy masked policy (or a baseline) on fixed seeds.

use unload_learner::ActorPolicy;
use unload_replay::WorkspaceMask;
use unload_sim::rollout::run_episode;
use unload_sim::{Action, EpisodeSummary, Observation, Policy, UnloadEnv};

/// Means over the evaluation episodes, in the paper's terms.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Evaluation {
    /// Mean successful picks / 42.
    pub picks: f32,
    /// Mean attempted picks outside W_I / 42.
    pub out_of_workspace: f32,
    /// Mean episode return.
    pub episode_return: f32,
}

/// The paper's evaluation policy: argmax Mask(min_k Qbar_k(s, .)).
pub struct GreedyPolicy<'a>(pub &'a mut ActorPolicy);

impl Policy for GreedyPolicy<'_> {
    fn act(&mut self, observation: &Observation) -> Action {
        let mask = WorkspaceMask::from_bools(&observation.workspace_mask);
        Action::from_index(usize::from(self.0.greedy(&observation.rgb, &mask)))
    }
}

impl Evaluation {
    /// The means over `summaries` (zeros when empty).
    pub fn mean(summaries: &[EpisodeSummary]) -> Self {
        let n = summaries.len().max(1) as f32;
        let sum = |f: fn(&EpisodeSummary) -> f32| summaries.iter().map(f).sum::<f32>() / n;
        Self {
            picks: sum(|s| s.pick_rate),
            out_of_workspace: sum(|s| s.out_of_workspace_rate),
            episode_return: sum(|s| s.episode_return),
        }
    }
}

/// Plays one episode per seed with `policy` and averages.
pub fn evaluate(
    env: &mut UnloadEnv,
    seeds: &[u64],
    policy: &mut dyn Policy,
) -> anyhow::Result<Evaluation> {
    let summaries = seeds
        .iter()
        .map(|&seed| run_episode(env, policy, seed, |_, _| Ok(())))
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(Evaluation::mean(&summaries))
}
