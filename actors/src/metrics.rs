//! Prometheus metrics of the actors (labelled by actor id).

use std::sync::LazyLock;

use prometheus::{
    Counter, CounterVec, IntCounter, IntCounterVec, IntGauge, IntGaugeVec, register_counter_vec,
    register_int_counter_vec, register_int_gauge_vec,
};

use unload_sim::EpisodeSummary;

static ENV_STEPS: LazyLock<IntCounterVec> = LazyLock::new(|| {
    register_int_counter_vec!(
        "actor_env_steps_total",
        "Environment steps (decisions) taken",
        &["actor"]
    )
    .expect("metric registers once")
});
static EPISODES: LazyLock<IntCounterVec> = LazyLock::new(|| {
    register_int_counter_vec!("actor_episodes_total", "Episodes finished", &["actor"])
        .expect("metric registers once")
});
static PICKS: LazyLock<IntCounterVec> = LazyLock::new(|| {
    register_int_counter_vec!("actor_picks_total", "Successful picks", &["actor"])
        .expect("metric registers once")
});
static OUT_OF_WORKSPACE: LazyLock<IntCounterVec> = LazyLock::new(|| {
    register_int_counter_vec!(
        "actor_out_of_workspace_total",
        "Attempted picks outside W_I",
        &["actor"]
    )
    .expect("metric registers once")
});
static SEND_SECONDS: LazyLock<CounterVec> = LazyLock::new(|| {
    register_counter_vec!(
        "actor_send_seconds_total",
        "Seconds spent handing transitions to the replay (sink.send)",
        &["actor"]
    )
    .expect("metric registers once")
});

static WEIGHTS_REFUSED: LazyLock<IntCounterVec> = LazyLock::new(|| {
    register_int_counter_vec!(
        "actor_weights_refused_total",
        "Weights payloads refused (corrupt or mismatched); the actor kept its old weights",
        &["actor"]
    )
    .expect("metric registers once")
});
static WEIGHTS_VERSION: LazyLock<IntGaugeVec> = LazyLock::new(|| {
    register_int_gauge_vec!(
        "actor_weights_version",
        "Version (learner updates) of the weights the actor acts with",
        &["actor"]
    )
    .expect("metric registers once")
});

/// One actor's handles into the shared metric families.
pub struct ActorMetrics {
    /// Weights refused by this actor.
    pub weights_refused: IntCounter,
    /// Environment steps of this actor.
    pub env_steps: IntCounter,
    /// Seconds this actor spent in `sink.send`.
    pub send_seconds: Counter,
    /// Version of the weights this actor acts with.
    pub weights_version: IntGauge,
    episodes: IntCounter,
    picks: IntCounter,
    out_of_workspace: IntCounter,
}

impl ActorMetrics {
    /// The counters labelled with `actor`.
    pub fn for_actor(actor: u32) -> Self {
        let label = actor.to_string();
        Self {
            weights_refused: WEIGHTS_REFUSED.with_label_values(&[&label]),
            env_steps: ENV_STEPS.with_label_values(&[&label]),
            send_seconds: SEND_SECONDS.with_label_values(&[&label]),
            weights_version: WEIGHTS_VERSION.with_label_values(&[&label]),
            episodes: EPISODES.with_label_values(&[&label]),
            picks: PICKS.with_label_values(&[&label]),
            out_of_workspace: OUT_OF_WORKSPACE.with_label_values(&[&label]),
        }
    }

    /// Counts a finished episode.
    pub fn record_episode(&self, summary: &EpisodeSummary) {
        self.episodes.inc();
        self.picks.inc_by(summary.picks as u64);
        self.out_of_workspace
            .inc_by(summary.out_of_workspace as u64);
    }
}
