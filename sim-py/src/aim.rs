//! Picks taken from Python with the episode's aim: the action's aim where the arm
//! reaches it, else the action itself (what the actors' reach check takes for one
//! candidate).

use unload_sim::env::ReachCheck;
use unload_sim::{Action, Observation, UnloadEnv};

/// The reach check of a simulator whose config has it on.
pub struct Reach(Option<ReachCheck>);

impl Reach {
    /// The reach check of `env`, where its config has it on.
    pub fn of(env: &UnloadEnv) -> Self {
        Self(env.config().episode.reach_check.then(|| env.reach_check()))
    }

    /// The pick taken for `action` in `observation`: its aim where the episode has one
    /// and the arm reaches it, else `action` (a pick without an aim plans nothing).
    pub fn taken(&mut self, observation: &Observation, action: Action) -> Action {
        let Some(reach) = &mut self.0 else {
            return action;
        };
        let aimed = reach.aim(observation, action);
        if aimed != action && reach.reachable(observation, aimed) {
            aimed
        } else {
            action
        }
    }

    /// Whether the arm reaches the pick path of `action` in `observation`; None without
    /// the reach check.
    pub fn reachable(&mut self, observation: &Observation, action: Action) -> Option<bool> {
        Some(self.0.as_mut()?.reachable(observation, action))
    }
}
