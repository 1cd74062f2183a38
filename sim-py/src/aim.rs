//! Picks taken from Python with the episode's reach check and aim, by the actors' rule
//! for one candidate ([`ReachCheck::first_reached`]): the action's aim where the arm
//! reaches it, else the action itself.

use unload_sim::env::ReachCheck;
use unload_sim::{Action, Observation, UnloadEnv};

/// The reach check of a simulator whose config has it on.
pub struct Reach(Option<ReachCheck>);

impl Reach {
    /// The reach check of `env`, where its config has it on.
    pub fn of(env: &UnloadEnv) -> Self {
        Self(env.config().episode.reach_check.then(|| env.reach_check()))
    }

    /// Whether the reach check is on (the aim needs the observation then).
    pub fn is_on(&self) -> bool {
        self.0.is_some()
    }

    /// The pick taken for `action` in `observation` (an action its aim leaves in place
    /// plans nothing).
    pub fn taken(&mut self, observation: &Observation, action: Action) -> Action {
        match &mut self.0 {
            Some(reach) if reach.aim(observation, action) != action => reach
                .first_reached(observation, [action])
                .map_or(action, |reached| reached.taken),
            _ => action,
        }
    }

    /// Whether the arm reaches the pick taken for `action` in `observation` (its aim or
    /// itself, as the actors accept a candidate); None without the reach check.
    pub fn reachable(&mut self, observation: &Observation, action: Action) -> Option<bool> {
        let reach = self.0.as_mut()?;
        Some(reach.first_reached(observation, [action]).is_some())
    }
}
