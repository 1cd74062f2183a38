//! What the actors, the evaluator and the learner loop read of a run's config: the
//! agent's settings ([`LearnerConfig`]), the task ([`EnvSettings`]) and the schedule
//! ([`Schedule`]), seen together as an [`AgentConfig`].

use serde::{Deserialize, Serialize};
use unload_networks::LearnerConfig;
use unload_sim::config::EpisodeConfig;
use unload_sim::{Approach, EnvConfig, PickAim, RewardKind, SceneFamily};

/// The parts of a run's config that acting, evaluating and learning depend on.
#[derive(Clone, Copy, Debug)]
pub struct AgentConfig<'a> {
    /// Network, loss, optimiser and exploration.
    pub learner: &'a LearnerConfig,
    /// The task.
    pub env: &'a EnvSettings,
    /// How long to train and when to evaluate.
    pub schedule: &'a Schedule,
}

/// Task settings chosen per run.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvSettings {
    /// R_b (binary) or R_v (vertical, lambda * z bonus).
    pub reward: RewardKind,
    /// The scene family the actors train on and the evaluator evaluates on.
    #[serde(default)]
    pub scene: SceneFamily,
    /// The approaches an action chooses from, one Q map each (`learner.network.q_maps`
    /// must match), in channel order.
    #[serde(default = "front_only")]
    pub approaches: Vec<Approach>,
    /// Whether the actors and the evaluator pass over actions the arm cannot reach
    /// ([`unload_sim::config::EpisodeConfig::reach_check`]).
    #[serde(default)]
    pub reach_check: bool,
    /// Where on its face they aim each action
    /// ([`unload_sim::config::EpisodeConfig::aim`]; other than none needs `reach_check`).
    #[serde(default, alias = "seal_aim")]
    pub aim: PickAim,
    /// Whether the mask leaves out the faces of failed picks until one succeeds
    /// ([`unload_sim::config::EpisodeConfig::mask_failed`]).
    #[serde(default)]
    pub mask_failed: bool,
    /// Whether the reach check also refuses approaches that do not fit the surface
    /// ([`unload_sim::config::EpisodeConfig::fit_approach`]; needs `reach_check`).
    #[serde(default)]
    pub fit_approach: bool,
    /// Whether the actors and the evaluator pick among face centres only
    /// ([`unload_sim::config::EpisodeConfig::mask_centres`]).
    #[serde(default)]
    pub mask_centres: bool,
}

/// The rules between the learner's settings and the episode's that a policy's choices
/// rest on; the error names the keys and the fix.
pub fn check_choice_settings(
    learner: &LearnerConfig,
    episode: &EpisodeConfig,
) -> anyhow::Result<()> {
    anyhow::ensure!(
        learner.heuristic_prior == 0.0 || episode.reach_check,
        "learner.heuristic_prior = {} needs env.reach_check = true (the prior is added where \
         the policy chooses with the reach check): set both, or heuristic_prior = 0",
        learner.heuristic_prior
    );
    anyhow::ensure!(
        !episode.mask_centres || learner.mask,
        "env.mask_centres = true needs learner.mask = true (the face centres are the mask the \
         policy picks in): set both, or mask_centres = false"
    );
    Ok(())
}

/// The paper's one approach.
fn front_only() -> Vec<Approach> {
    vec![Approach::Front]
}

impl EnvSettings {
    /// The simulator config of these settings (the embedded assets otherwise).
    pub fn env_config(&self) -> EnvConfig {
        EnvConfig::default()
            .with_reward(self.reward)
            .with_scene(self.scene)
            .with_approaches(self.approaches.clone())
            .with_reach_check(self.reach_check)
            .with_aim(self.aim)
            .with_mask_failed(self.mask_failed)
            .with_fit_approach(self.fit_approach)
            .with_mask_centres(self.mask_centres)
    }
}

/// The training schedule, in environment steps (decisions) and updates.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    /// Environment steps to train for (the paper: 1e5).
    pub env_steps: u64,
    /// Random actions for the first this many steps (the paper: 500): uniform, or the
    /// heuristic's where `heuristic_warmup` draws it.
    pub random_steps: u64,
    /// Evaluate after every this many actor episodes (the paper: 10).
    pub eval_every_episodes: u64,
    /// Greedy episodes per evaluation (the paper: 3).
    pub eval_episodes: usize,
    /// Actors: threads in single-process mode, processes in multi-process mode
    /// (`--actors` overrides). The random phase is split between them.
    pub actors: u32,
    /// Publish the target weights to the actors after every this many updates.
    pub publish_every_updates: u64,
    /// Transitions per message from an actor to the replay.
    pub send_batch: usize,
    /// The learner writes its checkpoint every this many updates (and after every
    /// evaluation): the most updates a learner crash can lose.
    #[serde(default = "default_checkpoint_every")]
    pub checkpoint_every_updates: u64,
    /// Learner updates per environment step (the replay ratio in batches): the replay's
    /// `rate_limiter.samples_per_insert` must equal this times `learner.batch_size`, so
    /// a changed batch cannot silently change how often each transition is replayed.
    #[serde(default = "default_updates_per_env_step")]
    pub updates_per_env_step: f64,
    /// Exploration of each actor: `fixed` = every actor uses `learner.epsilon` (the
    /// paper); `apex` = actor i of N uses 0.4^(1 + 7 i / (N - 1)) (Ape-X: from 0.4 down
    /// to 0.4^8), a single actor `learner.epsilon`.
    #[serde(default)]
    pub exploration: Exploration,
    /// Probability that a step of the random phase takes the observation-only
    /// heuristic's pick instead of a uniform one (0 = the paper's uniform phase; in [0,
    /// 1]): its picks seed the replay with what a short rule already gets right.
    #[serde(default)]
    pub heuristic_warmup: f64,
}

/// How the actors' exploration rates are set.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Exploration {
    /// `learner.epsilon` for every actor.
    #[default]
    Fixed,
    /// Ape-X's per-actor epsilons.
    Apex,
}

fn default_checkpoint_every() -> u64 {
    500
}

fn default_updates_per_env_step() -> f64 {
    1.0
}

impl Schedule {
    /// The random-phase steps actor `id` of `actors` takes: `random_steps` split
    /// as evenly as possible, so the whole system takes `random_steps`.
    pub fn random_steps_of(&self, id: u32) -> u64 {
        let n = u64::from(self.actors.max(1));
        self.random_steps / n + u64::from(u64::from(id) % n < self.random_steps % n)
    }
}
