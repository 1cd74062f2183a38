//! Prometheus metrics of the actors, labelled by actor id.

use std::sync::LazyLock;

use prometheus::{IntCounter, IntCounterVec, register_int_counter_vec};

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

/// One actor's handles into the shared metric families.
pub struct ActorMetrics {
    /// Environment steps of this actor.
    pub env_steps: IntCounter,
    episodes: IntCounter,
    picks: IntCounter,
    out_of_workspace: IntCounter,
}

impl ActorMetrics {
    /// The counters labelled with `actor`.
    pub fn for_actor(actor: u32) -> Self {
        let label = actor.to_string();
        Self {
            env_steps: ENV_STEPS.with_label_values(&[&label]),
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

/// The learner's gauges and counters (one learner per process).
pub struct LearnerMetrics {
    updates: IntCounter,
    loss: prometheus::Gauge,
    mean_q: prometheus::Gauge,
    /// Normalised picks of the last greedy evaluation.
    pub eval_picks: prometheus::Gauge,
}

static LEARNER: LazyLock<LearnerMetrics> = LazyLock::new(|| LearnerMetrics {
    updates: prometheus::register_int_counter!("learner_updates_total", "Learner updates")
        .expect("metric registers once"),
    loss: prometheus::register_gauge!("learner_loss", "Loss of the last update")
        .expect("metric registers once"),
    mean_q: prometheus::register_gauge!("learner_mean_q", "Mean min_k Q(s, a) of the last batch")
        .expect("metric registers once"),
    eval_picks: prometheus::register_gauge!(
        "learner_eval_picks",
        "Normalised picks of the last evaluation"
    )
    .expect("metric registers once"),
});

impl LearnerMetrics {
    /// The process's learner metrics.
    pub fn get() -> &'static Self {
        &LEARNER
    }

    /// Records one update.
    pub fn record(&self, stats: &unload_learner::UpdateStats) {
        self.updates.inc();
        self.loss.set(f64::from(stats.loss));
        self.mean_q.set(f64::from(stats.mean_q));
    }
}
