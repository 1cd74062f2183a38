//! Reverb-style rate limiter: a minimum size before sampling and a target ratio of
//! sampled to inserted transitions, kept within a tolerance.
//!
//! With I inserts, S sampled transitions, target r and tolerance e, the "debt"
//! d = (I - min_size) r - S is what sampling owes. Then:
//! - a sample of n may go iff size >= min_size and d - n >= -e (sampling never runs
//!   more than e ahead of the ratio); otherwise the *learner* waits;
//! - an insert may go iff size < min_size or d + r <= e (actors never run more than e
//!   ahead); otherwise the *actors* wait.
//!
//! [`crate::RateLimiterConfig::validate`] ensures e >= (r + n_max) / 2, so at least one
//! side can always move. The limiter only decides; [`crate::ReplayService`] makes the
//! side wait by holding its request (learner: until its timeout, then `None`) or by
//! not draining its transport (actors: their sends block).

use crate::config::RateLimiterConfig;

/// The decision state of the rate limiter.
#[derive(Clone, Debug)]
pub struct RateLimiter {
    config: RateLimiterConfig,
    inserts: u64,
    sampled: u64,
}

impl RateLimiter {
    /// A limiter that has seen nothing yet.
    pub fn new(config: RateLimiterConfig) -> Self {
        Self {
            config,
            inserts: 0,
            sampled: 0,
        }
    }

    /// Resumes counting from a restored replay's lifetime counters.
    pub fn with_counts(mut self, inserts: u64, sampled: u64) -> Self {
        self.inserts = inserts;
        self.sampled = sampled;
        self
    }

    fn debt(&self) -> f64 {
        (self.inserts as f64 - self.config.min_size as f64) * self.config.samples_per_insert
            - self.sampled as f64
    }

    /// Whether a batch of `n` may be sampled from a replay of `size` now.
    pub fn can_sample(&self, n: usize, size: usize) -> bool {
        size >= self.config.min_size && size > 0 && self.debt() - n as f64 >= -self.config.tolerance
    }

    /// Whether one more transition may be inserted into a replay of `size` now.
    pub fn can_insert(&self, size: usize) -> bool {
        size < self.config.min_size
            || self.debt() + self.config.samples_per_insert <= self.config.tolerance
    }

    /// Records `n` inserted transitions.
    pub fn on_insert(&mut self, n: usize) {
        self.inserts += n as u64;
    }

    /// Records a sampled batch of `n`.
    pub fn on_sample(&mut self, n: usize) {
        self.sampled += n as u64;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limiter(min_size: usize, spi: f64, tolerance: f64) -> RateLimiter {
        RateLimiter::new(RateLimiterConfig {
            min_size,
            samples_per_insert: spi,
            tolerance,
        })
    }

    #[test]
    fn sampling_waits_for_min_size() {
        let mut l = limiter(10, 1.0, f64::INFINITY);
        for size in 0..10 {
            assert!(!l.can_sample(1, size), "size {size}");
            assert!(l.can_insert(size));
            l.on_insert(1);
        }
        assert!(l.can_sample(1, 10));
    }

    #[test]
    fn ratio_blocks_and_releases_each_side() {
        // One batch of 4 per insert, drift up to 8 sampled transitions.
        let mut l = limiter(2, 4.0, 8.0);
        l.on_insert(2);
        let size = 2;
        // At the min size the debt is 0: sampling may run 8 ahead = two batches of 4.
        assert!(l.can_sample(4, size));
        l.on_sample(4);
        assert!(l.can_sample(4, size));
        l.on_sample(4);
        assert!(!l.can_sample(4, size), "sampling must wait at debt -8");
        // An insert pays 4: sampling of 4 is released.
        assert!(l.can_insert(size));
        l.on_insert(1);
        assert!(l.can_sample(4, size + 1));
        // Actors run ahead: debt grows by 4 per insert until the tolerance of 8.
        l.on_insert(3); // debt = (6 - 2) * 4 - 8 = 8
        assert!(!l.can_insert(6), "actors must wait at debt 8");
        l.on_sample(4); // debt 4
        assert!(l.can_insert(6), "a sampled batch releases the actors");
    }

    #[test]
    fn infinite_tolerance_only_checks_min_size() {
        let mut l = limiter(1, 64.0, f64::INFINITY);
        l.on_insert(1);
        for _ in 0..1000 {
            assert!(l.can_sample(64, 1));
            l.on_sample(64);
        }
        assert!(l.can_insert(1));
    }
}
