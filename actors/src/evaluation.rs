//! Evaluation episodes: the greedy masked policy (or a baseline) on fixed seeds.

use std::path::Path;

use crate::policy::ActorPolicy;
use unload_networks::{LearnerConfig, PolicyWeights, load_policy_weights, read_meta};
use unload_replay::WorkspaceMask;
use unload_sim::env::ReachCheck;
use unload_sim::policy::HeuristicPolicy;
use unload_sim::rollout::run_episode;
use unload_sim::{
    Action, EpisodeSummary, Observation, PickAim, Policy, SceneFamily, StepResult, UnloadEnv,
};

use crate::run_state::RunState;
use crate::settings::check_choice_settings;

/// Means over the evaluation episodes, in the paper's terms.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Evaluation {
    /// Mean successful picks / parcels in the initial scene.
    pub picks: f32,
    /// Mean attempted picks outside W_I / parcels in the initial scene.
    pub out_of_workspace: f32,
    /// Mean episode return.
    pub episode_return: f32,
}

/// The paper's evaluation policy: argmax Mask(min_k Qbar_k(s, .)); with the episode's
/// reach check on, the best of those the arm can reach.
pub struct GreedyPolicy<'a> {
    policy: &'a mut ActorPolicy,
    /// The episode's reach check and heuristic (for the heuristic prior), made on the
    /// first decision that has the reach check on.
    reach: Option<(ReachCheck, HeuristicPolicy)>,
}

impl<'a> GreedyPolicy<'a> {
    /// The greedy policy of `policy`'s network.
    pub fn new(policy: &'a mut ActorPolicy) -> Self {
        Self {
            policy,
            reach: None,
        }
    }
}

impl Policy for GreedyPolicy<'_> {
    fn act(&mut self, observation: &Observation) -> Action {
        let mask = WorkspaceMask::from_bools(&observation.workspace_mask);
        Action::from_flat(usize::from(self.policy.greedy_observed(observation, &mask)))
    }

    fn act_in(&mut self, env: &UnloadEnv, observation: &Observation) -> Action {
        let mask = WorkspaceMask::from_bools(&env.pick_mask(observation));
        if !env.config().episode.reach_check {
            return Action::from_flat(usize::from(self.policy.greedy_observed(observation, &mask)));
        }
        let (reach, heuristic) = self.reach.get_or_insert_with(|| {
            let approaches = &env.config().episode.approaches;
            (env.reach_check(), HeuristicPolicy::new(approaches))
        });
        Action::from_flat(usize::from(self.policy.greedy_reachable(
            observation,
            &mask,
            reach,
            heuristic,
        )))
    }
}

/// Decisions of two greedy policies over the same states.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Agreement {
    /// States seen.
    pub decisions: u64,
    /// States where both picked the same pixel.
    pub same: u64,
    /// Mean distance between the two picks where they differ, pixels.
    pub mean_distance_px: f64,
}

/// Acts greedily with `acting`, and asks `other` what it would have picked.
struct Compare<'a> {
    acting: &'a mut ActorPolicy,
    other: &'a mut ActorPolicy,
    agreement: Agreement,
}

impl Policy for Compare<'_> {
    fn act(&mut self, observation: &Observation) -> Action {
        let mask = WorkspaceMask::from_bools(&observation.workspace_mask);
        let picked = self.acting.greedy_observed(observation, &mask);
        let theirs = self.other.greedy_observed(observation, &mask);
        let a = &mut self.agreement;
        a.decisions += 1;
        if picked == theirs {
            a.same += 1;
        } else {
            let (p, q) = (
                Action::from_flat(usize::from(picked)),
                Action::from_flat(usize::from(theirs)),
            );
            let distance = f64::from(p.u.abs_diff(q.u)).hypot(f64::from(p.v.abs_diff(q.v)));
            let differing = (a.decisions - a.same) as f64;
            a.mean_distance_px += (distance - a.mean_distance_px) / differing;
        }
        Action::from_flat(usize::from(picked))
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

/// A checkpoint's greedy policy and an environment with the reward it was trained on
/// (`unload eval`, the ablation's fresh-seed evaluation).
pub struct CheckpointPlayer {
    policy: ActorPolicy,
    /// The learner config it plays with: its run's, with the overrides it was given.
    config: LearnerConfig,
    env: UnloadEnv,
    /// The run state stored with the checkpoint (env steps, reward, seed).
    pub state: RunState,
    /// Learner updates behind the checkpoint's weights.
    pub updates: u64,
}

impl CheckpointPlayer {
    /// Loads the checkpoint in `dir` (its target network, as the actors act), to play
    /// on `scene` (`None`: the family it was trained on).
    pub fn open(dir: &Path, scene: Option<SceneFamily>) -> anyhow::Result<Self> {
        let meta = read_meta(dir)?;
        let state = RunState::from_checkpoint(meta.extra.clone(), dir)?;
        let (weights, config) = load_policy_weights(dir)?;
        let env = state
            .env
            .env_config()
            .with_scene(scene.unwrap_or(state.env.scene));
        Ok(Self {
            policy: ActorPolicy::new(&config, &weights)?,
            config,
            env: UnloadEnv::new(env)?,
            state,
            updates: meta.updates,
        })
    }

    /// This player with the reach check on or off, whatever its run had
    /// ([`unload_sim::config::EpisodeConfig::reach_check`]).
    pub fn with_reach_check(mut self, on: bool) -> anyhow::Result<Self> {
        self.env = UnloadEnv::new(self.env.config().clone().with_reach_check(on))?;
        self.checked()
    }

    /// This player, or the error of a setting it would ignore
    /// ([`check_choice_settings`]).
    fn checked(self) -> anyhow::Result<Self> {
        check_choice_settings(&self.config, &self.env.config().episode)?;
        Ok(self)
    }

    /// This player with `aim`, whatever its run had
    /// ([`unload_sim::config::EpisodeConfig::aim`]; other than none needs the reach check).
    pub fn with_aim(mut self, aim: PickAim) -> anyhow::Result<Self> {
        self.env = UnloadEnv::new(self.env.config().clone().with_aim(aim))?;
        Ok(self)
    }

    /// This player with the failed faces masked or not, whatever its run had
    /// ([`unload_sim::config::EpisodeConfig::mask_failed`]).
    pub fn with_mask_failed(mut self, on: bool) -> anyhow::Result<Self> {
        self.env = UnloadEnv::new(self.env.config().clone().with_mask_failed(on))?;
        Ok(self)
    }

    /// This player with the approaches fitted to the surface or not, whatever its run had
    /// ([`unload_sim::config::EpisodeConfig::fit_approach`]; needs the reach check).
    pub fn with_fit_approach(mut self, on: bool) -> anyhow::Result<Self> {
        self.env = UnloadEnv::new(self.env.config().clone().with_fit_approach(on))?;
        Ok(self)
    }

    /// This player with the heuristic prior `prior`, whatever its run had
    /// ([`LearnerConfig::heuristic_prior`]; needs the reach check).
    pub fn with_heuristic_prior(mut self, prior: f32) -> anyhow::Result<Self> {
        self.config.heuristic_prior = prior;
        self.config.validate()?;
        self.policy.set_heuristic_prior(prior);
        self.checked()
    }

    /// This player picking among face centres or not, whatever its run had
    /// ([`unload_sim::config::EpisodeConfig::mask_centres`]).
    pub fn with_mask_centres(mut self, on: bool) -> anyhow::Result<Self> {
        self.env = UnloadEnv::new(self.env.config().clone().with_mask_centres(on))?;
        self.checked()
    }

    /// Plays one greedy episode from `reset(seed)`; `observe` sees the env as in
    /// [`run_episode`]. A failed forward pass is an error, not an argmax of zeros.
    pub fn play(
        &mut self,
        seed: u64,
        observe: impl FnMut(&UnloadEnv, Option<&StepResult>) -> anyhow::Result<()>,
    ) -> anyhow::Result<EpisodeSummary> {
        let summary = run_episode(
            &mut self.env,
            &mut GreedyPolicy::new(&mut self.policy),
            seed,
            observe,
        )?;
        match self.policy.take_error() {
            Some(error) => Err(error.context("the checkpoint's network failed while acting")),
            None => Ok(summary),
        }
    }

    /// Plays one greedy episode per seed and counts, over every decision, how often
    /// `other` (the same network with other weights, e.g. rounded to bf16) picks the
    /// same pixel.
    pub fn greedy_agreement(
        &mut self,
        other: &mut ActorPolicy,
        seeds: &[u64],
    ) -> anyhow::Result<Agreement> {
        let mut compare = Compare {
            acting: &mut self.policy,
            other,
            agreement: Agreement::default(),
        };
        for &seed in seeds {
            run_episode(&mut self.env, &mut compare, seed, |_, _| Ok(()))?;
            for policy in [&mut *compare.acting, &mut *compare.other] {
                if let Some(error) = policy.take_error() {
                    return Err(error.context("a network failed while acting"));
                }
            }
        }
        Ok(compare.agreement)
    }

    /// Acts with `weights` from now on (the same network).
    pub fn set_weights(&mut self, weights: &PolicyWeights) -> anyhow::Result<()> {
        self.policy.set_weights(weights)
    }

    /// The mean of one greedy episode per seed.
    pub fn evaluate(&mut self, seeds: &[u64]) -> anyhow::Result<Evaluation> {
        let summaries = seeds
            .iter()
            .map(|&seed| self.play(seed, |_, _| Ok(())))
            .collect::<anyhow::Result<Vec<_>>>()?;
        Ok(Evaluation::mean(&summaries))
    }
}
