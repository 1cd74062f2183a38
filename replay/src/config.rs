//! Typed configuration of the replay, its rate limiter and its service, loaded from
//! TOML. `assets/replay.toml` is embedded as the defaults; a file only overrides keys.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::frame_store::Frame;
use crate::slot::Slot;
use crate::{OBS_BYTES, Transition, WorkspaceMask};

/// The embedded defaults (`assets/replay.toml`).
pub const DEFAULT_TOML: &str = include_str!("../../assets/replay.toml");

/// Most actor processes one replay serves (`service.max_actors`).
pub const MAX_ACTORS: usize = 256;
/// Most transitions per iceoryx2 sample (`service.actor_chunk`).
pub const MAX_ACTOR_CHUNK: usize = 1024;
/// Most samples queued per actor (`service.actor_queue`).
pub const MAX_ACTOR_QUEUE: usize = 1024;
/// Largest batch (`service.max_batch`).
pub const MAX_BATCH: usize = 4096;
/// Longest `service.name`: iceoryx2 allows 255 bytes and appends `/<topic>`.
pub const MAX_NAME_LEN: usize = 200;
/// Keys of `[service]` that files of earlier versions hold and this one ignores, with
/// why (an old run directory's `config.toml` stays readable).
const RETIRED_SERVICE_KEYS: &[(&str, &str)] =
    &[("idle_sleep_us", "the replay sleeps until a peer wakes it")];
/// Longest of `dead_node_check_ms` and `send_retry_ms`, in
/// microseconds (60 s).
pub const MAX_PERIOD_US: u64 = 60_000_000;
/// Bytes of one sampled transition in a batch's shared memory: s, s', mask, key,
/// weight and scalars.
const BATCH_ITEM_BYTES: u64 = 2 * OBS_BYTES as u64 + size_of::<WorkspaceMask>() as u64 + 32;
/// Batches the shared-memory estimate counts: being gathered, queued for the
/// learner, held by it.
const BATCHES_IN_FLIGHT: u64 = 4;
/// Samples an actor's queue holds beyond `actor_queue`: those the service borrows.
const BORROWED_SAMPLES: u64 = 2;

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
        let mut overrides: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            anyhow::anyhow!(
                "replay config is not valid TOML: {}",
                unload_types::config_text::bounded(&e.to_string())
            )
        })?;
        if let Some(toml::Value::Table(service)) = overrides.get_mut("service") {
            for (key, why) in RETIRED_SERVICE_KEYS {
                if service.remove(*key).is_some() {
                    eprintln!("note: service.{key} is no longer used ({why}); ignored");
                }
            }
        }
        merge_toml(&mut merged, overrides);
        let config: Self = toml::Value::Table(merged).try_into().map_err(|e| {
            anyhow::anyhow!(
                "replay config: {} (see assets/replay.toml for the keys)",
                unload_types::config_text::bounded(&e.to_string())
            )
        })?;
        config.validate()?;
        Ok(config)
    }

    /// Reads and parses a config file.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = unload_types::config_text::read_config_text(path, "replay config")?;
        Self::from_toml_str(&text).map_err(|e| anyhow::anyhow!("{}: {e:#}", path.display()))
    }

    /// Checks ranges, the rate limiter's deadlock condition, and that the replay's
    /// estimated memory fits the machine ([`ReplayParams::validate`]). The shared
    /// memory of the iceoryx2 transport is checked apart, by
    /// [`ServiceConfig::check_shared_memory`].
    pub fn validate(&self) -> anyhow::Result<()> {
        self.replay.validate()?;
        self.rate_limiter.validate(self.service.max_batch)?;
        anyhow::ensure!(
            self.rate_limiter.min_size <= self.replay.capacity,
            "rate_limiter.min_size ({}) is above replay.capacity ({}): the replay never holds \
             that many transitions, so the learner would never start; lower min_size or \
             raise capacity",
            self.rate_limiter.min_size,
            self.replay.capacity
        );
        self.service.validate()
    }
}

impl ServiceConfig {
    /// Checks the name, the limits that size the iceoryx2 services and the periods.
    pub fn validate(&self) -> anyhow::Result<()> {
        let name = &self.name;
        anyhow::ensure!(!name.is_empty(), "service.name must not be empty");
        anyhow::ensure!(
            name.len() <= MAX_NAME_LEN,
            "service.name is {} bytes long; use at most {MAX_NAME_LEN} (iceoryx2 allows 255 \
             with the topic appended)",
            name.len()
        );
        anyhow::ensure!(
            name.bytes().all(|b| b.is_ascii_graphic()),
            "service.name = {name:?}: use printable ASCII without spaces (iceoryx2 refuses \
             NUL and non-ASCII), e.g. \"unload/replay\""
        );
        anyhow::ensure!(
            !name.starts_with("iox2://"),
            "service.name = {name:?}: the prefix iox2:// is iceoryx2's own; pick another name"
        );
        anyhow::ensure!(
            (1..=MAX_ACTORS).contains(&self.max_actors),
            "service.max_actors = {} must be in 1..={MAX_ACTORS}: iceoryx2 sizes every \
             service's tables by it (a huge value crashes it and fills /dev/shm) and each \
             actor queues up to actor_queue * actor_chunk transitions in shared memory",
            self.max_actors
        );
        for (key, value, max) in [
            ("actor_chunk", self.actor_chunk, MAX_ACTOR_CHUNK),
            ("actor_queue", self.actor_queue, MAX_ACTOR_QUEUE),
            ("max_batch", self.max_batch, MAX_BATCH),
        ] {
            anyhow::ensure!(
                (1..=max).contains(&value),
                "service.{key} = {value} must be in 1..={max}: it sizes shared-memory \
                 segments of about 25 kB per transition"
            );
        }
        for (key, value, per_us) in [
            ("dead_node_check_ms", self.dead_node_check_ms, 1_000),
            ("send_retry_ms", self.send_retry_ms, 1_000),
        ] {
            anyhow::ensure!(
                (1..=MAX_PERIOD_US / per_us).contains(&value),
                "service.{key} = {value} must be in 1..={} (0 would spin, more than 60 s \
                 would stall the service or its peers)",
                MAX_PERIOD_US / per_us
            );
        }
        Ok(())
    }

    /// Estimated bytes of shared memory the iceoryx2 services hold when every queue is
    /// full: each of `max_actors` actors' `actor_queue` (+ borrowed) samples of
    /// `actor_chunk` transitions, plus a few batches of `max_batch` items.
    pub fn shared_memory_bytes(&self) -> u64 {
        let transition = size_of::<Transition>() as u64;
        let actors = self.max_actors as u64
            * (self.actor_queue as u64 + BORROWED_SAMPLES)
            * self.actor_chunk as u64
            * transition;
        let batches = BATCHES_IN_FLIGHT * self.max_batch as u64 * BATCH_ITEM_BYTES;
        actors.saturating_add(batches)
    }

    /// Refuses a config whose [`Self::shared_memory_bytes`] exceeds the free space of
    /// /dev/shm (no check where it cannot be read). For the iceoryx2 transport, before
    /// it opens its services; the in-process transport uses no shared memory.
    pub fn check_shared_memory(&self) -> anyhow::Result<()> {
        match free_bytes(c"/dev/shm") {
            Some(free) => self.check_shared_memory_against(free),
            None => Ok(()),
        }
    }

    /// [`Self::check_shared_memory`] with `free` bytes in /dev/shm.
    pub fn check_shared_memory_against(&self, free: u64) -> anyhow::Result<()> {
        let needed = self.shared_memory_bytes();
        anyhow::ensure!(
            needed <= free,
            "service.max_actors * (actor_queue + {BORROWED_SAMPLES}) * actor_chunk transitions \
             ({} * {} * {} * {} B) and {BATCHES_IN_FLIGHT} batches of service.max_batch = {} \
             need about {} of shared memory, but /dev/shm has {} free; lower these keys or \
             enlarge /dev/shm (e.g. docker --shm-size)",
            self.max_actors,
            self.actor_queue as u64 + BORROWED_SAMPLES,
            self.actor_chunk,
            size_of::<Transition>(),
            self.max_batch,
            human(needed),
            human(free)
        );
        Ok(())
    }
}

/// Bytes that an unprivileged process may still write to the file system at `path`.
#[allow(clippy::unnecessary_cast)] // the fields are narrower than u64 on some targets
fn free_bytes(path: &std::ffi::CStr) -> Option<u64> {
    let mut stat = std::mem::MaybeUninit::<libc::statvfs>::uninit();
    // SAFETY: `path` is NUL-terminated and `stat` is writable; statvfs fills it on success.
    let rc = unsafe { libc::statvfs(path.as_ptr(), stat.as_mut_ptr()) };
    if rc != 0 {
        return None;
    }
    // SAFETY: statvfs returned 0, so it initialised `stat`.
    let stat = unsafe { stat.assume_init() };
    Some((stat.f_bavail as u64).saturating_mul(stat.f_frsize as u64))
}

/// Physical memory from /proc/meminfo's MemTotal, if readable.
fn physical_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib.saturating_mul(1024))
}

/// `bytes` in TiB, GiB or MiB, for messages.
fn human(bytes: u64) -> String {
    if bytes >= 1 << 40 {
        format!("{:.1} TiB", bytes as f64 / (1u64 << 40) as f64)
    } else if bytes >= 1 << 30 {
        format!("{:.1} GiB", bytes as f64 / (1u64 << 30) as f64)
    } else {
        format!("{:.1} MiB", bytes as f64 / (1u64 << 20) as f64)
    }
}

impl ReplayParams {
    /// Checks ranges, and that [`Self::memory_bytes`] fits the machine's physical
    /// memory (no check where /proc/meminfo cannot be read).
    pub fn validate(&self) -> anyhow::Result<()> {
        anyhow::ensure!(
            (1..=u32::MAX as usize / 2).contains(&self.capacity),
            "replay.capacity must be in 1..2^31, got {}",
            self.capacity
        );
        if let Some(memory) = physical_memory() {
            self.check_memory_against(memory)?;
        }
        anyhow::ensure!(
            self.alpha >= 0.0 && self.alpha.is_finite(),
            "replay.alpha must be a finite number >= 0, got {}",
            self.alpha
        );
        for (name, beta) in [("beta_start", self.beta_start), ("beta_end", self.beta_end)] {
            anyhow::ensure!(
                (0.0..=1.0).contains(&beta),
                "replay.{name} must be in [0, 1], got {beta}"
            );
        }
        anyhow::ensure!(
            self.priority_epsilon > 0.0 && self.priority_epsilon.is_finite(),
            "replay.priority_epsilon must be a finite number > 0, got {}",
            self.priority_epsilon
        );
        Ok(())
    }

    /// Estimated bytes of a full replay: per transition one frame (s' shared with the
    /// next s), its reference count and a slot, plus three f64 trees over the leaves
    /// (rounded up to a power of two); about 17.0 kB per transition.
    pub fn memory_bytes(&self) -> u64 {
        let per_transition = (size_of::<Frame>() + 4 + size_of::<Slot>()) as u64;
        let tree = self.capacity.max(1).next_power_of_two() as u64 * 2 * 3 * 8;
        (self.capacity as u64)
            .saturating_mul(per_transition)
            .saturating_add(tree)
    }

    /// Refuses a capacity whose [`Self::memory_bytes`] exceeds `memory` bytes.
    pub fn check_memory_against(&self, memory: u64) -> anyhow::Result<()> {
        let needed = self.memory_bytes();
        anyhow::ensure!(
            needed <= memory,
            "replay.capacity = {} needs about {} ({} B per transition), more than this \
             machine's {} of memory; lower replay.capacity",
            self.capacity,
            human(needed),
            needed / self.capacity as u64,
            human(memory)
        );
        Ok(())
    }
}

impl RateLimiterConfig {
    /// Checks ranges, and that a batch of `max_batch` can never leave both sides waiting.
    pub fn validate(&self, max_batch: usize) -> anyhow::Result<()> {
        anyhow::ensure!(
            self.samples_per_insert > 0.0 && self.samples_per_insert.is_finite(),
            "rate_limiter.samples_per_insert must be a finite number > 0, got {}",
            self.samples_per_insert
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

/// Puts every key of `overrides` into `base`, merging tables present in both (how a
/// config file's keys override the defaults, and a preset's those it extends).
pub fn merge_toml(base: &mut toml::Table, overrides: toml::Table) {
    for (key, value) in overrides {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_toml(b, o),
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

    /// The error of `text` as overrides, checking that it names `key`.
    fn refused(text: &str, key: &str) -> String {
        let err = ReplayConfig::from_toml_str(text)
            .expect_err(text)
            .to_string();
        assert!(err.contains(key), "{text}: {err}");
        err
    }

    #[test]
    fn defaults_are_valid() {
        let config = ReplayConfig::default();
        config.validate().unwrap();
        // About 17.0 kB per transition, as the crate docs say.
        let per = config.replay.memory_bytes() / config.replay.capacity as u64;
        assert!((16_900..17_100).contains(&per), "{per}");
        config.service.check_shared_memory_against(1 << 30).unwrap();
    }

    #[test]
    fn a_min_size_above_the_capacity_is_refused() {
        let err = refused(
            "[replay]\ncapacity = 100\n[rate_limiter]\nmin_size = 101\n",
            "rate_limiter.min_size",
        );
        assert!(err.contains("replay.capacity (100)"), "{err}");
        ReplayConfig::from_toml_str("[replay]\ncapacity = 100\n[rate_limiter]\nmin_size = 100\n")
            .unwrap();
    }

    #[test]
    fn max_actors_is_bounded() {
        for n in ["0", "257", "1000000", "9223372036854775807"] {
            let err = refused(
                &format!("[service]\nmax_actors = {n}\n"),
                "service.max_actors",
            );
            assert!(err.contains("iceoryx2"), "{err}");
        }
        ReplayConfig::from_toml_str("[service]\nmax_actors = 256\n").unwrap();
    }

    #[test]
    fn segment_sizes_are_bounded() {
        for (key, bad, good) in [
            ("actor_chunk", 1025, 1024),
            ("actor_queue", 1025, 1024),
            ("max_batch", 4097, 4096),
        ] {
            refused(
                &format!("[service]\n{key} = {bad}\n"),
                &format!("service.{key}"),
            );
            refused(
                &format!("[service]\n{key} = 0\n"),
                &format!("service.{key}"),
            );
            ReplayConfig::from_toml_str(&format!("[service]\n{key} = {good}\n")).unwrap();
        }
    }

    #[test]
    fn retired_keys_are_ignored_and_unknown_ones_refused() {
        let config = ReplayConfig::from_toml_str("[service]\nidle_sleep_us = 50\n").unwrap();
        assert_eq!(config, ReplayConfig::default());
        refused("[service]\nidle_sleep_ms = 50\n", "idle_sleep_ms");
    }

    #[test]
    fn periods_are_bounded() {
        for (key, bad) in [("dead_node_check_ms", 60_001), ("send_retry_ms", 60_001)] {
            refused(
                &format!("[service]\n{key} = 0\n"),
                &format!("service.{key}"),
            );
            refused(
                &format!("[service]\n{key} = {bad}\n"),
                &format!("service.{key}"),
            );
        }
    }

    #[test]
    fn service_name_is_checked() {
        let long = "a".repeat(MAX_NAME_LEN + 1);
        for name in [
            "",
            "a\\u0000b",
            "ünload",
            "two words",
            "iox2://x",
            long.as_str(),
        ] {
            refused(&format!("[service]\nname = \"{name}\"\n"), "service.name");
        }
        let longest = "a".repeat(MAX_NAME_LEN);
        ReplayConfig::from_toml_str(&format!("[service]\nname = \"{longest}\"\n")).unwrap();
    }

    #[test]
    fn capacity_must_fit_in_memory() {
        let params = |capacity| ReplayParams {
            capacity,
            ..ReplayConfig::default().replay
        };
        let err = params(100_000)
            .check_memory_against(1 << 30)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("replay.capacity = 100000") && err.contains("1.0 GiB"),
            "{err}"
        );
        params(100_000).check_memory_against(2 << 30).unwrap();
        // 2^31 - 1 transitions need about 27 TB: more than any machine's MemTotal.
        if physical_memory().is_some() {
            let err = refused("[replay]\ncapacity = 2147483647\n", "replay.capacity");
            assert!(err.contains("memory"), "{err}");
        }
        refused("[replay]\ncapacity = 2147483648\n", "replay.capacity");
    }

    #[test]
    fn shared_memory_must_fit_in_dev_shm() {
        let service = ReplayConfig::default().service;
        let err = service
            .check_shared_memory_against(10 << 20)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("service.max_actors") && err.contains("/dev/shm has 10.0 MiB"),
            "{err}"
        );
        // All limits at their maximum: about 6.7 TB.
        let huge = ServiceConfig {
            max_actors: MAX_ACTORS,
            actor_queue: MAX_ACTOR_QUEUE,
            actor_chunk: MAX_ACTOR_CHUNK,
            ..service
        };
        huge.validate().unwrap();
        if free_bytes(c"/dev/shm").is_some() {
            assert!(huge.check_shared_memory().is_err());
        }
    }

    #[test]
    fn bad_values_are_refused() {
        assert!(ReplayConfig::from_toml_str("[replay]\ncapacity = 0\n").is_err());
        assert!(ReplayConfig::from_toml_str("[replay]\ncapacty = 5\n").is_err());
        let err = ReplayConfig::from_toml_str("[rate_limiter]\ntolerance = 1.0\n").unwrap_err();
        assert!(err.to_string().contains("wait for each other"), "{err}");
    }
}
