//! Typed configuration of the replay, its rate limiter and its service, loaded from
//! TOML. `assets/replay.toml` is embedded as the defaults; a file only overrides keys.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The embedded defaults (`assets/replay.toml`).
pub const DEFAULT_TOML: &str = include_str!("../../assets/replay.toml");

/// Everything the replay process reads from its config file.
#[derive(Clone, Debug, Deserialize, PartialEq, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayConfig {
    /// The data structure.
    pub replay: ReplayParams,
    /// Who waits for whom.
    pub rate_limiter: RateLimiterConfig,
    /// The service process and its iceoryx2 transport.
    pub service: ServiceConfig,
}

/// Parameters of [`crate::PrioritizedReplay`].
#[derive(Clone, Debug, Deserialize, PartialEq, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayParams {
    /// Transitions kept before FIFO eviction.
    pub capacity: usize,
    /// Priority exponent; 0 samples uniformly.
    pub alpha: f64,
    /// Importance-sampling exponent at the first batch.
    pub beta_start: f64,
    /// Importance-sampling exponent after annealing.
    pub beta_end: f64,
    /// Batches over which beta moves linearly from start to end.
    pub beta_anneal_batches: u64,
    /// Smallest priority stored.
    pub priority_epsilon: f64,
    /// Seed of the sampling RNG.
    pub seed: u64,
}

/// Parameters of [`crate::RateLimiter`].
#[derive(Clone, Debug, Deserialize, PartialEq, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RateLimiterConfig {
    /// Size before sampling may start.
    pub min_size: usize,
    /// Target sampled transitions per inserted transition.
    pub samples_per_insert: f64,
    /// Allowed drift from the target, in sampled transitions (`inf` = ratio off).
    pub tolerance: f64,
}

/// Parameters of [`crate::ReplayService`] and the iceoryx2 transport.
#[derive(Clone, Debug, Deserialize, PartialEq, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ServiceConfig {
    /// Prefix of the iceoryx2 service names.
    pub name: String,
    /// Snapshot file; empty = none.
    pub snapshot_path: PathBuf,
    /// Seconds between periodic snapshots; 0 = only on shutdown.
    pub snapshot_period_s: u64,
    /// Actor processes that may publish at once.
    pub max_actors: usize,
    /// Transitions per iceoryx2 sample.
    pub actor_chunk: usize,
    /// iceoryx2 samples queued per actor.
    pub actor_queue: usize,
    /// Largest batch a learner may request.
    pub max_batch: usize,
    /// Idle sleep of the service loop, microseconds.
    pub idle_sleep_us: u64,
    /// Period of dead-node cleanup, milliseconds.
    pub dead_node_check_ms: u64,
    /// How long one blocked delivery waits before checking its receiver, milliseconds.
    pub send_retry_ms: u64,
    /// The iceoryx2 learner asks for its next batch as soon as it has one, so the
    /// service gathers while the learner trains (that batch is drawn before the
    /// priority updates of the current one arrive, as in Ape-X's prefetching learner).
    /// Defaults to true when a file predating this key leaves it out.
    #[serde(default = "enabled")]
    pub learner_prefetch: bool,
}

fn enabled() -> bool {
    true
}

impl Default for ReplayConfig {
    fn default() -> Self {
        Self::from_toml_str("").expect("the embedded assets/replay.toml is valid")
    }
}

impl ReplayConfig {
    /// Parses `text` as overrides of the embedded defaults and validates the result.
    pub fn from_toml_str(text: &str) -> anyhow::Result<Self> {
        let mut merged: toml::Table = DEFAULT_TOML.parse()?;
        let overrides: toml::Table = text
            .parse()
            .map_err(|e| anyhow::anyhow!("replay config is not valid TOML: {e}"))?;
        merge(&mut merged, overrides);
        let config: Self = toml::Value::Table(merged).try_into().map_err(|e| {
            anyhow::anyhow!("replay config: {e} (see assets/replay.toml for the keys)")
        })?;
        config.validate()?;
        Ok(config)
    }

    /// Reads and parses a config file.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("cannot read replay config {}: {e}", path.display()))?;
        Self::from_toml_str(&text).map_err(|e| anyhow::anyhow!("{}: {e:#}", path.display()))
    }

    /// Checks ranges and the rate limiter's deadlock condition.
    pub fn validate(&self) -> anyhow::Result<()> {
        self.replay.validate()?;
        self.rate_limiter.validate(self.service.max_batch)?;
        let s = &self.service;
        anyhow::ensure!(s.max_actors >= 1, "service.max_actors must be >= 1");
        anyhow::ensure!(s.actor_chunk >= 1, "service.actor_chunk must be >= 1");
        anyhow::ensure!(s.actor_queue >= 1, "service.actor_queue must be >= 1");
        anyhow::ensure!(s.max_batch >= 1, "service.max_batch must be >= 1");
        anyhow::ensure!(!s.name.is_empty(), "service.name must not be empty");
        Ok(())
    }
}

impl ReplayParams {
    /// Checks ranges.
    pub fn validate(&self) -> anyhow::Result<()> {
        anyhow::ensure!(
            (1..=u32::MAX as usize / 2).contains(&self.capacity),
            "replay.capacity must be in 1..=2^31, got {}",
            self.capacity
        );
        anyhow::ensure!(
            self.alpha >= 0.0 && self.alpha.is_finite(),
            "replay.alpha must be >= 0"
        );
        for (name, beta) in [("beta_start", self.beta_start), ("beta_end", self.beta_end)] {
            anyhow::ensure!(
                (0.0..=1.0).contains(&beta),
                "replay.{name} must be in [0, 1], got {beta}"
            );
        }
        anyhow::ensure!(
            self.priority_epsilon > 0.0 && self.priority_epsilon.is_finite(),
            "replay.priority_epsilon must be > 0"
        );
        Ok(())
    }
}

impl RateLimiterConfig {
    /// Checks ranges, and that a batch of `max_batch` can never leave both sides waiting.
    pub fn validate(&self, max_batch: usize) -> anyhow::Result<()> {
        anyhow::ensure!(
            self.samples_per_insert > 0.0 && self.samples_per_insert.is_finite(),
            "rate_limiter.samples_per_insert must be > 0"
        );
        let needed = (self.samples_per_insert + max_batch as f64) / 2.0;
        anyhow::ensure!(
            self.tolerance >= needed,
            "rate_limiter.tolerance = {} would let sampling and inserts wait for each other; \
             use at least (samples_per_insert + service.max_batch) / 2 = {needed}",
            self.tolerance
        );
        Ok(())
    }
}

fn merge(base: &mut toml::Table, overrides: toml::Table) {
    for (key, value) in overrides {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_parse_and_overrides_apply() {
        let config = ReplayConfig::from_toml_str("[replay]\nalpha = 0.0\n").unwrap();
        assert_eq!(config.replay.alpha, 0.0);
        assert_eq!(config.replay.capacity, 100_000);
        assert_eq!(ReplayConfig::default().replay.alpha, 0.6);
    }

    #[test]
    fn bad_values_are_refused() {
        assert!(ReplayConfig::from_toml_str("[replay]\ncapacity = 0\n").is_err());
        assert!(ReplayConfig::from_toml_str("[replay]\ncapacty = 5\n").is_err());
        let err = ReplayConfig::from_toml_str("[rate_limiter]\ntolerance = 1.0\n").unwrap_err();
        assert!(err.to_string().contains("wait for each other"), "{err}");
    }
}
