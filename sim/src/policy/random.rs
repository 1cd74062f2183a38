//! Uniformly random pixels: over the whole image, or over the pixels inside W_I.

use super::Policy;
use crate::env::{Action, NUM_ACTIONS, Observation};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A uniformly random pixel of the whole image.
#[derive(Debug, Clone)]
pub struct RandomPolicy {
    rng: ChaCha8Rng,
}

impl RandomPolicy {
    /// Draws from a generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }
}

impl Policy for RandomPolicy {
    fn act(&mut self, _observation: &Observation) -> Action {
        Action::from_index(self.rng.random_range(0..NUM_ACTIONS))
    }
}

/// A uniformly random pixel among those whose point lies in W_I (any pixel if none does).
#[derive(Debug, Clone)]
pub struct SafeRandomPolicy {
    rng: ChaCha8Rng,
}

impl SafeRandomPolicy {
    /// Draws from a generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }
}

impl Policy for SafeRandomPolicy {
    fn act(&mut self, observation: &Observation) -> Action {
        let safe: Vec<usize> = (0..NUM_ACTIONS)
            .filter(|&i| observation.workspace_mask[i])
            .collect();
        if safe.is_empty() {
            return Action::from_index(self.rng.random_range(0..NUM_ACTIONS));
        }
        Action::from_index(safe[self.rng.random_range(0..safe.len())])
    }
}
