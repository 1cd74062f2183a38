//! Uniformly random actions: over every channel's whole image, or over the pixels inside
//! W_I (on every channel).

use super::Policy;
use crate::env::{Action, NUM_ACTIONS, Observation, UnloadEnv};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A uniformly random pixel of the whole image, on a uniformly random channel.
#[derive(Debug, Clone)]
pub struct RandomPolicy {
    rng: ChaCha8Rng,
    channels: usize,
}

impl RandomPolicy {
    /// Draws from a generator seeded with `seed`, on one channel.
    pub fn new(seed: u64) -> Self {
        Self::over(seed, 1)
    }

    /// Draws from a generator seeded with `seed` over `channels` approaches.
    pub fn over(seed: u64, channels: usize) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            channels: channels.max(1),
        }
    }
}

impl Policy for RandomPolicy {
    fn act(&mut self, _observation: &Observation) -> Action {
        Action::from_flat(self.rng.random_range(0..self.channels * NUM_ACTIONS))
    }
}

/// A uniformly random action among those whose pixel's point lies in W_I (in the
/// episode's pick mask where it acts through `act_in`), over every channel (any action
/// if none does).
#[derive(Debug, Clone)]
pub struct SafeRandomPolicy {
    rng: ChaCha8Rng,
    channels: usize,
}

impl SafeRandomPolicy {
    /// Draws from a generator seeded with `seed`, on one channel.
    pub fn new(seed: u64) -> Self {
        Self::over(seed, 1)
    }

    /// Draws from a generator seeded with `seed` over `channels` approaches.
    pub fn over(seed: u64, channels: usize) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            channels: channels.max(1),
        }
    }
}

impl SafeRandomPolicy {
    /// A uniform action among those whose pixel is in `mask` (any action if none is).
    fn draw(&mut self, mask: &[bool]) -> Action {
        let all = self.channels * NUM_ACTIONS;
        let safe: Vec<usize> = (0..all).filter(|&i| mask[i % NUM_ACTIONS]).collect();
        if safe.is_empty() {
            return Action::from_flat(self.rng.random_range(0..all));
        }
        Action::from_flat(safe[self.rng.random_range(0..safe.len())])
    }
}

impl Policy for SafeRandomPolicy {
    fn act(&mut self, observation: &Observation) -> Action {
        self.draw(&observation.workspace_mask)
    }

    /// Draws in the episode's pick mask ([`UnloadEnv::pick_mask`]).
    fn act_in(&mut self, env: &UnloadEnv, observation: &Observation) -> Action {
        self.draw(&env.pick_mask(observation))
    }
}
