//! Prometheus metrics of a replay service. Rates (inserts/s, ...) are the `rate()` of
//! the counters.

use prometheus::{Histogram, HistogramOpts, IntCounter, IntCounterVec, IntGauge, Opts, Registry};

use crate::prioritized_replay::Rejected;

/// The replay service's metrics, registered in one registry.
#[derive(Clone)]
pub struct ReplayMetrics {
    /// Transitions stored.
    pub size: IntGauge,
    /// Bytes held by the stored data.
    pub bytes: IntGauge,
    /// Transitions inserted.
    pub inserts: IntCounter,
    /// Transitions inserted, by `actor` = the id of the actor whose chunk they came in.
    pub actor_inserts: IntCounterVec,
    /// Transitions sampled.
    pub sampled: IntCounter,
    /// Batches sampled.
    pub batches: IntCounter,
    /// Priority updates applied.
    pub priority_updates: IntCounter,
    /// Transitions evicted.
    pub evictions: IntCounter,
    /// Times a side started waiting on the rate limiter, by `side` = sample | insert.
    pub rate_limiter_waits: IntCounterVec,
    /// Transitions an actor sent that never arrived (gaps in its sequence numbers).
    pub lost: IntCounter,
    /// Seconds to write one snapshot.
    pub snapshot_seconds: Histogram,
    /// Transitions refused at insert (failed [`crate::Transition::check`]), by `actor`
    /// = the actor id they carried; see [`Self::count_rejected`].
    pub rejected: IntCounterVec,
    /// Sleeps of the idle service, by `ended_by` = wake (a peer's send woke it) |
    /// timeout (upkeep was due, or no peer notified).
    pub sleeps: IntCounterVec,
}

impl ReplayMetrics {
    /// Creates the metrics and registers them in `registry` (e.g.
    /// `prometheus::default_registry()`, which the process's /metrics serves).
    pub fn register(registry: &Registry) -> prometheus::Result<Self> {
        let m = Self::unregistered()?;
        registry.register(Box::new(m.size.clone()))?;
        registry.register(Box::new(m.bytes.clone()))?;
        registry.register(Box::new(m.inserts.clone()))?;
        registry.register(Box::new(m.actor_inserts.clone()))?;
        registry.register(Box::new(m.sampled.clone()))?;
        registry.register(Box::new(m.batches.clone()))?;
        registry.register(Box::new(m.priority_updates.clone()))?;
        registry.register(Box::new(m.evictions.clone()))?;
        registry.register(Box::new(m.rate_limiter_waits.clone()))?;
        registry.register(Box::new(m.lost.clone()))?;
        registry.register(Box::new(m.snapshot_seconds.clone()))?;
        registry.register(Box::new(m.rejected.clone()))?;
        registry.register(Box::new(m.sleeps.clone()))?;
        Ok(m)
    }

    /// Metrics that no registry exports (tests, benchmarks).
    pub fn unregistered() -> prometheus::Result<Self> {
        Ok(Self {
            size: IntGauge::new("replay_size", "Transitions stored in the replay")?,
            bytes: IntGauge::new("replay_bytes", "Bytes held by the replay's stored data")?,
            inserts: IntCounter::new("replay_inserts_total", "Transitions inserted")?,
            actor_inserts: IntCounterVec::new(
                Opts::new(
                    "replay_actor_inserts_total",
                    "Transitions inserted, by the actor that sent them",
                ),
                &["actor"],
            )?,
            sampled: IntCounter::new("replay_sampled_total", "Transitions sampled")?,
            batches: IntCounter::new("replay_batches_total", "Batches sampled")?,
            priority_updates: IntCounter::new(
                "replay_priority_updates_total",
                "Priority updates applied",
            )?,
            evictions: IntCounter::new("replay_evictions_total", "Transitions evicted (FIFO)")?,
            rate_limiter_waits: IntCounterVec::new(
                Opts::new(
                    "replay_rate_limiter_waits_total",
                    "Times a side started waiting on the rate limiter",
                ),
                &["side"],
            )?,
            lost: IntCounter::new(
                "replay_lost_total",
                "Transitions sent by actors that never arrived",
            )?,
            snapshot_seconds: Histogram::with_opts(
                HistogramOpts::new("replay_snapshot_seconds", "Time to write one snapshot")
                    .buckets(vec![0.01, 0.1, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0]),
            )?,
            rejected: IntCounterVec::new(
                Opts::new(
                    "replay_rejected_transitions_total",
                    "Transitions refused at insert (bad action, reward, discount or priority)",
                ),
                &["actor"],
            )?,
            sleeps: IntCounterVec::new(
                Opts::new(
                    "replay_sleeps_total",
                    "Sleeps of the idle service, by what ended them (wake | timeout)",
                ),
                &["ended_by"],
            )?,
        })
    }

    /// Adds one entry of [`crate::PrioritizedReplay::take_rejections`] to
    /// `replay_rejected_transitions_total{actor="<actor id>"}`.
    pub fn count_rejected(&self, rejected: &Rejected) {
        self.rejected
            .with_label_values(&[rejected.actor_id.to_string().as_str()])
            .inc_by(rejected.count);
    }
}
